"""Maximum-likelihood refinement of X and Z on absolute poses, with a covariance for X.

Model
-----
Every station predicts the constant transform Z (eye-in-hand ``base_T_target``)::

    Z_i = P_i @ X @ S(C_i, s),   P_i = base_T_gripper[i]  (eye-to-hand: its inverse)

where ``C_i = cam_T_target[i]`` and ``S`` multiplies its translation by the sensor scale ``s``
(1 unless estimated).  The residual of station i is the 6-vector, in Z's parent frame::

    r_i = [Log(R_Zi R_Z^T), t_Zi - t_Z]

Both pose stacks are noisy, as the one noise model says (:class:`handeye.noise.Noise`: robot
noise on the right of ``R_G``, gripper frame; sensor noise on the left of ``R_C``, camera frame,
where PnP's errors live: depth along z; the frames are stated in :mod:`handeye.noise`).  To first
order the residual is
``r_i = J_g,i eps_g + J_c,i eps_c`` with covariance ``Sigma_i = J_g Sigma_g J_g^T + J_c Sigma_c
J_c^T``; eliminating the true poses (the errors-in-variables nuisance parameters) leaves the
first-order maximum-likelihood cost ``sum_i r_i^T Sigma_i^-1 r_i``, minimized here by Gauss-Newton
over ``X``, ``Z`` (the target pose, a nuisance parameter) and optionally ``s``.  Updates are
``R <- Exp(dtheta) R``, ``t <- t + dt`` (the convention of the reported covariance).

Noise models
------------
``noise=`` is a :class:`handeye.noise.Noise`, a dict of its fields, or an estimated model's name:
``"auto"`` (default: isotropic robot; sensor tilts, rotation about the optical axis, lateral and
depth translation - 6 variance components; checked on coverage with pose-dependent robot error,
:func:`handeye.simulate.arm_stations`), ``"auto5"``, ``"diagonal"``, ``"isotropic"``; or given
sigmas or covariances, whose level is then known.  The components of each model and the frames
they apply in are listed once, in :mod:`handeye.noise` (``COMPONENTS``).

Estimated components are restricted (residual) maximum-likelihood estimates (REML; Patterson &
Thompson 1971, Harville 1977), computed by Fisher scoring (far from the optimum) and Newton steps
with the observed or average information (near it; Gilmour, Thompson & Cullis 1995) alternated
with the Gauss-Newton steps until both the parameters and the components stop changing, so the
result does not depend on the starting estimate; every update is a monotone ascent of the REML
likelihood (halved in log-variance until it does not fall, components at their floors held:
:mod:`handeye.refinement.ascent`).
REML accounts for the degrees of freedom taken by the fitted X, Z (, s).

The covariance of (X, Z, s) is the inverse of the Gauss-Newton information ``J^T Sigma^-1 J`` at
the optimum; with estimated noise it gets the Kenward & Roger (1997) small-sample correction (the
extra variance from weighting with estimated components), and the effective degrees of freedom
of each block's variance (Satterthwaite 1946) are reported in ``noise["dof_effective"]`` for
Student-t / F quantiles (:func:`handeye.result.uncertainty`).

The X block of the covariance is ordered ``[dtheta (rad, 3), dt (m, 3)]`` with
``R_true = Exp(dtheta) R_est`` and ``t_true = t_est + dt`` in X's parent frame.

Modules:

* :mod:`handeye.refinement.model`: station residuals and their analytic Jacobians
* :mod:`handeye.refinement.noise`: the given pose noise (:class:`Noise`)
* :mod:`handeye.refinement.variance`: variance components: REML, Kenward-Roger, Satterthwaite
* :mod:`handeye.refinement.ascent`: the update of the components, a monotone safeguarded REML ascent
* :mod:`handeye.refinement.translation`: translation and sensor scale of X (:func:`solve_translation_and_scale`)
* :mod:`handeye.refinement.solver`: :func:`refine`, the Gauss-Newton / REML iteration and the covariance
"""

from __future__ import annotations

from .solver import (
    LOSSES,
    NOISE_MODELS,
    refine,
    Refinement,
    ROBUST_NOISE_UPDATES,
    ROBUST_RADIUS,
    station_mahalanobis,
    _robust_weights,
)
from .variance import (
    kenward_roger,
    MIN_DOF_PER_COMPONENT,
    MODEL_DESCRIPTIONS,
    RELATIVE_FLOOR,
    satterthwaite_dof,
    VARIANCE_FLOOR,
    _component_matrices,
    _COMPONENT_NAMES,
    _COMPONENTS,
    _reml_loglik,
    _reml_step,
    _reml_terms,
)
from .model import (
    station_jacobians,
    station_residuals,
    _jacobians,
    _quad,
    _residuals,
    _retract,
)
from .noise import Noise
from .translation import solve_translation_and_scale

__all__ = [
    "LOSSES",
    "NOISE_MODELS",
    "refine",
    "Refinement",
    "ROBUST_NOISE_UPDATES",
    "ROBUST_RADIUS",
    "station_mahalanobis",
    "kenward_roger",
    "MIN_DOF_PER_COMPONENT",
    "MODEL_DESCRIPTIONS",
    "RELATIVE_FLOOR",
    "satterthwaite_dof",
    "VARIANCE_FLOOR",
    "station_jacobians",
    "station_residuals",
    "Noise",
    "solve_translation_and_scale",
]
