"""Leave-one-out influence of each station (simulated and on the recorded data).

Rows name their station from 1 (``"station": 1`` is the first pose of the input), as every
message, summary and report does; :class:`handeye.study.SensitivityResult` writes
``station_index_base: 1`` with them."""

from __future__ import annotations

import numpy as np

from .. import motions
from ..solve import solve_axxb
from ..errors import DegenerateMotionError, HandEyeError
from .batch import _check_geometry, CHUNK_MOTIONS, station_pairs, x_errors
from .noise import apply_noise


def _influence(G, C, X, pairs_pairing, setup, method, noise_z, base_rot, base_trans):
    """Leave-one-out Monte Carlo with common random numbers; one batch over all left-out stations."""
    N = len(G)
    T = noise_z.shape[0]
    keep = np.array([np.delete(np.arange(N), s) for s in range(N)])              # (N, N-1)
    rows, all_pairs, ok = [], [], np.ones(N, bool)
    for s in range(N):  # N small index computations (no poses): the pairs of each subset
        p = station_pairs(G[keep[s]], C[keep[s]], pairs_pairing)
        all_pairs.append(p)
        try:
            _check_geometry(G[keep[s]], C[keep[s]], p, setup)
        except DegenerateMotionError:
            ok[s] = False
    P = np.stack(all_pairs)                                                       # (N, M', 2)
    idx = np.flatnonzero(ok)
    med_r, med_t = np.empty(len(idx)), np.empty(len(idx))
    if len(idx):
        Gn, Cn = apply_noise(G, C, noise_z)                                       # (T, N, 4, 4)
        Mp = P.shape[1]
        group = max(1, CHUNK_MOTIONS // (T * Mp))      # left-out stations per batch: bounds memory
        step = max(1, CHUNK_MOTIONS // Mp)
        for g0 in range(0, len(idx), group):
            sub = idx[g0:g0 + group]                                              # (S,)
            kept = keep[sub]                                                      # (S, N-1)
            sel = np.arange(len(sub))[:, None]
            ids = np.stack([kept[sel, P[sub, :, 0]], kept[sel, P[sub, :, 1]]], -1)  # (S, M', 2) station ids
            m = motions.build(Gn, Cn, setup=setup, pairs=ids)                     # (T, S, M', 4, 4)
            A, B = m.A.reshape(-1, Mp, 4, 4), m.B.reshape(-1, Mp, 4, 4)           # (T*S, M', 4, 4)
            Xs = np.concatenate([solve_axxb(A[k:k + step], B[k:k + step], method=method, check=False)
                                 for k in range(0, len(A), step)]).reshape(T, len(sub), 4, 4)
            er, et = x_errors(Xs, X)
            med_r[g0:g0 + group] = np.median(np.linalg.norm(er, axis=-1), axis=0)
            med_t[g0:g0 + group] = np.median(np.linalg.norm(et, axis=-1), axis=0)
    for s in range(N):
        if not ok[s]:
            rows.append({"station": s + 1, "essential": True, "influence_rot": None, "influence_trans": None})
            continue
        k = int(np.searchsorted(idx, s))
        rows.append({"station": s + 1, "essential": False,
                     "median_rot_deg_without": float(med_r[k]), "median_trans_mm_without": float(med_t[k]),
                     "influence_rot": float(med_r[k] / base_rot - 1.0),
                     "influence_trans": float(med_t[k] / base_trans - 1.0)})
    rows.sort(key=lambda r: np.inf if r["essential"] else r["influence_rot"] + r["influence_trans"])
    return rows


def _data_influence(G, recorded, setup, method, pairing, X_full):
    """Change of X when each station is left out of the recorded data (batched over stations)."""
    N = len(G)
    if N < 4:
        return None
    keep = np.array([np.delete(np.arange(N), s) for s in range(N)])
    P = np.stack([station_pairs(G[k], recorded[k], pairing) for k in keep])
    sel = np.arange(N)[:, None]
    ids = np.stack([keep[sel, P[..., 0]], keep[sel, P[..., 1]]], -1)             # (N, M', 2) station ids
    try:
        Xs = solve_axxb(motions.build(G, recorded, setup=setup, pairs=ids), method=method, check=False)
    except HandEyeError:
        return None
    er, et = x_errors(Xs, X_full)
    rows = [{"station": s + 1, "change_rot_deg": float(np.linalg.norm(er[s])),
             "change_trans_mm": float(np.linalg.norm(et[s]))} for s in range(N)]
    rows.sort(key=lambda r: -(r["change_rot_deg"] + r["change_trans_mm"]))
    return rows


def _influence_reduced(G, C, X, setup, camera_z, noise_z, base_rot, base_trans, axis, camera_yaw=None):
    """Leave-one-out Monte Carlo of the 4-DOF closed form (``sensitivity(dof=4)``), common random
    numbers, every left-out station of a group of trials solved as one batch.  A station is
    essential when without it the translations no longer fix the rotation about the axis
    (median ``phi_std_deg`` above :data:`handeye.reduced.MAX_PHI_STD_DEG`) or fewer than 3 remain."""
    from ..reduced import MAX_PHI_STD_DEG
    from .batch import solve_reduced_batch
    from .results import perpendicular

    N = len(G)
    T = noise_z.shape[0]
    keep = np.array([np.delete(np.arange(N), s) for s in range(N)])              # (N, N-1)
    Gn, Cn = apply_noise(G, C, noise_z)                                           # (T, N, 4, 4)
    group = max(1, CHUNK_MOTIONS // max(N * (N - 1), 1))                          # trials per batch
    med_r, med_t, phi = np.empty((T, N)), np.empty((T, N)), np.empty((T, N))
    for t0 in range(0, T, group):
        Xs, ph = solve_reduced_batch(Gn[t0:t0 + group][:, keep], Cn[t0:t0 + group][:, keep], setup=setup,
                                     camera_z=camera_z, progress=False, camera_yaw=camera_yaw)   # (t, N, 4, 4)
        er, et = x_errors(Xs, X)
        med_r[t0:t0 + group] = np.linalg.norm(er, axis=-1)
        med_t[t0:t0 + group] = np.linalg.norm(perpendicular(et, axis), axis=-1)
        phi[t0:t0 + group] = ph
    rows = []
    for s in range(N):
        if N - 1 < 3 or not np.median(phi[:, s]) <= MAX_PHI_STD_DEG:
            rows.append({"station": s + 1, "essential": True, "influence_rot": None, "influence_trans": None})
            continue
        r, t = float(np.median(med_r[:, s])), float(np.median(med_t[:, s]))
        rows.append({"station": s + 1, "essential": False, "median_rot_deg_without": r, "median_trans_mm_without": t,
                     "influence_rot": float(r / base_rot - 1.0), "influence_trans": float(t / base_trans - 1.0)})
    rows.sort(key=lambda r: np.inf if r["essential"] else r["influence_rot"] + r["influence_trans"])
    return rows


def _data_influence_reduced(G, recorded, setup, camera_z, X_full, axis, camera_yaw=None):
    """Change of X when each station is left out of the recorded data, 4-DOF closed form (batched)."""
    from .batch import solve_reduced_batch
    from .results import perpendicular

    N = len(G)
    if N < 5:
        return None
    keep = np.array([np.delete(np.arange(N), s) for s in range(N)])
    Xs, phi = solve_reduced_batch(G[keep], recorded[keep], setup=setup, camera_z=camera_z, progress=False,
                                  camera_yaw=camera_yaw)
    if not np.all(np.isfinite(phi)):
        return None
    er, et = x_errors(Xs, X_full)
    rows = [{"station": s + 1, "change_rot_deg": float(np.linalg.norm(er[s])),
             "change_trans_mm": float(np.linalg.norm(perpendicular(et[s], axis)))} for s in range(N)]
    rows.sort(key=lambda r: -(r["change_rot_deg"] + r["change_trans_mm"]))
    return rows
