"""First-order prediction of the error of X (numeric Jacobian of the solver pipeline)."""

from __future__ import annotations

import warnings

import numpy as np

from .. import motions, se3
from ..calibration import target_pose
from ..solve import DEFAULT_METHOD
from ..errors import DegenerateMotionError, HandEyeError
from .batch import _check_geometry, ideal_stations, REDUCED_METHOD, solve_batch, solve_reduced_batch, station_pairs
from .noise import apply_noise, as_noise
from .results import Prediction


#: Central-difference step of the numeric Jacobian (radians and metres).
JACOBIAN_STEP = 1e-6


def _prepare(base_T_gripper, cam_T_target, X, Z, setup, method, pairing, reduced=None):
    setup = motions.normalize_setup(setup)
    G = se3.check_poses(base_T_gripper, "base_T_gripper")
    if G.ndim != 3:
        raise HandEyeError(f"base_T_gripper must have shape (N, 4, 4), got {G.shape}")
    recorded = None
    if X is not None and Z is None and cam_T_target is not None:
        C0 = se3.check_poses(cam_T_target, "cam_T_target")
        if C0.shape == G.shape:
            Z = target_pose(G, C0, se3.check_poses(X, "X"), setup)[0]
    if X is None or Z is None:
        if cam_T_target is None:
            raise HandEyeError("give the assumed X and Z (target placement) for a planned set of poses, "
                               "or recorded sensor poses cam_T_target to estimate them from")
        from ..calibration import calibrate

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cal = calibrate(G, cam_T_target, setup=setup, method=method, pairing=pairing, **(reduced or {}))
        X = cal.X if X is None else X
        Z = cal.Z if Z is None else Z
    if cam_T_target is not None:
        recorded = se3.check_poses(cam_T_target, "cam_T_target")
        if recorded.shape != G.shape:
            raise HandEyeError(f"{len(recorded)} sensor poses for {len(G)} robot poses: the counts must match")
    G, C = ideal_stations(G, X, Z, setup)
    if len(G) < 3:
        raise DegenerateMotionError(f"{len(G)} stations: at least 3 are needed for X to be determined",
                                    "too_few_motions")
    return setup, G, C, np.asarray(X, float), np.asarray(Z, float), recorded


def predict(
    base_T_gripper,
    *,
    X,
    Z,
    noise,
    setup: str = "eye_in_hand",
    method: str = DEFAULT_METHOD,
    pairing: str = "auto",
    step: float = JACOBIAN_STEP,
) -> Prediction:
    """First-order covariance of the error of X for planned robot poses, without simulation.

    The solver pipeline (poses -> motions, :mod:`handeye.motions` -> ``method``) is linearized
    numerically about the noise-free stations: the ``24 N`` problems with one noise coordinate
    at ``+-step`` are solved as one batch and ``J = dX/dn`` (6 x 12N) is formed by central
    differences; then ``Cov = J diag(sigma^2) J^T``.  This is the covariance of the chosen
    closed-form solver itself (not a lower bound), valid while the noise is small compared
    with the motions.

    Parameters
    ----------
    base_T_gripper : array_like (N, 4, 4)
    X, Z : array_like (4, 4)
        Assumed hand-eye transform and target placement (see :func:`handeye.calibrate`).
    noise : NoiseModel or dict
    setup, method, pairing
        As in :func:`handeye.calibrate`.
    """
    noise = as_noise(noise)
    setup, G, C, X, Z, _ = _prepare(base_T_gripper, None, X, Z, setup, method, pairing)
    pairs = station_pairs(G, C, pairing)
    _check_geometry(G, C, pairs, setup)
    return _predict(G, C, X, pairs, setup, method, noise, step)


def _predict(G, C, X, pairs, setup, method, noise, step=JACOBIAN_STEP, *, camera_z=None, axis=None,
             camera_yaw=None) -> Prediction:
    cov = predict_covariances(G[None], C[None], X, pairs, setup=setup, method=method, noise=noise, step=step,
                              camera_z=camera_z, camera_yaw=camera_yaw)[0]
    return Prediction(cov=cov, method=method, n_stations=len(G), n_motions=len(pairs),
                      axis=None if axis is None else np.asarray(axis, float))


def predict_covariances(G, C, X, pairs, *, setup, method, noise, step=JACOBIAN_STEP, camera_z=None,
                        camera_yaw=None) -> np.ndarray:
    """First-order covariances ``(S, 6, 6)`` of X for S station sets ``(S, N, 4, 4)`` at once
    (see :func:`predict`); ``pairs`` are shared by all sets.  ``method`` :data:`REDUCED_METHOD`
    linearizes the 4-DOF closed form (:func:`solve_reduced_batch`, X's z held at ``camera_z``:
    its row and column of the covariance are zero)."""
    S, N = G.shape[:2]
    var = np.diagonal(as_noise(noise).covariance(N), axis1=1, axis2=2).reshape(-1)   # (12 N,)
    cols = np.flatnonzero(var > 0)
    K = len(cols)
    z = np.zeros((2 * K, N * 12))
    z[np.arange(K), cols] = step
    z[K + np.arange(K), cols] = -step
    z = z.reshape(2 * K, N, 12)
    Gn, Cn = apply_noise(G[:, None], C[:, None], z[None])       # (S, 2K, N, 4, 4)
    if method == REDUCED_METHOD:
        Xs = solve_reduced_batch(Gn, Cn, setup=setup, camera_z=camera_z, progress=False, camera_yaw=camera_yaw)[0]
    else:
        Xs = solve_batch(Gn.reshape(-1, N, 4, 4), Cn.reshape(-1, N, 4, 4), pairs, setup=setup, method=method,
                         progress=False).reshape(S, 2 * K, 4, 4)
    dr = se3.log_so3(Xs[:, :K, :3, :3] @ np.swapaxes(Xs[:, K:, :3, :3], -1, -2))   # (S, K, 3)
    dt = Xs[:, :K, :3, 3] - Xs[:, K:, :3, 3]
    J = np.swapaxes(np.concatenate([dr, dt], axis=-1), -1, -2) / (2.0 * step)      # (S, 6, K)
    cov = (J * var[cols]) @ np.swapaxes(J, -1, -2)
    return 0.5 * (cov + np.swapaxes(cov, -1, -2))
