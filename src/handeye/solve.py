"""Solving: :func:`solve_axxb` (A X = X B on motions) and :func:`solve_axzb` (A X = Z B on
absolute poses), with the translation scaling, the uniqueness checks (Zhuang & Roth 1991, Lemma 2)
and the half-turn disambiguation around every registered solver (:mod:`handeye.solvers`).

Calibrating from absolute poses (closed form -> refinement -> robust loop -> result) lives in
:mod:`handeye.calibration`.
"""

from __future__ import annotations

import numpy as np

from . import diagnostics, motions, se3, solvers
from .errors import (
    AmbiguousSolutionError,
    DegenerateMotionError,
    HandEyeError,
    NearDegenerateWarning,
    SolverError,
)
from .solvers.translation import solve_translation, translation_residuals

DEFAULT_METHOD = "zhuang_roth"
#: Motions whose angle is within this of pi (radians) count as half-turns for the ambiguity check.
HALF_TURN_WINDOW = np.radians(20.0)


def _length_scale(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Characteristic length (m) per problem, used to non-dimensionalize translations."""
    L = np.sqrt(0.5 * (np.mean(np.sum(A[..., :3, 3] ** 2, -1), -1) + np.mean(np.sum(B[..., :3, 3] ** 2, -1), -1)))
    return np.where(L > 0, L, 1.0)


def _scaled(T: np.ndarray, s) -> np.ndarray:
    out = T.copy()
    s = np.asarray(s, dtype=float)
    t = out[..., :3, 3]
    t *= s.reshape(s.shape + (1,) * (t.ndim - s.ndim))
    return out


def _rotation_residuals(A: np.ndarray, B: np.ndarray, R_X: np.ndarray) -> np.ndarray:
    """Angle (rad) of ``R_A R_X R_B^T R_X^T`` per motion ``(..., M)``: how far the rotation part
    of ``A X = X B``, ``R_A R_X = R_X R_B``, is from holding."""
    R_X = R_X[..., None, :, :]
    E = A[..., :3, :3] @ R_X @ np.swapaxes(B[..., :3, :3], -1, -2) @ np.swapaxes(R_X, -1, -2)
    return se3.rotation_angle(E)


def _fit(A: np.ndarray, B: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Combined rotation (rad) and translation RMS residual of X per problem ``(...)``; on scaled
    motions the translation part is non-dimensional."""
    rt = translation_residuals(A, B, X)
    rr = _rotation_residuals(A, B, X[..., :3, :3])
    return np.hypot(np.sqrt(np.mean(rr**2, -1)), np.sqrt(np.mean(np.sum(rt**2, -1), -1)))


def _describe_rotation(T: np.ndarray) -> str:
    rv = se3.log_so3(T[:3, :3])
    w = np.linalg.norm(rv)
    k = rv / w if w > 0 else np.array([0.0, 0.0, 1.0])
    return f"angle {w:.5f} rad, axis {np.round(k, 4).tolist()}"


def _resolve_half_turns(m: motions.Motions, X: np.ndarray, *, strict: bool):
    """Detect (and where the data allow, resolve) the half-turn ambiguity, per problem.

    When every motion is a half-turn and their axes are coplanar (always so for two motions),
    a rotation matrix does not carry its axis sign and ``X' = X Rot(n, pi)``, ``n`` normal to
    the sensor-side axis plane, satisfies the rotation equations as exactly as X (Zhuang & Roth
    1991, Table I: their eq. (13) needs the signed axes, which the matrices do not carry).  The screw pitch
    (translation along the axis, Shiu & Ahmad 1989, eq. (8)) may still tell them apart.  The
    better-fitting candidate is returned if it fits clearly better (by a factor 3).  Otherwise
    the data cannot decide: with ``strict`` :class:`AmbiguousSolutionError` is raised with both
    candidates (naming the trial of a batch); without, the solver's X is kept.

    ``m``: scaled :class:`~handeye.motions.Motions` ``(M, ...)`` or ``(T, M, ...)`` (its angles and
    sensor-side quaternions are read, not recomputed); ``X`` ``(4, 4)`` or ``(T, 4, 4)``.
    Returns X (a copy where a candidate was swapped) and, per problem, ``None`` (not every
    motion a half-turn), ``"kept"``, ``"flipped"`` or ``"ambiguous"``.
    """
    single = X.ndim == 2
    if m.all_pairs and m.n_stations > 4:
        # five or more unit quaternions in R^4 cannot be pairwise within 10 degrees of orthogonal
        # (Gershgorin: their Gram matrix would be non-singular), so some motion of all pairs is
        # clearly not a half-turn
        return X, (None if single else [None] * len(X))
    A3, B3, X3 = (m.A[None], m.B[None], X[None]) if single else (m.A, m.B, X)
    angle_a, qb = (m.angle_a[None], m.qb[None]) if single else (m.angle_a, m.qb)
    hit = np.flatnonzero(angle_a.min(-1) >= np.pi - HALF_TURN_WINDOW)
    status = [None] * len(X3)
    if hit.size == 0:
        return X, (status[0] if single else status)
    Ah, Bh, Xh = A3[hit], B3[hit], X3[hit]
    kB = qb[hit][..., :3]
    n = np.linalg.svd(kB)[2][..., -1, :]
    R_alt = Xh[..., :3, :3] @ se3.rot(n, np.full(len(hit), np.pi))
    X_alt = se3.make(R_alt, solve_translation(Ah, Bh, R_alt))
    f, f_alt = _fit(Ah, Bh, Xh), _fit(Ah, Bh, X_alt)
    tol = 1e-7
    keep, flip = f_alt > 3.0 * f + tol, f > 3.0 * f_alt + tol
    ambiguous = ~keep & ~flip
    if strict and ambiguous.any():
        k = int(np.argmax(ambiguous))
        where = "" if single else f"trial {int(hit[k])}: "
        raise AmbiguousSolutionError(
            f"{where}every motion is a half-turn (180 deg) about coplanar axes, so the rotation matrices do not "
            "fix the signs of the axes and two solutions fit equally well: "
            f"X1 ({_describe_rotation(Xh[k])}, residual {f[k]:.3g}) and X2 ({_describe_rotation(X_alt[k])}, "
            f"residual {f_alt[k]:.3g}). Add one motion whose rotation angle is clearly not 180 degrees (or give "
            "the axes with their signs to handeye.solvers.zhuang_roth.rotation_from_axes).",
            candidates=[Xh[k], X_alt[k]],
        )
    out = X3.copy()
    out[hit[flip]] = X_alt[flip]
    for j, i in enumerate(hit):
        status[i] = "flipped" if flip[j] else "kept" if keep[j] else "ambiguous"
    return (out[0], status[0]) if single else (out, status)


def _pose_pair(A, B, validate: bool, count: str) -> tuple[np.ndarray, np.ndarray]:
    """A and B as float stacks of one shape ``(count, 4, 4)`` or ``(T, count, 4, 4)``, validated
    as rigid transforms when asked."""
    if validate:
        A, B = se3.check_poses(A, "A"), se3.check_poses(B, "B")
    else:
        A, B = np.asarray(A, float), np.asarray(B, float)
    if A.ndim not in (3, 4) or A.shape != B.shape:
        raise HandEyeError(f"A and B must have the same shape ({count}, 4, 4) or (T, {count}, 4, 4); "
                           f"got {A.shape} and {B.shape}")
    return A, B


def solve_axxb(A, B=None, *, method: str = DEFAULT_METHOD, check: bool = True, return_diagnostics: bool = False):
    """Solve ``A X = X B`` for the rigid transform X.

    Parameters
    ----------
    A, B : array_like, shape (M, 4, 4) or (T, M, 4, 4)
        Robot and sensor motions (metres); for eye-in-hand ``A = inv(base_T_gripper[i]) @
        base_T_gripper[j]`` and ``B = cam_T_target[i] @ inv(cam_T_target[j])``.  A leading
        axis solves T independent problems at once.  Or ``A`` a :class:`handeye.motions.Motions`
        (``B`` omitted): its quaternions are used, not computed again.
    method : str, keyword-only
        A name from :func:`handeye.solvers.names`; default ``"zhuang_roth"`` (Zhuang & Roth
        1991, eq. (13) solved homogeneously, translation by Shiu & Ahmad's least squares).
    check : bool, keyword-only
        Validate the poses, check uniqueness (Zhuang & Roth 1991, Lemma 2) and refuse an
        ambiguous half-turn solution.  Only turn off for pre-validated data: the half-turn
        disambiguation (picking the one of two candidates the data prefer) still runs.
    return_diagnostics : bool, keyword-only
        Also return a :class:`~handeye.result.SolveDiagnostics`: the per-motion residuals of X
        (the quality of the fit, as ``Rotation.align_vectors`` returns its own), the motion
        diagnostics (single problems with ``check=True``), the half-turn outcome and the warnings.

    Returns
    -------
    X : ndarray, shape (4, 4) or (T, 4, 4)
    diagnostics : SolveDiagnostics
        Only with ``return_diagnostics=True``.

    Raises
    ------
    PoseError, DegenerateMotionError, AmbiguousSolutionError, SolverError

    Warns
    -----
    NearDegenerateWarning
        Nearly parallel axes, small rotations, mismatched robot/sensor angles.
    """
    import warnings

    X, diag, half = _solve_axxb(A, B, method, validate=check, check=check)
    for w in diag.warnings if diag is not None else ():
        warnings.warn(w, NearDegenerateWarning, stacklevel=2)
    if not return_diagnostics:
        return X
    from .result import SolveDiagnostics

    A, B = np.asarray(A, float), np.asarray(B, float)
    rot = np.degrees(_rotation_residuals(A, B, X[..., :3, :3]))
    trans = 1000.0 * np.linalg.norm(translation_residuals(A, B, X), axis=-1)
    return X, SolveDiagnostics(problem="AX = XB", method=method, n=int(A.shape[-3]), residual_rot_deg=rot,
                               residual_trans_mm=trans, motions=diag, half_turn=half,
                               warnings=list(diag.warnings) if diag is not None else [])


def _solve_axxb(A, B, method: str, *, validate: bool, check: bool, units: bool = True, release: bool = False):
    """:func:`solve_axxb` without emitting warnings: ``(X, motion diagnostics, half-turn status)``.

    ``A``: motion stacks with ``B``, or a :class:`handeye.motions.Motions` (``B`` None), whose
    quaternions the checks, the solver and the half-turn check share.
    ``validate``: check the pose stacks (skipped for motions built from validated poses);
    ``check``: Lemma 2 (the motion diagnostics, None for batches or without ``check``, carry the
    near-degeneracy warnings for the caller to emit or record) and refusing an ambiguous
    half-turn solution.  The half-turn disambiguation itself always runs.
    ``release``: a Motions built by the caller, whose stacks nobody else holds, hands its stacks of
    more than :data:`RELEASE_MOTIONS` motions to their scaled copy (:meth:`Motions.scaled`).
    """
    solver = solvers.get(method)
    diag = None
    if isinstance(A, motions.Motions):
        m = A
        if B is not None:
            raise HandEyeError("give a Motions of shape (M, 4, 4) or (T, M, 4, 4) alone, without B")
        if m.robot is None and (m.A.ndim not in (3, 4) or m.A.shape != m.B.shape):
            raise HandEyeError("give a Motions of shape (M, 4, 4) or (T, M, 4, 4) alone, without B")
        if validate:
            _pose_pair(m.A, m.B, True, "M")
    else:
        m = motions.Motions(*_pose_pair(A, B, validate, "M"))
    single = (m.robot if m.robot is not None else m.A).ndim == 3
    # all pairs of stations: the station form of the solver (handeye.allpairs), when it has one,
    # never forms the N (N - 1) / 2 motions
    station_form = m.all_pairs and hasattr(solver, "all_pairs")
    if check:
        # the per-motion diagnostics (angles, axes, their medians and extremes) read explicit
        # motions: for all pairs of many stations, the linear-size strided subset of them
        ex = m.explicit()
        if single:
            diag = diagnostics.check_motions(ex, emit=False, units=units)
            diag.n_motions = int(m.n_motions)
        else:
            diagnostics.check_motions_batch(ex)
    L = _length_scale_of(m)
    # many motions: their stacks move to the scaled copy (m forms them again if read again)
    ms = m.scaled(1.0 / L, release=release and m.n_motions > RELEASE_MOTIONS)
    X = np.asarray(solver.all_pairs(ms) if station_form else solver(ms.A, ms.B, quats=ms.quats), dtype=float)
    bad = ~np.isfinite(X).all(axis=(-1, -2))
    det = np.linalg.det(X[..., :3, :3])
    if bad.any() or (np.abs(det - 1.0) > 1e-6).any():
        raise SolverError(
            f"method {method!r} produced a non-finite or non-rotation X (det {np.ravel(det)[0]:.6g}); "
            "the data are probably degenerate for this method; try method='zhuang_roth'")
    X, half = _resolve_half_turns(ms, X, strict=check)
    return _scaled(X, L), diag, half


#: Above this many motions :func:`_solve_axxb` hands the motion stacks to their scaled copy
#: instead of copying them (100,000 motions: 26 MB per copy).
RELEASE_MOTIONS = 100_000


def _length_scale_of(m: motions.Motions) -> np.ndarray:
    """:func:`_length_scale` of the motions of ``m``; for all pairs from station sums."""
    if not m.all_pairs:
        return _length_scale(m.A, m.B)
    sa, sb = m.translation_sums()
    L = np.sqrt(0.5 * (sa + sb) / m.n_motions)
    return np.where(L > 0, L, 1.0)


AXZB_DEFAULT_METHOD = "zhuang_roth_sudhakar"


def solve_axzb(A, B, *, method: str = AXZB_DEFAULT_METHOD, check: bool = True, return_diagnostics: bool = False):
    """Solve ``A[i] @ X = Z @ B[i]`` for the rigid transforms X and Z from absolute poses.

    Eye-in-hand: ``A = base_T_gripper``, ``B = inv(cam_T_target)``, giving ``X = gripper_T_cam``
    and ``Z = base_T_target``.

    Parameters
    ----------
    A, B : array_like, shape (N, 4, 4) or (T, N, 4, 4)
        Absolute poses of the N stations (metres); a leading axis solves T problems at once.
    method : str, keyword-only
        A name from ``handeye.solvers.names(kind="axzb")``: ``"zhuang_roth_sudhakar"``
        (default; Zhuang, Roth & Sudhakar 1994), ``"shah"`` (Shah 2013), ``"li"`` (Li et al. 2010).
    check : bool, keyword-only
        Validate the poses and check uniqueness: the relative motions ``A_i^-1 A_j``,
        ``B_i^-1 B_j`` must satisfy Zhuang & Roth 1991, Lemma 2.
    return_diagnostics : bool, keyword-only
        Also return a :class:`~handeye.result.SolveDiagnostics`: per-station residuals of
        ``A[i] X = Z B[i]``, the motion diagnostics and the warnings.

    Returns
    -------
    X, Z : ndarray, shape (4, 4) or (T, 4, 4)
    diagnostics : SolveDiagnostics
        Only with ``return_diagnostics=True``.

    Raises
    ------
    PoseError, DegenerateMotionError, SolverError

    Warns
    -----
    NearDegenerateWarning
        Nearly parallel axes or small rotations of the relative motions.
    """
    import warnings

    solver = solvers.get(method, kind="axzb")
    A, B = _pose_pair(A, B, check, "N")
    n = A.shape[-3]
    if n < 3:
        raise DegenerateMotionError(
            f"{n} stations give at most one independent relative motion; AX = ZB needs at least 3 "
            "stations whose relative rotations turn about non-parallel axes (Zhuang & Roth 1991, "
            "Lemma 2)", "too_few_motions")
    diag = None
    if check:
        # the relative motions A_i^-1 A_j and B_i^-1 B_j: the builder's eye-in-hand motions of the
        # stations (A, B^-1)
        m = motions.build(A, se3.inv(B), setup="eye_in_hand", pairing="auto")
        if A.ndim == 3:
            diag = diagnostics.check_motions(m, emit=False)
            for w in diag.warnings:
                warnings.warn(w, NearDegenerateWarning, stacklevel=2)
        else:
            diagnostics.check_motions_batch(m)
    L = _length_scale(A, B)
    X, Z = solver(_scaled(A, 1.0 / L), _scaled(B, 1.0 / L))
    X, Z = np.asarray(X, float), np.asarray(Z, float)
    for name, T in (("X", X), ("Z", Z)):
        det = np.linalg.det(T[..., :3, :3])
        if (~np.isfinite(T).all(axis=(-1, -2))).any() or (np.abs(det - 1.0) > 1e-6).any():
            raise SolverError(
                f"AX = ZB method {method!r} produced a non-finite or non-rotation {name} "
                f"(det {np.ravel(det)[0]:.6g}); the data are probably degenerate for this method")
    X, Z = _scaled(X, L), _scaled(Z, L)
    if not return_diagnostics:
        return X, Z
    from .result import SolveDiagnostics

    AX, ZB = A @ X[..., None, :, :], Z[..., None, :, :] @ B
    rot = np.degrees(se3.rotation_angle(np.swapaxes(AX[..., :3, :3], -1, -2) @ ZB[..., :3, :3]))
    trans = 1000.0 * np.linalg.norm(AX[..., :3, 3] - ZB[..., :3, 3], axis=-1)
    return X, Z, SolveDiagnostics(problem="AX = ZB", method=method, n=int(n), residual_rot_deg=rot,
                                  residual_trans_mm=trans, motions=diag,
                                  warnings=list(diag.warnings) if diag is not None else [])
