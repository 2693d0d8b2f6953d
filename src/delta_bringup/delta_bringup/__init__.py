"""delta_bringup: the composition layer (scenario -> node parameters), bring-up and supervision,
experiments, studies and the demo."""
