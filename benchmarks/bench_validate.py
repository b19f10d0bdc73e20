"""Validation verdicts (issue 15, part 1): are they calibrated, and do they catch a moved camera?

Writes the ``validate`` section of docs/benchmarks.md.

    PYTHONPATH=src python benchmarks/bench_validate.py              # full run
    PYTHONPATH=src python benchmarks/bench_validate.py --quick      # smoke run, not written

Scenario (as ``bench_realdata``'s "arm + PnP"): :func:`handeye.simulate.arm_stations`, a UR10e
whose true kinematics differ from the nominal ones (joint offsets 0.05 deg, link lengths
0.7 mm, twists 0.03 deg: reported poses 0.8-4 mm off, pose-dependent), plus PnP-like camera
noise (:func:`handeye.simulate.add_pnp_noise`: tilts 0.05 deg, about the optical axis 3x
smaller, lateral 0.2 mm, depth 5x larger).  Per data set: the default ``calibrate`` on N
stations, then

* ``validate`` on 10 new stations of the same robot, camera and target (consistent: should pass
  95 % of the time), and on 10 new stations after the camera moved on its mount by 2 mm and
  0.2 deg in random directions (should fail), also with ``target_moved=True`` (Z re-estimated);
* the calibration's own leave-one-out verdict (``result.cross_validation``);
* ``compare`` against a second calibration (N further stations) of the same camera (should pass)
  and of the moved camera (should fail).

Also the time of the default ``calibrate`` at 10 and 20 stations with and without the
leave-one-out cross-validation (interleaved calls, medians).
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import handeye  # noqa: E402
from handeye import se3, simulate  # noqa: E402
from handeye import validation as V  # noqa: E402
from _report import machine, table, write_section  # noqa: E402

STATIONS = (6, 8, 10, 20)
NEW = 10
TILT, LATERAL = float(np.radians(0.05)), 2e-4
MOVE_MM, MOVE_DEG = 2.0, 0.2
#: Draws of the simulated null distributions per check (the library's default is V.NULL_DRAWS; the
#: level of a simulated test is exact for any number of draws, fewer cost a little power).
DRAWS = 100


def _data(rng, n, arm_true=None, X=None, Z=None, arm=True):
    kw = {} if arm else dict(joint_offset_deg=0.0, length_mm=0.0, twist_deg=0.0)
    st = simulate.arm_stations(rng, n, arm_true=arm_true, X=X, Z=Z, **kw)
    extra = {} if arm else dict(robot_rot=float(np.radians(0.03)), robot_trans=5e-4)
    return simulate.add_pnp_noise(rng, st, sensor_rot=TILT, sensor_trans=LATERAL, **extra)


def _moved(rng, X):
    a, d = rng.normal(size=3), rng.normal(size=3)
    return se3.make(se3.rot(a, np.radians(MOVE_DEG)) @ X[:3, :3], X[:3, 3] + MOVE_MM * 1e-3 * d / np.linalg.norm(d))


def trial(rng, n, arm=True) -> dict:
    st = _data(rng, n, arm=arm)
    cal = handeye.calibrate(st.base_T_gripper, st.cam_T_target)
    Xm = _moved(rng, st.X)
    new = _data(rng, NEW, arm_true=st.arm_true, X=st.X, Z=st.Z, arm=arm)
    mov = _data(rng, NEW, arm_true=st.arm_true, X=Xm, Z=st.Z, arm=arm)
    again = _data(rng, n, arm_true=st.arm_true, X=st.X, Z=st.Z, arm=arm)
    again_m = _data(rng, n, arm_true=st.arm_true, X=Xm, Z=st.Z, arm=arm)
    cal2 = handeye.calibrate(again.base_T_gripper, again.cam_T_target)
    cal3 = handeye.calibrate(again_m.base_T_gripper, again_m.cam_T_target)
    # each calibration's model built once: its simulated calibrations (the null distributions of
    # validate and compare) are kept in it, as repeated checks of one result file would share them
    m1, m2, m3 = (V.model_of(c) for c in (cal, cal2, cal3))
    kw = dict(draws=DRAWS, seed=int(rng.integers(1 << 30)))
    v = V.validate(cal, new.base_T_gripper, new.cam_T_target, model=m1, **kw)
    w = V.validate(cal, mov.base_T_gripper, mov.cam_T_target, model=m1, **kw)
    wz = V.validate(cal, mov.base_T_gripper, mov.cam_T_target, target_moved=True, model=m1, **kw)
    return {"new_pass": v.consistent, "new_pass_q": v.p_all >= 0.05,
            "moved_caught": not w.consistent, "moved_caught_q": w.p_all < 0.05,
            "moved_caught_z": not wz.consistent, "moved_caught_z_q": wz.p_all < 0.05,
            "loo_pass": bool(cal.cross_validation["consistent"]),
            "compare_pass": not V.compare(cal, cal2, models=(m1, m2), **kw).moved,
            "compare_caught": V.compare(cal, cal3, models=(m1, m3), **kw).moved,
            "nu": v.dof_noise, "lam": v.noise_scale}


def rates(rows: list, key: str) -> tuple[float, float]:
    x = np.array([r[key] for r in rows], float)
    p = float(x.mean())
    return p, float(np.sqrt(max(p * (1 - p), 1e-12) / len(x)))


def timing(reps: int) -> list:
    """Default calibrate with and without the leave-one-out cross-validation, interleaved (the
    result's ``cross_validation`` read in both: it is computed when first read).  CPU time of the
    process (``time.process_time``), which other jobs on the machine do not inflate as they do wall time."""
    out = []
    real = V.cross_validation_of_fit
    for n in (10, 20):
        rng = np.random.default_rng(100 + n)
        st = _data(rng, n)
        t_on, t_off = [], []
        for _ in range(reps):
            V.cross_validation_of_fit = real
            t = time.process_time()
            handeye.calibrate(st.base_T_gripper, st.cam_T_target).cross_validation
            t_on.append(time.process_time() - t)
            V.cross_validation_of_fit = lambda *a, **k: None
            t = time.process_time()
            handeye.calibrate(st.base_T_gripper, st.cam_T_target).cross_validation
            t_off.append(time.process_time() - t)
        V.cross_validation_of_fit = real
        out.append([n, 1e3 * float(np.median(t_off)), 1e3 * float(np.median(t_on)),
                    float(np.median(t_on) / np.median(t_off))])
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=100, help="data sets per station count (arm scenario)")
    ap.add_argument("--exact-trials", type=int, default=60, help="data sets per station count, model-exact scenario")
    ap.add_argument("--quick", action="store_true", help="a few trials, nothing written")

    ap.add_argument("--timing-only", action="store_true",
                    help="only the cost of the cross-validation in calibrate (section validate-timing)")
    args = ap.parse_args()
    if args.timing_only:
        warnings.simplefilter("ignore")
        tim = timing(25)
        md = f"""### Cost of the leave-one-out cross-validation in every `calibrate` (re-measured)

`python benchmarks/bench_validate.py --timing-only` — {machine()}.  Default `calibrate` (arm + PnP
data), median of 25 interleaved calls each (CPU time), the result's `cross_validation` read (it is
computed when first read), with the cross-validation and with it replaced by a no-op:

{table(["stations", "calibrate without [ms]", "calibrate with [ms]", "ratio"], tim)}
"""
        write_section("validate-timing", md)
        print(md)
        return
    trials, exact = (4, 2) if args.quick else (args.trials, args.exact_trials)
    warnings.simplefilter("ignore")
    t0 = time.time()
    res = {}
    for arm, T in ((True, trials), (False, exact)):
        if T == 0:
            continue
        for n in STATIONS:
            rng = np.random.default_rng([15, n, int(arm)])
            rows = []
            for _ in range(T):
                try:
                    rows.append(trial(rng, n, arm))
                except handeye.HandEyeError as e:         # counted, not hidden
                    rows.append({"error": str(e)})
            ok = [r for r in rows if "error" not in r]
            res[(arm, n)] = (ok, len(rows) - len(ok))
            print(f"arm={arm} n={n}: " + ", ".join(f"{k} {rates(ok, k)[0]:.3f}" for k in
                  ("new_pass", "new_pass_q", "moved_caught", "moved_caught_q", "moved_caught_z", "loo_pass",
                   "compare_pass", "compare_caught")),
                  f"({time.time() - t0:.0f} s)", flush=True)
    tt = time.time() - t0
    tim = timing(3 if args.quick else 15)
    print(tim)

    def row(arm, n):
        ok, bad = res[(arm, n)]
        cells = [n, len(ok)]
        for k in ("new_pass", "new_pass_q", "loo_pass", "compare_pass", "moved_caught", "moved_caught_q",
                  "moved_caught_z", "moved_caught_z_q", "compare_caught"):
            p, se = rates(ok, k)
            cells.append(f"{p:.3f} (+-{se:.3f})")
        cells.append(f"{np.median([r['nu'] for r in ok]):.0f} / {np.median([r['lam'] for r in ok]):.3f}")
        return cells

    head = ["stations", "data sets", "validate: consistent passes", "... by Q alone", "leave-one-out passes",
            "compare: same camera passes", f"validate: moved {MOVE_MM:g} mm / {MOVE_DEG:g} deg caught", "... by Q alone",
            "... with target_moved (Z re-fit)", "... by Q alone", "compare: moved caught", "median nu / lambda"]
    exact_md = "" if not exact else f"""
### Model-exact noise (no kinematic error; isotropic robot noise 0.03 deg / 0.5 mm + the same PnP noise)

{table(head, [row(False, n) for n in STATIONS])}
"""
    md = f"""## Validation: calibrated verdicts, moved cameras caught (issue 15, `benchmarks/bench_validate.py`)

`python benchmarks/bench_validate.py --trials {trials} --exact-trials {exact}` — {machine()}; {tt:.0f} s.
Scenario: see the script's docstring (an arm with kinematic error plus PnP-like noise; the
verdicts at level 0.05, so a calibrated "passes" is 0.95).  Each validation uses {NEW} new
stations; "moved" moves the camera on its mount by {MOVE_MM:g} mm and {MOVE_DEG:g} deg in random
directions; +- is the binomial standard error.  `validate`'s verdict combines two statistics
(docs/validation.md): Q, the summed Mahalanobis distance of the new stations, and T, the part of
Q that a change of the calibration explains; the "by Q alone" columns give the verdict of Q
alone (the verdict before T was added), on the same data.  `validate` and `compare` refer their statistics
to distributions simulated under the calibrations' models with the noise re-estimated in every
draw ({DRAWS} draws per check here; `handeye.validation`, docs/validation.md); the last column
gives the analytic approximation's median noise degrees of freedom and shape factor
(`Q / q ~ lambda F(q, nu)`), which the per-station p-values and bounds still use.

### Arm with kinematic error + PnP noise (the done-when scenario)

{table(head, [row(True, n) for n in STATIONS])}
{exact_md}
Data sets that raised: {sum(res[k][1] for k in res)}.

### Cost of the leave-one-out cross-validation in every `calibrate`

Default `calibrate` (arm + PnP data), median of {3 if args.quick else 15} interleaved calls each (CPU time), with
the cross-validation and with it replaced by a no-op (the time before it existed):

{table(["stations", "calibrate without [ms]", "calibrate with [ms]", "ratio"], tim)}
"""
    if not args.quick:
        write_section("validate", md)
    print(md)


if __name__ == "__main__":
    main()
