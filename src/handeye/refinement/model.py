"""The station model of the ML refinement: residuals and their analytic Jacobians.

Model (the errors-in-variables AX = ZB model of :mod:`handeye.refinement`): every station predicts

    (1)  ``Z_i = P_i X S(C_i, s)``,  ``P_i = base_T_gripper[i]`` (eye-to-hand: its inverse),

``S`` scaling the sensor translation by ``s``; the residual in Z's parent frame is

    (2)  ``r_i = [phi_i, t_Zi - t_Z]``,  ``phi_i = Log(R_Zi R_Z^T)``,
         ``t_Zi = R_P q_i + t_P``,  ``q_i = s R_X t_C + t_X``.

With ``J_l^-1`` the inverse left Jacobian of SO(3) at ``phi_i`` (:func:`handeye.se3.left_jacobian_inv_so3`;
Barfoot 2017, *State Estimation for Robotics*, ch. 7;
``Log(Exp(u) Exp(phi)) = phi + J_l^-1(phi) u``) and ``[v]x`` the skew matrix, the first-order
derivatives of (2) for the updates ``R <- Exp(dtheta) R``, ``t <- t + dt``, ``s <- s + ds`` are

    (3)  ``d phi / d theta_X = J_l^-1 R_P``,     ``d t_Zi / d theta_X = -R_P [q_i - t_X]x``,
         ``d t_Zi / d t_X = R_P``,
         ``d phi / d theta_Z = -J_l^-T``,        ``d t_Zi / d t_Z = -I``,
         ``d t_Zi / d s = R_P R_X t_C``;

and for the pose noise (robot ``R_G Exp(e)``, ``t_G + n``; sensor ``Exp(e) R_C``, ``t_C + n``):

    (4)  eye-in-hand robot: ``d phi / d e = J_l^-1 R_P``, ``d t_Zi / d e = -R_P [q_i]x``,
         ``d t_Zi / d n = I``;
         eye-to-hand robot (``P = G^-1``): ``d phi / d e = -J_l^-1``, ``d t_Zi / d e = [t_Zi]x``,
         ``d t_Zi / d n = -R_P``;
         sensor: ``d phi / d e = J_l^-1 R_P R_X``, ``d t_Zi / d n = s R_P R_X``.

:func:`station_jacobians` returns (3) and (4); they are checked against central differences in
the tests, and the planner's Fisher information (:func:`handeye.plan.station_information`) is
built from them.
"""

from __future__ import annotations

import math

import numpy as np

from .. import se3
from ..motions import robot_poses
from . import _kernels


def station_residuals(base_T_gripper, cam_T_target, X, Z, *, setup: str = "eye_in_hand", scale: float = 1.0):
    """Residuals ``r_i = [Log(R_Zi R_Z^T), t_Zi - t_Z]`` ``(N, 6)`` (see module docstring)."""
    P = robot_poses(np.asarray(base_T_gripper, float), setup)
    C = np.asarray(cam_T_target, float)
    return _residual_vectors(P, C, X, Z, scale)


def _residual_vectors(P, C, X, Z, s):
    """The residuals (2) alone ``(N, 6)`` (the compiled kernel on many stations)."""
    if _kernels.use_numba(len(P)):
        return _kernels.residuals(P, C, X, Z, s)
    return _residuals(P, C, X, Z, s)[0]


def _log_so3(R: np.ndarray) -> np.ndarray:
    """``Log`` of rotations ``(N, 3, 3)`` through their unit quaternions: :func:`handeye.se3.rotvec_from_quat`
    of :func:`handeye.se3.quat_from_matrix` (Shepperd's method, accurate at every angle), a handful of
    array operations where scipy's conversion costs a hundred microseconds per call; it agrees
    with :func:`handeye.se3.log_so3` to rounding (tested)."""
    return se3.rotvec_from_quat(se3.quat_from_matrix(R))


def _residuals(P, C, X, Z, s):
    """Residuals (2) with the intermediate ``phi``, ``q``, ``t_Zi``, ``R_P R_X`` reused by (3), (4)."""
    RX, tX, RZ, tZ = X[:3, :3], X[:3, 3], Z[:3, :3], Z[:3, 3]
    RP, tP = P[:, :3, :3], P[:, :3, 3]
    q = (s * C[:, :3, 3]) @ RX.T + tX                 # X @ S(C) translation, in the gripper frame
    tZi = (RP @ q[:, :, None])[:, :, 0] + tP
    RPX = RP @ RX
    phi = _log_so3(RPX @ (C[:, :3, :3] @ RZ.T))
    return np.concatenate([phi, tZi - tZ], -1), phi, q, tZi, RPX


def station_jacobians(base_T_gripper, cam_T_target, X, Z, *, setup: str = "eye_in_hand", scale: float = 1.0,
                      estimate_scale: bool = False):
    """Analytic Jacobians of :func:`station_residuals`.

    Returns
    -------
    J : ndarray (N, 6, 12) or (N, 6, 13)
        With respect to ``[dtheta_X, dt_X, dtheta_Z, dt_Z (, ds)]`` for the updates
        ``R <- Exp(dtheta) R``, ``t <- t + dt``, ``s <- s + ds``.
    J_robot, J_sensor : ndarray (N, 6, 6)
        With respect to the robot and sensor pose noise ``[rotation, translation]`` (module
        docstring for the frames).
    """
    P = robot_poses(np.asarray(base_T_gripper, float), setup)
    C = np.asarray(cam_T_target, float)
    return _jacobians(P, C, X, Z, scale, setup, estimate_scale)[:3]


def _jacobians(P, C, X, Z, s, setup, estimate_scale, cache=None, stacked=False):
    """Jacobians (3) ``(N, 6, p)`` and (4) ``(N, 6, 6)`` twice, and the residuals (2).

    ``stacked``: (4) as one array ``[J_robot | J_sensor]`` ``(N, 6, 12)`` instead of two (what the
    variance components are columns of; one array per station instead of three)."""
    r, phi, q, tZi, RPX = cache if cache is not None else _residuals(P, C, X, Z, s)
    n = len(P)
    RP = P[:, :3, :3]
    Jli = se3.left_jacobian_inv_so3(phi)
    JliRP = Jli @ RP
    J = np.zeros((n, 6, 13 if estimate_scale else 12))
    J[:, :3, 0:3] = JliRP
    J[:, 3:, 0:3] = -RP @ se3.skew(q - X[:3, 3])
    J[:, 3:, 3:6] = RP
    J[:, :3, 6:9] = -np.swapaxes(Jli, -1, -2)
    J[:, 3:, 9:12] = -np.eye(3)
    if estimate_scale:
        J[:, 3:, 12] = (RPX @ C[:, :3, 3:4])[:, :, 0]
    Jn = np.zeros((n, 6, 12))
    Jg, Js = Jn[:, :, :6], Jn[:, :, 6:]
    if setup == "eye_in_hand":
        Jg[:, :3, :3] = JliRP
        Jg[:, 3:, :3] = -RP @ se3.skew(q)
        Jg[:, 3:, 3:] = np.eye(3)
    else:
        Jg[:, :3, :3] = -Jli
        Jg[:, 3:, :3] = se3.skew(tZi)
        Jg[:, 3:, 3:] = -RP
    Js[:, :3, :3] = Jli @ RPX
    Js[:, 3:, 3:] = s * RPX
    if stacked:
        return J, Jn, r
    return J, np.ascontiguousarray(Jg), np.ascontiguousarray(Js), r


def _model(P, C, X, Z, s, setup, estimate_scale, out=None):
    """``(J, J_all, r)`` of :func:`_jacobians` (``stacked``): the refinement's one evaluation of the
    model per iteration; on many stations the compiled kernel of :mod:`handeye.refinement._kernels`
    (the same formulas (2)-(4), station by station), which writes into ``out`` (the previous
    iteration's arrays, when given and no longer needed)."""
    if _kernels.use_numba(len(P)):
        return _kernels.model(P, C, X, Z, s, setup, estimate_scale, out)
    return _jacobians(P, C, X, Z, s, setup, estimate_scale, stacked=True)


def _quad(r: np.ndarray, P: np.ndarray) -> np.ndarray:
    """``r_i^T P_i r_i`` ``(N,)``."""
    return np.sum(r * (P @ r[:, :, None])[:, :, 0], axis=-1)


def _retract(T: np.ndarray, d: np.ndarray) -> np.ndarray:
    """``R <- Exp(d[:3]) R``, ``t <- t + d[3:6]``: Rodrigues' formula
    ``Exp(u) = I + sin(a)/a [u]x + (1 - cos a)/a^2 [u]x^2`` (``a = |u|``, with
    ``1 - cos a = 2 sin^2(a/2)``, exact at small angles) on one 3-vector, in scalar arithmetic."""
    x, y, z = float(d[0]), float(d[1]), float(d[2])
    a = math.sqrt(x * x + y * y + z * z)
    if a < 1e-8:
        s1, s2 = 1.0 - a * a / 6.0, 0.5 - a * a / 24.0
    else:
        s1, s2 = math.sin(a) / a, 2.0 * (math.sin(0.5 * a) / a) ** 2
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    out = T.copy()
    out[:3, :3] = (np.eye(3) + s1 * K + s2 * (K @ K)) @ T[:3, :3]
    out[:3, 3] = T[:3, 3] + d[3:6]
    return out
