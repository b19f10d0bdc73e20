"""Fisher information of stations about (X, Z) and the design criteria.

Information.  The planner uses the maximum-likelihood AX = ZB model of
:mod:`handeye.refinement` (its module docstring states the model): per station the residual
``r_i = [Log(R_Zi R_Z^T), t_Zi - t_Z]`` of ``Z_i = P_i X C_i`` with the analytic Jacobians
``J_i = dr_i / d(X, Z)`` (left updates ``R <- Exp(dtheta) R``, ``t <- t + dt``) and ``J_g,i``,
``J_c,i`` with respect to the robot and sensor pose noise
(:func:`handeye.refinement.station_jacobians`).  The residual covariance is
``Sigma_i = J_g,i S_g J_g,i^T + J_c,i S_c J_c,i^T`` and the station's Fisher information

    ``F_i = J_i^T Sigma_i^-1 J_i``                                          (12 x 12)

is the Gauss-Newton information of :func:`handeye.refinement.refine` at noise-free stations, so
``(sum_i F_i)^-1`` is the covariance refine reports for a given noise, and its X block the
Cramer-Rao bound of the station set.  The noise frames are those of :mod:`handeye.study`
(robot ``R_G Exp(e)``, ``t_G + n`` in the base frame; sensor ``Exp(e) R_C``, ``t_C + n`` in the
camera frame), which are the refinement's.

Criteria (:func:`design_criterion`, lower is better) of a covariance ``C`` of X ordered
``[dtheta, dt]`` (``docs/conventions.md``):

* ``"A"``: ``L^2 tr C_rr + tr C_tt``, the expected squared error of X (A-optimality, weighted:
  a rotation error of X displaces points at the camera-target distance ``L`` by ``L`` times
  it; Atkinson, Donev & Tobias 2007, ch. 10);
* ``"D"``: ``log det C`` (D-optimality, unit-free; the volume of the error ellipsoid).
"""

from __future__ import annotations

import numpy as np

from .. import se3
from ..motions import robot_poses
from ..refinement.model import _jacobians
from ..study import as_noise

CRITERIA = ("A", "D")


def station_information(G, C, X, Z, setup: str, noise) -> np.ndarray:
    """Fisher information ``F_i = J_i^T Sigma_i^-1 J_i`` ``(n, 12, 12)`` of each station about
    ``(X, Z)`` (module docstring), from :mod:`handeye.refinement`'s analytic Jacobians.

    Parameter order: X rotation, X translation, Z rotation, Z translation (rad, m).
    """
    noise = as_noise(noise)
    G, C = np.asarray(G, float), np.asarray(C, float)
    X, Z = np.asarray(X, float), np.asarray(Z, float)
    var = noise.sigmas**2                                            # robot rot, trans; sensor rot, trans
    J, Jg, Js, _ = _jacobians(robot_poses(G, setup), C, X, Z, 1.0, setup, False)
    S = (Jg * var[:6]) @ np.swapaxes(Jg, -1, -2) + (Js * var[6:]) @ np.swapaxes(Js, -1, -2)
    # a noise model with some sigmas zero leaves Sigma_i singular along the unperturbed residuals
    ridge = 1e-10 * np.trace(S, axis1=-2, axis2=-1)[..., None, None] / 6.0
    Sinv = np.linalg.inv(S + ridge * np.eye(6))
    F = np.swapaxes(J, -1, -2) @ Sinv @ J
    return 0.5 * (F + np.swapaxes(F, -1, -2))


#: Robots that turn the tool about one axis only (SCARA, 4-axis palletizers; :mod:`handeye.reduced`):
#: ``dof=4`` holds X's translation along that axis (given by the user, ``camera_z``), ``dof=6`` nothing.
DOFS = (6, 4)


def estimated_parameters(dof: int, p: int = 12) -> np.ndarray:
    """Which of the ``p`` parameters ``[dtheta_X, dt_X, dtheta_Z, dt_Z]`` are estimated: all for
    ``dof=6``; for ``dof=4`` all but the direction :func:`handeye.reduced.fixed_directions`
    holds (X's z translation, the one number such data do not determine)."""
    from ..errors import OptionError
    from ..reduced import fixed_directions

    if isinstance(dof, bool) or dof not in DOFS:
        raise OptionError(f"dof must be one of {DOFS} (6: the full problem; 4: a robot that turns the tool about one "
                          f"axis only, e.g. a SCARA), got {dof!r}")
    keep = np.ones(p, bool)
    if dof == 4:
        keep[np.flatnonzero(fixed_directions(p)[0])] = False
    return keep


def x_covariance(F: np.ndarray, dof: int = 6) -> np.ndarray:
    """Covariance of X ``(..., 6, 6)`` from information matrices ``(..., 12, 12)`` about (X, Z):
    the X block of ``F^-1`` (Z is a nuisance parameter).  With ``dof=4`` the information of the
    estimated parameters only (:func:`estimated_parameters`): the given direction has zero
    variance, the rest is the covariance ``calibrate(dof=4)`` reports (the Gauss-Markov
    covariance with that direction held, ``N H_N^-1 N^T``, docs/reduced.md)."""
    if dof == 6:
        return np.linalg.inv(F)[..., :6, :6]
    keep = estimated_parameters(dof, F.shape[-1])
    inv = np.linalg.inv(F[..., keep, :][..., :, keep])
    ix = np.flatnonzero(keep[:6])
    out = np.zeros(F.shape[:-2] + (6, 6))
    out[..., ix[:, None], ix[None, :]] = inv[..., :len(ix), :len(ix)]
    return out


def _lever(C: np.ndarray) -> float:
    """``L``: the median camera-target distance of the stations (metres)."""
    return float(np.median(np.linalg.norm(C[:, :3, 3], axis=-1)))


def design_criterion(cov: np.ndarray, kind: str, lever: float) -> np.ndarray:
    """Design criterion ``"A"`` or ``"D"`` (module docstring) of covariances of X ``(..., 6, 6)``;
    lower is better.  Used for the ML information (``design_criterion(x_covariance(F), ...)``) and for a
    solver's own first-order covariance alike."""
    if kind == "A":
        d = np.diagonal(cov, axis1=-2, axis2=-1)
        return lever**2 * d[..., :3].sum(-1) + d[..., 3:].sum(-1)
    # a given direction (zero variance, dof=4) is not part of the error: log det of the rest
    given = np.all(cov == 0.0, axis=-1)
    sign, logdet = np.linalg.slogdet(cov + given[..., None] * np.eye(cov.shape[-1]))
    return np.where(sign > 0, logdet, np.inf)


def _prior(F: np.ndarray) -> np.ndarray:
    """A vanishing prior that keeps the information invertible before X is determined."""
    scale = np.trace(F, axis1=-2, axis2=-1).mean() / 12.0 if len(F) else 1.0
    return 1e-9 * scale * np.eye(12)


#: Robot models of :func:`reduced_bound`.
ROBOT_MODELS = ("axis", "free")


def reduced_bound(G, C, X, Z, setup: str, noise, *, robot: str = "axis", step: float = 1e-6) -> np.ndarray:
    """Cramer-Rao bound ``(6, 6)`` of X ``[dtheta, dt]`` for a 4-axis robot, X's z given (zero rows).

    The Fisher information of the *whole* recording (robot and sensor poses, ``12 N``
    observations in the noise frames of :mod:`handeye.noise`, the given ``noise``) at the
    noise-free stations ``G``, ``C``, with the unknowns: X (but its z, which the user gives),
    Z, and the true robot poses as nuisance parameters.  ``robot="axis"``: the true robot poses
    are a 4-axis robot's, ``R_Gi = Exp(u) Rot(k, psi_i) R_Gi,0 Exp(v)`` (a common axis ``k`` in the
    base frame tilted by ``u``, a common tool tilt ``v`` perpendicular to the gripper's axis, a
    turn ``psi_i`` and a position ``t_Gi`` per station: ``4 N + 4`` nuisance parameters), which is
    what the data of a SCARA are; ``robot="free"``: every true robot pose is free (``6 N``), which
    gives the information :func:`station_information` sums (the refinement's model, eliminating
    the robot noise per station) - a check of this function.  The bound is ``F^-1``'s X block
    (Rao 1945; Cramer 1946): with ``"axis"`` it is lower along the rotation about the axis when
    the robot's reported rotations carry noise off the axis (the data then show that noise for
    what it is).  The information is formed by central differences of the observations, all
    ``2 p`` perturbed parameter vectors at once.
    """
    from ..reduced import fixed_directions, robot_axis

    if robot not in ROBOT_MODELS:
        from ..errors import OptionError

        raise OptionError(f"robot must be one of {ROBOT_MODELS}, got {robot!r}")
    noise = as_noise(noise)
    G, C = np.asarray(G, float), np.asarray(C, float)
    X, Z = np.asarray(X, float), np.asarray(Z, float)
    n = len(G)
    R0, t0 = G[:, :3, :3], G[:, :3, 3]
    held = np.flatnonzero(fixed_directions(12)[0][:6])              # X's z translation
    keepX = np.setdiff1d(np.arange(6), held)
    if robot == "axis":
        ax = robot_axis(G)                                            # on G itself: k in base, k_g in gripper
        k_b, k_g = np.asarray(ax["k_Z"]), np.asarray(ax["k_X"])
        Bu = np.linalg.svd(np.eye(3) - np.outer(k_b, k_b))[0][:, :2]
        Bv = np.linalg.svd(np.eye(3) - np.outer(k_g, k_g))[0][:, :2]
        p_robot = 4 + 4 * n
    else:
        p_robot = 6 * n
    p = len(keepX) + 6 + p_robot

    def observe(th):                                                  # (B, p) -> (B, n, 12)
        B = len(th)
        xv = np.zeros((B, 6))
        xv[:, keepX] = th[:, :len(keepX)]
        o = len(keepX)
        zv = th[:, o:o + 6]
        o += 6
        Xs = se3.make(se3.exp_so3(xv[:, :3]) @ X[:3, :3], X[:3, 3] + xv[:, 3:])
        Zs = se3.make(se3.exp_so3(zv[:, :3]) @ Z[:3, :3], Z[:3, 3] + zv[:, 3:])
        if robot == "axis":
            u, v = th[:, o:o + 2] @ Bu.T, th[:, o + 2:o + 4] @ Bv.T
            dpsi, dp = th[:, o + 4:o + 4 + n], th[:, o + 4 + n:].reshape(B, n, 3)
            R = (se3.exp_so3(u)[:, None] @ se3.rot(np.broadcast_to(k_b, (B, n, 3)), dpsi) @ R0
                 @ se3.exp_so3(v)[:, None])
            Gs = se3.make(R, t0 + dp)
        else:
            e = th[:, o:].reshape(B, n, 6)
            Gs = se3.make(R0 @ se3.exp_so3(e[..., :3]), t0 + e[..., 3:])
        Cs = se3.inv(Xs)[:, None] @ robot_poses(Gs, setup, inverse=True) @ Zs[:, None]
        return np.concatenate([se3.log_so3(np.swapaxes(R0, -1, -2) @ Gs[..., :3, :3]), Gs[..., :3, 3] - t0,
                               se3.log_so3(Cs[..., :3, :3] @ np.swapaxes(C[:, :3, :3], -1, -2)),
                               Cs[..., :3, 3] - C[:, :3, 3]], -1)

    d = step * np.eye(p)
    J = (observe(d) - observe(-d)) / (2.0 * step)                      # (p, n, 12)
    S = noise.covariance(n)                                          # (n, 12, 12)
    lam, V = np.linalg.eigh(S)
    # a zero sigma makes its observation exact: a variance 1e-8 of the largest stands for it
    W = (V / np.maximum(lam, 1e-8 * lam.max())[:, None, :]) @ np.swapaxes(V, -1, -2)
    Jn = np.transpose(J, (1, 2, 0))                                   # (n, 12, p)
    F = np.einsum("nip,nij,njq->pq", Jn, W, Jn)
    cov = np.linalg.inv(F)[: len(keepX), : len(keepX)]
    out = np.zeros((6, 6))
    out[np.ix_(keepX, keepX)] = cov
    return 0.5 * (out + out.T)
