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
   scale check) against one ``cv2.calibrateHandEye`` PARK call; the leave-one-out
   cross-validation is computed when the result's ``cross_validation`` is first read, timed as its
   own call (``calibrate(G, C).cross_validation``), and the default with the numba kernels forced
   (``HANDEYE_KERNELS=numba``, compiled before the timing) when numba is installed.
4. ``handeye.sensitivity``: 10,000 trials x 20 stations, all pairs (no influence, no prediction),
   against an OpenCV loop (TSAI, one call per trial; 1,000 calls timed and scaled).
5. ``calibrate`` with the defaults on 1,000,000 stations given as arrays (``--large N``; one run
   in a fresh process, with ``HANDEYE_KERNELS=auto``: the numba kernels when installed), and the
   same with ``HANDEYE_KERNELS=numpy`` (``--large-numpy N``); the kernels' first-use compile time
   with an empty cache.
6. ``handeye --help`` in a fresh process against ``python -c "import numpy"``.

Rows 1-3 are medians over ``--reps`` interleaved repetitions (every call once per repetition, in a
shuffled order), rows 4 and 6 medians of interleaved repetitions as well.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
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
from handeye.refinement import _kernels as kernels  # noqa: E402
from _report import machine, table, write_section  # noqa: E402

CV = {"TSAI": cv2.CALIB_HAND_EYE_TSAI, "PARK": cv2.CALIB_HAND_EYE_PARK, "HORAUD": cv2.CALIB_HAND_EYE_HORAUD,
      "ANDREFF": cv2.CALIB_HAND_EYE_ANDREFF, "DANIILIDIS": cv2.CALIB_HAND_EYE_DANIILIDIS}
NAMESAKES = {"tsai_lenz": "TSAI", "park_martin": "PARK", "horaud": "HORAUD", "andreff": "ANDREFF",
             "daniilidis": "DANIILIDIS"}
TARGET_RATIO = 10.0
NUMPY = "python -c 'import numpy'"


def with_kernels(mode: str, f, *a, **k):
    """``f(*a, **k)`` with ``HANDEYE_KERNELS=mode`` (read by the refinement at every call)."""
    old = os.environ.get(kernels.ENV)
    os.environ[kernels.ENV] = mode
    try:
        return f(*a, **k)
    finally:
        if old is None:
            del os.environ[kernels.ENV]
        else:
            os.environ[kernels.ENV] = old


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
    # the leave-one-out cross-validation is computed when the result's field is first read
    calls["calibrate (default), cross-validation read"] = lambda: handeye.calibrate(G, C).cross_validation
    if kernels.numba_available():
        calls["calibrate (default), numba kernels"] = lambda: with_kernels("numba", handeye.calibrate, G, C)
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


def large_row(n: int, mode: str = "auto"):
    """Default ``calibrate`` on ``n`` simulated stations with ``HANDEYE_KERNELS=mode``, in a fresh
    process (so that the peak memory is this call's): wall, CPU, peak MB, result, X error."""
    code = f"""
import os, sys, time, json, resource, warnings
os.environ["{kernels.ENV}"] = "{mode}"
import numpy as np, handeye
from handeye import simulate, se3
rng = np.random.default_rng(3)
st = simulate.add_noise(rng, simulate.stations(rng, {n}), robot_rot=1e-4, sensor_rot=1e-3, sensor_trans=1e-3)
warnings.simplefilter("ignore")
t0, c0 = time.perf_counter(), time.process_time()
res = handeye.calibrate(st.base_T_gripper, st.cam_T_target)
wall, cpu = time.perf_counter() - t0, time.process_time() - c0
er, et = se3.pose_error(res.X, st.X)
print(json.dumps(dict(wall=wall, cpu=cpu, rss=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                      motions=int(res.n_motions), pairing=res.pairing, err=[float(er), float(et)])))
"""
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    out = subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


#: What the numbers say (written from the runs recorded in docs/benchmarks.md; see the note of issue 14).
READING = """**Reading.**  All pairs cost O(N) (docs/allpairs.md): the Monte Carlo row solves 20
stations per trial instead of 190 motions.  The closed-form path converts each station rotation
once (the motions' quaternions are products of the stations'), takes the observability, Lemma 2's
noise test and the off-axis scatter from station sums and the 4 x 4 quaternion moment, fits the
outlier check's N leave-one-out problems in one batched step, and calls no scipy `Rotation`; what
is left of `calibrate(refine=False)` is a flat profile of about fifteen diagnostics (the outlier
check, the motion statistics, the scale check's jackknife, the sign-consistent Zhuang-Roth sums,
the planarity test, pose validation, ...), each a few dozen numpy calls of 1-2 us.  Keeping every
diagnostic, numpy's call overhead puts its floor near 1.5-2 ms, an order of magnitude above 10x
OpenCV; reaching that would take the whole diagnostic chain compiled, and numba's import (about
half a second in a fresh process) does not pay back on tens of stations, so small calibrations
stay on numpy.  The default `calibrate` spends most of its time in its two maximum-likelihood
refinements with estimated noise (the fit, and the scale check's refit with the scale free, which
was kept because taking the scale's error from the first fit moved it by up to 0.4 sigma); each
runs about twenty restricted-likelihood evaluations of some 25 array operations, now from one pass
over the stations for every REML sum, with Kenward-Roger's B only ever contracted with the
component weights.  The leave-one-out cross-validation is computed when the result's
`cross_validation` is first read (by the summary, the result file, the report); the table shows
the default with and without it.  Large inputs: the refinement's per-station arithmetic (model and
Jacobians, the residual covariances' factors, the Gauss-Newton, REML and Kenward-Roger sums) runs in
compiled station-by-station kernels with numba (`pip install "handeye[fast]"`; `HANDEYE_KERNELS`
chooses, `auto` from 10,000 stations), equal to the numpy path to rounding (tests/test_refine_kernels.py);
about half of what remains at 1,000,000 stations is the closed form and its diagnostics on the
4 N strided motions, and the kernels' REML sums run some 5,000 multiply-adds per station and
iteration, so under 30 s is not reached."""

COMPILE_N = 6000


def compile_row() -> tuple:
    """Wall seconds of two fresh processes calibrating ``COMPILE_N`` stations with numba forced: the
    first with an empty kernel cache (``NUMBA_CACHE_DIR``), the second with the cache it left."""
    import tempfile

    code = f"""
import os, warnings
import numpy as np, handeye
from handeye import simulate
rng = np.random.default_rng(3)
st = simulate.add_noise(rng, simulate.stations(rng, {COMPILE_N}), robot_rot=1e-4, sensor_rot=1e-3, sensor_trans=1e-3)
warnings.simplefilter("ignore")
handeye.calibrate(st.base_T_gripper, st.cam_T_target)
"""
    with tempfile.TemporaryDirectory() as d:
        env = dict(os.environ, PYTHONPATH=str(ROOT / "src"), NUMBA_CACHE_DIR=d, **{kernels.ENV: "numba"})
        out = []
        for _ in range(2):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True)
            out.append(time.perf_counter() - t0)
    return tuple(out)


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
    ap.add_argument("--large-numpy", type=int, default=1_000_000,
                    help="stations of the numpy-kernel run of row 5 (0: skip; only when numba is installed)")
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
    large, large_np, compile_s = None, None, None
    if args.large:
        if kernels.numba_available():
            compile_s = compile_row()
        large = large_row(args.large, "auto")
        how = "numba kernels" if kernels.numba_available() and args.large >= kernels.NUMBA_MIN_STATIONS else "numpy"
        summary.append([f"{args.large:,} stations from arrays, default `calibrate` ({how})",
                        f"{large['cpu']:.1f} s CPU ({large['wall']:.1f} s wall)", "under 30 s (at 1,000,000)",
                        "met" if large["cpu"] < 30.0 and args.large >= 1_000_000 else "not met"])
        if args.large_numpy and how != "numpy":
            large_np = large_row(args.large_numpy, "numpy")
            summary.append([f"{args.large_numpy:,} stations, the same with `HANDEYE_KERNELS=numpy` (no numba)",
                            f"{large_np['cpu']:.1f} s CPU ({large_np['wall']:.1f} s wall)", "under 30 s (at 1,000,000)",
                            "met" if large_np["cpu"] < 30.0 and args.large_numpy >= 1_000_000 else "not met"])
    su = startup_row(args.startup_reps)
    rh = su["handeye --help"] / su[NUMPY]
    summary.append(["`handeye --help` (fresh process)", f"{1e3 * su['handeye --help']:.0f} ms = {rh:.2f} x "
                    f"`python -c 'import numpy'` ({1e3 * su[chr(112) + 'ython -c ' + chr(39) + 'import numpy' + chr(39)]:.0f} ms)",
                    "the cost of importing numpy", "met" if rh <= 1.1 else "not met"])

    rows1 = [[k, us(k)] for k in sorted(t, key=t.get) if k.startswith("cv2") or k.startswith("calibrate (")
             or k == "calibrate(refine=False)"]
    label = f" ({args.label})" if args.label else ""
    large_txt = ""
    for n, lr, mode in ((args.large, large, "auto"), (args.large_numpy, large_np, "numpy")):
        if lr:
            er, et = lr["err"]
            large_txt += (f"\n\n{n:,} stations (simulated look-at views, robot 1e-4 rad, sensor 1e-3 rad / 1 mm "
                          f"noise), `calibrate(G, C)` with the defaults and `HANDEYE_KERNELS={mode}`, in a fresh process: "
                          f"{lr['cpu']:.1f} s CPU, {lr['wall']:.1f} s wall, peak memory of that process {lr['rss']:.0f} MB, "
                          f"{lr['motions']:,} motions for the closed form ({lr['pairing']} pairing), X error "
                          f"{er:.2g} deg / {et:.2g} mm.")
    if compile_s:
        large_txt += (f"  The numba kernels are compiled on their first use and cached on disk: a fresh process "
                      f"calibrating {COMPILE_N:,} stations with `HANDEYE_KERNELS=numba` took {compile_s[0]:.1f} s wall "
                      f"with an empty cache and {compile_s[1]:.1f} s with the cache it left.")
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

{READING}

Run: `PYTHONPATH=src python benchmarks/bench_speed.py --reps {args.reps} --large {args.large} --large-numpy {args.large_numpy}`
({time.perf_counter() - t_start:.0f} s).
"""
    write_section("speed" + (f"-{args.label}" if args.label else ""), md)
    print(md)


if __name__ == "__main__":
    main()
