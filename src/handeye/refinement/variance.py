"""Variance components: REML scoring, Kenward-Roger and Satterthwaite."""

from __future__ import annotations

import numpy as np

from .. import noise as _noise
from ..errors import HandEyeError
from . import _kernels


#: Smallest variance (rad^2 or m^2) a component may take, so exact data keep finite weights.
VARIANCE_FLOOR = 1e-24


#: Smallest variance relative to the initial residual variance of its kind (rotation, translation).
RELATIVE_FLOOR = 1e-8


#: With fewer residual degrees of freedom per variance component than this, "auto" falls back to
#: a two-component isotropic model.
MIN_DOF_PER_COMPONENT = 4


#: Variance components of the estimated models, ``(pose, indices into its 6-vector)``, and their
#: names and descriptions: the one table of :mod:`handeye.noise` (``COMPONENTS``), which also
#: states the frame each component applies in.
_COMPONENTS = {kind: [(pose, idx) for _, pose, idx in comps] for kind, comps in _noise.COMPONENTS.items()}
_COMPONENT_NAMES = {kind: [name for name, _, _ in comps] for kind, comps in _noise.COMPONENTS.items()}
MODEL_DESCRIPTIONS = _noise.DESCRIPTIONS



def nnls(A, b):
    """``min |A x - b|, x >= 0`` (Lawson & Hanson), as :func:`scipy.optimize.nnls`, for the variance
    updates.  scipy before 1.15 stops after ``3 n`` iterations (raising RuntimeError on a few
    components with near ties, seen on rendered images at scipy 1.14): the iteration limit is
    raised, and if it is still reached the bounded least squares of
    :func:`scipy.optimize.lsq_linear` answers instead."""
    from scipy.optimize import lsq_linear
    from scipy.optimize import nnls as _scipy_nnls

    A, b = np.asarray(A, float), np.asarray(b, float)
    try:
        return _scipy_nnls(A, b, maxiter=100 * max(A.shape[1], 1))
    except RuntimeError:
        res = lsq_linear(A, b, bounds=(0.0, np.inf), method="bvls")
        return res.x, float(np.linalg.norm(A @ res.x - b))

def _component_matrices(kind: str, Jg: np.ndarray, Js: np.ndarray) -> np.ndarray:
    """``M_ik`` ``(K, N, 6, 6)``: residual covariance per unit variance of component k."""
    out = []
    for pose, idx in _COMPONENTS[kind]:
        Jc = (Jg if pose == "robot" else Js)[:, :, list(idx)]
        out.append(Jc @ np.swapaxes(Jc, -1, -2))
    return np.stack(out)


def _reml_terms(Mk, J, P, w, with_B=False, WJ=None, H=None):
    """The pieces of the REML equations for variance components at the current linearization.

    With ``Sigma_i = sum_k theta_k M_ik`` (block diagonal over stations), ``W_i = Sigma_i^-1``,
    the Gauss-Newton information ``H = sum_i J_i^T W_i J_i`` and the projection
    ``Pi = W - W J H^-1 J^T W`` (all stations stacked), returns

    * ``F_kl = tr(Pi M_k Pi M_l)`` (twice the REML Fisher information, Harville 1977 eq. (6.6);
      Searle, Casella & McCulloch 1992, eq. (6.77)), expanded per station as
      ``tr(W M_k W M_l) - 2 tr(H^-1 B_kl) + tr(H^-1 A_k H^-1 A_l)`` with
      ``A_k = sum_i J_i^T W_i M_ik W_i J_i`` and ``B_kl = sum_i J_i^T W_i M_ik W_i M_il W_i J_i``
      (the stacked 6N x 6N projection is never formed);
    * ``A`` ``(K, p, p)``: ``-dH/dtheta_k`` (for the Satterthwaite degrees of freedom);
    * ``H^-1``;
    * with ``with_B``, ``B`` ``(K, K, p, p)``.

    ``w`` are per-station weights (robust losses), applied as ``W_i -> w_i W_i``; ``WJ`` (the
    weighted ``W_i J_i``) and ``H``, when already computed at these weights, are not recomputed.
    """
    Pw = P * w[:, None, None]
    PM = Pw[None] @ Mk                                           # W_i M_ik            (K, N, 6, 6)
    K = Mk.shape[0]
    F0 = PM.reshape(K, -1) @ np.swapaxes(PM, -1, -2).reshape(K, -1).T
    if WJ is None:
        WJ = Pw @ J                                              # W_i J_i             (N, 6, p)
    p = J.shape[-1]
    WJf = WJ.reshape(-1, p)
    if H is None:
        H = J.reshape(-1, p).T @ WJf
    Hinv = np.linalg.inv(H)
    V = Mk @ WJ[None]                                            # M_ik W_i J_i        (K, N, 6, p)
    Vf = V.reshape(K, -1, p)
    A = WJf.T[None] @ Vf                                         # (K, p, p)
    WV = Pw[None] @ V
    VH = V @ Hinv
    T2 = WV.reshape(K, -1) @ VH.reshape(K, -1).T
    HA = Hinv[None] @ A
    T3 = HA.reshape(K, -1) @ np.swapaxes(HA, -1, -2).reshape(K, -1).T
    F = F0 - T2 - T2.T + T3
    if not with_B:
        return 0.5 * (F + F.T), A, Hinv
    B = np.swapaxes(WV.reshape(K, -1, p), -1, -2)[:, None] @ Vf[None]
    return 0.5 * (F + F.T), A, Hinv, B


def _reml_step(Mk, r, J, P, w, floor, WJ=None, H=None, theta=None, held=None):
    """One Fisher-scoring step of the REML equations for the variance components.

    Solves ``sum_l tr(Pi M_k Pi M_l) theta_l = r^T W M_k W r`` (:func:`_reml_terms`; at the
    Gauss-Newton optimum ``Pi r = W r``) with ``theta >= floor``, by non-negative least squares in
    the metric of the information.  Its fixed point is the restricted (residual) maximum
    likelihood estimate (Patterson & Thompson 1971; Harville 1977, eq. (6.6)): unlike plain ML,
    it counts the degrees of freedom the fitted X, Z (, s) take from each component, which is
    what keeps the error bars honest at 6-10 stations.  ``theta`` and ``held``: the current
    components and those held at their values (:func:`_scoring_solve`).
    """
    F, _, _ = _reml_terms(Mk, J, P, w, WJ=WJ, H=H)
    Pr = (P @ r[:, :, None]) * w[:, None, None]                   # (N, 6, 1)
    g = np.sum((Mk @ Pr[None]) * Pr[None], axis=(1, 2, 3))
    return _scoring_solve(F, g, floor, theta, held)


def _free_components(F, rhs, held):
    """The components a step may move: not ``held``, and with a finite row of ``F``, a finite
    right-hand side and a positive diagonal of ``F``.  ``F`` is a Gram matrix, but it is summed
    from terms that cancel (:func:`_reml_terms`): with weights made extreme by components at
    their floors, its rows for those components are rounding (a negative diagonal, seen on a
    valid 6-station set); those are held at their current values for this step instead of
    being divided by (an overflow to inf and a crash in nnls before)."""
    diag = np.diag(F)
    with np.errstate(invalid="ignore"):
        free = np.isfinite(F).all(1) & np.isfinite(rhs) & (diag > 0)
    if held is not None:
        free &= ~np.asarray(held, bool)
    return free


def _scoring_solve(F, g, floor, theta=None, held=None):
    """``theta' >= floor`` of ``F theta' = g`` by non-negative least squares in the metric of ``F``.

    With ``held`` (a mask, needs ``theta``), those components keep their values in ``theta``
    and the others solve ``F_ff theta'_f = g_f - F_fh theta_h``; components whose rows of ``F``
    are not usable (:func:`_free_components`) are held too (at ``theta``, or at the floor when no
    ``theta`` is given)."""

    K = len(g)
    floor = np.broadcast_to(np.asarray(floor, float), (K,))
    if held is not None and theta is None:
        raise HandEyeError("_scoring_solve: held components need the current components theta")
    base = np.array(floor if theta is None else theta, float)
    free = _free_components(F, g, held)
    if not free.any():
        return base
    hh = ~free
    rhs = g[free] - (F[np.ix_(free, hh)] @ base[hh] if hh.any() else 0.0)
    Ff = F[np.ix_(free, free)]
    d = np.sqrt(np.diag(Ff))
    Fn = Ff / np.outer(d, d)
    # F is a Gram matrix (PSD); components that the data cannot tell apart make it nearly
    # singular, so factor it through its eigenvalues, clipped at 1e-10 of the largest
    lam, V = np.linalg.eigh(0.5 * (Fn + Fn.T))
    lam = np.clip(lam, 1e-10 * max(lam[-1], 1e-300), None)
    U = np.sqrt(lam)[:, None] * V.T                               # Fn = U^T U
    y = (V.T @ (rhs / d)) / np.sqrt(lam)                          # U^T y = rhs / d
    if not (np.isfinite(U).all() and np.isfinite(y).all()):
        return base
    x, _ = nnls(U, y)
    out = base.copy()
    out[free] = np.maximum(x / d, floor[free])
    return out


# --- the same terms from the columns of the noise Jacobians (the refinement's hot path) -------------
#
# Every variance component k is a set S_k of columns of J_all = [J_robot | J_sensor] (N, 6, 12)
# (handeye.noise.COMPONENTS), so M_ik = J_all,i[:, S_k] J_all,i[:, S_k]^T and every trace of
# products of M_k, W and J reduces to sums over stations of blocks of U_i = J_all^T W_i J_all
# (12 x 12) and Y_i = J_all^T W_i J (12 x p): no (K, N, 6, 6) array is formed.

def component_columns(kind: str) -> np.ndarray:
    """``E`` (K, 12): ``E[k, c] = 1`` when column c of ``[J_robot | J_sensor]`` belongs to component k."""
    E = np.zeros((len(_COMPONENTS[kind]), 12))
    for k, (pose, idx) in enumerate(_COMPONENTS[kind]):
        E[k, [i + (0 if pose == "robot" else 6) for i in idx]] = 1.0
    return E


def component_covariance(theta, E, Jall) -> np.ndarray:
    """``Sigma_i = sum_k theta_k M_ik = J_all diag(theta E) J_all^T`` ``(N, 6, 6)`` (the compiled
    kernel on many stations)."""
    if Jall.shape[1:] == (6, 12) and _kernels.use_numba(len(Jall)):
        return _kernels.component_covariance(np.asarray(theta, float) @ E, Jall)
    return (Jall * (theta @ E)) @ np.swapaxes(Jall, -1, -2)


#: Stations per block of the column-form sums (bounds the memory of the per-station 12 x 12 terms).
TERMS_BLOCK = 1 << 14


def _column_sums(Jall, J, P, w, Hinv, r=None, hb=None):
    """Sums over stations of the per-station blocks every column-form REML term is made of:
    ``U_i = J_all^T W_i J_all`` (12 x 12), ``Y_i = J_all^T W_i J`` (12 x p),
    ``Q_i = Y_i H^-1 Y_i^T`` and, with ``r``, ``yw_i = J_all^T W_i r_i`` (12) and, with ``hb``
    (``H^-1 b``), ``y_i = yw_i - Y_i hb = J_all^T (Pi r)_i`` (``W_i`` weighted by ``w_i``).

    Returns ``UU = sum U o U``, ``UQ = sum U o Q``, ``Zc[c] = sum Y[c]^T Y[c]`` (12, p, p) and,
    with ``r``: ``gw = sum yw o yw``; with ``hb`` also ``gy = sum y o y``, ``UY = sum (y y^T) o U``
    and ``yY = sum y Y^T``-rows (``sum_i y_i[c] Y_i[c]``, (12, p)); ``o`` the elementwise product.
    One pass over the stations (in blocks of :data:`TERMS_BLOCK`), or the compiled kernel of
    :mod:`handeye.refinement._kernels` on many stations (the same sums)."""
    if Jall.shape[1:] == (6, 12) and _kernels.use_numba(len(J)):
        return _kernels.column_sums(Jall, J, P, w, Hinv, r, hb)
    p = J.shape[-1]
    n = len(J)
    UU = np.zeros((12, 12))
    UQ = np.zeros((12, 12))
    Zc = np.zeros((12, p, p))
    out = {"UU": UU, "UQ": UQ, "Zc": Zc}
    if r is not None:
        out["gw"] = np.zeros(12)
        if hb is not None:
            out.update(gy=np.zeros(12), UY=np.zeros((12, 12)), yY=np.zeros((12, p)))
    unit = bool(np.all(w == 1.0))
    for s in range(0, n, TERMS_BLOCK):
        b = slice(s, s + TERMS_BLOCK)
        Ja = Jall[b]
        Pb = P[b] if unit else P[b] * w[b, None, None]
        WJall = Pb @ Ja                                           # (n_b, 6, 12)
        JaT = np.swapaxes(Ja, -1, -2)
        U = JaT @ WJall                                           # (n_b, 12, 12), symmetric
        Y = np.swapaxes(WJall, -1, -2) @ J[b]                     # (n_b, 12, p)
        UU += np.sum(U * U, 0)
        Q = (Y @ Hinv) @ np.swapaxes(Y, -1, -2)                   # (n_b, 12, 12), symmetric
        UQ += np.sum(U * Q, 0)
        Yc = Y.transpose(1, 2, 0)                                 # (12, p, n_b)
        Zc += Yc @ Y.transpose(1, 0, 2)                           # sum_n Y[c]^T Y[c]
        if r is not None:
            yw = (np.swapaxes(WJall, -1, -2) @ r[b][:, :, None])[:, :, 0]     # J_all^T W r  (n_b, 12)
            out["gw"] += np.sum(yw * yw, 0)
            if hb is not None:
                y = yw - Y @ hb                                   # J_all^T Pi r
                out["gy"] += np.sum(y * y, 0)
                out["UY"] += np.sum(U * (y[:, :, None] * y[:, None, :]), 0)
                out["yY"] += np.sum(y[:, :, None] * Y, 0)
    return out


def _f_from_sums(E, sums, Hinv):
    """``F`` and ``A`` of :func:`_reml_terms` from :func:`_column_sums`."""
    K = E.shape[0]
    A = np.tensordot(E, sums["Zc"], 1)
    T2 = E @ sums["UQ"] @ E.T
    HA = Hinv[None] @ A
    T3 = HA.reshape(K, -1) @ np.swapaxes(HA, -1, -2).reshape(K, -1).T
    F = E @ sums["UU"] @ E.T - T2 - T2.T + T3
    return 0.5 * (F + F.T), A


def _reml_terms_columns(E, Jall, J, P, w, WJ=None, H=None, Hinv=None):
    """:func:`_reml_terms` (the same quantities, ``F``, ``A`` and ``H^-1``; ``B`` only contracted,
    :func:`kenward_roger_sum`) from the columns of ``J_all`` (:func:`component_columns`): with
    ``U_i = J_all^T W_i J_all``, ``Y_i = J_all^T W_i J`` and ``Q_i = Y_i H^-1 Y_i^T``,
    ``tr(W M_k W M_l) = ||U[S_k, S_l]||^2``, ``A_k = sum_{c in S_k} Y[c]^T Y[c]`` and
    ``tr(H^-1 B_kl) = sum_{c in S_k, d in S_l} U[c, d] Q[d, c]`` (summed over stations,
    :func:`_column_sums`).  ``Hinv`` (or ``H``, or ``WJ``), when already computed, is not again."""
    p = J.shape[-1]
    if Hinv is None:
        if H is None:
            if WJ is None:
                WJ = (P * w[:, None, None]) @ J
            H = J.reshape(-1, p).T @ WJ.reshape(-1, p)
        Hinv = np.linalg.inv(H)
    F, A = _f_from_sums(E, _column_sums(Jall, J, P, w, Hinv), Hinv)
    return F, A, Hinv


def kenward_roger_sum(E, Jall, J, P, w, Wt):
    """``sum_kl Wt_kl B_kl`` (``B`` of :func:`_reml_terms`, ``Wt`` (K, K)) from the columns of
    ``J_all``: ``B_kl = sum_i Y_i^T (U_i o 1[S_k, S_l]) Y_i``, so the weighted sum is
    ``sum_i Y_i^T (U_i o Omega) Y_i`` with ``Omega = E^T Wt E`` (12 x 12): the Kenward-Roger term
    without the (K, K, p, p) array."""
    Om = E.T @ Wt @ E
    if Jall.shape[1:] == (6, 12) and _kernels.use_numba(len(J)):
        return _kernels.kr_sum(Jall, J, P, w, Om)
    p = J.shape[-1]
    out = np.zeros((p, p))
    for s in range(0, len(J), TERMS_BLOCK):
        b = slice(s, s + TERMS_BLOCK)
        WJall = (P[b] * w[b, None, None]) @ Jall[b]
        U = np.swapaxes(Jall[b], -1, -2) @ WJall
        Y = np.swapaxes(WJall, -1, -2) @ J[b]
        out += np.sum(np.swapaxes(Y, -1, -2) @ ((U * Om) @ Y), 0)
    return 0.5 * (out + out.T)


def _reml_step_columns(E, Jall, r, J, P, w, floor, WJ=None, H=None, theta=None, held=None):
    """:func:`_reml_step` from the columns of ``J_all`` (:func:`_column_sums`)."""
    p = J.shape[-1]
    if H is None:
        if WJ is None:
            WJ = (P * w[:, None, None]) @ J
        H = J.reshape(-1, p).T @ WJ.reshape(-1, p)
    Hinv = np.linalg.inv(H)
    sums = _column_sums(Jall, J, P, w, Hinv, r)
    F, _ = _f_from_sums(E, sums, Hinv)
    return _scoring_solve(F, E @ sums["gw"], floor, theta, held)


def _reml_newton_step_columns(E, Jall, r, J, P, w, theta, floor, WJ=None, H=None, newton=True, b=None,
                              hb=None, held=None):
    """One Newton step of the REML equations with the average information (AI-REML: Gilmour,
    Thompson & Cullis 1995, Biometrics 51, eq. (9); Johnson & Thompson 1995), from the columns of
    ``J_all``.

    With ``Pi`` the projection of :func:`_reml_terms` and ``F`` its trace matrix, the REML score
    is ``1/2 (g - F theta)`` with ``g_k = r^T Pi M_k Pi r`` (``tr(Pi M_k) = (F theta)_k`` because
    ``Pi Sigma Pi = Pi``) and the average of the observed and the expected information is
    ``1/2 AI``, ``AI_kl = v_k^T Pi v_l``, ``v_k = M_k Pi r`` (``M_ik = J_all,i[:, S_k] J_all,i[:, S_k]^T``,
    so ``v_ik = J_all,i (E_k * y_i)`` with ``y_i = J_all,i^T (Pi r)_i``, and
    ``AI_kl = sum_i (E_k * y_i)^T U_i (E_l * y_i) - c_k^T H^-1 c_l``, ``c_k = sum_i Y_i^T (E_k * y_i)``:
    sums of :func:`_column_sums`, nothing per component and station is formed).  The step solves
    ``AI (theta' - theta) = g - F theta`` with ``theta' >= floor``
    by the non-negative least squares of :func:`_newton_solve`; its fixed points are those of
    Fisher scoring (:func:`_reml_step_columns`: the score vanishes on the free components and
    points below on those at the floor), reached at Newton's rate instead of the linear rate of
    scoring, which at 6-10 stations with nearly confounded components contracts by only about
    0.75 per iteration (40 iterations where this takes 5-8).

    Returns the Newton step (None with ``newton=False``) and a function of no arguments giving the
    Fisher-scoring step of :func:`_reml_step_columns` (``g`` from ``W r``, as the refinement took
    it before the Newton step: the same where the Gauss-Newton step is converged, ``J^T W r = 0``),
    computed only when asked for (the fallback when the Newton step does not raise the restricted
    likelihood).  ``WJ``, ``H``, and ``b`` (``sum_i J_i^T W_i r_i``) with ``hb = H^-1 b``, when
    already computed at these weights, are not again.  ``held``: components both steps leave at
    their values in ``theta`` (:func:`_scoring_solve`)."""
    p = J.shape[-1]
    if H is None or b is None:
        if WJ is None:
            WJ = (P * w[:, None, None]) @ J
        if H is None:
            H = J.reshape(-1, p).T @ WJ.reshape(-1, p)
        b = WJ.reshape(-1, p).T @ r.reshape(-1)
        hb = None
    Hinv = np.linalg.inv(H)
    if hb is None:
        hb = Hinv @ b
    sums = _column_sums(Jall, J, P, w, Hinv, r, hb if newton else None)
    F, _ = _f_from_sums(E, sums, Hinv)

    def fisher():                                                           # = _reml_step_columns
        return _scoring_solve(F, E @ sums["gw"], floor, theta, held)

    if not newton:
        return None, fisher
    g = E @ sums["gy"]
    JWV = E @ sums["yY"]                                                    # J^T W v_k  (K, p)
    AI = E @ sums["UY"] @ E.T - JWV @ Hinv @ JWV.T
    AI = 0.5 * (AI + AI.T)
    return _newton_solve(F, AI, g - F @ theta, theta, floor, held), fisher


#: Directions of the variance components whose REML information (the eigenvalues of the
#: diagonally scaled ``F``) is below this fraction of the largest are not identifiable: the data
#: cannot tell the components apart along them (e.g. isotropic robot translation noise against
#: lateral plus depth sensor translation noise, eye-in-hand, whose residual covariances are equal).
NULL_INFORMATION = 1e-9


def _newton_solve(F, AI, score, theta, floor, held=None):
    """``theta' >= floor`` from the Newton equations ``M (theta' - theta) = score`` (``score`` =
    ``g - F theta``, twice the REML score), by non-negative least squares in the metric of ``M``.

    ``M`` is twice the observed information, ``2 AI - F``, where it is positive definite on the
    identifiable directions (near the optimum), and the average information ``AI`` otherwise
    (always positive semi-definite).  Along the directions that :data:`NULL_INFORMATION` calls
    not identifiable the likelihood is flat (the score is zero there up to rounding), so no step
    is stepped along them: ``M`` is made stiff there, and the components are put where Fisher
    scoring puts them, at the least-norm point of the flat ridge in the scaled coordinates (zero
    coordinate along it).  Without that, rounding in the score would be amplified along them and
    the components would wander along a ridge that changes no residual covariance.

    Components ``held``, and those whose rows of ``F`` or ``AI`` are not usable
    (:func:`_free_components`), keep their values: the step is solved over the others."""

    theta = np.asarray(theta, float)
    floor = np.broadcast_to(np.asarray(floor, float), theta.shape)
    free = _free_components(F, score, held) & np.isfinite(AI).all(1)
    if not free.any():
        return theta.copy()
    out = theta.copy()
    ix = np.ix_(free, free)
    F, AI, score, theta = F[ix], AI[ix], score[free], theta[free]
    d = np.sqrt(np.diag(F))
    dd = np.outer(d, d)
    lamF, VF = np.linalg.eigh(0.5 * (F + F.T) / dd)
    null = lamF < NULL_INFORMATION * max(lamF[-1], 1e-300)
    Pn = VF[:, null] @ VF[:, null].T                              # projector on the flat directions
    Q = np.eye(len(theta)) - Pn
    sn = Q @ (score / d)
    top = max(lamF[-1], 1e-300)
    for Mn in ((2.0 * AI - F) / dd, AI / dd):
        Mq = Q @ (0.5 * (Mn + Mn.T)) @ Q
        lam, V = np.linalg.eigh(Mq + top * Pn)
        if lam[0] > 1e-10 * lam[-1]:
            break
    lam = np.clip(lam, 1e-10 * max(lam[-1], 1e-300), None)
    U = np.sqrt(lam)[:, None] * V.T                                  # Mq + top Pn = U^T U
    # along the flat directions: the point Fisher scoring (:func:`_scoring_solve`) takes, the
    # least-norm one in the scaled coordinates, which does not depend on the start
    x0 = Q @ (theta * d)
    y = U @ x0 + (V.T @ sn) / np.sqrt(lam)                           # U^T (U x0 + ...) = M x0 + score
    if not (np.isfinite(U).all() and np.isfinite(y).all()):
        return out
    x, _ = nnls(U, y)
    out[free] = np.maximum(x / d, floor[free])
    return out


def kenward_roger(cov: np.ndarray, A: np.ndarray, B, F: np.ndarray, active: np.ndarray, *,
                  weighted_B=None) -> np.ndarray:
    """Small-sample adjusted covariance of the fitted parameters when the noise is estimated.

    ``Phi_A = Phi + 2 Phi [sum_kl W_kl (B_kl - A_k Phi A_l)] Phi`` with ``Phi = H^-1``,
    ``W = Var(theta_hat) = 2 F^-1`` (REML) over the active components, ``A_k = -dH/dtheta_k`` and
    ``B_kl`` of :func:`_reml_terms` (Kenward & Roger 1997, eqs. (2)-(5), with ``R_kl = 0``
    because ``Sigma`` is linear in the components).  One ``Phi Lambda Phi`` is the extra variance
    of the parameters caused by weighting with estimated variances (Kackar & Harville 1984), the
    other the bias of ``H(theta_hat)^-1`` as an estimate of ``H(theta)^-1``.

    ``B`` is the ``(K, K, p, p)`` array, or None with ``weighted_B``: a function of ``W`` (over the
    active components) giving ``sum_kl W_kl B_kl`` (:func:`kenward_roger_sum`, which never forms
    ``B``).
    """
    act = np.flatnonzero(active)
    if len(act) == 0:
        return cov
    Wt = 2.0 * np.linalg.pinv(F[np.ix_(act, act)])
    Aa = A[act]
    APA = Aa[:, None] @ cov[None, None] @ Aa[None, :]
    if B is not None:
        Lam = np.einsum("kl,klpq->pq", Wt, B[np.ix_(act, act)] - APA)
    else:
        Lam = weighted_B(Wt) - np.einsum("kl,klpq->pq", Wt, APA)
    extra = 2.0 * cov @ Lam @ cov
    # the adjustment only widens; remove a numerically negative part in the metric of Phi
    L = np.linalg.cholesky(cov)
    D = np.linalg.solve(L, np.linalg.solve(L, 0.5 * (extra + extra.T)).T)
    lam, U = np.linalg.eigh(0.5 * (D + D.T))
    extra = L @ ((U * np.clip(lam, 0.0, None)) @ U.T) @ L.T
    out = cov + extra
    return 0.5 * (out + out.T)


def _reml_loglik(theta, Mk, r, J, w, offset=None) -> float:
    """Restricted log-likelihood (up to a constant) of the model linearized at the current
    parameters: ``-1/2 [sum_i log det Sigma_i + log det H + r^T Pi r]`` (Harville 1977, eq. (6.3));
    ``-inf`` where a residual covariance is not positive definite.  ``offset`` (optional,
    ``(N, d, d)``) is added to every ``Sigma_i``: the unit covariance of the unobserved slots of
    :mod:`handeye.refinement.joint`, whose residuals and Jacobians are zero."""
    S = np.tensordot(theta, Mk, 1)
    if offset is not None:
        S = S + offset
    ev = _evaluate(S, r, J, w)
    return -np.inf if ev is None else ev["loglik"]


def _factor(S: np.ndarray):
    """``(Sigma^-1, log det Sigma, bad)`` of residual covariances ``(N, d, d)`` by the Cholesky
    factor of the diagonally scaled ``Sigma`` (``bad``: stations whose scaled pivots are under
    1e-14); None when one is not positive definite.  On many stations the compiled kernel of
    :mod:`handeye.refinement._kernels` (the same formula, station by station)."""
    if S.shape[-1] == 6 and _kernels.use_numba(len(S)):
        return _kernels.factor(S)
    d = np.sqrt(np.maximum(np.diagonal(S, axis1=1, axis2=2), 1e-300))
    dd = d[:, :, None] * d[:, None, :]
    try:
        Ln = np.linalg.cholesky(S / dd)
    except np.linalg.LinAlgError:
        return None
    piv = np.diagonal(Ln, axis1=1, axis2=2)
    Li = np.linalg.inv(Ln)
    logdet = 2.0 * float(np.log(piv * d).sum())
    return (np.swapaxes(Li, -1, -2) @ Li) / dd, logdet, piv.min(1) ** 2 <= 1e-14


def _factor_components(theta, E, Jall):
    """:func:`_factor` of :func:`component_covariance` (on many stations one compiled kernel,
    which never forms the ``(N, 6, 6)`` covariances)."""
    if Jall.shape[1:] == (6, 12) and _kernels.use_numba(len(Jall)):
        return _kernels.factor_components(np.asarray(theta, float) @ E, Jall)
    return _factor(component_covariance(theta, E, Jall))


def _weighted_sums(Pinv, J, r, w):
    """``H = sum_i w_i J_i^T Sigma_i^-1 J_i``, ``b = sum_i w_i J_i^T Sigma_i^-1 r_i`` and the squared
    Mahalanobis residuals ``d2_i = r_i^T Sigma_i^-1 r_i`` (the compiled kernel on many stations)."""
    if Pinv.shape[-1] == 6 and _kernels.use_numba(len(J)):
        return _kernels.weighted_sums(Pinv, J, r, w)
    p = J.shape[-1]
    d2 = np.sum(r * (Pinv @ r[:, :, None])[:, :, 0], -1)
    WJ = (Pinv @ J) if np.all(w == 1.0) else (Pinv * w[:, None, None]) @ J
    WJf = WJ.reshape(-1, p)
    return J.reshape(-1, p).T @ WJf, WJf.T @ r.reshape(-1), d2


def _evaluate(S, r, J, w, factored=None):
    """Everything the iteration needs at one set of residual covariances ``S`` ``(N, 6, 6)``:
    ``Pinv`` (``Sigma_i^-1``), the Gauss-Newton ``H = sum_i w_i J_i^T Sigma_i^-1 J_i`` and
    ``b = sum_i w_i J_i^T Sigma_i^-1 r_i``, ``hb = H^-1 b`` (None when ``H`` is singular), the squared
    Mahalanobis residuals ``d2``, and the restricted log-likelihood of :func:`_reml_loglik`; None
    when ``S`` is not positive definite.  ``factored``: :func:`_factor` of ``S``, when already
    computed."""
    f = _factor(S) if factored is None else factored
    if f is None:
        return None
    Pinv, logdet, bad = f
    H, b, d2 = _weighted_sums(Pinv, J, r, w)
    sign, logdetH = np.linalg.slogdet(H)
    hb = None
    if sign <= 0:
        ll = -np.inf
    else:
        hb = np.linalg.solve(H, b)
        ll = -0.5 * (logdet + logdetH + float(w @ d2 - b @ hb))
    return {"Pinv": Pinv, "bad": bad, "H": H, "b": b, "hb": hb, "d2": d2, "loglik": ll}


def sigma_stds(theta: np.ndarray, F: np.ndarray, active: np.ndarray) -> list:
    """Standard errors of the estimated noise sigmas, ``None`` for a component at its floor.

    REML's ``Var(theta_hat) = 2 F^-1`` (Harville 1977, the REML information of the variance
    components ``theta``) over the active components; ``sigma = sqrt(theta)`` gives
    ``std(sigma) = std(theta) / (2 sigma)`` (the delta method).
    """
    act = np.flatnonzero(active)
    var_theta = np.zeros(len(theta))
    if len(act):
        # F is a Gram matrix, summed from cancelling terms: its pseudo-inverse is taken on its
        # positive part (in the diagonally scaled metric), so no variance comes out negative
        # (a NaN standard error from rounding before, on a 6-station SCARA set)
        Fa = F[np.ix_(act, act)]
        d = np.sqrt(np.abs(np.diag(Fa)))
        d = np.where((d > 0) & np.isfinite(d), d, 1.0)
        Fn = np.nan_to_num(Fa / np.outer(d, d), nan=0.0, posinf=0.0, neginf=0.0)
        lam, U = np.linalg.eigh(0.5 * (Fn + Fn.T))
        keep = lam > 1e-12 * max(lam[-1], 1e-300)
        inv = (U[:, keep] / lam[keep]) @ U[:, keep].T / np.outer(d, d)
        var_theta[act] = 2.0 * np.clip(np.diag(inv), 0.0, None)
    sig = np.sqrt(theta)
    return [float(np.sqrt(vt) / (2 * v)) if a else None for v, vt, a in zip(sig, var_theta, active)]


def satterthwaite_dof(cov: np.ndarray, A: np.ndarray, F: np.ndarray, active: np.ndarray,
                      blocks: list) -> list:
    """Effective degrees of freedom of estimated variances (Satterthwaite 1946).

    For ``v = tr(C_block)``, ``C = H^-1``, the gradient in the variance components is
    ``dv/dtheta_k = tr((C A_k C)_block)`` and ``Var(theta_hat) = 2 F^-1`` (REML), so
    ``nu = 2 v^2 / Var(v_hat) = v^2 / (grad^T F^-1 grad)`` over the components not held at
    their floor (Giesbrecht & Burns 1985; Kenward & Roger 1997, sec. 2).  With one component
    this is ``6 N - p``.  Returns one ``nu`` per block (a slice of the parameters).
    """
    CAC = cov[None] @ A @ cov[None]
    act = np.flatnonzero(active)
    if len(act) == 0:
        return [float("inf")] * len(blocks)
    Finv = np.linalg.pinv(F[np.ix_(act, act)])
    out = []
    for sl in blocks:
        v = float(np.trace(cov[sl, sl]))
        grad = np.trace(CAC[:, sl, sl], axis1=1, axis2=2)[act]
        var = float(grad @ Finv @ grad)
        out.append(float(v * v / var) if var > 0 else float("inf"))
    return out
