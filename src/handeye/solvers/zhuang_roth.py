"""Zhuang & Roth 1991: quaternion closed form of the rotation of X in ``A X = X B``.

H. Zhuang and Z. S. Roth, "Comments on 'Calibration of wrist-mounted robotic sensors by solving
homogeneous transform equations of the form AX = XB'", IEEE Trans. Robotics and Automation
7(6), 1991.  The translation follows Shiu & Ahmad 1989 (see :mod:`.translation`).
"""

from __future__ import annotations

import numpy as np

from .. import se3
from ..errors import ArrayError, DegenerateMotionError, OptionError, SolverError
from . import register
from ._rotation import consistent_quaternions
from .translation import solve_translation

#: Largest |z| = tan(w/2) the paper's form accepts (X within about 1.1 deg of 180 degrees):
#: beyond it the benchmark (protocol 4) shows errors many times the noise level.
TAN_LIMIT = 100.0


def _rotation_from_z(z: np.ndarray) -> np.ndarray:
    """``R_X`` from ``z = tan(w/2) k_X`` by eqs. (25a), (25b); ``z = 0`` gives the identity."""
    norm = np.linalg.norm(z, axis=-1)
    safe = np.where(norm > 0, norm, 1.0)
    k = np.where((norm > 0)[..., None], z / safe[..., None], [0.0, 0.0, 1.0])  # (25a)
    imax = np.argmax(np.abs(z), axis=-1)[..., None]
    z_max = np.take_along_axis(z, imax, -1)[..., 0]
    k_max = np.take_along_axis(k, imax, -1)[..., 0]
    w = np.where(norm > 0, 2.0 * np.arctan(z_max / np.where(norm > 0, k_max, 1.0)), 0.0)  # (25b)
    return se3.exp_so3(k * w[..., None])


def _tan_form(k_A: np.ndarray, k_B: np.ndarray) -> np.ndarray:
    """Least-squares ``z`` of ``G z = h``, eqs. (19), (20a), (20b), for axes ``(..., M, 3)``."""
    G = se3.skew(k_A + k_B)                      # (..., M, 3, 3), eq. (20a)
    h = k_B - k_A                                # eq. (20b)
    GtG = np.einsum("...mki,...mkj->...ij", G, G)
    Gth = np.einsum("...mki,...mk->...i", G, h)
    eig = np.linalg.eigvalsh(GtG)
    if (eig[..., 0] <= 1e-12 * np.maximum(eig[..., -1], 1e-300)).any():
        raise DegenerateMotionError(
            "Zhuang & Roth 1991, Lemma 2: rank(G) < 3, the motion axes are parallel or "
            "anti-parallel (or fewer than two motions rotate); add a motion whose rotation "
            "axis is not parallel to the others",
            "parallel_axes",
        )
    return np.linalg.solve(GtG, Gth[..., None])[..., 0], eig[..., 0] / eig[..., -1]


def rotation_from_axes(k_A, k_B) -> np.ndarray:
    """R_X from motion axes with their signs as given, exactly as in the paper.

    Eq. (15), ``tan(w/2) (k_A + k_B) x k_X = k_B - k_A``, holds for any non-zero motion angle
    and needs no angles; the axes of two or more motions are stacked into ``G z = h``
    (eqs. (19), (20)), solved by least squares, and ``k_X``, ``w`` follow from eqs. (25a),
    (25b).  Table I of the paper (all four motions half-turns) is solved this way.

    Parameters
    ----------
    k_A, k_B : array_like, shape (M, 3) (or (..., M, 3))
        Rotation axes of the robot and sensor motions; normalized here.

    Returns
    -------
    R_X : ndarray, shape (3, 3)
    """
    k_A = np.asarray(k_A, dtype=float)
    k_B = np.asarray(k_B, dtype=float)
    if k_A.shape != k_B.shape or k_A.shape[-1] != 3 or k_A.ndim < 2:
        raise ArrayError(f"k_A and k_B must both have shape (M, 3); got {k_A.shape} and {k_B.shape}")
    if k_A.shape[-2] < 2:
        raise DegenerateMotionError(
            "Zhuang & Roth 1991, Theorem 1: one motion leaves a one-parameter family of "
            "rotations; give at least two motions with non-parallel axes",
            "too_few_motions",
        )
    for name, k in (("k_A", k_A), ("k_B", k_B)):
        n = np.linalg.norm(k, axis=-1)
        if not np.isfinite(k).all() or (n < 1e-12).any():
            bad = int(np.argmax(~np.isfinite(n) | (n < 1e-12)))
            raise ArrayError(f"{name}[{bad}] is not a finite non-zero axis")
    k_A = k_A / np.linalg.norm(k_A, axis=-1, keepdims=True)
    k_B = k_B / np.linalg.norm(k_B, axis=-1, keepdims=True)
    return _rotation_from_z(_tan_form(k_A, k_B)[0])


def rotation(RA: np.ndarray, RB: np.ndarray, *, form: str = "homogeneous", quats: tuple | None = None) -> np.ndarray:
    """R_X ``(..., 3, 3)`` from motion rotations ``(..., M, 3, 3)``.

    ``form="homogeneous"`` (default) solves eq. (13), ``(b + a) x x = x0 (b - a)``, for the
    unit quaternion ``(x0, x)`` as the eigenvector of the smallest eigenvalue of the stacked
    normal matrix.  Here ``a = sin(theta/2) k_A`` and ``b = sin(theta/2) k_B`` (eq. (14)) are
    the quaternion vector parts, so each motion is weighted by ``sin(theta/2)``: small,
    noise-dominated rotations count little.  Nothing is divided by ``x0 = cos(w/2)``, so X's
    own rotation may be at or near 180 degrees, where ``tan(w/2)`` of eq. (17) is infinite and
    the paper's form loses all accuracy.

    ``form="tan"`` is the paper as printed: unit axes in eq. (15), ``z = tan(w/2) k_X`` from
    eq. (19) by least squares, then eqs. (25a), (25b).

    Signs of the quaternions are made consistent first (see :mod:`._rotation`), so motions at
    and around 180 degrees are as good as any others.
    """
    qa, qb = consistent_quaternions(RA, RB, quats=quats)
    if form == "homogeneous":
        return rotation_from_quaternions(qa, qb)
    if form != "tan":
        raise OptionError(f"form must be 'homogeneous' or 'tan', got {form!r}")
    a, b = qa[..., :3], qb[..., :3]
    sa = np.linalg.norm(a, axis=-1, keepdims=True)
    sb = np.linalg.norm(b, axis=-1, keepdims=True)
    moving = (sa[..., 0] > 1e-12) & (sb[..., 0] > 1e-12)
    k_A = np.where(moving[..., None], a / np.where(sa > 1e-12, sa, 1.0), 0.0)
    k_B = np.where(moving[..., None], b / np.where(sb > 1e-12, sb, 1.0), 0.0)
    try:
        z, cond = _tan_form(k_A, k_B)
    except DegenerateMotionError:
        # Lemma 2 holds (checked by solve_axxb), so rank(G) < 3 means every k_A + k_B is
        # parallel to k_X: X itself is a half-turn and z = tan(w/2) k_X is infinite.
        raise SolverError(
            "zhuang_roth_tan: G of eq. (20a) is rank-deficient although the motion axes are "
            "not parallel: X's own rotation is (near) 180 degrees, where z = tan(w/2) k_X of "
            "eq. (17) is infinite; use method='zhuang_roth' (the singularity-free form)") from None
    # k_A + k_B = (I + R_X) k_B loses its component across k_X as cos(w/2) -> 0, so G's
    # conditioning measures the nearness of w to pi from the axes alone (noise-robust,
    # unlike |z| itself, which noise can pull back below any limit).
    if (np.linalg.norm(z, axis=-1) > TAN_LIMIT).any() or (cond < 1.0 / TAN_LIMIT**2).any():
        raise SolverError(
            f"zhuang_roth_tan: G of eq. (20a) is ill-conditioned (|z| = tan(w/2) over {TAN_LIMIT:g} or "
            f"eigenvalue ratio under {1 / TAN_LIMIT**2:g}): X's rotation is within about "
            f"{180 - np.degrees(2 * np.arctan(TAN_LIMIT)):.2g} deg of 180 degrees (or the motion axes "
            "are nearly parallel), where eq. (17) amplifies noise without bound; use "
            "method='zhuang_roth' (the singularity-free form)")
    return _rotation_from_z(z)


def rotation_from_quaternions(qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    """R_X ``(..., 3, 3)`` from motion quaternions ``(..., M, 4)`` (scalar last) with their signs
    as given: eq. (13), ``(b + a) x x = x0 (b - a)``, solved homogeneously for the unit
    quaternion ``(x0, x)`` (the eigenvector of the smallest eigenvalue of the stacked normal
    matrix).  :func:`rotation` chooses the signs first; the half-turn resolution of
    :func:`handeye.solve_axxb` gives each candidate the signs it implies."""
    a, b = qa[..., :3], qb[..., :3]
    # Rows of eq. (13) acting on q = (x0, x): [-(b - a) | Omega(a + b)] q = 0.
    # Their normal matrix sum_m C_m^T C_m is bilinear in v_m = (a_m, b_m): sum_kl Q_kl K_kl with the
    # 6 x 6 moment Q = sum_m v_m v_m^T (_row_basis), one BLAS product instead of the (M, 3, 4) rows
    v = np.concatenate([a, b], axis=-1)                                    # (..., M, 6)
    Q = np.swapaxes(v, -1, -2) @ v
    N = (Q.reshape(Q.shape[:-2] + (36,)) @ _K.reshape(36, 16)).reshape(Q.shape[:-2] + (4, 4))
    _, V = np.linalg.eigh(N)
    q = V[..., :, 0]                               # (x0, x), scalar first
    return se3.matrix_from_quat(q, scalar_first=True)


def _row_basis() -> np.ndarray:
    """``K[k, l] = C_k^T C_l`` (6, 6, 4, 4), ``C_k`` the rows ``[a - b | Omega(a + b)]`` of eq. (13)
    for the unit vector ``(a, b) = e_k``: ``C(v)^T C(v) = sum_kl v_k v_l K[k, l]``."""
    E = np.eye(6)
    Cb = np.concatenate([(E[:, :3] - E[:, 3:])[:, :, None], se3.skew(E[:, :3] + E[:, 3:])], -1)   # (6, 3, 4)
    return np.einsum("kra,lrb->klab", Cb, Cb)


_K = _row_basis()


def normal_matrix_all_pairs(m) -> np.ndarray:
    """The normal matrix of eq. (13) over every unordered station pair, ``(..., 4, 4)``, in O(N).

    ``sum_{i<j} C_ij^T C_ij = 1/2 sum_kl Q_kl K_kl`` with ``Q`` the ordered-pair moment of the
    motion quaternions' vector parts (:func:`handeye.allpairs.pair_moment`, a contraction of the
    8 x 8 station moment) and ``K_kl`` fixed (docs/allpairs.md, "Rotation").  ``m``: a
    :class:`handeye.motions.Motions` of all pairs, with stations.
    """
    from .. import allpairs

    qs = allpairs.consistent_sensor_quaternions(m.q_robot, m.q_sensor, m.robot[..., :3, :3], m.sensor[..., :3, :3])
    Q = allpairs.pair_moment(allpairs.station_moment(m.q_robot, qs))
    return 0.5 * (Q.reshape(Q.shape[:-2] + (36,)) @ _K.reshape(36, 16)).reshape(Q.shape[:-2] + (4, 4))


def _solve_all_pairs(m) -> np.ndarray:
    """:func:`solve` over all pairs of the stations of ``m``, in O(N) (docs/allpairs.md)."""
    from .. import allpairs

    _, V = np.linalg.eigh(normal_matrix_all_pairs(m))
    R_X = se3.matrix_from_quat(V[..., :, 0], scalar_first=True)
    H, g = allpairs.translation_normal_equations(m.robot, m.sensor, R_X)
    return se3.make(R_X, np.linalg.solve(H, g[..., None])[..., 0])


def _solve(A: np.ndarray, B: np.ndarray, form: str, quats) -> np.ndarray:
    R_X = rotation(A[..., :3, :3], B[..., :3, :3], form=form, quats=quats)
    return se3.make(R_X, solve_translation(A, B, R_X))


@register("zhuang_roth")
def solve(A: np.ndarray, B: np.ndarray, *, quats: tuple | None = None) -> np.ndarray:
    """Zhuang & Roth 1991, eq. (13) solved homogeneously (singularity-free); translation by
    Shiu & Ahmad's stacked least squares.  See :func:`rotation`."""
    return _solve(A, B, "homogeneous", quats)


#: The station form over all pairs (``solve_axxb`` uses it for a ``Motions`` with ``all_pairs``).
solve.all_pairs = _solve_all_pairs


@register("zhuang_roth_tan")
def solve_tan(A: np.ndarray, B: np.ndarray, *, quats: tuple | None = None) -> np.ndarray:
    """Zhuang & Roth 1991 as printed: eqs. (15), (17)-(20), (25a), (25b).  Inaccurate when X's
    rotation nears 180 degrees (``tan(w/2)`` grows without bound); see :func:`rotation`."""
    return _solve(A, B, "tan", quats)
