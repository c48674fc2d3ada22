r"""Discrete dynamical-system motor primitives (DMPs) in the formulation of Kroemer et al.

Notation (Kroemer et al., "Grasping with vision descriptors and motor primitives", appendix
eq. 1 and section 2.3; Ijspeert et al. 2002/2003), used in every module of this package:

- ``t``: time in s, measured from the start of the movement; ``T`` a time grid, shape (n_steps,).
- ``y, yd, ydd``: position, velocity, acceleration of the primitives, shape (..., n_dims); one
  1-D DMP per dimension, all sharing a single canonical system.
- ``x``: phase of the canonical system, ``x_dot = -alpha_x x / tau``, ``x(0) = 1`` (see
  :mod:`models.dmp.canonical_system` for why ``tau`` appears inverted relative to the paper's
  typeset ``-alpha_x tau x``).
- ``tau``: duration (time scale) of the primitive in s; ``alpha_z, beta_z``: gains of the
  transformation system (critically damped for ``beta_z = alpha_z / 4``).
- ``g, y0``: goal and start; ``g_T, y0_T``: goal and start of the training demonstration.
- ``a``: amplitude scaling the forcing term; standard ``a = g - y0`` or the supervisory
  amplitude ``a = |eta (g - y0) + (1 - eta)(g_T - y0_T)|`` (section 2.3).
- ``f(x) = sum_j psi_j(x) w_j x / sum_j psi_j(x)``: forcing term with Gaussian basis functions
  ``psi_j(x) = exp(-h_j (x - c_j)^2)`` and weights ``w`` (``weights_``, shape
  (n_dims, n_weights_per_dim)).
- ``u``: detractor term (section 2.2), entering as
  ``ydd = alpha_z (beta_z tau^-2 (g - y) - tau^-1 yd) + a tau^-2 f(x) - tau^-2 u``.

Batch arrays put the batch axis first: ``(n_batch, n_steps, n_dims)``.
"""

from models.dmp.amplitude import kroemer_amplitude, standard_amplitude
from models.dmp.canonical_system import (
    basis_activations,
    basis_centres,
    canonical_alpha,
    phase,
)
from models.dmp.dmp import DMP, dmp_acceleration, dmp_integrate, target_forcing
from models.dmp.forcing_term import (
    design_matrix,
    forcing_term,
    least_squares_weights,
    lwr_weights,
)
from models.dmp.grasp import GraspPrimitives, demo_in_task_frame, final_direction
from models.dmp.task_frame import SupervisedReach, TaskFrames, task_frame_rotation

__all__ = [
    "DMP",
    "GraspPrimitives",
    "SupervisedReach",
    "TaskFrames",
    "basis_activations",
    "basis_centres",
    "canonical_alpha",
    "demo_in_task_frame",
    "design_matrix",
    "dmp_acceleration",
    "dmp_integrate",
    "final_direction",
    "forcing_term",
    "kroemer_amplitude",
    "least_squares_weights",
    "lwr_weights",
    "phase",
    "standard_amplitude",
    "target_forcing",
    "task_frame_rotation",
]
