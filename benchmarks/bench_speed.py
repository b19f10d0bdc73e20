"""Speed against OpenCV: every row of issue 14's table in one run.  Writes the "speed" section.

    PYTHONPATH=src python benchmarks/bench_speed.py [--reps 200] [--large 1000000] [--label after]

One BLAS thread (``OPENBLAS_NUM_THREADS=OMP_NUM_THREADS=MKL_NUM_THREADS=1``, set below before
numpy is imported): on the shared 2-core machine threaded BLAS makes timings erratic, and
OpenCV's own loops are single-threaded.  Rows:

1. ``calibrate(refine=False)`` (closed form on all pairs, with validation, Lemma 2, half-turn
   check, Z and residuals) against the fastest of OpenCV's five ``calibrateHandEye`` methods, on
   the same 20 absolute poses (OpenCV forms the 190 pairs itself).
2. Each classic closed form, ``calibrate(method=m, refine=False)`` and ``solve_axxb`` on the 190
   motions, against its OpenCV namesake.
3. The default ``calibrate`` (closed form, ML refinement with estimated noise, covariance,
   scale check, leave-one-out cross-validation) against one ``cv2.calibrateHandEye`` PARK call.
4. ``handeye.sensitivity``: 10,000 trials x 20 stations, all pairs (no influence, no prediction),
   against an OpenCV loop (TSAI, one call per trial; 1,000 calls timed and scaled).
5. ``calibrate`` with the defaults on 1,000,000 stations given as arrays (``--large N``; one run).
6. ``handeye --help`` in a fresh process against ``python -c "import numpy"``.

Rows 1-3 are medians over ``--reps`` interleaved repetitions (every call once per repetition, in a
shuffled order), rows 4 and 6 medians of interleaved repetitions as well.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(ROOT / "src"))

import cv2  # noqa: E402

import handeye  # noqa: E402
from handeye import motions, se3, simulate  # noqa: E402
from _report import machine, table, write_section  # noqa: E402

CV = {"TSAI": cv2.CALIB_HAND_EYE_TSAI, "PARK": cv2.CALIB_HAND_EYE_PARK, "HORAUD": cv2.CALIB_HAND_EYE_HORAUD,
      "ANDREFF": cv2.CALIB_HAND_EYE_ANDREFF, "DANIILIDIS": cv2.CALIB_HAND_EYE_DANIILIDIS}
NAMESAKES = {"tsai_lenz": "TSAI", "park_martin": "PARK", "horaud": "HORAUD", "andreff": "ANDREFF",
             "daniilidis": "DANIILIDIS"}
TARGET_RATIO = 10.0
NUMPY = "python -c 'import numpy'"


def cv_call(G, C, flag):
    Rg, tg, Rc, tc = list(G[:, :3, :3]), list(G[:, :3, 3]), list(C[:, :3, :3]), list(C[:, :3, 3])
    return lambda: cv2.calibrateHandEye(Rg, tg, Rc, tc, method=flag)


#: The clock of every in-process timing: CPU time of this process (``time.process_time``).  On
#: the shared machine wall time also counts the time the process waits for a core, which other
#: jobs' load inflates unevenly (Python-level code more than OpenCV's C++); CPU time does not.
#: Every call here is single-threaded (one BLAS thread), so CPU time is its running time.
clock = time.process_time


def interleaved(calls: dict, reps: int, rng) -> dict:
    """Median seconds (CPU time) per call; every call once per repetition, in a fresh random order."""
    names = list(calls)
    times = {k: [] for k in names}
    for f in calls.values():
        f()
    for _ in range(reps):
        for k in rng.permutation(names):
            t0 = clock()
            calls[k]()
            times[k].append(clock() - t0)
    return {k: float(np.median(v)) for k, v in times.items()}


def closed_forms(reps: int, rng):
    st = simulate.add_noise(rng, simulate.stations(rng, 20), sensor_rot=np.radians(0.1), sensor_trans=1e-3)
    G, C = st.base_T_gripper, st.cam_T_target
    A, B, _ = motions.motions_from_poses(G, C, pairing="all")
    calls = {f"cv2 {k}": cv_call(G, C, f) for k, f in CV.items()}
    calls["calibrate(refine=False)"] = lambda: handeye.calibrate(G, C, refine=False)
    for m in NAMESAKES:
        calls[f"calibrate {m}"] = lambda m=m: handeye.calibrate(G, C, method=m, refine=False)
        calls[f"solve_axxb {m}"] = lambda m=m: handeye.solve_axxb(A, B, method=m)
    calls["calibrate (default)"] = lambda: handeye.calibrate(G, C)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t = interleaved(calls, reps, rng)
        X_default = handeye.calibrate(G, C)
        X_closed = handeye.calibrate(G, C, refine=False)
    err = {"default": se3.pose_error(X_default.X, st.X), "closed": se3.pose_error(X_closed.X, st.X)}
    return t, err, (G, C)


def refinement_iterations(G, C) -> list:
    """Iterations of each maximum-likelihood refinement inside one default ``calibrate`` (the fit,
    then the scale check's refit with the scale free), counted by wrapping the one ``refine``."""
    from handeye import refinement
    from handeye.refinement import solver

    real, counts = solver.refine, []

    def counted(*a, **k):
        rf = real(*a, **k)
        counts.append(rf.n_iterations)
        return rf

    refinement.refine = solver.refine = counted
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            handeye.calibrate(G, C)
    finally:
        refinement.refine = solver.refine = real
    return counts


def arm_row(reps: int, rng):
    """Default ``calibrate`` on 10 arm stations with kinematic error and PnP-like noise (the
    scenario of ``benchmarks/bench_validate.py``), the data real calibrations look like."""
    data_rng = np.random.default_rng(110)
    st = simulate.add_pnp_noise(data_rng, simulate.arm_stations(data_rng, 10), sensor_rot=float(np.radians(0.05)),
                                sensor_trans=2e-4)
    G, C = st.base_T_gripper, st.cam_T_target
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t = interleaved({"calibrate (default), arm + PnP, 10 stations": lambda: handeye.calibrate(G, C),
                         "cv2 PARK, arm + PnP, 10 stations": cv_call(G, C, CV["PARK"])}, reps, rng)
    return t, refinement_iterations(G, C)


def sensitivity_row(reps: int):
    st = simulate.stations(np.random.default_rng(0), 20)
    noise = handeye.Noise.from_units(robot_rot_deg=0.02, robot_trans_mm=0.1, sensor_rot_deg=0.1,
                                     sensor_trans_mm=[0.3, 0.3, 1.5])
    T, T_cv = 10_000, 1000
    rng = np.random.default_rng(1)
    from handeye.study import apply_noise

    Gn, Cn = apply_noise(st.base_T_gripper, st.cam_T_target, noise.draw(rng, (T_cv, 20)))
    lists = [(list(Gn[k, :, :3, :3]), list(Gn[k, :, :3, 3]), list(Cn[k, :, :3, :3]), list(Cn[k, :, :3, 3]))
             for k in range(T_cv)]
    ours, cv, res = [], [], None
    for _ in range(reps):
        t0 = clock()
        res = handeye.sensitivity(st.base_T_gripper, noise=noise, X=st.X, Z=st.Z, trials=T, pairing="all",
                                  influence=False, predict_first_order=False, progress=False)
        ours.append(clock() - t0)
        t0 = clock()
        for a in lists:
            cv2.calibrateHandEye(*a, method=cv2.CALIB_HAND_EYE_TSAI)
        cv.append((clock() - t0) * T / T_cv)
    return float(np.median(ours)), float(np.median(cv)), res


def large_row(n: int):
    rng = np.random.default_rng(3)
    st = simulate.add_noise(rng, simulate.stations(rng, n), robot_rot=1e-4, sensor_rot=1e-3, sensor_trans=1e-3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0, c0 = time.perf_counter(), clock()
        res = handeye.calibrate(st.base_T_gripper, st.cam_T_target)
        wall, cpu = time.perf_counter() - t0, clock() - c0
    import resource

    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return wall, cpu, rss, res, se3.pose_error(res.X, st.X)


def startup_row(reps: int):
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    cmds = {"handeye --help": [sys.executable, "-m", "handeye", "--help"],
            "python -c 'import numpy'": [sys.executable, "-c", "import numpy"],
            "python -c 'import handeye'": [sys.executable, "-c", "import handeye"]}
    times = {k: [] for k in cmds}
    for _ in range(reps):
        for k, c in cmds.items():
            t0 = time.perf_counter()
            subprocess.run(c, env=env, check=True, capture_output=True)
            times[k].append(time.perf_counter() - t0)
    return {k: float(np.median(v)) for k, v in times.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=200)
    ap.add_argument("--sensitivity-reps", type=int, default=3)
    ap.add_argument("--startup-reps", type=int, default=9)
    ap.add_argument("--large", type=int, default=1_000_000, help="stations of row 5 (0: skip)")
    ap.add_argument("--label", default="", help="a word for the section heading (e.g. before / after)")
    args = ap.parse_args()
    t_start = time.perf_counter()
    load = os.getloadavg()[0]
    rng = np.random.default_rng(2026)

    t, err, poses20 = closed_forms(args.reps, rng)
    cv_fast = min((v, k) for k, v in t.items() if k.startswith("cv2"))
    us = lambda k: 1e6 * t[k]  # noqa: E731
    summary = []        # (row, measured, target, met)
    r1 = cv_fast[0] / t["calibrate(refine=False)"]
    summary.append(["`calibrate(refine=False)` vs OpenCV's fastest (" + cv_fast[1] + ")", f"{r1:.2f}x faster",
                    "10x faster", "met" if r1 >= TARGET_RATIO else "not met"])
    rows2 = []
    for m, cvn in NAMESAKES.items():
        rc, rs = t[f"cv2 {cvn}"] / t[f"calibrate {m}"], t[f"cv2 {cvn}"] / t[f"solve_axxb {m}"]
        rows2.append([m, us(f"calibrate {m}"), us(f"solve_axxb {m}"), f"{cvn}", us(f"cv2 {cvn}"), f"{rc:.2f}x",
                      f"{rs:.2f}x"])
    lo = min(t[f"cv2 {c}"] / t[f"calibrate {m}"] for m, c in NAMESAKES.items())
    hi = max(t[f"cv2 {c}"] / t[f"calibrate {m}"] for m, c in NAMESAKES.items())
    summary.append(["each classic closed form (`calibrate(method=m, refine=False)`) vs its OpenCV namesake",
                    f"{lo:.2f}x-{hi:.2f}x faster", "10x faster", "met" if lo >= TARGET_RATIO else "not met"])
    r3 = t["cv2 PARK"] / t["calibrate (default)"]
    summary.append(["default `calibrate` (closed form + ML refinement + covariance) vs one OpenCV PARK call",
                    f"{r3:.3g}x " + ("faster" if r3 >= 1 else f"(i.e. {1 / r3:.2f}x slower)"), "faster",
                    "met" if r3 >= 1 else "not met"])

    t_arm, it_arm = arm_row(max(10, args.reps // 3), rng)
    it_look = refinement_iterations(*poses20)
    ts, tcv, sres = sensitivity_row(args.sensitivity_reps)
    summary.append(["`handeye.sensitivity`, 10,000 trials x 20 stations, all pairs", f"{ts:.2f} s "
                    f"({tcv / ts:.1f}x faster than the OpenCV loop, {tcv:.1f} s)", "under 1 s",
                    "met" if ts < 1.0 else "not met"])
    large = None
    if args.large:
        wall, cpu, rss, lres, lerr = large_row(args.large)
        large = (wall, cpu, rss, lres, lerr)
        summary.append([f"{args.large:,} stations from arrays, default `calibrate`", f"{cpu:.1f} s CPU ({wall:.1f} s wall)",
                        "under 30 s (at 1,000,000)", "met" if cpu < 30.0 and args.large >= 1_000_000 else "not met"])
    su = startup_row(args.startup_reps)
    rh = su["handeye --help"] / su[NUMPY]
    summary.append(["`handeye --help` (fresh process)", f"{1e3 * su['handeye --help']:.0f} ms = {rh:.2f} x "
                    f"`python -c 'import numpy'` ({1e3 * su[chr(112) + 'ython -c ' + chr(39) + 'import numpy' + chr(39)]:.0f} ms)",
                    "the cost of importing numpy", "met" if rh <= 1.1 else "not met"])

    rows1 = [[k, us(k)] for k in sorted(t, key=t.get) if k.startswith("cv2") or k.startswith("calibrate (")
             or k == "calibrate(refine=False)"]
    label = f" ({args.label})" if args.label else ""
    large_txt = ""
    if large:
        wall, cpu, rss, lres, (er, et) = large
        large_txt = (f"\n\n{args.large:,} stations (simulated look-at views, robot 1e-4 rad, sensor 1e-3 rad / 1 mm "
                     f"noise), `calibrate(G, C)` with the defaults: {cpu:.1f} s CPU, {wall:.1f} s wall, peak memory "
                     f"of the benchmark process {rss:.0f} MB, {lres.n_motions:,} motions for the closed form "
                     f"({lres.pairing} pairing), X error {float(er):.2g} deg / {float(et):.2g} mm.")
    md = f"""## Speed against OpenCV (issue 14, `benchmarks/bench_speed.py`){label}

{machine()}.  One BLAS thread (`OPENBLAS_NUM_THREADS=OMP_NUM_THREADS=MKL_NUM_THREADS=1`, set
before numpy is imported); load average {load:.1f} at the start on 2 cores shared with other jobs.
Times are CPU time of the process (`time.process_time`; every call is single-threaded), which the
other jobs' load does not inflate as it does wall time.  20 look-at stations with camera noise
0.1 deg / 1 mm; rows 1-3 are medians of {args.reps} interleaved repetitions (every call once per
repetition, shuffled order), the same data for every call.  Ratios are OpenCV's median time
divided by ours (> 1: ours is faster).  Start-up times are wall times of fresh processes.

{table(["row of the issue", "measured", "target", "verdict"], summary)}

### Closed forms and the default calibration at 20 stations (median microseconds)

{table(["call", "median [us]"], rows1)}

| method | `calibrate(method=m, refine=False)` [us] | `solve_axxb` on 190 motions [us] | OpenCV | OpenCV [us] | speed-up: calibrate | speed-up: solve_axxb |
|---|---|---|---|---|---|---|
""" + "\n".join("| " + " | ".join(f"{v:.4g}" if isinstance(v, float) else str(v) for v in r) + " |" for r in rows2) + f"""

Errors of X on these data: closed form {float(err['closed'][0]):.3g} deg / {float(err['closed'][1]):.3g} mm,
default (refined) {float(err['default'][0]):.3g} deg / {float(err['default'][1]):.3g} mm.

Default `calibrate` on 10 arm stations with kinematic error and PnP-like noise (the scenario of
`benchmarks/bench_validate.py`; median of {max(10, args.reps // 3)} interleaved repetitions):
{1e3 * t_arm["calibrate (default), arm + PnP, 10 stations"]:.1f} ms, cv2 PARK on the same poses
{1e3 * t_arm["cv2 PARK, arm + PnP, 10 stations"]:.2f} ms.  Iterations of the two maximum-likelihood
refinements in one default `calibrate` (the fit; the scale check's refit with the scale free):
{" + ".join(map(str, it_look))} on the 20 look-at stations, {" + ".join(map(str, it_arm))} on these
10 arm stations.

### Monte Carlo, large input, start-up

`handeye.sensitivity(G, noise=..., X=X, Z=Z, trials=10000, pairing="all", influence=False,
predict_first_order=False)`: median of {args.sensitivity_reps} runs {ts:.2f} s ({sres.n_motions} motions per
trial, median rotation error {float(np.median(sres.rot_deg)):.4g} deg); OpenCV TSAI loop, 1,000 calls
scaled to 10,000, interleaved with it: {tcv:.2f} s.{large_txt}

Start-up, median of {args.startup_reps} fresh processes each (interleaved): `handeye --help`
{1e3 * su['handeye --help']:.0f} ms, `python -c "import handeye"` {1e3 * su["python -c 'import handeye'"]:.0f} ms,
`python -c "import numpy"` {1e3 * su["python -c 'import numpy'"]:.0f} ms.

**Reading.**  All pairs cost O(N) (docs/allpairs.md): the Monte Carlo row solves 20
stations per trial instead of 190 motions.  The refinement's variance components (REML) are
updated by Fisher scoring far from the optimum and by Newton steps with the observed (or
average) information near it, with no step along directions the data cannot tell apart
(`handeye.refinement.variance._reml_newton_step_columns`); the old scoring alone converged
linearly, by a factor of only about 0.75 per iteration when components are nearly confounded,
which is why 10 arm + PnP stations took 42 + 38 iterations (bench_validate's 286-428 ms, wall time
on the loaded machine) and now take the count above; the optimum is the same (the accuracy,
coverage and scale-check tables of bench_refine, bench_trust and bench_realdata re-run at small
trial counts are unchanged).  What is not met, and why: the 20-station rows are call overhead,
not arithmetic.  `solve_axxb` alone beats its OpenCV namesakes, but `calibrate(refine=False)`
adds pose validation, Lemma 2 and its noise test, the half-turn check, Z, residuals, the
outlier-station refit and the scale check's jackknife, some 60 numpy calls of 30-100 us each,
where 10x OpenCV's TSAI would leave 0.16 ms for all of them; the default `calibrate` runs two
maximum-likelihood refinements with estimated noise (each iteration some 100 numpy calls), the
Kenward-Roger correction and the leave-one-out cross-validation, where OpenCV's PARK is one
closed form in C++.  Dropping the scale check's refit (its standard error from the first fit
with the noise held) was tried and rejected: at 8-20 stations it moved the scale by up to
0.4 of its standard deviation and changed that deviation by up to 70 %, because freeing the scale
changes the noise estimate.  Large inputs: per station and iteration the refinement makes a
few dozen batched products of 6 x 12 matrices, which numpy runs at about 1 GFlop/s here; the
memory now stays near 5-6 kB per station (one array for the pose-noise Jacobians, the REML
terms summed in blocks of 16,384 stations, the motion stacks freed before the refinement), but
1,000,000 stations under 30 s would need each pass about 5 times cheaper again (a compiled
per-station kernel), which this change does not add.

Run: `PYTHONPATH=src python benchmarks/bench_speed.py --reps {args.reps} --large {args.large}`
({time.perf_counter() - t_start:.0f} s).
"""
    write_section("speed" + (f"-{args.label}" if args.label else ""), md)
    print(md)


if __name__ == "__main__":
    main()
