"""Rotations: quaternions (scalar-last unless ``scalar_first=True``), SO(3) exp/log and Jacobians,
nearest rotation, roll-pitch-yaw, rotation angles and errors.

Part of :mod:`handeye.se3`, the one place that converts rotations; import it from there
(``handeye.se3`` re-exports every name).
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import PoseError

__all__ = [
    "QUAT_NORM_TOL",
    "quat_from_matrix",
    "rpy_from_matrix",
    "matrix_from_rpy",
    "matrix_from_euler",
    "random_rotation",
    "quat_multiply",
    "quat_conjugate",
    "quat_angle",
    "rotvec_from_quat",
    "matrix_from_quat",
    "check_quat",
    "norm_quat",
    "quat_left",
    "quat_right",
    "nearest_rotation",
    "cross",
    "skew",
    "exp_so3",
    "log_so3",
    "right_jacobian_so3",
    "left_jacobian_inv_so3",
    "rotation_angle",
    "rotation_error_deg",
]

#: Tolerance on the norm of a quaternion read from a file or the command line (files store a
#: limited number of digits; the quaternion is normalized after this check).
QUAT_NORM_TOL = 1e-3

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


def rpy_from_matrix(R) -> np.ndarray:
    """Roll, pitch, yaw (rad), ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (fixed axes: ROS REP 103, URDF), of
    ``(..., 3, 3)``; at gimbal lock (scipy warns, silenced) the angles still reproduce R."""
    R = np.asarray(R, dtype=float)
    with warnings.catch_warnings():          # (catch_warnings(action=) is Python 3.11+)
        warnings.simplefilter("ignore")
        return Rotation.from_matrix(R.reshape(-1, 3, 3)).as_euler("xyz").reshape(R.shape[:-2] + (3,))


def matrix_from_rpy(rpy) -> np.ndarray:
    """Inverse of :func:`rpy_from_matrix`: rotations ``(..., 3, 3)``."""
    return matrix_from_euler("xyz", rpy)


def matrix_from_euler(seq: str, angles, *, degrees: bool = False) -> np.ndarray:
    """Rotations ``(..., 3, 3)`` of Euler angles ``(..., 3)`` in scipy's ``seq`` (lower case:
    fixed axes, upper case: moving axes; ``"xyz"`` is roll-pitch-yaw)."""
    a = np.asarray(angles, dtype=float)
    return Rotation.from_euler(seq, a.reshape(-1, 3), degrees=degrees).as_matrix().reshape(a.shape[:-1] + (3, 3))


def random_rotation(rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    """Uniformly distributed rotations: one ``(3, 3)`` or ``n`` of them ``(n, 3, 3)``."""
    return Rotation.random(n, random_state=rng).as_matrix()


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
