"""The numba kernels of :mod:`handeye.refinement._kernels` (imported only from there, lazily).

Each function is the station-by-station form of one numpy function of the refinement, with the
same formula (named in its docstring); the tests run both on the same data and require agreement
to rounding (``tests/test_refine_kernels.py``).  Sums over stations are accumulated in one pass,
so no per-station array of more than ``6 x 12`` numbers per station is formed beyond the inputs.
``fastmath`` allows reassociation and contraction only (no assumption about NaN or infinity).
"""

from __future__ import annotations

import math

import numpy as np
import numba

_FM = {"nsz", "arcp", "contract", "reassoc"}
_JIT = dict(cache=True, nogil=True, fastmath=_FM, error_model="numpy")


@numba.njit(**_JIT)
def _log_quat(M, out):
    """``Log`` of one rotation through its quaternion (:func:`handeye.refinement.model._log_so3`,
    Shepperd's choice of :func:`handeye.se3.quat_from_matrix`)."""
    r00, r01, r02 = M[0, 0], M[0, 1], M[0, 2]
    r10, r11, r12 = M[1, 0], M[1, 1], M[1, 2]
    r20, r21, r22 = M[2, 0], M[2, 1], M[2, 2]
    k0 = 1.0 + r00 - r11 - r22
    k1 = 1.0 - r00 + r11 - r22
    k2 = 1.0 - r00 - r11 + r22
    k3 = 1.0 + r00 + r11 + r22
    k4, k5, k6 = r01 + r10, r02 + r20, r12 + r21
    k7, k8, k9 = r21 - r12, r02 - r20, r10 - r01
    # first largest of k0..k3 (numpy.argmax)
    j = 0
    best = k0
    if k1 > best:
        j, best = 1, k1
    if k2 > best:
        j, best = 2, k2
    if k3 > best:
        j = 3
    if j == 0:
        x, y, z, w = k0, k4, k5, k7
    elif j == 1:
        x, y, z, w = k4, k1, k6, k8
    elif j == 2:
        x, y, z, w = k5, k6, k2, k9
    else:
        x, y, z, w = k7, k8, k9, k3
    f = (-1.0 if w < 0 else 1.0) / math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x * f, y * f, z * f, w * f
    nv = math.sqrt(x * x + y * y + z * z)
    c = 2.0 / w if nv == 0.0 else 2.0 * math.atan2(nv, w) / nv
    out[0], out[1], out[2] = x * c, y * c, z * c


@numba.njit(**_JIT)
def _residual(P, C, X, Z, s, i, q, tZi, RPX, RCZ, M, phi):
    """Residual (2) of station ``i`` of :mod:`handeye.refinement.model` (``q``, ``t_Zi``, ``R_P R_X``
    and ``phi`` written into the scratch arrays)."""
    RX, tX, RZ = X[:3, :3], X[:3, 3], Z[:3, :3]
    for a in range(3):
        q[a] = tX[a]
        for b in range(3):
            q[a] += s * RX[a, b] * C[i, b, 3]
    for a in range(3):
        tZi[a] = P[i, a, 3]
        for b in range(3):
            tZi[a] += P[i, a, b] * q[b]
            acc = 0.0
            acc2 = 0.0
            for c in range(3):
                acc += P[i, a, c] * RX[c, b]
                acc2 += C[i, a, c] * RZ[b, c]
            RPX[a, b] = acc
            RCZ[a, b] = acc2
    for a in range(3):
        for b in range(3):
            acc = 0.0
            for c in range(3):
                acc += RPX[a, c] * RCZ[c, b]
            M[a, b] = acc
    _log_quat(M, phi)


@numba.njit(**_JIT)
def residuals(P, C, X, Z, s):
    """Residuals (2) of :mod:`handeye.refinement.model` (:func:`~handeye.refinement.model._residual_vectors`)."""
    n = P.shape[0]
    r = np.empty((n, 6))
    q, tZi, phi = np.empty(3), np.empty(3), np.empty(3)
    RPX, RCZ, M = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    for i in range(n):
        _residual(P, C, X, Z, s, i, q, tZi, RPX, RCZ, M, phi)
        for a in range(3):
            r[i, a] = phi[a]
            r[i, 3 + a] = tZi[a] - Z[a, 3]
    return r


@numba.njit(**_JIT)
def model(P, C, X, Z, s, eye_in_hand, J, Jn, r):
    """Residuals (2) and Jacobians (3), (4) of :mod:`handeye.refinement.model`
    (:func:`~handeye.refinement.model._jacobians` with ``stacked=True``), written into ``J``
    ``(N, 6, p)``, ``Jn`` ``(N, 6, 12)`` and ``r`` ``(N, 6)`` (every entry)."""
    n, p = J.shape[0], J.shape[2]
    tX, tZ = X[:3, 3], Z[:3, 3]
    q, tZi, phi = np.empty(3), np.empty(3), np.empty(3)
    RPX, RCZ, M = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    Jli = np.empty((3, 3))
    JliRP = np.empty((3, 3))
    for i in range(n):
        for a in range(6):
            for b in range(p):
                J[i, a, b] = 0.0
            for b in range(12):
                Jn[i, a, b] = 0.0
        _residual(P, C, X, Z, s, i, q, tZi, RPX, RCZ, M, phi)
        # inverse left Jacobian (handeye.se3.left_jacobian_inv_so3)
        th2 = phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2]
        th = math.sqrt(th2)
        if th < 1e-4:
            coef = 1.0 / 12.0 + th2 / 720.0
        else:
            coef = 1.0 / th2 - (1.0 + math.cos(th)) / (2.0 * th * math.sin(th))
        x, y, z = phi[0], phi[1], phi[2]
        # I - [phi]x / 2 + coef [phi]x^2, with [phi]x^2 = phi phi^T - th2 I
        Jli[0, 0] = 1.0 + coef * (x * x - th2)
        Jli[1, 1] = 1.0 + coef * (y * y - th2)
        Jli[2, 2] = 1.0 + coef * (z * z - th2)
        Jli[0, 1] = 0.5 * z + coef * x * y
        Jli[1, 0] = -0.5 * z + coef * x * y
        Jli[0, 2] = -0.5 * y + coef * x * z
        Jli[2, 0] = 0.5 * y + coef * x * z
        Jli[1, 2] = 0.5 * x + coef * y * z
        Jli[2, 1] = -0.5 * x + coef * y * z
        for a in range(3):
            r[i, a] = phi[a]
            r[i, 3 + a] = tZi[a] - tZ[a]
            for b in range(3):
                acc = 0.0
                acc2 = 0.0
                for c in range(3):
                    acc += Jli[a, c] * P[i, c, b]
                    acc2 += Jli[a, c] * RPX[c, b]
                JliRP[a, b] = acc
                J[i, a, b] = acc                            # d phi / d theta_X
                J[i, 3 + a, 3 + b] = P[i, a, b]            # d t / d t_X
                J[i, a, 6 + b] = -Jli[b, a]                 # d phi / d theta_Z
                Jn[i, a, 6 + b] = acc2                      # sensor rotation
                Jn[i, 3 + a, 9 + b] = s * RPX[a, b]         # sensor translation
            J[i, 3 + a, 9 + a] = -1.0                       # d t / d t_Z
        # -R_P [u]x, u = q - t_X; row a of R_P [u]x is (p_a1 u_z - p_a2 u_y, p_a2 u_x - p_a0 u_z,
        # p_a0 u_y - p_a1 u_x) with p_a the row a of R_P
        ux, uy, uz = q[0] - tX[0], q[1] - tX[1], q[2] - tX[2]
        for a in range(3):
            pa0, pa1, pa2 = P[i, a, 0], P[i, a, 1], P[i, a, 2]
            J[i, 3 + a, 0] = -(pa1 * uz - pa2 * uy)
            J[i, 3 + a, 1] = -(pa2 * ux - pa0 * uz)
            J[i, 3 + a, 2] = -(pa0 * uy - pa1 * ux)
        if p == 13:
            for a in range(3):
                acc = 0.0
                for b in range(3):
                    acc += RPX[a, b] * C[i, b, 3]
                J[i, 3 + a, 12] = acc
        if eye_in_hand:
            qx, qy, qz = q[0], q[1], q[2]
            for a in range(3):
                pa0, pa1, pa2 = P[i, a, 0], P[i, a, 1], P[i, a, 2]
                for b in range(3):
                    Jn[i, a, b] = JliRP[a, b]
                Jn[i, 3 + a, 0] = -(pa1 * qz - pa2 * qy)
                Jn[i, 3 + a, 1] = -(pa2 * qx - pa0 * qz)
                Jn[i, 3 + a, 2] = -(pa0 * qy - pa1 * qx)
                Jn[i, 3 + a, 3 + a] = 1.0
        else:
            for a in range(3):
                for b in range(3):
                    Jn[i, a, b] = -Jli[a, b]
                    Jn[i, 3 + a, 3 + b] = -P[i, a, b]
            tx, ty, tz = tZi[0], tZi[1], tZi[2]
            Jn[i, 3, 1], Jn[i, 3, 2] = -tz, ty
            Jn[i, 4, 0], Jn[i, 4, 2] = tz, -tx
            Jn[i, 5, 0], Jn[i, 5, 1] = -ty, tx


@numba.njit(**_JIT)
def component_covariance(v, Jall):
    """``Sigma_i = J_all diag(v) J_all^T`` (:func:`handeye.refinement.variance.component_covariance`)."""
    n = Jall.shape[0]
    S = np.empty((n, 6, 6))
    for i in range(n):
        for a in range(6):
            for b in range(a + 1):
                acc = 0.0
                for c in range(12):
                    acc += Jall[i, a, c] * v[c] * Jall[i, b, c]
                S[i, a, b] = acc
                S[i, b, a] = acc
    return S


@numba.njit(**_JIT)
def _factor_station(S, i, Pinv, L, Li, d):
    """:func:`handeye.refinement.variance._factor` of ``S`` (6, 6) into ``Pinv[i]``: returns
    ``(log det S, smallest squared scaled pivot)``, the pivot -1 when not positive definite."""
    for a in range(6):
        d[a] = math.sqrt(max(S[a, a], 1e-300))
    pmin = np.inf
    for a in range(6):
        for b in range(a + 1):
            acc = S[a, b] / (d[a] * d[b])
            for c in range(b):
                acc -= L[a, c] * L[b, c]
            if a == b:
                if not acc > 0.0:
                    return 0.0, -1.0
                L[a, a] = math.sqrt(acc)
                pmin = min(pmin, acc)
            else:
                L[a, b] = acc / L[b, b]
    logdet = 0.0
    for a in range(6):
        logdet += 2.0 * math.log(L[a, a] * d[a])
    # inverse of the lower triangular factor
    for a in range(6):
        Li[a, a] = 1.0 / L[a, a]
        for b in range(a):
            acc = 0.0
            for c in range(b, a):
                acc -= L[a, c] * Li[c, b]
            Li[a, b] = acc / L[a, a]
    for a in range(6):
        for b in range(a + 1):
            acc = 0.0
            for c in range(a, 6):
                acc += Li[c, a] * Li[c, b]
            acc /= d[a] * d[b]
            Pinv[i, a, b] = acc
            Pinv[i, b, a] = acc
    return logdet, pmin


@numba.njit(**_JIT)
def factor(S):
    """:func:`handeye.refinement.variance._factor`: ``Sigma^-1``, ``log det Sigma`` and the stations
    with scaled pivots under 1e-14, by the Cholesky factor of the diagonally scaled ``Sigma``;
    ``ok`` False when one is not positive definite."""
    n = S.shape[0]
    Pinv = np.empty((n, 6, 6))
    bad = np.zeros(n, dtype=np.bool_)
    L, Li, d = np.zeros((6, 6)), np.zeros((6, 6)), np.empty(6)
    logdet = 0.0
    for i in range(n):
        ld, pmin = _factor_station(S[i], i, Pinv, L, Li, d)
        if pmin < 0.0:
            return Pinv, 0.0, bad, False
        logdet += ld
        bad[i] = pmin <= 1e-14
    return Pinv, logdet, bad, True


@numba.njit(**_JIT)
def factor_components(v, Jall):
    """:func:`handeye.refinement.variance._factor_components`: :func:`factor` of
    ``Sigma_i = J_all diag(v) J_all^T`` (:func:`component_covariance`), station by station,
    without the ``(N, 6, 6)`` array of the covariances."""
    n = Jall.shape[0]
    Pinv = np.empty((n, 6, 6))
    bad = np.zeros(n, dtype=np.bool_)
    L, Li, d = np.zeros((6, 6)), np.zeros((6, 6)), np.empty(6)
    S = np.empty((6, 6))
    Jv = np.empty((6, 12))
    logdet = 0.0
    for i in range(n):
        for a in range(6):
            for c in range(12):
                Jv[a, c] = Jall[i, a, c] * v[c]
        for a in range(6):
            for b in range(a + 1):
                acc = 0.0
                for c in range(12):
                    acc += Jv[a, c] * Jall[i, b, c]
                S[a, b] = acc
                S[b, a] = acc
        ld, pmin = _factor_station(S, i, Pinv, L, Li, d)
        if pmin < 0.0:
            return Pinv, 0.0, bad, False
        logdet += ld
        bad[i] = pmin <= 1e-14
    return Pinv, logdet, bad, True


@numba.njit(**_JIT)
def weighted_sums(Pinv, J, r, w):
    """:func:`handeye.refinement.variance._weighted_sums`: ``H``, ``b`` and ``d2``."""
    n, p = J.shape[0], J.shape[2]
    H = np.zeros((p, p))
    b = np.zeros(p)
    d2 = np.empty(n)
    WJ = np.empty((6, p))
    Wr = np.empty(6)
    for i in range(n):
        wi = w[i]
        for a in range(6):
            acc = 0.0
            for c in range(6):
                acc += Pinv[i, a, c] * r[i, c]
            Wr[a] = acc
            for k in range(p):
                acc = 0.0
                for c in range(6):
                    acc += Pinv[i, a, c] * J[i, c, k]
                WJ[a, k] = wi * acc
        acc = 0.0
        for a in range(6):
            acc += r[i, a] * Wr[a]
        d2[i] = acc
        for k in range(p):
            acc = 0.0
            for a in range(6):
                acc += WJ[a, k] * r[i, a]
            b[k] += acc
            for m in range(k + 1):
                acc = 0.0
                for a in range(6):
                    acc += J[i, a, k] * WJ[a, m]
                H[k, m] += acc
    for k in range(p):
        for m in range(k):
            H[m, k] = H[k, m]
    return H, b, d2


@numba.njit(**_JIT)
def _station_blocks(Jall, J, P, w, i, WJa, U, Y):
    """``U_i = J_all^T W_i J_all`` and ``Y_i = J_all^T W_i J`` of one station (``W_i`` weighted)."""
    p = J.shape[2]
    wi = w[i]
    for a in range(6):
        for c in range(12):
            acc = 0.0
            for e in range(6):
                acc += P[i, a, e] * Jall[i, e, c]
            WJa[a, c] = wi * acc
    for c in range(12):
        for d in range(c + 1):
            acc = 0.0
            for a in range(6):
                acc += Jall[i, a, c] * WJa[a, d]
            U[c, d] = acc
            U[d, c] = acc
        for k in range(p):
            acc = 0.0
            for a in range(6):
                acc += WJa[a, c] * J[i, a, k]
            Y[c, k] = acc


@numba.njit(**_JIT)
def column_sums(Jall, J, P, w, R, r, hb, with_r, with_hb):
    """:func:`handeye.refinement.variance._column_sums` (``UU``, ``UQ``, ``Zc``, ``gw``, ``gy``,
    ``UY``, ``yY``), one pass over the stations; ``R`` is the lower Cholesky factor of ``H^-1``
    (``Q_i = (Y_i R)(Y_i R)^T``, half the products of ``Y_i H^-1 Y_i^T``)."""
    n, p = J.shape[0], J.shape[2]
    UU = np.zeros((12, 12))
    UQ = np.zeros((12, 12))
    Zc = np.zeros((12, p, p))
    gw = np.zeros(12)
    gy = np.zeros(12)
    UY = np.zeros((12, 12))
    yY = np.zeros((12, p))
    WJa = np.empty((6, 12))
    U = np.empty((12, 12))
    Y = np.empty((12, p))
    YH = np.empty((12, p))
    Wr = np.empty(6)
    yw = np.empty(12)
    y = np.empty(12)
    for i in range(n):
        _station_blocks(Jall, J, P, w, i, WJa, U, Y)
        for c in range(12):
            for k in range(p):
                acc = 0.0
                for m in range(k, p):
                    acc += Y[c, m] * R[m, k]
                YH[c, k] = acc
        for c in range(12):
            for d in range(c + 1):
                acc = 0.0
                for k in range(p):
                    acc += YH[c, k] * YH[d, k]
                u = U[c, d]
                UU[c, d] += u * u
                UQ[c, d] += u * acc
            for k in range(p):
                yck = Y[c, k]
                for m in range(k + 1):
                    Zc[c, k, m] += yck * Y[c, m]
        if with_r:
            for c in range(12):
                acc = 0.0
                for a in range(6):
                    acc += WJa[a, c] * r[i, a]
                yw[c] = acc
                gw[c] += acc * acc
            if with_hb:
                for c in range(12):
                    acc = yw[c]
                    for k in range(p):
                        acc -= Y[c, k] * hb[k]
                    y[c] = acc
                    gy[c] += acc * acc
                    for k in range(p):
                        yY[c, k] += acc * Y[c, k]
                for c in range(12):
                    for d in range(c + 1):
                        UY[c, d] += U[c, d] * y[c] * y[d]
    for c in range(12):
        for d in range(c):
            UU[d, c] = UU[c, d]
            UQ[d, c] = UQ[c, d]
            UY[d, c] = UY[c, d]
        for k in range(p):
            for m in range(k):
                Zc[c, m, k] = Zc[c, k, m]
    return UU, UQ, Zc, gw, gy, UY, yY


@numba.njit(**_JIT)
def kr_sum(Jall, J, P, w, Om):
    """:func:`handeye.refinement.variance.kenward_roger_sum`: ``sum_i Y_i^T (U_i o Omega) Y_i``."""
    n, p = J.shape[0], J.shape[2]
    out = np.zeros((p, p))
    WJa = np.empty((6, 12))
    U = np.empty((12, 12))
    Y = np.empty((12, p))
    T = np.empty((12, p))
    for i in range(n):
        _station_blocks(Jall, J, P, w, i, WJa, U, Y)
        for c in range(12):
            for k in range(p):
                acc = 0.0
                for d in range(12):
                    acc += U[c, d] * Om[c, d] * Y[d, k]
                T[c, k] = acc
        for k in range(p):
            for m in range(k + 1):
                acc = 0.0
                for c in range(12):
                    acc += Y[c, k] * T[c, m]
                out[k, m] += acc
    for k in range(p):
        for m in range(k):
            out[m, k] = out[k, m]
    return out
