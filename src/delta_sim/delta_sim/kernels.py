"""The compiled truth-dynamics kernels, public: what other packages may call of them.

The kernels themselves live in the package's private module ``delta_sim._fast`` (numba, scalar
code; the same equations as :class:`delta_sim.dynamics.TruthDynamics`). This module is the name
another package imports them by: the analysis (``delta_analysis.disturbance``) and the model
benchmark (``delta_studies.bench.model``).

- :func:`pack_params`: a ``RobotParams`` as the kernels' packed parameter vector.
- :func:`truth_accel`: ``thetadd = M^-1 (tau + d - C thetad - G - F)`` into an output array;
  returns False when the configuration cannot be assembled or is singular.
- :func:`rk4_step`: the plant's step (RK4, ``substeps`` fixed steps, the command held and
  saturated, the disturbance read from a table at the stage times) into an output array;
  returns False on failure.
- :data:`HAVE_NUMBA`: whether numba compiles them (without it they run as plain Python).
"""

from delta_sim._fast import HAVE_NUMBA, pack_params, rk4_step, truth_accel

__all__ = ["HAVE_NUMBA", "pack_params", "rk4_step", "truth_accel"]
