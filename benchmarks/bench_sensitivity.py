"""Sensitivity and planning benchmark: writes the "sensitivity" section of docs/benchmarks.md.

    PYTHONPATH=src python benchmarks/bench_sensitivity.py [--quick]

1. Batched throughput: 10,000 Monte Carlo trials of 20 stations, closed-form solver
   (zhuang_roth), per pairing; OpenCV's calibrateHandEye (Tsai) timed interleaved in the same
   run, one call per trial, for the ratio.
2. First-order prediction versus Monte Carlo: per-axis standard deviations of X.
3. Planner: k of 200 random reachable candidates chosen by `plan` versus random choices of k,
   median X error by Monte Carlo (k = 8, 12, 20), for two candidate pools.
"""

from __future__ import annotations

import os

# One BLAS thread: on this shared 2-core machine threaded BLAS makes timings erratic.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import machine, table, write_section  # noqa: E402

import handeye  # noqa: E402
from handeye import plan, simulate  # noqa: E402
from handeye.study import DEFAULT_X, DEFAULT_Z, NoiseModel  # noqa: E402
from handeye.study import apply_noise  # noqa: E402

QUICK = False      # set by --quick in main()
NOISE = NoiseModel.from_units(robot_rot_deg=0.02, robot_trans_mm=0.1, sensor_rot_deg=0.1,
                              sensor_trans_mm=[0.3, 0.3, 1.5])
NOISE_TEXT = ("robot 0.02 deg (gripper frame) and 0.1 mm; sensor 0.1 deg and 0.3, 0.3, 1.5 mm "
              "(camera x, y, depth z), all 1 sigma per station")


def throughput() -> str:
    import cv2

    st = simulate.stations(np.random.default_rng(0), 20)
    T = 2000 if QUICK else 10_000
    T_cv = 1000 if QUICK else 2000

    def ours(pairing):
        t0 = time.perf_counter()
        r = handeye.sensitivity(st.base_T_gripper, noise=NOISE, X=st.X, Z=st.Z, trials=T, pairing=pairing,
                                influence=False, predict_first_order=False, progress=False)
        return time.perf_counter() - t0, r

    rng = np.random.default_rng(1)
    z = rng.standard_normal((T_cv, 20, 12)) * NOISE.sigmas
    Gn, Cn = apply_noise(st.base_T_gripper, st.cam_T_target, z)
    Rg, tg = Gn[..., :3, :3], Gn[..., :3, 3:]
    Rc, tc = Cn[..., :3, :3], Cn[..., :3, 3:]

    def opencv():
        t0 = time.perf_counter()
        for k in range(T_cv):
            cv2.calibrateHandEye(list(Rg[k]), list(tg[k]), list(Rc[k]), list(tc[k]), method=cv2.CALIB_HAND_EYE_TSAI)
        return (time.perf_counter() - t0) * T / T_cv

    rows = []
    times = {p: [] for p in ("strided", "all", "reference")}
    cv_times = []
    results = {}
    for _ in range(2):  # interleaved, best of two
        for p in times:
            dt, r = ours(p)
            times[p].append(dt)
            results[p] = r
            cv_times.append(opencv())
    cv_best = min(cv_times)
    for p, ts in times.items():
        r = results[p]
        best = min(ts)
        rows.append([p, r.n_motions, T, f"{best:.2f}", f"{cv_best / best:.1f}x",
                     "yes" if best < 2.0 else "no", float(np.median(r.rot_deg)), float(np.median(r.trans_mm))])
    md = [f"### Batched Monte Carlo throughput ({T:,} trials x 20 stations, zhuang_roth)", "",
          f"Whole `handeye.sensitivity` call (noise draw, motions, solve, errors; no influence or prediction), "
          f"best of 2 interleaved runs.  OpenCV = `cv2.calibrateHandEye` (Tsai) called once per trial, "
          f"{T_cv} calls timed and scaled to {T:,}, best {cv_best:.2f} s.  One BLAS thread; load average "
          f"at start {os.getloadavg()[0]:.1f} on 2 cores shared with other jobs.",
          "", table(["pairing", "motions/trial", "trials", "time [s]", "speed-up vs OpenCV loop", "< 2 s",
                     "median rot err [deg]", "median trans err [mm]"], rows)]
    return "\n".join(md)


def prediction_vs_mc() -> tuple[str, float]:
    T = 3000 if QUICK else 10_000
    cases = []
    rng = np.random.default_rng(5)
    for n in (8, 12, 20):
        s = simulate.stations(rng, n)
        cases.append((f"look-at, {n} stations, eye-in-hand", s.base_T_gripper, s.X, s.Z, "eye_in_hand", NOISE))
    s = simulate.stations(rng, 12, setup="eye_to_hand")
    cases.append(("look-at, 12 stations, eye-to-hand", s.base_T_gripper, s.X, s.Z, "eye_to_hand", NOISE))
    s = simulate.stations(rng, 12)
    for f in (5.0, 20.0):
        cases.append((f"look-at, 12 stations, noise x{f:g}", s.base_T_gripper, s.X, s.Z, "eye_in_hand", NOISE.scaled(f)))
    rows, worst_realistic = [], 0.0
    for name, G, X, Z, setup, nz in cases:
        r = handeye.sensitivity(G, noise=nz, X=X, Z=Z, setup=setup, trials=T, seed=1, influence=False, progress=False)
        p = r.prediction
        ratio = np.concatenate([r.rot_axis_deg.std(0) / p.std_rot_deg, r.trans_axis_mm.std(0) / p.std_trans_mm])
        dev = float(np.abs(ratio - 1).max())
        if "noise x" not in name:
            worst_realistic = max(worst_realistic, dev)
        rows.append([name, " ".join(f"{v:.3f}" for v in p.std_rot_deg), " ".join(f"{v:.3f}" for v in r.rot_axis_deg.std(0)),
                     " ".join(f"{v:.3f}" for v in p.std_trans_mm), " ".join(f"{v:.3f}" for v in r.trans_axis_mm.std(0)),
                     f"{100 * dev:.1f}%", "yes" if dev <= 0.15 else "no"])
    md = ["### First-order prediction versus Monte Carlo", "",
          f"Per-axis standard deviation of X's error (rotation about, translation along gripper x, y, z; base "
          f"frame for eye-to-hand), {T:,} trials, zhuang_roth, all pairs.  Noise: {NOISE_TEXT}; the last two "
          "rows scale it to show where the linearization stops holding.", "",
          table(["geometry", "predicted rot std [deg]", "MC rot std [deg]", "predicted trans std [mm]",
                 "MC trans std [mm]", "max deviation", "within 15%"], rows)]
    return "\n".join(md), worst_realistic


def _mc_median(G, trials, seed):
    r = handeye.sensitivity(G, noise=NOISE, X=DEFAULT_X, Z=DEFAULT_Z, trials=trials, seed=seed, influence=False,
                            predict_first_order=False, progress=False)
    return r.rot_deg, r.trans_mm


def planner() -> tuple[str, list]:
    bounds = [[-0.5, 1.5], [-1.0, 1.0], [-1.0, 1.0]]
    T_plan = 2000 if QUICK else 5000
    n_random, T_random = (10, 200) if QUICK else (25, 400)
    pools = [("roll +-180 deg", dict(roll_deg=180.0)), ("roll +-45 deg", dict(roll_deg=45.0))]
    rows, verdicts = [], []
    for pool_name, kw in pools:
        cand = plan.generate_candidates(200, X=DEFAULT_X, Z=DEFAULT_Z, bounds=bounds, seed=3, cone_deg=45.0,
                                        distance=(0.3, 0.7), **kw)
        for k in (8, 12, 20):
            t0 = time.perf_counter()
            ch = plan.choose_poses(cand, k, X=DEFAULT_X, Z=DEFAULT_Z, noise=NOISE, bounds=bounds, exchange_passes=4)
            t_plan = time.perf_counter() - t0
            pr, pt = _mc_median(ch.base_T_gripper, T_plan, 11)
            rng = np.random.default_rng(100 + k)
            rr, rt = [], []
            for j in range(n_random):
                idx = rng.choice(len(cand), k, replace=False)
                try:
                    a, b = _mc_median(cand[idx], T_random, 1000 + j)
                except handeye.HandEyeError:
                    continue
                rr.append(a)
                rt.append(b)
            rr, rt = np.concatenate(rr), np.concatenate(rt)
            red_r = 1 - np.median(pr) / np.median(rr)
            red_t = 1 - np.median(pt) / np.median(rt)
            met = red_r >= 0.30 and red_t >= 0.30
            verdicts.append(met)
            rows.append([pool_name, k, f"{t_plan:.1f}", float(np.median(pr)), float(np.median(rr)), f"{100 * red_r:.0f}%",
                         float(np.median(pt)), float(np.median(rt)), f"{100 * red_t:.0f}%", "yes" if met else "no"])
    md = ["### Planner versus random choice", "",
          "200 candidates generated by `plan.generate_candidates` (gripper inside the box x -0.5..1.5, y, z "
          "-1..1 m; camera 0.3-0.7 m from the target inside a 45 deg cone about its normal, looking at it; "
          "roll about the optical axis uniform in the stated range), X and Z = `study.DEFAULT_X/Z`. "
          f"`plan.choose_poses(k, exchange_passes=4)` versus {n_random} random k-subsets of the same candidates.  "
          f"Medians of X's error by Monte Carlo with zhuang_roth, all pairs ({T_plan:,} trials for the plan, "
          f"{n_random} x {T_random} pooled for the random subsets).  Noise: {NOISE_TEXT}.  Target: both medians "
          "at least 30% lower.", "",
          table(["candidate pool", "k", "plan time [s]", "plan rot [deg]", "random rot [deg]", "reduction",
                 "plan trans [mm]", "random trans [mm]", "reduction", "target met"], rows)]
    return "\n".join(md), verdicts


def main(argv=None) -> None:
    global QUICK
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 epilog="Writes the 'sensitivity' section of docs/benchmarks.md.")
    ap.add_argument("--quick", action="store_true", help="reduced trials (a smoke run; the section says so)")
    QUICK = ap.parse_args(argv).quick
    warnings.simplefilter("ignore")
    t0 = time.perf_counter()
    parts = [f"Machine: {machine()}." + (" QUICK run (reduced trials)." if QUICK else ""), ""]
    tp = throughput()
    print(tp, flush=True)
    pv, worst = prediction_vs_mc()
    print(pv, flush=True)
    pl, verdicts = planner()
    print(pl, flush=True)
    parts += [tp, "", pv, "", pl, "",
              f"Summary: predicted vs Monte Carlo std at realistic noise agree within {100 * worst:.1f}% "
              f"({'met' if worst <= 0.15 else 'NOT met'}); planner target met for {sum(verdicts)} of "
              f"{len(verdicts)} (pool, k) cases.  Total benchmark time {time.perf_counter() - t0:.0f} s.  "
              "Re-run: `PYTHONPATH=src python benchmarks/bench_sensitivity.py`."]
    write_section("sensitivity", "## Sensitivity and planning (issue 5)\n\n" + "\n".join(parts))


if __name__ == "__main__":
    main()
