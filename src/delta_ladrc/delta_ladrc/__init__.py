"""delta_ladrc."""
