"""Learned models of reach-and-grasp: GMM/GMR, SEDS, CDS, rest posture, DMP, ECVD fields.

``models`` imports nothing else of the project; it depends on numpy, scipy and scikit-learn.

Notation (Lukic et al., section IV; the same names are used in code):

- ``xi`` (n_dims,): a DS state in the target frame, attractor ``xi* = 0`` unless given;
  ``xi_dot``: its time derivative (state units per second). ``X``, ``X_dot``: (n_samples, n_dims)
  concatenated demonstrations.
- ``xi_e`` (2,) retinal error, ``xi_a`` (3,) palm minus target (m), ``xi_h`` (9,) hand joints
  minus grasp configuration (rad); ``Psi_e = ||xi_e||``, ``Psi_a = ||xi_a||`` couplings;
  ``alpha`` speed and ``beta`` amplitude gains (Algorithm 1).
- A GMM has ``K = n_components`` Gaussians: priors ``pi_k`` (K,), means ``mu_k`` (K, n),
  covariances ``Sigma_k`` (K, n, n); GMR conditions output dims ``i_out`` on input dims ``i_in``.
- SEDS: ``A_k`` (K, n_dims, n_dims) with ``A_k + A_k^T`` negative definite, ``b_k = -A_k xi*``.

Main entry points (imported lazily, so ``import models.dmp`` stays light):
``GMR`` (models.gmr), ``SEDS`` (models.seds), ``CDS``/``CDSConfig`` (models.cds),
``RestPostureModel`` (models.rest_posture), ``load_lasa`` (models.lasa),
``grid_search`` (models.selection), ``save_model``/``load_model`` (models.model_io).
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "GMR": "models.gmr",
    "SEDS": "models.seds",
    "CDS": "models.cds",
    "CDSConfig": "models.cds",
    "RestPostureModel": "models.rest_posture",
    "load_lasa": "models.lasa",
    "grid_search": "models.selection",
    "save_model": "models.model_io",
    "load_model": "models.model_io",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'models' has no attribute {name!r}")
