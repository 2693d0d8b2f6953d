"""Where a package's configuration file is found, and reading it guarded: moved to
``delta_ros.config_files`` (the node adapters of every package read their installed defaults
with it); the names stay importable from here."""

from delta_ros.config_files import (  # noqa: F401 - re-exported for delta_sim's users
    MAX_CONFIG_BYTES,
    find_config_file,
    load_keyed_yaml,
    load_yaml_file,
)
