"""All pairs at the cost of N: sums over the ``N (N - 1) / 2`` motions of every station pair, from
station-level sums (the derivation is in docs/allpairs.md).

The motion of stations ``i, j`` is ``A_ij = P_i^-1 P_j``, ``B_ij = C_i C_j^-1`` (``P`` the
robot-side poses, :func:`handeye.motions.robot_poses`; ``C = cam_T_target``).  Its rotation
quaternions are products of station quaternions, ``a_ij = p_i^* p_j`` and ``b_ij = c_i c_j^*``, so
every sum over pairs of a quantity quadratic in ``(a_ij, b_ij)`` is a contraction of the station
second moment ``M = sum_i e_i e_i^T``, ``e_i = (p_i, c_i)`` (8 x 8): the pair ``i = j`` contributes
nothing (``p^* p`` and ``c c^*`` have zero vector part), so no diagonal correction is needed.
Likewise the translation least squares of Shiu & Ahmad over all ordered pairs is a function of
sums over stations (:func:`translation_normal_equations`).  Everything here is O(N) and exact
(the same numbers as the explicit sums, to rounding; ``tests/test_allpairs.py``).

Signs.  A station quaternion is defined up to sign, and ``a_ij``, ``b_ij`` inherit the signs of
``p_i, p_j, c_i, c_j``.  The motion equations need ``a_ij = x b_ij x^*`` with matching signs,
which holds for every pair at once when the stations' predictions of the target quaternion,
``y_i = p_i x c_i``, all have one sign.  :func:`consistent_sensor_quaternions` chooses the sign of
each ``c_i`` so (docs/allpairs.md, "Signs").
"""

from __future__ import annotations

import numpy as np

from . import se3

#: Stations whose motion to the reference station rotates less than this (both sides) take their
#: sign from it (the angle below which canonical motion quaternions are consistent,
#: :data:`handeye.solvers._rotation.SIGN_SAFE_ANGLE`).
SIGN_SAFE_ANGLE = np.radians(150.0)

#: Up to this many stations a station far from the reference may take its sign in two steps
#: (the Gram matrices of the station quaternions, N x N per problem, are formed).
TWO_STEP_MAX = 200


_hamilton = se3.quat_multiply
_conj = se3.quat_conjugate


def _pair_tensor() -> np.ndarray:
    """``H`` (6, 8, 8): ``(vec(p_i^* p_j), vec(c_i c_j^*))_k = sum_mn H[k, m, n] e_i[m] e_j[n]``."""
    E = np.eye(4)
    H = np.zeros((6, 8, 8))
    for m in range(4):
        for n in range(4):
            H[:3, m, n] = _hamilton(_conj(E[m]), E[n])[:3]
            H[3:, 4 + m, 4 + n] = _hamilton(E[m], _conj(E[n]))[:3]
    return H


_H = _pair_tensor()


def consistent_sensor_quaternions(q_robot: np.ndarray, q_sensor: np.ndarray, R_robot: np.ndarray,
                                  R_sensor: np.ndarray) -> np.ndarray:
    """``q_sensor`` ``(..., N, 4)`` with each sign chosen so that every pair's motion quaternions
    satisfy ``a_ij = x b_ij x^*`` with matching signs (docs/allpairs.md, "Signs").

    With ``k`` the station nearest the principal direction of the robot quaternions: when every
    station's motion to station ``k`` rotates by less than :data:`SIGN_SAFE_ANGLE` (robot and
    sensor side), the canonical signs of those motions (scalar parts ``p_k . p_i`` and
    ``c_k . c_i`` of one sign) decide: ``s_i = sign((p_k . p_i)(c_k . c_i))``.  Otherwise a station
    far from ``k`` takes its sign in the same way from the station near ``k`` whose motion to it
    rotates least, if that is below the angle (up to :data:`TWO_STEP_MAX` stations); otherwise
    (per problem of a batch) the signs come from a sign-free first estimate of ``R_X`` (the all-pairs Kronecker solution,
    Andreff et al. 2001, eq. (10), from station sums): ``s_i = sign(y_i . z)``, ``y_i = p_i x
    c_i``, ``z`` the principal direction of the ``y_i``.
    """
    # reference station: the one nearest the principal direction of the robot quaternions (their
    # sign-free mean), so that its motions to the others rotate least
    single = q_robot.ndim == 2          # one problem: plain indexing instead of take_along_axis
    _, V = np.linalg.eigh(np.swapaxes(q_robot, -1, -2) @ q_robot)
    k = np.argmax(np.abs(q_robot @ V[..., :, -1:]), axis=-2)[..., None]               # (..., 1, 1)
    if single:
        ref_p, ref_c = q_robot[k[0]], q_sensor[k[0]]
    else:
        ref_p = np.take_along_axis(q_robot, k, axis=-2)
        ref_c = np.take_along_axis(q_sensor, k, axis=-2)
    dp = np.sum(ref_p * q_robot, -1)
    dc = np.sum(ref_c * q_sensor, -1)
    c = np.cos(SIGN_SAFE_ANGLE / 2.0)
    sign = np.where(dp * dc < 0, -1.0, 1.0)
    near = (np.abs(dp) >= c) & (np.abs(dc) >= c)
    if not near.all() and q_robot.shape[-2] <= TWO_STEP_MAX:
        # a station far from the reference takes its sign from the near station it is nearest
        Gp = q_robot @ np.swapaxes(q_robot, -1, -2)
        Gc = q_sensor @ np.swapaxes(q_sensor, -1, -2)
        score = np.where(near[..., :, None], np.minimum(np.abs(Gp), np.abs(Gc)), -1.0)      # [j near, i]
        j = np.argmax(score, axis=-2)[..., None, :]                                          # (..., 1, N)
        if single:
            jj, ii = j[0], np.arange(len(sign))
            hop = score[jj, ii] >= c
            via = sign[jj] * np.where(Gp[jj, ii] * Gc[jj, ii] < 0, -1.0, 1.0)
        else:
            hop = np.take_along_axis(score, j, -2)[..., 0, :] >= c
            via = np.take_along_axis(sign, j[..., 0, :], -1) * np.where(
                np.take_along_axis(Gp, j, -2)[..., 0, :] * np.take_along_axis(Gc, j, -2)[..., 0, :] < 0, -1.0, 1.0)
        sign = np.where(near, sign, via)
        near = near | hop
    out = q_sensor * sign[..., None]
    far = ~near.all(-1)                                                                    # (...)
    if far.any():
        out = np.array(out)
        qp, qc = q_robot[far], q_sensor[far]
        x = se3.quat_from_matrix(sign_free_rotation(R_robot[far], R_sensor[far]))
        y = _hamilton(_hamilton(qp, x[..., None, :]), qc)
        _, V = np.linalg.eigh(np.swapaxes(y, -1, -2) @ y)
        z = V[..., :, -1]
        out[far] = qc * np.where(np.sum(y * z[..., None, :], -1) < 0, -1.0, 1.0)[..., None]
    return out


def sign_free_rotation(R_robot: np.ndarray, R_sensor: np.ndarray) -> np.ndarray:
    """Least-squares ``R_X`` of ``R_A R_X = R_X R_B`` over all pairs, from the rotations alone.

    Over all ordered pairs ``sum_{i != j} R_Aij (x) R_Bij = U U^T - N I`` with
    ``U = sum_i R_Pi^T (x) R_Ci``, so ``vec(R_X)`` (row-major) is the top left singular vector of
    ``U`` (:func:`handeye.solvers._rotation.sign_free_rotation` on the explicit motions), then
    projected onto SO(3).
    """
    U = np.einsum("...nba,...ncd->...acbd", R_robot, R_sensor).reshape(R_robot.shape[:-3] + (9, 9))
    _, V = np.linalg.eigh(U @ np.swapaxes(U, -1, -2))
    M = V[..., :, -1].reshape(R_robot.shape[:-3] + (3, 3))
    M = M * np.where(np.linalg.det(M) < 0, -1.0, 1.0)[..., None, None]
    return se3.nearest_rotation(M)


def station_moment(q_robot: np.ndarray, q_sensor: np.ndarray) -> np.ndarray:
    """``M = sum_i e_i e_i^T`` ``(..., 8, 8)``, ``e_i = (p_i, c_i)`` (sensor signs made consistent)."""
    e = np.concatenate([q_robot, q_sensor], -1)
    return np.swapaxes(e, -1, -2) @ e


def pair_moment(M: np.ndarray) -> np.ndarray:
    """``sum_{i != j} v_ij v_ij^T`` ``(..., 6, 6)`` over ordered pairs, ``v_ij = (vec(a_ij), vec(b_ij))``:
    ``sum_mnrs H[k, m, n] H[l, r, s] M[m, r] M[n, s]`` (the pairs ``i = j`` contribute zero)."""
    HM = np.swapaxes(M, -1, -2)[..., None, :, :] @ _H        # (..., 6, 8, 8): [k, r, n] = sum_m M[m, r] H[k, m, n]
    HMM = HM @ M[..., None, :, :]                            # [k, r, s]
    return HMM.reshape(HMM.shape[:-2] + (64,)) @ _H.reshape(6, 64).T


def motion_translation_sums(P: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``sum_{i<j} |t_Aij|^2`` and ``sum_{i<j} |t_Bij|^2`` ``(...)``: ``N sum_i |d_i - mean d|^2`` with
    ``d_i = t_Pi`` (``t_Aij = R_Pi^T (t_Pj - t_Pi)``) and ``d_i = R_Ci^T t_Ci``
    (``t_Bij = R_Ci (d_i - d_j)``)."""
    n = P.shape[-3]
    out = []
    for d in (P[..., :3, 3], np.einsum("...nji,...nj->...ni", C[..., :3, :3], C[..., :3, 3])):
        dc = d - d.mean(-2, keepdims=True)
        out.append(n * np.sum(dc * dc, axis=(-1, -2)))
    return out[0], out[1]


def rotation_scatter(P: np.ndarray) -> np.ndarray:
    """``sum_{i<j} (R_Aij - I)^T (R_Aij - I) = N sum_i (R_Pi - Rbar)^T (R_Pi - Rbar)`` ``(..., 3, 3)``."""
    n = P.shape[-3]
    R = P[..., :3, :3]
    Rc = R - R.mean(-3, keepdims=True)
    return n * np.einsum("...nki,...nkj->...ij", Rc, Rc)


def translation_normal_equations(P: np.ndarray, C: np.ndarray, R_X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Normal equations ``H t_X = g`` of Shiu & Ahmad's translation rows over all ordered pairs.

    The rows ``(R_Aij - I) t_X = R_X t_Bij - t_Aij`` of every ordered pair ``i != j`` (both
    directions of each unordered pair: :func:`handeye.solvers.translation.solve_translation`)
    give, with ``R_i, t_i`` the robot-side station poses, ``Q_i, u_i`` the sensor poses,
    ``Rbar, tbar`` the means and ``S`` for a sum over stations (docs/allpairs.md, "Translation"):

        ``H = 2 N sum_i (R_i - Rbar)^T (R_i - Rbar)``
        ``g = S[R]^T S[R_i R_X u_i] - sum_j R_j^T S[R_i R_X Q_i] Q_j^T u_j - N R_X S[u]
        + R_X S[Q] S[Q^T u] - 2 N sum_i (R_i - Rbar)^T (t_i - tbar)``.

    Returns ``H`` ``(..., 3, 3)`` and ``g`` ``(..., 3)``.
    """
    n = P.shape[-3]
    batch = P.shape[:-3]
    R, t = P[..., :3, :3], P[..., :3, 3:]
    Q, u = C[..., :3, :3], C[..., :3, 3:]

    def rows(M):            # (..., N, 3, k) -> (..., 3N, k): station blocks stacked as rows
        return M.reshape(batch + (3 * n, M.shape[-1]))

    def cols(M):            # (..., N, 3, 3) -> (..., 3, 3N): [M_1 | M_2 | ...]
        return np.swapaxes(M, -3, -2).reshape(batch + (3, 3 * n))

    # sums over stations of products as one matrix product per problem:
    # sum_n R_n^T V_n = rows(R)^T rows(V),  sum_n R_n V_n = cols(R) rows(V)
    w = R_X[..., None, :, :] @ u                                        # R_X u_i          (..., N, 3, 1)
    v = np.swapaxes(Q, -1, -2) @ u                                      # Q_i^T u_i
    Rr, Rcl = rows(R), cols(R)
    SR = R.sum(-3)
    SM = Rcl @ rows(R_X[..., None, :, :] @ Q)                            # sum R_i R_X Q_i
    Rc = rows(R - SR[..., None, :, :] / n)
    tc = rows(t - t.mean(-3, keepdims=True))
    Rct = np.swapaxes(Rc, -1, -2)
    H = 2.0 * n * (Rct @ Rc)
    g = (np.swapaxes(SR, -1, -2) @ (Rcl @ rows(w))
         - np.swapaxes(Rr, -1, -2) @ rows(SM[..., None, :, :] @ v)
         - n * w.sum(-3)
         + R_X @ (Q.sum(-3) @ v.sum(-3))
         - 2.0 * n * (Rct @ tc))
    return H, g[..., 0]
