"""Stations, fixed pairings and batched solving of many noisy station sets at once."""

from __future__ import annotations

import sys
import warnings

import numpy as np

from .. import diagnostics, motions, reduced, se3, solvers
from ..solve import solve_axxb
from ..errors import DegenerateMotionError, HandEyeError


#: Motions per solver call; bounds memory (each motion is two 4x4 float64 arrays + temporaries).
CHUNK_MOTIONS = 100_000


#: Show a progress bar (if tqdm is installed and stderr is a terminal) above this many motions.
PROGRESS_MOTIONS = 2_000_000


def ideal_stations(base_T_gripper, X, Z, setup: str = "eye_in_hand") -> tuple[np.ndarray, np.ndarray]:
    """Noise-free sensor poses ``cam_T_target`` predicted by X and Z for robot poses ``(N, 4, 4)``.

    Eye-in-hand: ``G X C = Z`` so ``C = X^-1 G^-1 Z``; eye-to-hand: ``G^-1 X C = Z`` so
    ``C = X^-1 G Z``.
    """
    setup = motions.normalize_setup(setup)
    G = se3.check_poses(base_T_gripper, "base_T_gripper")
    X = se3.check_poses(X, "X")
    Z = se3.check_poses(Z, "Z")
    if G.ndim != 3 or X.shape != (4, 4) or Z.shape != (4, 4):
        raise HandEyeError(f"expected robot poses (N, 4, 4) and X, Z (4, 4); got {G.shape}, {X.shape}, {Z.shape}")
    return G, se3.inv(X) @ motions.robot_poses(G, setup, inverse=True) @ Z


def station_pairs(G: np.ndarray, C: np.ndarray, pairing: str) -> np.ndarray:
    """Pairs ``(M, 2)`` of :func:`handeye.motions.station_pairs` in the given station order, as
    :func:`handeye.calibrate` forms them (the same for every trial)."""
    return motions.station_pairs(len(G), pairing)


def _progress(total: int, enabled: bool | None, work: int, desc: str):
    if enabled is False or (enabled is None and (work < PROGRESS_MOTIONS or not sys.stderr.isatty())):
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    from .._progress import stderr

    return tqdm(total=total, desc=desc, unit="trial", file=stderr(), leave=False)


def solve_batch(G: np.ndarray, C: np.ndarray, pairs: np.ndarray, *, setup: str, method: str,
                progress: bool | None = None, chunk_motions: int = CHUNK_MOTIONS) -> np.ndarray:
    """Solve every problem of station stacks ``(T, N, 4, 4)`` (or ``(N, 4, 4)``): ``(T, 4, 4)``.

    Trials are solved in chunks of ``chunk_motions // M`` trials by :func:`handeye.solve_axxb`
    (``check=False``: the noise-free geometry is checked once by the caller).
    """
    single = G.ndim == 3
    if single:
        G, C = G[None], C[None]
    T, M = G.shape[0], len(pairs)
    m0 = motions.build(G[:1], C[:1], setup=setup, pairs=pairs)
    # all pairs with a station form (handeye.allpairs): the work and memory are per station
    work = G.shape[1] if m0.all_pairs and hasattr(solvers.get(method), "all_pairs") else M
    step = max(1, chunk_motions // max(work, 1))
    out = np.empty((T, 4, 4))
    bar = _progress(T, progress, T * M, "handeye sensitivity")
    try:
        for s in range(0, T, step):
            m = motions.build(G[s:s + step], C[s:s + step], setup=setup, pairs=pairs)
            try:
                out[s:s + step] = solve_axxb(m, method=method, check=False)
            except HandEyeError as e:
                raise HandEyeError(f"trials {s}..{min(s + step, T) - 1}: {e}") from e
            if bar is not None:
                bar.update(min(step, T - s))
    finally:
        if bar is not None:
            bar.close()
    return out[0] if single else out


def x_errors(X_est: np.ndarray, X_true: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-axis errors of X ``(..., 3)`` each: rotation vector ``Log(R_est R_true^T)`` in degrees
    and ``t_est - t_true`` in millimetres (parent frame of X)."""
    e_r = se3.log_so3(X_est[..., :3, :3] @ X_true[:3, :3].T)
    return np.degrees(e_r), 1e3 * (X_est[..., :3, 3] - X_true[:3, 3])


def _check_geometry(G: np.ndarray, C: np.ndarray, pairs: np.ndarray, setup: str) -> diagnostics.MotionDiagnostics:
    m = motions.build(G, C, setup=setup, pairs=pairs)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return diagnostics.check_motions(m, emit=False)


#: The solver of a 4-DOF study (``sensitivity(dof=4)``): :func:`handeye.reduced.closed_form`
#: (:data:`handeye.reduced.METHOD`, the name ``calibrate(dof=4)`` reports too).
REDUCED_METHOD = reduced.METHOD


#: With ``dof=4`` the noise-free robot rotations must share one axis to within this rms angle
#: (deg): the 4-DOF model is that of a robot turning the tool about one axis only.
MAX_OFF_AXIS_DEG = 1.0


def solve_reduced_batch(G: np.ndarray, C: np.ndarray, *, setup: str, camera_z: float,
                        progress: bool | None = None, chunk_motions: int = CHUNK_MOTIONS, camera_yaw=None):
    """The 4-DOF closed form (:func:`handeye.reduced.closed_form`) of every problem of station stacks
    ``(..., N, 4, 4)``: X ``(..., 4, 4)`` and the rotation-about-the-axis std ``phi_std_deg`` ``(...)``.

    Each problem finds its own robot axis (:func:`handeye.reduced.robot_axis`), as
    ``calibrate(dof=4)`` does on its data; X's z is ``camera_z`` (and its yaw ``camera_yaw`` when
    given, :func:`handeye.reduced.closed_form`).  Chunks of
    ``chunk_motions // N`` problems bound memory (the closed form holds ``3 N x 8`` per problem).
    """
    from .. import reduced

    lead = G.shape[:-3]
    N = G.shape[-3]
    Gf, Cf = G.reshape((-1, N, 4, 4)), C.reshape((-1, N, 4, 4))
    T = len(Gf)
    step = max(1, chunk_motions // max(N, 1))
    X, phi = np.empty((T, 4, 4)), np.empty(T)
    bar = _progress(T, progress, T * N, "handeye sensitivity (4-DOF)")
    try:
        for s in range(0, T, step):
            P = motions.robot_poses(Gf[s:s + step], setup)
            with np.errstate(all="ignore"):
                try:
                    Xs, _, info = reduced.closed_form(P, Cf[s:s + step], camera_z, check=False, camera_yaw=camera_yaw)
                except (np.linalg.LinAlgError, HandEyeError):
                    Xs, info = np.full((len(P), 4, 4), np.nan), {"phi_std_deg": np.full(len(P), np.inf)}
            X[s:s + step], phi[s:s + step] = Xs, info["phi_std_deg"]
            if bar is not None:
                bar.update(min(step, T - s))
    finally:
        if bar is not None:
            bar.close()
    bad = ~np.all(np.isfinite(X.reshape(T, 16)), axis=1)
    phi[bad] = np.inf
    return X.reshape(lead + (4, 4)), phi.reshape(lead)


def reduced_geometry(G: np.ndarray, setup: str) -> dict:
    """Check that noise-free stations are those of a 4-axis robot (``sensitivity(dof=4)``) and
    return their axis (:func:`handeye.reduced.robot_axis`): the rotations share one axis (within
    :data:`MAX_OFF_AXIS_DEG`), which lies within :data:`handeye.reduced.MAX_AXIS_TILT_DEG` of the
    z axis of X's parent frame, and they turn about it."""
    from .. import reduced

    axis = reduced.robot_axis(motions.robot_poses(G, setup))
    frame = "gripper" if setup == "eye_in_hand" else "base"
    if axis["off_axis_rms_deg"] > MAX_OFF_AXIS_DEG:
        raise HandEyeError(
            f"dof=4 describes a robot that turns the tool about one axis only (SCARA, 4-axis palletizer), but these "
            f"stations' rotations are {axis['off_axis_rms_deg']:.3g} deg rms off their common axis (at most "
            f"{MAX_OFF_AXIS_DEG:g} deg): their data determine X completely; study them with dof=6")
    if axis["spread_deg"] < 1.0:
        raise DegenerateMotionError(
            f"the stations turn the tool by only {axis['spread_deg']:.3g} deg rms about the robot's axis: the 4-DOF "
            "closed form needs rotations about it (several tool angles)", "no_rotation")
    reduced.check_axis(axis["k_X"], frame)
    return axis
