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
   maximum-likelihood refinement (:func:`handeye.refine.refine`); every station is then judged
   by its Mahalanobis residual under the refined noise model, and refinement and judgement are
   repeated until the inlier set is stable.

Each rejected station gets a reason (:func:`explain`).
"""

from __future__ import annotations

import numpy as np

from . import se3, solvers
from .errors import HandEyeError
from .motions import canonical_order
from .solvers._rotation import nearest_rotation

#: Minimal set: 3 stations give 3 motions about (in general) non-parallel axes.
MINIMAL_STATIONS = 3
#: Fewest stations for which outliers can be told from inliers at all.
MIN_STATIONS = 6
#: Gate on the robust-scale-normalized squared residual of the RANSAC winner (6 dof, loose:
#: the refined Mahalanobis test decides).
RANSAC_GATE = 40.0
#: Mahalanobis gate (squared, 6 dof) under the refined noise model: chi2_6(0.9999), so that a
#: good station is rejected about once in 10^4 (gross errors lie far beyond it).
MAHALANOBIS_GATE = 27.856
#: A rejected station within this many degrees (or twice the inliers' largest rotation
#: residual) of the predicted pose's planar-ambiguity twin is called a flipped target.  The twin
#: moves with the line of sight, so noise on the translation moves it further than the pose.
FLIP_TOL_DEG = 1.0
#: Median of the norm of a 3-vector of unit normals (chi with 3 dof).
CHI3_MEDIAN = 1.5382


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

    The sampling runs in the canonical station order (:func:`handeye.motions.canonical_order`),
    so the result does not depend on the order in which stations are listed.
    """
    G = np.asarray(base_T_gripper, float)
    C = np.asarray(cam_T_target, float)
    n = len(G)
    if n < MIN_STATIONS:
        raise HandEyeError(f"robust mode needs at least {MIN_STATIONS} stations to tell outliers from inliers; got {n}")
    order = canonical_order(G, C)
    P = G if setup == "eye_in_hand" else se3.inv(G)
    tri = order[_hypotheses(n, n_hypotheses, np.random.default_rng(seed))]          # (K, 3)
    i, j = tri[:, [0, 0, 1]], tri[:, [1, 2, 2]]
    A = se3.inv(P[i]) @ P[j]
    B = C[i] @ se3.inv(C[j])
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
            mahalanobis: np.ndarray | None = None, scale: float = 1.0) -> list[dict]:
    """A reason for every rejected station.

    * ``flipped_target``: the measured target pose is far from the predicted one
      (``inv(P_i X) Z``) but close to the predicted pose's planar-ambiguity twin
      (:func:`flipped_target_pose`): the PnP picked the wrong one of its two solutions.
    * ``mispaired``: the sensor pose fits another station's robot pose: timestamps or pairing off.
    * ``inconsistent``: neither; the robot pose or the target pose is wrong (they cannot be told
      apart from the pair alone), with the rotation and translation residuals.
    """
    G = np.asarray(base_T_gripper, float)
    C = np.asarray(cam_T_target, float).copy()
    C[:, :3, 3] *= scale
    P = G if setup == "eye_in_hand" else se3.inv(G)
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
        if mahalanobis is not None:
            what += f", Mahalanobis distance {mahalanobis[i]:.3g} (gate {np.sqrt(MAHALANOBIS_GATE):.3g})"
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
