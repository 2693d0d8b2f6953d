"""delta_sim."""
