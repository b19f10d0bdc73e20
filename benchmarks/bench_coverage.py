"""Coverage of handeye's 95 % error bars, measured with the independent simulator (indep_sim.py).

For each number of stations (6, 8, 10, 15, 30) it records ``--trials`` eye-in-hand cells with an
arm whose joint offsets and link lengths are off (pose-dependent robot error, about 0.03 deg and
0.6 mm), white robot noise and PnP-like camera noise (tilts 0.1 deg, rotation about the optical
axis 0.03 deg, lateral 0.3 mm, depth 1.5 mm), calibrates each with ``handeye.calibrate`` as a
user would (noise estimated), and counts how often the truth lies inside what the result
reports:

* ``bound``: the reported 95 % bounds on the rotation error (deg) and the translation error (mm);
* ``ellipsoid``: the 95 % chi-square(3) ellipsoid of the reported 6x6 covariance, per block
  (how well the covariance's shape and size match the real errors);
* ``flagged``: results whose scale check failed or that were called implausible (a target printed
  1 % and 2 % too large is a third case, at 6, 8 and 10 stations);
* refused: calibrations that ended in a typed HandEyeError (each is named in the output).

The goal of issue 23 is 0.93-0.97.  With 200 trials the standard error of a coverage near 0.95
is about 0.015.

    PYTHONPATH=src python benchmarks/bench_coverage.py                 # the run written to docs
    PYTHONPATH=src python benchmarks/bench_coverage.py --quick         # smoke run, not written
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

STATIONS = (6, 8, 10, 15, 30)
#: chi-square(3) 95 % quantile.
CHI2_3_95 = 7.814727903251178


def one(seed: int, n: int, noise: dict):
    import handeye
    import indep_sim
    from handeye.errors import HandEyeError

    rng = np.random.default_rng([seed, n])
    rec = indep_sim.record(rng, n, **noise)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cal = handeye.calibrate(rec.base_T_gripper, rec.cam_T_target)
            unc = cal.to_dict()["uncertainty"]["X"]
    except HandEyeError as e:
        return {"refused": f"{type(e).__name__}: {str(e)[:120]}"}
    dth, dt = indep_sim.pose_error(cal.X, rec.X)
    cov = np.asarray(cal.covariance, float)
    m_r = float(dth @ np.linalg.solve(cov[:3, :3], dth))
    m_t = float(dt @ np.linalg.solve(cov[3:, 3:], dt))
    diag = cal.to_dict()["diagnostics"]
    flagged = bool(diag.get("implausible")) or not (diag.get("scale_check") or {}).get("consistent", True)
    return {"flagged": flagged, "err_deg": float(np.degrees(np.linalg.norm(dth))), "err_mm": float(1000 * np.linalg.norm(dt)),
            "bound_deg": float(unc["bound_rotation_deg"]), "bound_mm": float(unc["bound_translation_mm"]),
            "m_r": m_r, "m_t": m_t, "robot_err_mm": float(np.median(rec.robot_error_mm))}


def run(trials: int, seed: int, stations, noise: dict):
    rows, refusals = [], []
    for n in stations:
        t0 = time.process_time()
        out = [one(seed + k, n, noise) for k in range(trials)]
        ok = [o for o in out if "refused" not in o]
        refusals += [(n, o["refused"]) for o in out if "refused" in o]
        cov_r = np.mean([o["err_deg"] <= o["bound_deg"] for o in ok])
        cov_t = np.mean([o["err_mm"] <= o["bound_mm"] for o in ok])
        ell_r = np.mean([o["m_r"] <= CHI2_3_95 for o in ok])
        ell_t = np.mean([o["m_t"] <= CHI2_3_95 for o in ok])
        flag = float(np.mean([o["flagged"] for o in ok]))
        rows.append([n, len(ok), len(out) - len(ok), flag, float(cov_r), float(cov_t), float(ell_r), float(ell_t),
                     float(np.median([o["err_deg"] for o in ok])), float(np.median([o["bound_deg"] for o in ok])),
                     float(np.median([o["err_mm"] for o in ok])), float(np.median([o["bound_mm"] for o in ok]))])
        print(f"{n:3d} stations: bound coverage {cov_r:.3f} / {cov_t:.3f}, ellipsoid {ell_r:.3f} / {ell_t:.3f} "
              f"({len(ok)} results, {len(out) - len(ok)} refused, {flag:.2f} flagged; "
              f"{time.process_time() - t0:.0f} CPU s)", flush=True)
    return rows, refusals


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--trials", type=int, default=200, help="recordings per number of stations (default 200)")
    ap.add_argument("--seed", type=int, default=0, help="first seed (default 0; trial k uses seed + k)")
    ap.add_argument("--quick", action="store_true", help="20 trials at 6 and 10 stations; nothing written")
    args = ap.parse_args(argv)
    from _report import machine, table, write_section

    noise = dict(robot_rot_deg=0.02, robot_trans_mm=0.2, cam_tilt_deg=0.1, cam_roll_deg=0.03, cam_lateral_mm=0.3,
                 cam_depth_mm=1.5, joint_offset_deg=0.03, link_mm=0.3)
    trials, stations = (20, (6, 10)) if args.quick else (args.trials, STATIONS)
    print("arm with kinematic error + white robot noise + PnP-like camera noise")
    rows, refusals = run(trials, args.seed, stations, noise)
    # the control: the same cells with the arm exact (white robot noise of the same size instead)
    white = dict(noise, joint_offset_deg=0.0, link_mm=0.0, robot_rot_deg=0.026, robot_trans_mm=0.39)
    print("control: exact arm, white robot noise 0.026 deg / 0.39 mm per axis + the same camera noise")
    rows_w, refusals_w = run(trials, args.seed, stations, white)
    # a target printed 1 % and 2 % too large (the camera's translations scaled): is it flagged
    # (the scale check, an implausible result), and do the bounds still hold the truth?
    scaled = []
    for scale in (1.01, 1.02):
        print(f"board printed {100 * (scale - 1):.0f} % too large (arm error as in the first case)")
        rows_s, _ = run(max(trials // 2, 10), args.seed, stations[:3], dict(noise, board_scale=scale))
        scaled += [[f"{100 * (scale - 1):.0f} %"] + r for r in rows_s]
    if args.quick:
        return
    header = ["stations", "results", "refused", "flagged", "bound cov. rot", "bound cov. trans", "ellipsoid cov. rot",
              "ellipsoid cov. trans", "median err deg", "median bound deg", "median err mm", "median bound mm"]
    md = [
        "## Coverage of the 95 % error bars (independent simulator)",
        "",
        f"`benchmarks/bench_coverage.py --trials {trials} --seed {args.seed}` on {machine()}. Recordings from "
        "`benchmarks/indep_sim.py` (written apart from `handeye.simulate`: own rotations, a UR5-like arm whose "
        "joint offsets (0.03 deg) and link lengths (0.3 mm) are off, so the robot error depends on the pose; "
        "white robot noise 0.02 deg / 0.2 mm; PnP-like camera noise: tilts 0.1 deg, about the optical axis "
        "0.03 deg, lateral 0.3 mm, depth 1.5 mm), calibrated by `handeye.calibrate` with the noise estimated. "
        "Coverage: the fraction of results whose true X lies within the reported 95 % bound (rotation, "
        "translation), and within the 95 % chi-square(3) ellipsoid of the reported covariance. Goal (issue 23): "
        "0.93-0.97; standard error about 0.015 at 200 trials.",
        "",
        table(header, rows),
        "",
        "Control: the same cells with an exact arm and white robot noise of about the arm error's size "
        "(0.026 deg / 0.39 mm per axis and station, the arm error of 0.03 deg / 0.57 mm median plus the white noise, independent between stations):",
        "",
        table(header, rows_w),
        "",
        "Where the first table falls short of the control, the cause is the arm error's dependence on the pose "
        "(its error is correlated between stations, so it does not average out as white noise does, while the "
        "bounds shrink with the stations): the kinematic-error issue (25) models it.",
        "",
        f"A board printed too large (the camera's translations scaled; arm error as in the first table; "
        f"{max(trials // 2, 10)} recordings each): `flagged` is the fraction with the scale check failing or the "
        "result called implausible; the coverage is that of the results, flagged or not.",
        "",
        table(["board"] + header, scaled),
    ]
    for label, refused in (("", refusals), (" (control)", refusals_w)):
        if refused:
            md += ["", f"Refused{label}:", ""] + [f"- {n} stations: {why}" for n, why in refused[:20]]
    write_section("coverage", "\n".join(md))


if __name__ == "__main__":
    main()
