"""Outlier rejection over stations: RANSAC on minimal sets of 3 stations, then ML on the inliers.

A station is a pair (robot pose, sensor pose); one bad pose (a flipped planar-target pose from
the PnP ambiguity, a robot pose recorded at the wrong time, a joint read wrong) spoils every
motion it takes part in, so outliers are found per station, not per motion.

1. Hypotheses: the closed form (:mod:`handeye.solvers`, AX = XB on the 3 motions) on random
   triples of stations, all at once (batched); each gives X and the triple's mean Z.
2. Score: every station's rotation and translation residual against each hypothesis' Z,
   normalized by the best medians over hypotheses; least median of the summed squares wins
   (no threshold to tune, up to 50% outliers).
3. Inliers of the winner (a loose chi-square gate on its robust scales) seed the
   maximum-likelihood refinement (:func:`handeye.refinement.refine`).
4. Every station is then judged statistically against a fit and a noise level from the *other*
   stations (:func:`station_test`, leave-one-out): a station in the fit by its externally
   studentized residual, one outside it by its prediction residual, each with the F
   distribution of the noise level's degrees of freedom, at a level corrected for testing N
   stations (Sidak).  A station outside the fit that fails is re-admitted if the fit including it
   passes all its stations and leaves the other stations' likelihood where it was (with few
   stations, the estimated shape of the noise model moves with every station).  Refinement and judgement are repeated until the inlier set is stable
   (:func:`select`).  Clean data therefore keep all their stations (a good station is rejected
   with probability about :data:`FAMILY_ALPHA` / N), while a gross outlier, judged against a noise
   level it did not inflate, is far beyond the gate.

Each rejected station gets a reason (:func:`explain`).
"""

from __future__ import annotations

import numpy as np

from . import motions, se3, solvers
from .stats import chi2, f as fdist
from .errors import DegenerateMotionError, HandEyeError
from .se3 import nearest_rotation

#: Minimal set: 3 stations give 3 motions about (in general) non-parallel axes.
MINIMAL_STATIONS = 3
#: Fewest stations for which outliers can be told from inliers at all.
MIN_STATIONS = 6
#: Gate on the robust-scale-normalized squared residual of the RANSAC winner (6 dof, loose:
#: the refined Mahalanobis test decides).
RANSAC_GATE = 40.0
#: Family-wise level of the station tests: the probability that a clean data set loses any
#: station (Sidak-corrected over the N stations tested).
FAMILY_ALPHA = 0.001
#: Most refinement/judgement rounds of :func:`select`.
MAX_ROUNDS = 10
#: A rejected station within this many degrees (or twice the inliers' largest rotation
#: residual) of the predicted pose's planar-ambiguity twin is called a flipped target.  The twin
#: moves with the line of sight, so noise on the translation moves it further than the pose.
FLIP_TOL_DEG = 1.0
#: Median of the norm of a 3-vector of unit normals (chi with 3 dof).
CHI3_MEDIAN = 1.5382


def _sampling_order(G: np.ndarray, C: np.ndarray) -> np.ndarray:
    """A station order that depends only on the pose values (lexicographic), so that the random
    minimal sets, and the seed they give, do not depend on how the stations were listed.  Only the
    RANSAC seed uses it: the inliers are then decided by the statistical gate, which is order-free."""
    keys = np.concatenate([G[:, :3, :].reshape(len(G), -1), C[:, :3, :].reshape(len(C), -1)], axis=1)
    return np.lexsort(keys.T[::-1])


def _hypotheses(n: int, k: int, rng: np.random.Generator) -> np.ndarray:
    """Up to ``k`` distinct triples of station indices ``(K, 3)``."""
    from itertools import combinations

    total = n * (n - 1) * (n - 2) // 6
    if total <= k:
        return np.array(list(combinations(range(n), 3)))
    picks = set()
    while len(picks) < k:
        picks.add(tuple(sorted(rng.choice(n, 3, replace=False).tolist())))
    return np.array(sorted(picks))


def ransac(base_T_gripper: np.ndarray, cam_T_target: np.ndarray, *, setup: str = "eye_in_hand",
           n_hypotheses: int = 200, seed: int = 0, method: str = "zhuang_roth") -> dict:
    """LMedS/RANSAC over stations; returns the winning X, Z, initial inlier mask and scales.

    The sampling runs in a value-based station order (:func:`_sampling_order`), so the result
    does not depend on the order in which stations are listed.
    """

    G = np.asarray(base_T_gripper, float)
    C = np.asarray(cam_T_target, float)
    n = len(G)
    if n < MIN_STATIONS:
        raise HandEyeError(f"robust mode needs at least {MIN_STATIONS} stations to tell outliers from inliers; got {n}")
    order = _sampling_order(G, C)
    tri = order[_hypotheses(n, n_hypotheses, np.random.default_rng(seed))]          # (K, 3)
    m = motions.build(G, C, setup=setup, pairs=np.stack([tri[:, [0, 0, 1]], tri[:, [1, 2, 2]]], -1))
    P, A, B = m.robot, m.A, m.B                                                     # A, B: (K, 3, 4, 4)
    L = np.median(np.linalg.norm(np.concatenate([A[..., :3, 3], B[..., :3, 3]], 1), axis=-1), axis=-1)
    L = np.where(L > 0, L, 1.0)
    As, Bs = A.copy(), B.copy()
    As[..., :3, 3] /= L[:, None, None]
    Bs[..., :3, 3] /= L[:, None, None]
    solve = solvers.get(method)
    with np.errstate(all="ignore"):
        try:
            X = solve(As, Bs)
        except (np.linalg.LinAlgError, HandEyeError):
            # some triple is exactly degenerate (repeated stations): solve one at a time
            X = np.full((len(tri), 4, 4), np.nan)
            for k in range(len(tri)):
                try:
                    X[k] = solve(As[k], Bs[k])
                except (np.linalg.LinAlgError, HandEyeError):
                    pass
    X[:, :3, 3] *= L[:, None]
    ok = np.isfinite(X).all(axis=(1, 2))
    X = np.where(ok[:, None, None], X, np.eye(4))
    Zi = P[None] @ X[:, None] @ C[None]                                          # (K, N, 4, 4)
    Zt = np.take_along_axis(Zi, tri[:, :, None, None], axis=1)
    Z = se3.make(nearest_rotation(Zt[:, :, :3, :3].sum(1)), Zt[:, :, :3, 3].mean(1))
    rot = se3.rotation_angle(Zi[..., :3, :3] @ np.swapaxes(Z[:, None, :3, :3], -1, -2))
    trans = np.linalg.norm(Zi[..., :3, 3] - Z[:, None, :3, 3], axis=-1)
    med_r, med_t = np.median(rot, 1), np.median(trans, 1)
    med_r = np.where(ok, med_r, np.inf)
    med_t = np.where(ok, med_t, np.inf)
    m_r, m_t = max(med_r.min(), 1e-12), max(med_t.min(), 1e-15)
    score = np.median((rot / m_r) ** 2 + (trans / m_t) ** 2, axis=1)
    score = np.where(ok, score, np.inf)
    best = int(np.argmin(score))
    s_r = max(med_r[best] / CHI3_MEDIAN, 1e-12)
    s_t = max(med_t[best] / CHI3_MEDIAN, 1e-15)
    e2 = (rot[best] / s_r) ** 2 + (trans[best] / s_t) ** 2
    inliers = e2 <= RANSAC_GATE
    return {"X": X[best], "Z": Z[best], "inliers": inliers, "rot_scale": s_r, "trans_scale": s_t,
            "stations": tri[best], "n_hypotheses": len(tri)}


def _flip(R_cam_target: np.ndarray, t_cam_target: np.ndarray) -> np.ndarray:
    """The other pose of the planar-target ambiguity: ``Rot(v, pi) R Rot(z, pi)``.

    ``v`` is the line of sight to the target origin.  The target's in-plane axes are mirrored
    about the plane perpendicular to ``v``, so under (near-)orthographic viewing both poses give
    the same image; the target normal becomes ``2 (n.v) v - n``.
    """
    v = t_cam_target / np.linalg.norm(t_cam_target, axis=-1, keepdims=True)
    Rv = 2.0 * np.einsum("...i,...j->...ij", v, v) - np.eye(3)          # Rot(v, pi)
    return Rv @ R_cam_target @ np.diag([-1.0, -1.0, 1.0])


def flipped_target_pose(cam_T_target: np.ndarray) -> np.ndarray:
    """:func:`_flip` applied to poses ``(..., 4, 4)`` (used by tests and benchmarks)."""
    T = np.asarray(cam_T_target, float)
    return se3.make(_flip(T[..., :3, :3], T[..., :3, 3]), T[..., :3, 3])


def explain(base_T_gripper: np.ndarray, cam_T_target: np.ndarray, X: np.ndarray, Z: np.ndarray,
            rejected: np.ndarray, inliers: np.ndarray, *, setup: str = "eye_in_hand",
            test: dict | None = None, scale: float = 1.0) -> list[dict]:
    """A reason for every rejected station.

    * ``flipped_target``: the measured target pose is far from the predicted one
      (``inv(P_i X) Z``) but close to the predicted pose's planar-ambiguity twin
      (:func:`flipped_target_pose`): the PnP picked the wrong one of its two solutions.
    * ``mispaired``: the sensor pose fits another station's robot pose: timestamps or pairing off.
    * ``inconsistent``: neither; the robot pose or the target pose is wrong (they cannot be told
      apart from the pair alone), with the rotation and translation residuals.

    ``test`` (:func:`station_test`) adds each station's statistic and p-value to its reason.
    """
    G = np.asarray(base_T_gripper, float)
    C = np.asarray(cam_T_target, float).copy()
    C[:, :3, 3] *= scale
    P = motions.robot_poses(G, setup)
    Cpred = se3.inv(P @ X) @ Z
    r_rot = np.degrees(se3.rotation_angle(C[:, :3, :3] @ np.swapaxes(Cpred[:, :3, :3], -1, -2)))
    r_tr = 1000.0 * np.linalg.norm(C[:, :3, 3] - Cpred[:, :3, 3], axis=-1)
    flip = _flip(Cpred[:, :3, :3], Cpred[:, :3, 3])
    r_flip = np.degrees(se3.rotation_angle(C[:, :3, :3] @ np.swapaxes(flip, -1, -2)))
    inl = np.flatnonzero(inliers)
    tol_rot = 3.0 * max(float(np.max(r_rot[inl])) if len(inl) else 0.0, 1e-6)
    tol_tr = 3.0 * max(float(np.max(r_tr[inl])) if len(inl) else 0.0, 1e-6)
    out = []
    for i in np.flatnonzero(rejected):
        what = f"rotation residual {r_rot[i]:.3g} deg, translation residual {r_tr[i]:.3g} mm"
        if test is not None:
            what += (f", leave-one-out statistic {test['statistic'][i]:.3g} on {int(test['dof'][i])} dof, "
                     f"p = {test['p_value'][i]:.2g} below the gate {test['alpha']:.2g}")
        if r_flip[i] < min(max(2.0 * tol_rot, FLIP_TOL_DEG), 0.2 * r_rot[i]) and r_tr[i] < max(tol_tr, 0.05 * 1000 * np.linalg.norm(Cpred[i, :3, 3])):
            out.append({"station": int(i), "kind": "flipped_target",
                        "reason": f"flipped planar-target pose (PnP ambiguity): the measured target pose is "
                                  f"within {r_flip[i]:.3g} deg of the mirror image of the predicted one about "
                                  f"the plane perpendicular to the line of sight ({what})"})
            continue
        # does this sensor pose fit another station's robot pose? (pairing / timestamp error)
        Cj = Cpred                                               # predictions from every robot pose
        rr = np.degrees(se3.rotation_angle(C[i, :3, :3] @ np.swapaxes(Cj[:, :3, :3], -1, -2)))
        rt = 1000.0 * np.linalg.norm(C[i, :3, 3] - Cj[:, :3, 3], axis=-1)
        fit = (rr < tol_rot) & (rt < tol_tr)
        fit[i] = False
        if fit.any():
            j = int(np.flatnonzero(fit)[np.argmin(rr[fit] / tol_rot + rt[fit] / tol_tr)])
            out.append({"station": int(i), "kind": "mispaired",
                        "reason": f"sensor pose fits the robot pose of station {j + 1}, not its own: the poses "
                                  f"are paired wrongly (timestamps or order) ({what})"})
            continue
        kind = "rotation and translation" if r_rot[i] > tol_rot and r_tr[i] > tol_tr else \
            "rotation" if r_rot[i] > tol_rot else "translation"
        out.append({"station": int(i), "kind": "inconsistent",
                    "reason": f"robot and sensor poses disagree in {kind} with every other station: a wrong "
                              f"robot pose or a bad target detection ({what})"})
    return out


def _model(G, C, rf, setup, noise):
    """Jacobians ``(N, 6, p)``, residual covariances ``S`` ``(N, 6, 6)`` and residuals ``(N, 6)`` of
    every station under the refinement ``rf`` (its noise model, or the given ``noise``)."""
    from . import refinement as _refine

    P = motions.robot_poses(G, setup)
    J, Jg, Js, r = _refine._jacobians(P, C, rf.X, rf.Z, rf.scale, setup, rf.scale_std is not None)
    if rf.kind is not None:
        S = np.tensordot(rf.theta, _refine._component_matrices(rf.kind, Jg, Js), 1)
    else:
        Cg, Cs = noise.covariances(len(P))
        S = Jg @ Cg @ np.swapaxes(Jg, -1, -2) + Js @ Cs @ np.swapaxes(Js, -1, -2)
    return J, S, r


def _deviance(G, C, rf, mask, setup, noise) -> float:
    """``sum_i r_i^T S_i^-1 r_i + log det S_i`` over the stations ``mask`` under ``rf``: minus twice
    their Gaussian log-likelihood (up to a constant)."""
    _, S, r = _model(G[mask], C[mask], rf, setup, noise.subset(mask))
    sign, logdet = np.linalg.slogdet(S)
    return float(np.sum(np.einsum("ni,ni->n", r, np.linalg.solve(S, r[:, :, None])[:, :, 0]) + logdet))


def station_test(base_T_gripper: np.ndarray, cam_T_target: np.ndarray, rf, inliers: np.ndarray, *,
                 setup: str = "eye_in_hand", noise=None, family_alpha: float = FAMILY_ALPHA) -> dict:
    """Leave-one-out test of every station against the refinement ``rf`` on ``inliers``.

    With residual ``r_i``, its noise covariance ``S_i`` and ``V_i = J_i H^-1 J_i^T`` (the fit's
    uncertainty at station i, ``H`` the Gauss-Newton information), the Gauss-Markov deletion
    identities (e.g. Cook & Weisberg 1982, "Residuals and influence in regression", ch. 2;
    Koch 1999, "Parameter estimation and hypothesis testing in linear models", sec. 4.4) give,
    without refitting:

    * a station in the fit: its residual from the fit *without* it has the statistic
      ``D_i = r_i^T (S_i - V_i)^-1 r_i`` (the studentized residual), and the chi-square of the
      others is ``chi2 - D_i``, so with the level re-estimated from them
      ``t_i = D_i (dof - k) / (dof - D_i)``, ``t_i / k ~ F(k, dof - k)``;
    * a station outside the fit: ``D_i = r_i^T (S_i + V_i)^-1 r_i``, ``D_i / k ~ F(k, dof)``;
    * a given noise level: ``D_i ~ chi2(k)``.

    ``k`` is 6 less the directions the fit determines entirely (leverage 1).  The linearization
    and the estimated shape of the noise model make these approximate.  A station is ``passed``
    if its p-value is at least ``1 - (1 - family_alpha)^(1/N)`` (Sidak over N stations).
    """

    from . import refinement as _refine

    G = np.asarray(base_T_gripper, float)
    C = np.asarray(cam_T_target, float)
    n = len(G)
    J, S, r = _model(G, C, rf, setup, noise)
    V = J @ rf.covariance_full @ np.swapaxes(J, -1, -2)
    # whiten by S: the test is on the eigenvalues h of S^-1/2 V S^-1/2 (leverages)
    L = np.linalg.cholesky(S + 1e-300 * np.eye(6))
    Li = np.linalg.inv(L)
    Vw = Li @ V @ np.swapaxes(Li, -1, -2)
    rw = (Li @ r[:, :, None])[:, :, 0]
    h, U = np.linalg.eigh(0.5 * (Vw + np.swapaxes(Vw, -1, -2)))
    u = np.einsum("nki,nk->ni", U, rw) ** 2                       # squared components along U
    inl = np.asarray(inliers, bool)
    live = np.where(inl[:, None], h < 1.0 - 1e-6, True)
    denom = np.where(inl[:, None], 1.0 - h, 1.0 + h)
    D = np.sum(np.where(live, u / np.where(live, denom, 1.0), 0.0), axis=1)
    k = live.sum(1)
    dof = int(rf.noise.get("dof", 6 * inl.sum() - rf.covariance_full.shape[0])) if rf.noise_estimated else None
    if dof is None:
        p = chi2.sf(D, k)
        stat = D
    else:
        rest = dof - D
        d2 = np.maximum(dof - k, 1)
        t_in = np.where(rest > 0, D * d2 / np.where(rest > 0, rest, 1.0), np.inf)
        stat = np.where(inl, t_in, D)
        p = np.where(inl, fdist.sf(t_in / k, k, d2), fdist.sf(D / k, k, max(dof, 1)))
    alpha = 1.0 - (1.0 - family_alpha) ** (1.0 / n)
    return {"statistic": stat, "dof": k, "p_value": p, "alpha": alpha, "passed": p >= alpha}


def select(fit_on, base_T_gripper: np.ndarray, cam_T_target: np.ndarray, *, setup: str = "eye_in_hand",
           noise=None, seed: int = 0):
    """Inlier stations by refinement and :func:`station_test` until the set is stable.

    ``fit_on(mask)`` fits the stations ``mask`` and returns a dict with the refinement ``"rf"``.
    Seeded by :func:`ransac`; if that seed cannot be fitted (weak motions make minimal sets
    meaningless), the rounds start from all stations, and if no inlier set can be fitted the
    full fit is kept with ``ok=False``: robust mode never fails where the plain fit works.

    Returns ``(fit, inliers, test, ok)``.
    """

    G = np.asarray(base_T_gripper, float)
    C = np.asarray(cam_T_target, float)
    n = len(G)
    if n < MIN_STATIONS:
        raise HandEyeError(f"robust mode needs at least {MIN_STATIONS} stations to tell outliers from inliers; got {n}")
    everything = np.ones(n, bool)

    def rounds(inl):
        seen = []
        fit = None
        for _ in range(MAX_ROUNDS):
            if inl.sum() < MIN_STATIONS - 1:
                return None
            fit = fit_on(inl)
            test = station_test(G, C, fit["rf"], inl, setup=setup, noise=noise)
            new = test["passed"].copy()
            # an excluded station that fails its prediction test is re-admitted if the fit that
            # includes it passes every one of its stations (the station's own studentized test
            # included): the shape of a noise model estimated from few stations moves with every
            # station, so a borderline station is not thrown out by that shape alone, while a gross
            # outlier either fails or distorts the noise model so that good stations fail
            failing = np.flatnonzero(~new & ~inl)
            if len(failing):
                own = _deviance(G, C, fit["rf"], inl, setup, noise)
                npar = fit["rf"].covariance_full.shape[0] + (len(fit["rf"].theta) if fit["rf"].theta is not None else 0)
                gate = float(chi2.isf(1.0 - (1.0 - FAMILY_ALPHA) ** (1.0 / n), npar))
            for i in failing:
                with_i = inl.copy()
                with_i[i] = True
                try:
                    rf_i = fit_on(with_i)["rf"]
                    t_i = station_test(G, C, rf_i, with_i, setup=setup, noise=noise)
                    # ... and if it leaves the other stations' likelihood where it was (a gross
                    # outlier can blow the noise model up until it fits everything)
                    worse = _deviance(G, C, rf_i, inl, setup, noise) - own
                except (HandEyeError, np.linalg.LinAlgError):
                    continue
                new[i] = bool(t_i["passed"][with_i].all()) and worse <= gate
            if (new == inl).all():
                return fit, inl, test
            key = new.tobytes()
            if key in seen:                      # a cycle: keep the larger set of the cycle
                inl = inl | new
                fit = fit_on(inl)
                return fit, inl, station_test(G, C, fit["rf"], inl, setup=setup, noise=noise)
            seen.append(key)
            inl = new
        return fit, inl, station_test(G, C, fit["rf"], inl, setup=setup, noise=noise)

    starts = []
    try:
        starts.append(ransac(G, C, setup=setup, seed=seed)["inliers"])
    except (HandEyeError, np.linalg.LinAlgError):
        pass
    starts.append(everything)
    for start in starts:
        try:
            out = rounds(start.copy())
        except (DegenerateMotionError, HandEyeError, np.linalg.LinAlgError):
            out = None
        if out is not None:
            return (*out, True)
    fit = fit_on(everything)
    return fit, everything, station_test(G, C, fit["rf"], everything, setup=setup, noise=noise), False
