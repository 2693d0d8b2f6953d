"""delta_trajectory."""
