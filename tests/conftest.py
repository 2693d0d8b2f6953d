"""Shared test set-up: keep DDS local. The packages under test are the installed ones of the
sourced workspace (scripts/test sources it; nothing here changes sys.path)."""

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("MPLBACKEND", "Agg")
