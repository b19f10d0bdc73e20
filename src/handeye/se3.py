"""Rigid transforms: validation, inverse, conversions, random poses and error metrics.

Conventions (see ``docs/conventions.md``): ``a_T_b`` maps coordinates in frame b to frame a,
stacks of poses have shape ``(..., N, 4, 4)``, units are metres and radians, quaternions are
scalar-last ``(x, y, z, w)``.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from .errors import HandEyeError, PoseError

#: Default tolerance on ``max |R^T R - I|`` and ``|det R - 1|`` for a pose to count as rigid.
#: Poses stored with 6 significant digits pass; anything worse must be repaired explicitly
#: with ``orthonormalize=True``.
ORTHO_TOL = 1e-5
#: Largest defect that ``orthonormalize=True`` is willing to repair.
REPAIR_TOL = 1e-2
#: Largest translation component (metres) a pose may have: beyond it a file holds the wrong
#: units or a corrupted number, and squared distances would lose all precision or overflow.
MAX_TRANSLATION = 1e6
#: Tolerance on the norm of a quaternion read from a file or the command line (files store a
#: limited number of digits; the quaternion is normalized after this check).
QUAT_NORM_TOL = 1e-3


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
        if orthonormalize:
            U, _, Vt = np.linalg.svd(flat[:, :3, :3])
            flat[:, :3, :3] = U @ Vt
        return flat.reshape(T.shape)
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
        if orthonormalize:
            U, _, Vt = np.linalg.svd(R)
            flat[:, :3, :3] = U @ Vt
        return flat.reshape(T.shape)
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


# ---------------------------------------------------------------------------- quaternions
#
# One convention flag, keyword-only, as in ``scipy.spatial.transform.Rotation``: quaternions are
# scalar-last ``(x, y, z, w)`` unless ``scalar_first=True`` says ``(w, x, y, z)``.  A function is
# hand-written here only where ``benchmarks/bench_rotation.py`` measures it faster than scipy
# (matrix -> quaternion, cross products, skew); the others call scipy (quaternion -> matrix,
# exp, log).  Each hand-written one is tested against scipy in ``tests/test_se3_rotations.py``.

_TO_LAST = [1, 2, 3, 0]
_TO_FIRST = [3, 0, 1, 2]


#: For each row k of ``K = 4 q q^T``, the positions of K[k, 0..3] among its 10 distinct entries
#: (diagonal x, y, z, w first, then xy, xz, yz, xw, yw, zw).
_K_ROWS = np.array([[0, 4, 5, 7], [4, 1, 6, 8], [5, 6, 2, 9], [7, 8, 9, 3]])
#: The diagonal entries ``1 + s0 R00 + s1 R11 + s2 R22`` (signs per entry, summed in that order) and
#: the off-diagonal ones ``R[p] + s R[q]`` (row-major positions p, q) of ``K``.
_DIAG_SIGNS = np.array([[1.0, -1.0, -1.0], [-1.0, 1.0, -1.0], [-1.0, -1.0, 1.0], [1.0, 1.0, 1.0]]).T[:, :, None]
_OFF_P, _OFF_Q = np.array([1, 2, 5, 7, 2, 3]), np.array([3, 6, 7, 5, 6, 1])
_OFF_SIGNS = np.array([1.0, 1.0, 1.0, -1.0, -1.0, -1.0])[:, None]


def quat_from_matrix(R, *, scalar_first: bool = False) -> np.ndarray:
    """Unit quaternions ``(..., 4)`` with ``w >= 0`` of rotations ``(..., 3, 3)``.

    Scalar-last ``(x, y, z, w)``, or ``(w, x, y, z)`` with ``scalar_first=True``.  The same result
    as ``Rotation.from_matrix(R).as_quat(canonical=True, scalar_first=...)`` for exact rotations
    (tested), vectorized over any number of leading axes and 2-5 times faster than scipy at every
    batch size (``benchmarks/bench_rotation.py``), because the solvers convert every motion of
    every Monte Carlo trial on a hot path.  The entries of ``K = 4 q q^T`` are linear in R
    (``4 x^2 = 1 + R00 - R11 - R22``, ``4 x w = R21 - R12``, ...); the row of K with the largest
    diagonal entry is the best conditioned multiple of q (Shepperd 1978), so this is accurate at
    every angle, 180 degrees included.  Elementwise arithmetic only (a matrix product here would
    go through BLAS, whose threads slow it down tenfold on a loaded machine), the four diagonal and
    the six off-diagonal entries each in one stacked operation, then one gather of the chosen rows:
    a fixed dozen array operations whatever the batch size, each entry summed in the order of the
    formulas above (the numba kernels of the refinement repeat them bit for bit).
    """
    R = np.asarray(R, dtype=float)
    batch = R.shape[:-2]
    r = R.reshape(-1, 9).T                                                   # (9, n)
    n = r.shape[1]
    K = np.empty((10, n))
    d = K[:4]
    np.multiply(_DIAG_SIGNS[0], r[0], out=d)
    d += 1.0
    d += _DIAG_SIGNS[1] * r[4]
    d += _DIAG_SIGNS[2] * r[8]
    np.multiply(_OFF_SIGNS, r[_OFF_Q], out=K[4:])
    K[4:] += r[_OFF_P]
    q = K.ravel()[_K_ROWS[np.argmax(d, axis=0)].T * n + np.arange(n)]        # (4, n): row k of K
    q *= np.where(q[3] < 0, -1.0, 1.0) / np.sqrt(np.einsum("ij,ij->j", q, q))
    return (q[_TO_FIRST] if scalar_first else q).T.reshape(batch + (4,))


def quat_multiply(p, q) -> np.ndarray:
    """Hamilton product ``p q`` of scalar-last quaternions ``(..., 4)`` (broadcast): the quaternion
    of ``R(p) @ R(q)`` (Sola 2017, "Quaternion kinematics for the error-state Kalman filter",
    eq. (13)).  Products of unit quaternions are unit to rounding; not normalized here."""
    pv, pw, qv, qw = p[..., :3], p[..., 3:], q[..., :3], q[..., 3:]
    out = np.empty(np.broadcast_shapes(p.shape, q.shape))
    out[..., :3] = pw * qv + qw * pv + cross(pv, qv)
    out[..., 3:] = pw * qw - np.sum(pv * qv, -1, keepdims=True)
    return out


def quat_conjugate(q) -> np.ndarray:
    """Conjugate ``q^*`` of scalar-last quaternions ``(..., 4)``: the inverse rotation."""
    return np.asarray(q, dtype=float) * _CONJ


_CONJ = np.array([-1.0, -1.0, -1.0, 1.0])


def quat_angle(q) -> np.ndarray:
    """Rotation angle in ``[0, pi]`` of quaternions ``(..., 4)`` (scalar last, any sign, any norm):
    ``2 atan2(|v|, |w|)``, accurate near 0 and pi."""
    q = np.asarray(q, dtype=float)
    return 2.0 * np.arctan2(np.sqrt(np.einsum("...i,...i->...", q[..., :3], q[..., :3])), np.abs(q[..., 3]))


def rotvec_from_quat(q) -> np.ndarray:
    """Rotation vectors ``(..., 3)`` of norm at most pi of quaternions ``(..., 4)`` (scalar last, any
    sign and norm): ``angle * v / |v|`` with the sign for which ``w >= 0`` (``Log`` from the quaternion,
    the same vector as :func:`log_so3` of its matrix, to rounding)."""
    q = np.asarray(q, dtype=float)
    v = q[..., :3] * np.where(q[..., 3:] < 0, -1.0, 1.0)
    n = np.sqrt(np.einsum("...i,...i->...", v, v))
    angle = 2.0 * np.arctan2(n, np.abs(q[..., 3]))
    return v * (angle / np.where(n > 0, n, 1.0))[..., None]


def matrix_from_quat(q, *, scalar_first: bool = False) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of quaternions ``(..., 4)`` (normalized here).

    Scalar-last unless ``scalar_first=True``.  scipy's conversion: it is faster than a
    hand-written one at every batch size on scipy 1.17 (``benchmarks/bench_rotation.py``).
    """
    q = np.asarray(q, dtype=float)
    if q.shape == (4,) and np.isfinite(q).all() and q.any():
        # one quaternion (a solver's X): the textbook formula on floats, without scipy's per-call
        # overhead (tested against scipy)
        w, x, y, z = q.tolist() if scalar_first else (q[3], q[0], q[1], q[2])
        w, x, y, z = float(w), float(x), float(y), float(z)
        n = 1.0 / (w * w + x * x + y * y + z * z)
        return np.array([[1.0 - 2.0 * n * (y * y + z * z), 2.0 * n * (x * y - z * w), 2.0 * n * (x * z + y * w)],
                         [2.0 * n * (x * y + z * w), 1.0 - 2.0 * n * (x * x + z * z), 2.0 * n * (y * z - x * w)],
                         [2.0 * n * (x * z - y * w), 2.0 * n * (y * z + x * w), 1.0 - 2.0 * n * (x * x + y * y)]])
    R = Rotation.from_quat(q.reshape(-1, 4), scalar_first=scalar_first).as_matrix()
    return R.reshape(q.shape[:-1] + (3, 3))


def check_quat(q, name: str = "quaternions", *, scalar_first: bool = False, tol: float = QUAT_NORM_TOL,
               first_index: int = 0) -> np.ndarray:
    """Validate quaternions ``(N, 4)`` read from a file or a command line; return them as floats.

    The one quaternion check of every reader (pose files, trajectories, bags, result files,
    exports, easy_handeye files, TF frames, command-line values); :func:`norm_quat` then
    normalizes the checked values (pytransform3d's ``check_*`` / ``norm_*`` split).  Each
    quaternion must be finite and have a norm within ``tol`` of 1 (:data:`QUAT_NORM_TOL`, see
    ``docs/conventions.md`` for why one tolerance serves hand-typed and machine-written files).

    Raises
    ------
    PoseError
        Naming ``name`` and the row (``first_index`` + position): a non-finite component (and
        which), a zero quaternion, or a norm away from 1, quoting the values in the order given.
    """
    a = np.asarray(q, dtype=float)
    if a.ndim != 2 or a.shape[1] != 4:
        raise PoseError(name, None, f"expected quaternions of 4 numbers, got shape {a.shape}")
    cols = ("qw", "qx", "qy", "qz") if scalar_first else ("qx", "qy", "qz", "qw")
    finite = np.isfinite(a)
    if not finite.all():
        i, c = (int(v) for v in np.argwhere(~finite)[0])
        raise PoseError(name, first_index + i, f"{cols[c]} = {a[i, c]} is not a finite number")
    # clipped, so that no norm overflows; a clipped row's norm is far from 1 either way
    n = np.sqrt(np.einsum("ij,ij->i", a, a)) if np.abs(a).max(initial=0.0) <= 1e3 \
        else np.linalg.norm(np.clip(a, -1e3, 1e3), axis=1)
    bad = ~(np.abs(n - 1.0) <= tol)
    if bad.any():
        i = int(np.argmax(bad))
        order = ", ".join(cols)
        if n[i] == 0:
            raise PoseError(name, first_index + i, f"quaternion ({order}) is zero: not a rotation")
        raise PoseError(name, first_index + i, f"quaternion ({order}) = {a[i].tolist()} has norm {n[i]:.6g}, not 1 "
                                               f"(tolerance {tol:g})")
    return a


def norm_quat(q) -> np.ndarray:
    """Quaternions ``(..., 4)`` scaled to unit norm (either order: the norm does not depend on it).

    The repair half of :func:`check_quat`: apply it to checked values only (a zero quaternion
    has no direction to keep).
    """
    q = np.asarray(q, dtype=float)
    return q / np.sqrt(np.einsum("...i,...i->...", q, q))[..., None]


def quat_left(q, *, scalar_first: bool = False) -> np.ndarray:
    """``L(q)`` ``(..., 4, 4)`` with ``q o p = L(q) p`` (Hamilton product), in the order given.

    Scalar-first, ``L(q) = [[w, -v^T], [v, w I + Omega(v)]]``: the matrix ``Q(q)`` of Horaud &
    Dornaika 1995 (Appendix A) and ``[q]_L`` of Sola 2017 ("Quaternion kinematics for the
    error-state Kalman filter", Sec. 1.2.2, the quaternion product as a matrix product).  ``scalar_first=False`` gives the same matrix with
    rows and columns in the order ``x, y, z, w``.
    """
    return _quat_product_matrix(q, scalar_first, +1.0)


def quat_right(q, *, scalar_first: bool = False) -> np.ndarray:
    """``R(q)`` ``(..., 4, 4)`` with ``p o q = R(q) p`` (Hamilton product), in the order given.

    Scalar-first, ``R(q) = [[w, -v^T], [v, w I - Omega(v)]]``: ``W(q)`` of Horaud & Dornaika 1995
    (Appendix A), ``[q]_R`` of Sola 2017 (Sec. 1.2.2).
    """
    return _quat_product_matrix(q, scalar_first, -1.0)


def _quat_product_matrix(q, scalar_first: bool, sign: float) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if scalar_first:
        w, v, s, iv = q[..., 0], q[..., 1:], 0, slice(1, 4)
    else:
        w, v, s, iv = q[..., 3], q[..., :3], 3, slice(0, 3)
    out = np.zeros(q.shape[:-1] + (4, 4))
    out[..., iv, iv] = sign * skew(v)
    for k in range(4):
        out[..., k, k] = w
    out[..., iv, s] = v
    out[..., s, iv] = -v
    return out


# ---------------------------------------------------------------------------- SO(3)

def nearest_rotation(M) -> np.ndarray:
    """Nearest rotation (Frobenius norm) to each matrix ``(..., 3, 3)``, determinant +1.

    ``U diag(1, 1, det(U V^T)) V^T`` of the SVD ``M = U S V^T`` (the orthogonal Procrustes
    solution restricted to SO(3); Umeyama 1991, eq. (39)).
    """
    M = np.asarray(M, dtype=float)
    U, _, Vt = np.linalg.svd(M)
    if M.shape == (3, 3):
        # one matrix (a mean, an iteration of a fit): the sign of the determinant from floats
        R = U @ Vt
        (a, b, c), (d, e, f), (g, h, i) = R.tolist()
        if a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g) < 0:
            U[:, 2] = -U[:, 2]
            R = U @ Vt
        return R
    d = np.sign(np.linalg.det(U @ Vt))
    d = np.where(d == 0, 1.0, d)
    U = U.copy()
    U[..., :, 2] *= d[..., None]
    return U @ Vt


def cross(u, v) -> np.ndarray:
    """``u x v`` over the last axis, broadcast (``np.cross`` without its per-call axis handling,
    faster at every size measured in ``benchmarks/bench_rotation.py``)."""
    u0, u1, u2 = u[..., 0], u[..., 1], u[..., 2]
    v0, v1, v2 = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([u1 * v2 - u2 * v1, u2 * v0 - u0 * v2, u0 * v1 - u1 * v0], -1)


def skew(v) -> np.ndarray:
    """``Omega(v)`` ``(..., 3, 3)`` of Zhuang & Roth 1991 eq. (16): ``skew(v) @ w == cross(v, w)``.

    The hat operator ``[v]_x`` of SO(3) in Sola, Deray & Atchuthan 2018 ("A micro Lie theory for
    state estimation in robotics", arXiv:1812.01537, Appendix B).
    """
    v = np.asarray(v, dtype=float)
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def exp_so3(rotvec) -> np.ndarray:
    """``Exp``: rotation matrices ``(..., 3, 3)`` of rotation vectors ``(..., 3)`` (radians).

    Rodrigues' formula ``I + sin(t)/t [v]_x + (1 - cos t)/t^2 [v]_x^2``; scipy's conversion,
    faster than a hand-written one at every batch size on scipy 1.17
    (``benchmarks/bench_rotation.py``).
    """
    v = np.asarray(rotvec, dtype=float)
    return Rotation.from_rotvec(v.reshape(-1, 3)).as_matrix().reshape(v.shape[:-1] + (3, 3))


def log_so3(R) -> np.ndarray:
    """``Log``: rotation vectors ``(..., 3)``, of norm at most pi, of rotations ``(..., 3, 3)``.

    scipy's conversion, the reference.  A hand-written one (``atan2`` of the skew part, the quaternion beyond
    150 degrees; kept in ``benchmarks/bench_rotation.py``) is as fast up to tens of poses and
    2-4 times faster from a thousand, but it differs from scipy in the last bits, and
    ``vision.refine_reprojection``'s variance-component iteration turned out to depend on those
    bits (tests/test_roundtrip.py diverged with it).  The one other route is the quaternion's,
    ``rotvec_from_quat(quat_from_matrix(R))`` (a dozen array operations, no scipy call), which the
    calibration's hot paths use (the maximum-likelihood refinement's residuals and the diagnostics)
    and which agrees with this one to rounding (tests/test_refine_kernels.py).
    """
    R = np.asarray(R, dtype=float)
    return Rotation.from_matrix(R.reshape(-1, 3, 3)).as_rotvec().reshape(R.shape[:-2] + (3,))


def right_jacobian_so3(phi) -> np.ndarray:
    """Right Jacobian of SO(3) ``(..., 3, 3)``: ``Exp(phi + u) = Exp(phi) Exp(J_r(phi) u)`` to first order.

    ``J_r(phi) = I - (1 - cos t) / t^2 [phi]_x + (t - sin t) / t^3 [phi]_x^2`` with ``t = |phi|``
    (Sola, Deray & Atchuthan 2018, "A micro Lie theory for state estimation in robotics",
    arXiv:1812.01537, eq. (143)); Taylor series below ``t = 1e-5``.  The left Jacobian is
    ``J_l(phi) = J_r(-phi) = J_r(phi)^T`` (ibid., eq. (145)); its inverse is
    :func:`left_jacobian_inv_so3` (eq. (146)).  Checked against finite differences
    at the identity, near it, at random points and near pi in ``tests/test_se3_rotations.py``.
    """
    phi = np.asarray(phi, dtype=float)
    th = np.linalg.norm(phi, axis=-1)
    small = th < 1e-5
    ths = np.where(small, 1.0, th)
    a = np.where(small, 0.5 - th**2 / 24.0, (1.0 - np.cos(ths)) / ths**2)
    b = np.where(small, 1.0 / 6.0 - th**2 / 120.0, (ths - np.sin(ths)) / ths**3)
    K = skew(phi)
    return np.eye(3) - a[..., None, None] * K + b[..., None, None] * (K @ K)


def left_jacobian_inv_so3(phi) -> np.ndarray:
    """Inverse left Jacobian of SO(3) ``(..., 3, 3)``: ``Log(Exp(u) Exp(phi)) = phi + J_l^-1(phi) u``
    to first order.

    ``J_l^-1(phi) = I - 1/2 [phi]_x + (1/t^2 - (1 + cos t) / (2 t sin t)) [phi]_x^2`` with
    ``t = |phi|`` (Sola, Deray & Atchuthan 2018, arXiv:1812.01537, eq. (146)); the Taylor
    coefficient ``1/12 + t^2/720`` below ``t = 1e-4``.  The ML refinement's Jacobians
    (:mod:`handeye.refinement.model`, eqs. (3)-(4)) are built on it; checked against finite
    differences with the others in ``tests/test_jacobians.py``.
    """
    phi = np.asarray(phi, dtype=float)
    th2 = np.sum(phi**2, -1)
    th = np.sqrt(th2)
    small = th < 1e-4
    ths = np.where(small, 1.0, th)
    coef = np.where(small, 1.0 / 12.0 + th2 / 720.0,
                    (1.0 / ths**2) - (1.0 + np.cos(ths)) / (2.0 * ths * np.sin(ths)))
    K = skew(phi)
    return np.eye(3) - 0.5 * K + coef[..., None, None] * (K @ K)


def rotation_angle(R) -> np.ndarray:
    """Rotation angle in radians, in ``[0, pi]``, of rotations ``(..., 3, 3)``.

    Computed from the quaternion (``2 atan2(|v|, w)``), which is accurate near 0 and pi where
    ``arccos((trace - 1) / 2)`` loses half the digits.
    """
    q = quat_from_matrix(R)
    return 2.0 * np.arctan2(np.linalg.norm(q[..., :3], axis=-1), q[..., 3])


def rotation_error_deg(R_est, R_true) -> np.ndarray:
    """Angle of ``R_est @ R_true.T`` in degrees (the project's rotation error metric)."""
    R_est, R_true = np.asarray(R_est, dtype=float), np.asarray(R_true, dtype=float)
    return np.degrees(rotation_angle(R_est @ np.swapaxes(R_true, -1, -2)))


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
    R = Rotation.random(n, random_state=rng).as_matrix()
    return make(R, rng.normal(scale=translation_scale, size=(n, 3)))

