"""Solving: :func:`solve_axxb` (A X = X B on motions) and :func:`solve_axzb` (A X = Z B on
absolute poses), with the translation scaling, the uniqueness checks (Zhuang & Roth 1991, Lemma 2)
and the half-turn disambiguation around every registered solver (:mod:`handeye.solvers`).

Calibrating from absolute poses (closed form -> refinement -> robust loop -> result) lives in
:mod:`handeye.calibration`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import diagnostics, motions, se3, solvers
from .diagnostics import MotionDiagnostics
from .errors import (
    AmbiguousSolutionError,
    DegenerateMotionError,
    HandEyeError,
    NearDegenerateWarning,
    SolverError,
)
from .solvers._rotation import align_quaternions
from .solvers.translation import solve_translation, translation_residuals
from .solvers.zhuang_roth import rotation_from_quaternions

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


#: With at most this many motions, products of pairs of their axes are candidates too.
_PAIR_CANDIDATE_MOTIONS = 8


def _half_turn_candidates(axes: np.ndarray, rotating: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Candidate axes ``n`` (sensor side) of the rotations ``Q = Rot(n, pi)`` that may commute
    with every sensor motion, ``(T, C, 3)``, and which of them are usable ``(T, C)``.

    ``Q R_B Q^T = R_B`` needs ``Q k_B = +-k_B`` for a half-turn and ``Q k_B = k_B`` for any other
    rotation: ``n`` parallel or perpendicular to every axis.  So ``n`` is one of the motion axes,
    a normal of two of them (for a few motions), or the normal of their best-fitting plane.
    """
    T, M, _ = axes.shape
    cands, ok = [axes], [rotating]
    if M <= _PAIR_CANDIDATE_MOTIONS:
        i, j = np.triu_indices(M, 1)
        cr = se3.cross(axes[:, i], axes[:, j])
        cands.append(cr)
        ok.append(rotating[:, i] & rotating[:, j] & (np.linalg.norm(cr, axis=-1) > 0.2))
    cands.append(np.linalg.svd(axes * rotating[..., None])[2][:, -1:, :])
    ok.append(np.ones((T, 1), bool))
    n = np.concatenate(cands, 1)
    valid = np.concatenate(ok, 1)
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    valid &= norm[..., 0] > 1e-9
    n = np.where(valid[..., None], n / np.where(norm > 1e-9, norm, 1.0), [0.0, 0.0, 1.0])
    return n, valid


def _resolve_half_turns(m: motions.Motions, X: np.ndarray, *, strict: bool):
    """Detect (and where the data allow, resolve) the half-turn ambiguity, per problem.

    A rotation matrix at 180 degrees does not carry the sign of its axis (Zhuang & Roth 1991,
    Table I: their eq. (13) needs the signed axes, which the matrices do not carry).  So when
    every rotating motion that is not a half-turn turns about one axis (or there is none),
    ``X' = X Rot(n, pi)`` may satisfy every rotation equation as exactly as X: for two
    half-turns (any coplanar set) with ``n`` normal to the sensor-side axis plane, for half-turns
    about three perpendicular axes with ``n`` any of them (four solutions), for half-turns
    perpendicular to one general motion with ``n`` its axis.  Motions that do not rotate (a
    station repeated) carry no axis and are ignored.  Every candidate that fits the rotation
    equations as well as X (within a factor 3: the noise the data show) is given the
    quaternion signs it implies and solved again (eq. (13), :func:`~handeye.solvers.zhuang_roth.
    rotation_from_quaternions`), so that each candidate is the least-squares solution for its
    own signs and does not depend on which of them the solver happened to reach; its translation
    follows by Shiu & Ahmad's least squares (1989, eq. (8)).  The translations (the screw pitch
    and the lever arms) then tell the candidates apart: the best-fitting one is returned when
    it fits clearly better than every other (by a factor 3).  Otherwise the data cannot decide:
    with ``strict`` :class:`AmbiguousSolutionError` is raised with the two best candidates
    (naming the trial of a batch); without, the best-fitting one is kept.

    ``m``: scaled :class:`~handeye.motions.Motions` ``(M, ...)`` or ``(T, M, ...)``; for all
    pairs of many stations its linear-size explicit subset is read.  ``X`` ``(4, 4)`` or
    ``(T, 4, 4)``.  Returns X (a copy where a candidate was swapped) and, per problem, ``None``
    (no half-turn ambiguity possible), ``"kept"``, ``"flipped"`` or ``"ambiguous"``.
    """
    single = X.ndim == 2
    status = [None] * (1 if single else len(X))
    if m.all_pairs and m.n_stations is not None:
        # a motion of stations i, j turns by 2 acos|q_i . q_j|: without a near-half-turn pair the
        # N (N - 1) / 2 motions need not be formed
        q = m.q_robot
        gram = np.abs(q @ np.swapaxes(q, -1, -2))
        if not (gram <= np.sin(HALF_TURN_WINDOW / 2)).any():
            return X, (status[0] if single else status)
        m = m.explicit()
    angle = m.angle_a if not single else m.angle_a[None]
    near = angle >= np.pi - HALF_TURN_WINDOW
    if not near.any():
        return X, (status[0] if single else status)
    axis_a = m.axis_a if not single else m.axis_a[None]
    general = (angle > HALF_TURN_WINDOW) & ~near
    S = np.einsum("tm,tmi,tmj->tij", general.astype(float), axis_a, axis_a)
    lam = np.linalg.eigvalsh(S)
    # two general motions about clearly different axes fix X's rotation (Zhuang & Roth, Lemma 2)
    pinned = lam[:, 1] > 0.03 * np.maximum(lam[:, 2], 1e-300)
    hit = np.flatnonzero(near.any(-1) & ~pinned)
    if hit.size == 0:
        return X, (status[0] if single else status)
    A3, B3, X3 = (m.A[None], m.B[None], X[None]) if single else (m.A, m.B, X)
    qa3, qb3 = (m.qa[None], m.qb[None]) if single else (m.qa, m.qb)
    axis_b = m.axis_b[None] if single else m.axis_b
    Ah, Bh, Xh, qa, qb = A3[hit], B3[hit], X3[hit], qa3[hit], qb3[hit]
    rotating = angle[hit] > HALF_TURN_WINDOW
    n, valid = _half_turn_candidates(axis_b[hit], rotating)
    R0 = Xh[:, None, :3, :3]
    R = np.concatenate([R0, R0 @ se3.rot(n, np.full(n.shape[:2], np.pi))], 1)         # (H, 1 + C, 3, 3)
    valid = np.concatenate([np.ones((len(hit), 1), bool), valid], 1)
    rr = np.sqrt(np.mean(_rotation_residuals(Ah[:, None], Bh[:, None], R) ** 2, -1))
    rr = np.where(valid, rr, np.inf)
    pool = valid & (rr <= 3.0 * rr.min(1, keepdims=True) + 1e-9)
    t, c = np.nonzero(pool)
    several = pool.sum(1) > 1
    Rc = R[t, c]
    # a candidate among others gets the signs it implies and is solved again for them
    again = several[t]
    if again.any():
        qb_own = align_quaternions(qa[t[again]], qb[t[again]], Rc[again])
        Rc[again] = rotation_from_quaternions(qa[t[again]], qb_own)
    Xc = se3.make(Rc, solve_translation(Ah[t], Bh[t], Rc))
    f = np.full(pool.shape, np.inf)
    f[t, c] = _fit(Ah[t], Bh[t], Xc)
    cand = np.full(pool.shape + (4, 4), np.nan)
    cand[t, c] = Xc
    best = np.argmin(f, 1)
    rows = np.arange(len(hit))
    f_best, X_best = f[rows, best], cand[rows, best]
    # the runner-up: the best-fitting candidate that is a different solution (not the best one
    # reached twice); candidates differ from each other by rotations of 2 x their axes' angle
    dist = se3.rotation_angle(np.swapaxes(X_best[:, None, :3, :3], -1, -2) @ np.where(
        pool[..., None, None], cand[..., :3, :3], np.eye(3)))
    other = pool & (dist > 2 * HALF_TURN_WINDOW)
    f_other = np.where(other, f, np.inf)
    second = np.argmin(f_other, 1)
    tol = 1e-7
    ambiguous = f_other[rows, second] <= 3.0 * f_best + tol
    if strict and ambiguous.any():
        k = int(np.argmax(ambiguous))
        where = "" if single else f"trial {int(hit[k])}: "
        X1, X2 = X_best[k], cand[k, second[k]]
        raise AmbiguousSolutionError(
            f"{where}the rotating motions are half-turns (180 deg) about axes that leave X's rotation "
            f"open: a rotation matrix does not fix the sign of its axis, so {int(pool[k].sum())} solutions "
            "satisfy the rotation equations, and the translations do not tell the best two apart: "
            f"X1 ({_describe_rotation(X1)}, residual {f_best[k]:.3g}) and X2 ({_describe_rotation(X2)}, "
            f"residual {f_other[k, second[k]]:.3g}). Add one motion whose rotation angle is clearly not 180 "
            "degrees about another axis (or give the axes with their signs to "
            "handeye.solvers.zhuang_roth.rotation_from_axes).",
            candidates=[X1, X2],
        )
    out = X3.copy()
    moved = se3.rotation_angle(np.swapaxes(X_best[:, :3, :3], -1, -2) @ Xh[:, :3, :3]) > 2 * HALF_TURN_WINDOW
    out[hit] = np.where(several[:, None, None], X_best, Xh)
    for j, i in enumerate(hit):
        status[i] = "ambiguous" if ambiguous[j] else "flipped" if moved[j] else "kept"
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

    AX, ZB = A @ X[..., None, :, :], Z[..., None, :, :] @ B
    rot = np.degrees(se3.rotation_angle(np.swapaxes(AX[..., :3, :3], -1, -2) @ ZB[..., :3, :3]))
    trans = 1000.0 * np.linalg.norm(AX[..., :3, 3] - ZB[..., :3, 3], axis=-1)
    return X, Z, SolveDiagnostics(problem="AX = ZB", method=method, n=int(n), residual_rot_deg=rot,
                                  residual_trans_mm=trans, motions=diag,
                                  warnings=list(diag.warnings) if diag is not None else [])


@dataclass
class SolveDiagnostics:
    """The quality of a closed-form solution, returned by :func:`handeye.solve_axxb` and
    :func:`handeye.solve_axzb` with ``return_diagnostics=True`` (as ``Rotation.align_vectors``
    returns its own quality).

    Attributes
    ----------
    problem : {"AX = XB", "AX = ZB"}
    method : str
        The solver used.
    n : int
        Motions (AX = XB) or stations (AX = ZB) per problem.
    residual_rot_deg : ndarray (n,) or (T, n)
        AX = XB, per motion: the angle (deg) of ``R_A R_X R_B^T R_X^T``.  AX = ZB, per station:
        the angle between ``A[i] X`` and ``Z B[i]``.
    residual_trans_mm : ndarray (n,) or (T, n)
        AX = XB, per motion: ``|(R_A - I) t_X - R_X t_B + t_A|`` (Shiu & Ahmad 1989, eq. (8)), in
        the frame of A.  AX = ZB, per station: the distance between the translations of ``A[i] X``
        and ``Z B[i]``, in the frame of Z.  Millimetres for inputs in metres.
    motions : MotionDiagnostics or None
        Uniqueness and observability (Zhuang & Roth 1991, Lemma 2) of the motions (for AX = ZB:
        of the relative motions between stations) of a single problem solved with
        ``check=True``; None for batches or ``check=False``.
    half_turn : str or None (a list of them for a batch)
        AX = XB only: ``None`` unless every motion is a half-turn; then ``"kept"`` or
        ``"flipped"`` (the data chose between X and ``X Rot(n, pi)``) or ``"ambiguous"`` (only
        with ``check=False``; with the check an AmbiguousSolutionError is raised).
    warnings : list of str
        The near-degeneracy warnings (also emitted as :class:`~handeye.errors.NearDegenerateWarning`).
    """

    problem: str
    method: str
    n: int
    residual_rot_deg: np.ndarray
    residual_trans_mm: np.ndarray
    motions: MotionDiagnostics | None = None
    half_turn: object = None
    warnings: list = field(default_factory=list)

    @property
    def rms_rot_deg(self):
        """RMS rotation residual (deg), per problem."""
        return np.sqrt(np.mean(self.residual_rot_deg**2, axis=-1))

    @property
    def rms_trans_mm(self):
        """RMS translation residual (mm), per problem."""
        return np.sqrt(np.mean(self.residual_trans_mm**2, axis=-1))

    def summary(self) -> str:
        """A short readable summary: residuals (deg, mm), uniqueness, half-turns, warnings."""
        rr, tt = np.atleast_1d(self.rms_rot_deg), np.atleast_1d(self.rms_trans_mm)
        batch = np.ndim(self.residual_rot_deg) == 2
        unit = "motions" if self.problem == "AX = XB" else "stations"
        what = f"{len(rr)} problems of {self.n} {unit}" if batch else f"{self.n} {unit}"
        span = (lambda v, d: f"{v.min():.{d}f}..{v.max():.{d}f}") if batch else (lambda v, d: f"{v[0]:.{d}f}")
        per = "motion" if unit == "motions" else "station"
        lines = [f"handeye: {self.problem} solved by {self.method}, {what}"]
        if self.problem == "AX = ZB":
            lines.append("  (eye-in-hand: A = base_T_gripper, B = inv(cam_T_target), X = gripper_T_cam, "
                         "Z = base_T_target)")
        lines.append(f"residuals per {per} (rms): rotation {span(rr, 4)} deg, translation {span(tt, 3)} mm; "
                     "closed form, no covariance (handeye.calibrate on absolute poses gives X with an error bar)")
        g = self.motions
        if g is not None:
            lines.append(f"motions: angles {g.angle_min_deg:.1f}..{g.angle_max_deg:.1f} deg, axis spread "
                         f"{g.axis_spread_deg:.1f} deg (Zhuang & Roth 1991, Lemma 2 holds)")
        halves = [h for h in (self.half_turn if isinstance(self.half_turn, list) else [self.half_turn]) if h]
        if halves:
            lines.append("every motion is a half-turn: " + ", ".join(
                f"{k} {halves.count(k)}" for k in ("kept", "flipped", "ambiguous") if k in halves)
                + " (flipped: X Rot(n, pi) fits the translations better and was returned)")
        lines += [f"WARNING: {w}" for w in self.warnings]
        return "\n".join(lines)
