"""Variance components: REML scoring, Kenward-Roger and Satterthwaite."""

from __future__ import annotations

import numpy as np

from .. import noise as _noise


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


def _reml_step(Mk, r, J, P, w, floor, WJ=None, H=None):
    """One Fisher-scoring step of the REML equations for the variance components.

    Solves ``sum_l tr(Pi M_k Pi M_l) theta_l = r^T W M_k W r`` (:func:`_reml_terms`; at the
    Gauss-Newton optimum ``Pi r = W r``) with ``theta >= floor``, by non-negative least squares in
    the metric of the information.  Its fixed point is the restricted (residual) maximum
    likelihood estimate (Patterson & Thompson 1971; Harville 1977, eq. (6.6)): unlike plain ML,
    it counts the degrees of freedom the fitted X, Z (, s) take from each component, which is
    what keeps the error bars honest at 6-10 stations.
    """
    F, _, _ = _reml_terms(Mk, J, P, w, WJ=WJ, H=H)
    Pr = (P @ r[:, :, None]) * w[:, None, None]                   # (N, 6, 1)
    g = np.sum((Mk @ Pr[None]) * Pr[None], axis=(1, 2, 3))
    return _scoring_solve(F, g, floor)


def _scoring_solve(F, g, floor):
    """``theta >= floor`` of ``F theta = g`` by non-negative least squares in the metric of ``F``."""
    from scipy.optimize import nnls

    d = np.sqrt(np.clip(np.diag(F), 1e-300, None))
    Fn = F / np.outer(d, d)
    # F is a Gram matrix (PSD); components that the data cannot tell apart make it nearly
    # singular, so factor it through its eigenvalues, clipped at 1e-10 of the largest
    lam, V = np.linalg.eigh(0.5 * (Fn + Fn.T))
    lam = np.clip(lam, 1e-10 * max(lam[-1], 1e-300), None)
    U = np.sqrt(lam)[:, None] * V.T                               # Fn = U^T U
    y = (V.T @ (g / d)) / np.sqrt(lam)                            # U^T y = g / d
    x, _ = nnls(U, y)
    return np.maximum(x / d, floor)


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
    """``Sigma_i = sum_k theta_k M_ik = J_all diag(theta E) J_all^T`` ``(N, 6, 6)``."""
    return (Jall * (theta @ E)) @ np.swapaxes(Jall, -1, -2)


#: Stations per block of the column-form sums (bounds the memory of the per-station 12 x 12 terms).
TERMS_BLOCK = 1 << 14


def _reml_terms_columns(E, Jall, J, P, w, with_B=False, WJ=None, H=None):
    """:func:`_reml_terms` (the same quantities, ``F``, ``A``, ``H^-1`` and ``B``) from the columns
    of ``J_all`` (:func:`component_columns`): with ``U_i = J_all^T W_i J_all``, ``Y_i = J_all^T W_i J``
    and ``Q_i = Y_i H^-1 Y_i^T``, ``tr(W M_k W M_l) = ||U[S_k, S_l]||^2``,
    ``A_k = sum_{c in S_k} Y[c]^T Y[c]``, ``tr(H^-1 B_kl) = sum_{c in S_k, d in S_l} U[c, d] Q[d, c]``
    and ``B_kl = sum_{c in S_k, d in S_l} U[c, d] Y[c]^T Y[d]`` (summed over stations, in blocks of
    :data:`TERMS_BLOCK`)."""
    p = J.shape[-1]
    n = len(J)
    K = E.shape[0]
    if H is None:
        if WJ is None:
            WJ = (P * w[:, None, None]) @ J
        H = J.reshape(-1, p).T @ WJ.reshape(-1, p)
    Hinv = np.linalg.inv(H)
    UU = np.zeros((12, 12))
    UQ = np.zeros((12, 12))
    Zc = np.zeros((12, p, p))
    B = np.zeros((K, K, p, p)) if with_B else None
    for s in range(0, n, TERMS_BLOCK):
        b = slice(s, s + TERMS_BLOCK)
        Ja = Jall[b]
        nb = len(Ja)
        WJall = (P[b] * w[b, None, None]) @ Ja                    # (n_b, 6, 12)
        U = np.swapaxes(Ja, -1, -2) @ WJall                       # (n_b, 12, 12), symmetric
        Y = np.swapaxes(WJall, -1, -2) @ J[b]                     # (n_b, 12, p)
        Ur = U.reshape(nb, 144)
        UU += np.einsum("ni,ni->i", Ur, Ur).reshape(12, 12)
        YH = (Y.reshape(-1, p) @ Hinv).reshape(Y.shape)
        Q = YH @ np.swapaxes(Y, -1, -2)                           # (n_b, 12, 12), symmetric
        UQ += np.einsum("ni,ni->i", Ur, Q.reshape(nb, 144)).reshape(12, 12)
        for c in range(12):
            Zc[c] += Y[:, c, :].T @ Y[:, c, :]                     # sum_n Y[c]^T Y[c]
        if with_B:
            for d in range(12):
                ls = np.flatnonzero(E[:, d])
                if ls.size == 0:
                    continue
                # sum_n sum_{c in S_k} U[n, c, d] Y[n, c]^T Y[n, d], for every k at once
                X = E @ (U[:, :, d, None] * Y)                     # (n_b, K, p)
                B[:, ls] += (X.reshape(nb, -1).T @ Y[:, d, :]).reshape(K, p, p)[:, None]
    F0 = E @ UU @ E.T
    A = np.tensordot(E, Zc, 1)
    T2 = E @ UQ @ E.T
    HA = Hinv[None] @ A
    T3 = HA.reshape(K, -1) @ np.swapaxes(HA, -1, -2).reshape(K, -1).T
    F = F0 - T2 - T2.T + T3
    if not with_B:
        return 0.5 * (F + F.T), A, Hinv
    return 0.5 * (F + F.T), A, Hinv, B


def _reml_step_columns(E, Jall, r, J, P, w, floor, WJ=None, H=None):
    """:func:`_reml_step` from the columns of ``J_all`` (:func:`_reml_terms_columns`)."""
    F, _, _ = _reml_terms_columns(E, Jall, J, P, w, WJ=WJ, H=H)
    Pr = (P @ r[:, :, None]) * w[:, None, None]                   # (N, 6, 1)
    y = (np.swapaxes(Jall, -1, -2) @ Pr)[:, :, 0]                 # (N, 12): J_all^T W r
    return _scoring_solve(F, E @ np.sum(y * y, 0), floor)


def _reml_newton_step_columns(E, Jall, r, J, P, w, theta, floor, WJ=None, H=None):
    """One Newton step of the REML equations with the average information (AI-REML: Gilmour,
    Thompson & Cullis 1995, Biometrics 51, eq. (9); Johnson & Thompson 1995), from the columns of
    ``J_all``.

    With ``Pi`` the projection of :func:`_reml_terms` and ``F`` its trace matrix, the REML score
    is ``1/2 (g - F theta)`` with ``g_k = r^T Pi M_k Pi r`` (``tr(Pi M_k) = (F theta)_k`` because
    ``Pi Sigma Pi = Pi``) and the average of the observed and the expected information is
    ``1/2 AI``, ``AI_kl = v_k^T Pi v_l``, ``v_k = M_k Pi r`` (``M_ik = J_all,i[:, S_k] J_all,i[:, S_k]^T``,
    so ``v_ik = J_all,i (E_k * J_all,i^T (Pi r)_i)``: K vectors of length 6 N, nothing per station
    is squared).  The step solves ``AI (theta' - theta) = g - F theta`` with ``theta' >= floor``
    by the non-negative least squares of :func:`_newton_solve`; its fixed points are those of
    Fisher scoring (:func:`_reml_step_columns`: the score vanishes on the free components and
    points below on those at the floor), reached at Newton's rate instead of the linear rate of
    scoring, which at 6-10 stations with nearly confounded components contracts by only about
    0.75 per iteration (40 iterations where this takes 5-8).

    Returns the Newton step and the Fisher-scoring step of :func:`_reml_step_columns` (``g`` from
    ``W r``, as the refinement took it before the Newton step: the same where the Gauss-Newton
    step is converged, ``J^T W r = 0``), the fallback when the Newton step does not raise the
    restricted likelihood."""
    p = J.shape[-1]
    K = E.shape[0]
    Pw = P * w[:, None, None]
    if WJ is None:
        WJ = Pw @ J
    if H is None:
        H = J.reshape(-1, p).T @ WJ.reshape(-1, p)
    F, _, Hinv = _reml_terms_columns(E, Jall, J, P, w, WJ=WJ, H=H)
    WJf = WJ.reshape(-1, p)
    b = WJf.T @ r.reshape(-1)
    Wr = (Pw @ r[:, :, None])[:, :, 0]
    Pir = Wr - (WJ @ (Hinv @ b))                                            # Pi r  (N, 6)
    JW = np.swapaxes(Jall, -1, -2)
    y = (JW @ Pir[:, :, None])[:, :, 0]                                     # (N, 12)
    g = E @ np.sum(y * y, 0)
    yw = (JW @ Wr[:, :, None])[:, :, 0]
    fisher = _scoring_solve(F, E @ np.sum(yw * yw, 0), floor)               # = _reml_step_columns
    V = np.empty((K,) + Pir.shape)                                          # v_k (K, N, 6)
    WV = np.empty_like(V)
    for k in range(K):                  # per component: (N, 12) temporaries, not (K, N, 12)
        V[k] = (Jall @ (E[k] * y)[:, :, None])[:, :, 0]
        WV[k] = (Pw @ V[k][:, :, None])[:, :, 0]
    JWV = WV.reshape(K, -1) @ J.reshape(-1, p)                              # J^T W v_k  (K, p)
    AI = WV.reshape(K, -1) @ V.reshape(K, -1).T - JWV @ Hinv @ JWV.T
    AI = 0.5 * (AI + AI.T)
    return _newton_solve(F, AI, g - F @ theta, theta, floor), fisher


#: Directions of the variance components whose REML information (the eigenvalues of the
#: diagonally scaled ``F``) is below this fraction of the largest are not identifiable: the data
#: cannot tell the components apart along them (e.g. isotropic robot translation noise against
#: lateral plus depth sensor translation noise, eye-in-hand, whose residual covariances are equal).
NULL_INFORMATION = 1e-9


def _newton_solve(F, AI, score, theta, floor):
    """``theta' >= floor`` from the Newton equations ``M (theta' - theta) = score`` (``score`` =
    ``g - F theta``, twice the REML score), by non-negative least squares in the metric of ``M``.

    ``M`` is twice the observed information, ``2 AI - F``, where it is positive definite on the
    identifiable directions (near the optimum), and the average information ``AI`` otherwise
    (always positive semi-definite).  Along the directions that :data:`NULL_INFORMATION` calls
    not identifiable the likelihood is flat (the score is zero there up to rounding), so no step
    is stepped along them: ``M`` is made stiff there, and the components are put where Fisher
    scoring puts them, at the least-norm point of the flat ridge in the scaled coordinates (zero
    coordinate along it).  Without that, rounding in the score would be amplified along them and
    the components would wander along a ridge that changes no residual covariance."""
    from scipy.optimize import nnls

    d = np.sqrt(np.clip(np.diag(F), 1e-300, None))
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
    x, _ = nnls(U, y)
    return np.maximum(x / d, floor)


def kenward_roger(cov: np.ndarray, A: np.ndarray, B: np.ndarray, F: np.ndarray, active: np.ndarray) -> np.ndarray:
    """Small-sample adjusted covariance of the fitted parameters when the noise is estimated.

    ``Phi_A = Phi + 2 Phi [sum_kl W_kl (B_kl - A_k Phi A_l)] Phi`` with ``Phi = H^-1``,
    ``W = Var(theta_hat) = 2 F^-1`` (REML) over the active components, ``A_k = -dH/dtheta_k`` and
    ``B_kl`` of :func:`_reml_terms` (Kenward & Roger 1997, eqs. (2)-(5), with ``R_kl = 0``
    because ``Sigma`` is linear in the components).  One ``Phi Lambda Phi`` is the extra variance
    of the parameters caused by weighting with estimated variances (Kackar & Harville 1984), the
    other the bias of ``H(theta_hat)^-1`` as an estimate of ``H(theta)^-1``.
    """
    act = np.flatnonzero(active)
    if len(act) == 0:
        return cov
    Wt = 2.0 * np.linalg.pinv(F[np.ix_(act, act)])
    Aa = A[act]
    Ba = B[np.ix_(act, act)]
    APA = Aa[:, None] @ cov[None, None] @ Aa[None, :]
    Lam = np.einsum("kl,klpq->pq", Wt, Ba - APA)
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
    1e-14); None when one is not positive definite."""
    d = np.sqrt(np.clip(np.diagonal(S, axis1=1, axis2=2), 1e-300, None))
    dd = d[:, :, None] * d[:, None, :]
    try:
        Ln = np.linalg.cholesky(S / dd)
    except np.linalg.LinAlgError:
        return None
    piv = np.diagonal(Ln, axis1=1, axis2=2)
    Li = np.linalg.inv(Ln)
    logdet = 2.0 * (np.log(piv).sum() + np.log(d).sum())
    return (np.swapaxes(Li, -1, -2) @ Li) / dd, float(logdet), piv.min(1) ** 2 <= 1e-14


def _evaluate(S, r, J, w, factored=None):
    """Everything the iteration needs at one set of residual covariances ``S`` ``(N, 6, 6)``:
    ``Pinv`` (``Sigma_i^-1``), the weighted ``WJ``, the Gauss-Newton ``H = sum_i w_i J_i^T Sigma_i^-1
    J_i`` and ``b = sum_i w_i J_i^T Sigma_i^-1 r_i``, the squared Mahalanobis residuals ``d2``, and
    the restricted log-likelihood of :func:`_reml_loglik`; None when ``S`` is not positive definite.
    ``factored``: :func:`_factor` of ``S``, when already computed."""
    f = _factor(S) if factored is None else factored
    if f is None:
        return None
    Pinv, logdet, bad = f
    p = J.shape[-1]
    Pr = (Pinv @ r[:, :, None])[:, :, 0]
    d2 = np.sum(r * Pr, -1)
    WJ = (Pinv @ J) if np.all(w == 1.0) else (Pinv * w[:, None, None]) @ J
    H = J.reshape(-1, p).T @ WJ.reshape(-1, p)
    b = WJ.reshape(-1, p).T @ r.reshape(-1)
    sign, logdetH = np.linalg.slogdet(H)
    if sign <= 0:
        ll = -np.inf
    else:
        ll = -0.5 * (logdet + logdetH + float(np.sum(w * d2) - b @ np.linalg.solve(H, b)))
    return {"Pinv": Pinv, "bad": bad, "WJ": WJ, "H": H, "b": b, "d2": d2, "loglik": ll}


def sigma_stds(theta: np.ndarray, F: np.ndarray, active: np.ndarray) -> list:
    """Standard errors of the estimated noise sigmas, ``None`` for a component at its floor.

    REML's ``Var(theta_hat) = 2 F^-1`` (Harville 1977, the REML information of the variance
    components ``theta``) over the active components; ``sigma = sqrt(theta)`` gives
    ``std(sigma) = std(theta) / (2 sigma)`` (the delta method).
    """
    act = np.flatnonzero(active)
    var_theta = np.zeros(len(theta))
    if len(act):
        var_theta[act] = 2.0 * np.diag(np.linalg.pinv(F[np.ix_(act, act)]))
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
