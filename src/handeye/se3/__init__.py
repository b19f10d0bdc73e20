"""Rigid transforms: validation, inverse, conversions, random poses and error metrics.

The one place that converts rotations.  Poses (checks, stacking, inverse, interpolation, the
pose-row layout of files, errors) are here; quaternions, SO(3) and roll-pitch-yaw are in
:mod:`handeye.se3.rotations`, whose every name this module re-exports (``se3.quat_from_matrix``).

Conventions (see ``docs/conventions.md``): ``a_T_b`` maps coordinates in frame b to frame a,
stacks of poses have shape ``(..., N, 4, 4)``, units are metres and radians, quaternions are
scalar-last ``(x, y, z, w)``.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from ..errors import HandEyeError, PoseError
from .rotations import *  # noqa: F401,F403  (the rotation half of se3: every public name)
from .rotations import check_quat, exp_so3, random_rotation, matrix_from_quat, norm_quat, quat_from_matrix, rotation_error_deg

#: Default tolerance on ``max |R^T R - I|`` and ``|det R - 1|`` for a pose to count as rigid.
#: Poses stored with 6 significant digits pass; anything worse must be repaired explicitly
#: with ``orthonormalize=True``.
ORTHO_TOL = 1e-5
#: Largest defect that ``orthonormalize=True`` is willing to repair.
REPAIR_TOL = 1e-2
#: Largest translation component (metres) a pose may have: beyond it a file holds the wrong
#: units or a corrupted number, and squared distances would lose all precision or overflow.
MAX_TRANSLATION = 1e6


def _index(flat_index: int, batch_shape: tuple) -> int | tuple:
    idx = np.unravel_index(flat_index, batch_shape)
    return int(idx[0]) if len(idx) == 1 else tuple(int(i) for i in idx)


def _det3(R: np.ndarray) -> np.ndarray:
    """Determinants of 3x3 matrices ``(..., 3, 3)`` as ``(r0 x r1) . r2`` (vectorized, no LAPACK call per matrix)."""
    a, b, c = R[..., 0, :], R[..., 1, :], R[..., 2, :]
    return (c[..., 0] * (a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1])
            + c[..., 1] * (a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2])
            + c[..., 2] * (a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]))


def _ortho_defect(R: np.ndarray) -> np.ndarray:
    """``max |R^T R - I|`` of ``(N, 3, 3)`` matrices from the column dot products (vectorized over
    N without a batched 3x3 matmul, which is slow for millions of poses)."""
    c = [R[:, :, k] for k in range(3)]
    out = np.zeros(len(R))
    for i in range(3):
        for j in range(i, 3):
            d = np.einsum("ij,ij->i", c[i], c[j])
            if i == j:
                d -= 1.0
            np.maximum(out, np.abs(d), out=out)
    return out


#: Up to this many poses :func:`check_poses` first tries one whole-stack test (fewer array operations;
#: beyond it the per-pose test below is faster).
_FAST_CHECK_MAX = 4096
_LAST_ROW = np.array([0.0, 0.0, 0.0, 1.0])


def _rigid_within(flat: np.ndarray, tol: float, limit: float, limit_t: float) -> bool:
    """Whether every pose of ``flat`` ``(N, 4, 4)`` passes :func:`check_poses`' tests: finite, translation
    within ``limit_t``, last row within ``tol``, ``max |R^T R - I|`` and ``|det R - 1|`` within ``limit``."""
    if not np.isfinite(flat).all() or np.abs(flat[:, :3, 3]).max() > limit_t:
        return False
    R = flat[:, :3, :3]
    D = np.einsum("nki,nkj->nij", R, R)
    D -= np.eye(3)
    return bool(np.abs(flat[:, 3, :] - _LAST_ROW).max() <= tol and np.abs(D).max() <= limit
                and np.abs(_det3(R) - 1.0).max() <= limit)


def _repaired(flat: np.ndarray, orthonormalize: bool) -> np.ndarray:
    if orthonormalize:
        U, _, Vt = np.linalg.svd(flat[:, :3, :3])
        flat[:, :3, :3] = U @ Vt
    return flat


def check_poses(
    T, name: str = "poses", *, tol: float = ORTHO_TOL, orthonormalize: bool = False,
    max_translation: float | None = None,
) -> np.ndarray:
    """Validate a stack of rigid transforms and return it as a float array.

    Parameters
    ----------
    T : array_like, shape (..., 4, 4)
        Homogeneous transforms.
    name : str
        Name used in error messages, e.g. ``"base_T_gripper"``.
    tol : float
        Tolerance on ``max |R^T R - I|``; the determinant must be +1 within the same tolerance.
    orthonormalize : bool, keyword-only
        Opt-in repair: rotations whose defect is at most :data:`REPAIR_TOL` are replaced by the
        nearest rotation (SVD).  A returned copy is repaired; the input is never modified.
    max_translation : float, keyword-only
        Largest plausible translation norm (default :data:`MAX_TRANSLATION` metres); anything
        larger is a unit or parsing mistake, and squares of it would overflow downstream.

    Raises
    ------
    PoseError
        Naming the first offending pose index and its defect: wrong shape, non-finite entries
        (always tested, and named by row and column), an implausibly large translation, last
        row not ``[0, 0, 0, 1]``, non-orthonormal rotation (quoting the defect that exceeds the
        tolerance), or a reflection (det = -1).
    """
    T = np.asarray(T)
    if T.ndim < 2 or T.shape[-2:] != (4, 4):
        raise PoseError(name, None, f"expected shape (..., 4, 4), got {T.shape}")
    if not np.issubdtype(T.dtype, np.number) or np.iscomplexobj(T):
        raise PoseError(name, None, f"expected real numbers, got dtype {T.dtype}")
    T = np.array(T, dtype=float)
    batch = T.shape[:-2]
    flat = T.reshape(-1, 4, 4)
    if flat.shape[0] == 0:
        raise PoseError(name, None, "the stack is empty")
    limit_t = MAX_TRANSLATION if max_translation is None else max_translation
    limit = REPAIR_TOL if orthonormalize else tol
    if flat.shape[0] <= _FAST_CHECK_MAX and _rigid_within(flat, tol, limit, limit_t):
        # the common case of a few poses, all fine: a handful of whole-stack reductions
        return _repaired(flat, orthonormalize).reshape(T.shape)
    finite = np.isfinite(flat).all(axis=(1, 2))
    if not finite.all():
        i = int(np.argmin(finite))
        r, c = (int(v) for v in np.argwhere(~np.isfinite(flat[i]))[0])
        raise PoseError(name, _index(i, batch), f"contains NaN or infinity (entry [{r}, {c}] = {flat[i, r, c]})")
    tmax = np.abs(flat[:, :3, 3]).max(axis=1)
    if (tmax > limit_t).any():
        i = int(np.argmax(tmax > limit_t))
        raise PoseError(name, _index(i, batch),
                        f"translation {flat[i, :3, 3].tolist()} is implausibly large (beyond {limit_t:g} m): "
                        "wrong units, or a corrupted number")
    R = flat[:, :3, :3]
    det = _det3(R)
    ortho = _ortho_defect(R)
    last = np.abs(flat[:, 3, :3]).max(axis=1)
    np.maximum(last, np.abs(flat[:, 3, 3] - 1.0), out=last)
    # one combined test on the fast path; the code below only runs to name the defect
    ok = (last <= tol) & (np.maximum(ortho, np.abs(det - 1.0)) <= limit)
    if ok.all():
        return _repaired(flat, orthonormalize).reshape(T.shape)
    i = int(np.argmin(ok))
    where = _index(i, batch)
    if last[i] > tol:
        raise PoseError(name, where, f"last row is {flat[i, 3].tolist()}, expected [0, 0, 0, 1]")
    if det[i] < 0:
        raise PoseError(
            name, where,
            f"rotation has determinant {det[i]:.6g}: a reflection, not a rotation "
            "(a left-handed frame or a transposed/mirrored axis?)",
        )
    hint = "" if orthonormalize else "; pass orthonormalize=True to repair small defects"
    ddet = abs(det[i] - 1.0)
    # quote the defect that exceeds the tolerance (both when both do)
    defects = [f"max|R^T R - I| = {ortho[i]:.3g}"] if ortho[i] > limit else []
    if ddet > limit:
        defects.append(f"|det R - 1| = {ddet:.3g}")
    raise PoseError(
        name, where,
        f"rotation is not orthonormal: {' and '.join(defects)} {'exceed' if len(defects) > 1 else 'exceeds'} "
        f"the tolerance {limit:g}{hint}",
    )


def poses_from_quat_rows(rows, name: str = "poses", *, scalar_first: bool = False) -> np.ndarray:
    """Poses ``(N, 4, 4)`` from rows ``(N, 7)`` of ``x, y, z`` and a quaternion.

    The one quaternion-row parser of every reader (pose files, trajectories, bags, result files,
    exports, command-line values).  The quaternion is ``qx, qy, qz, qw`` (``scalar_first=False``)
    or ``qw, qx, qy, qz``; it is checked by :func:`check_quat` (finite, norm within
    :data:`QUAT_NORM_TOL` of 1) and normalized by :func:`norm_quat`.  Translations are checked
    by :func:`check_poses`.

    Raises
    ------
    PoseError
        Naming the first bad row: non-finite value (and its column), zero quaternion, a norm
        away from 1.
    """
    a = np.asarray(rows, dtype=float)
    if a.ndim != 2 or a.shape[1] != 7:
        raise PoseError(name, None, f"expected rows of 7 numbers (x, y, z and a quaternion), got shape {a.shape}")
    cols = ("x", "y", "z", "qw", "qx", "qy", "qz") if scalar_first else ("x", "y", "z", "qx", "qy", "qz", "qw")
    finite = np.isfinite(a)
    if not finite.all():
        i, c = (int(v) for v in np.argwhere(~finite)[0])
        raise PoseError(name, i, f"{cols[c]} = {a[i, c]} is not a finite number")
    q = norm_quat(check_quat(a[:, 3:], name, scalar_first=scalar_first))
    return make(matrix_from_quat(q, scalar_first=scalar_first), a[:, :3])


def make(R, t) -> np.ndarray:
    """Stack rotations ``(..., 3, 3)`` and translations ``(..., 3)`` into ``(..., 4, 4)``."""
    R = np.asarray(R, dtype=float)
    t = np.asarray(t, dtype=float)
    shape = np.broadcast_shapes(R.shape[:-2], t.shape[:-1])
    T = np.zeros(shape + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def inv(T) -> np.ndarray:
    """Inverse of rigid transforms ``(..., 4, 4)``: ``[R^T, -R^T t]``."""
    T = np.asarray(T, dtype=float)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    return make(Rt, -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3]))


def interpolate(stamps, poses, t, *, name: str = "poses") -> np.ndarray:
    """Poses at times ``t``: SLERP for rotation, linear for translation.

    ``stamps`` ``(N,)`` strictly increasing, ``poses`` ``(N, 4, 4)``; rotations by
    ``scipy.spatial.transform.Slerp``.

    Raises
    ------
    HandEyeError
        If any ``t`` lies outside ``[stamps[0], stamps[-1]]`` (no extrapolation), or the stamps
        do not increase.
    """
    s, T = np.asarray(stamps, dtype=float), np.asarray(poses, dtype=float)
    if s.ndim != 1 or T.shape != (len(s), 4, 4) or len(s) < 2 or (np.diff(s) <= 0).any():
        raise HandEyeError(f"{name}: interpolation needs at least 2 poses (N, 4, 4) with strictly increasing stamps")
    t = np.asarray(t, dtype=float)
    eps = 1e-9 * max(1.0, abs(s[-1]))
    if t.size and (t.min() < s[0] - eps or t.max() > s[-1] + eps):
        raise HandEyeError(f"{name}: cannot interpolate at t = {t.min():.6f}..{t.max():.6f} s outside the "
                         f"stream's time range {s[0]:.6f}..{s[-1]:.6f} s")
    tc = np.clip(t, s[0], s[-1])
    R = Slerp(s, Rotation.from_matrix(T[:, :3, :3]))(tc.ravel()).as_matrix().reshape(t.shape + (3, 3))
    p = np.stack([np.interp(tc, s, T[:, k, 3]) for k in range(3)], -1)
    return make(R, p)


def pose_rows(T) -> np.ndarray:
    """The one pose-row layout of the files handeye writes: ``(..., 7)`` rows ``x, y, z, qx, qy, qz,
    qw`` (canonical quaternion, ``w >= 0``) of transforms ``(..., 4, 4)``."""
    T = np.asarray(T, dtype=float)
    return np.concatenate([T[..., :3, 3], quat_from_matrix(T[..., :3, :3])], -1)


def translation_error_mm(t_est, t_true) -> np.ndarray:
    """``||t_est - t_true||`` in millimetres, for translations given in metres."""
    return 1000.0 * np.linalg.norm(np.asarray(t_est, float) - np.asarray(t_true, float), axis=-1)


def pose_error(T_est, T_true) -> tuple[np.ndarray, np.ndarray]:
    """Rotation error (deg) and translation error (mm) between transforms ``(..., 4, 4)``."""
    T_est, T_true = np.asarray(T_est, float), np.asarray(T_true, float)
    return (
        rotation_error_deg(T_est[..., :3, :3], T_true[..., :3, :3]),
        translation_error_mm(T_est[..., :3, 3], T_true[..., :3, 3]),
    )


def rot(axis, angle) -> np.ndarray:
    """``Rot(k, angle)``: rotation by ``angle`` radians about the unit axis ``k``."""
    axis = np.asarray(axis, dtype=float)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    return exp_so3(axis * np.asarray(angle, dtype=float)[..., None])


def random_poses(rng: np.random.Generator, n: int, *, translation_scale: float = 1.0) -> np.ndarray:
    """``n`` poses with uniformly distributed rotations and normal translations (metres)."""
    R = random_rotation(rng, n)
    return make(R, rng.normal(scale=translation_scale, size=(n, 3)))

