"""Realistic imperfections (issue 10): an arm with kinematic error, PnP-like sensor noise, few
stations.  Error of X against the oracle (true noise given) and against every
``cv2.calibrateHandEye`` method in the same run, and coverage of the default's 95 % regions.

Writes the ``realdata`` section of docs/benchmarks.md.

    PYTHONPATH=src python benchmarks/bench_realdata.py              # full run (~8 min on 2 cores)
    PYTHONPATH=src python benchmarks/bench_realdata.py --quick      # smoke run, not written

Scenarios
---------
arm + PnP
    :func:`handeye.simulate.arm_stations`: a UR10e whose true kinematics differ from the nominal
    ones by joint offsets (0.05 deg), link lengths (0.7 mm) and twists (0.03 deg) - reported
    poses 0.8-4 mm and 0.05-0.2 deg off, pose-dependent - plus PnP-like camera noise
    (:func:`handeye.simulate.add_pnp_noise`: tilts 0.05 deg, about the optical axis 3x smaller,
    lateral 0.2 mm, depth 5x larger).  A robot with kinematic error has no "true X" that its
    reported poses reach (a constant error of the last link is indistinguishable from X), so the
    reference is the answer its own data converge to: ``calibrate`` on 300 further stations of
    the same robot (as the issue judged a real recording by its 88-station answer).  The oracle
    is given the true camera covariance and the robot error's per-axis variance measured from
    the simulation (its constant part removed).
PnP only
    look-at stations, small robot noise (0.01 deg, 0.1 mm) and PnP-like camera noise (tilts
    0.1 deg, lateral 0.3 mm): the oracle is exact; the truth is the simulated X.
plain
    isotropic robot noise (0.05 deg, 1 mm) and camera noise (0.1 deg; lateral 0.3 mm, depth
    1.5 mm): coverage with the noise estimated.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import handeye  # noqa: E402
from handeye import se3, simulate  # noqa: E402
from _report import machine, table, write_section  # noqa: E402

STATIONS = (6, 8, 10, 15, 30)
REF_STATIONS = 300
MODELS = ("auto", "auto5", "isotropic", "diagonal")
TILT, LATERAL = float(np.radians(0.05)), 2e-4
PNP = dict(sensor_rot=float(np.radians(0.1)), sensor_trans=3e-4, robot_rot=float(np.radians(0.01)), robot_trans=1e-4)
PLAIN = dict(robot_rot=float(np.radians(0.05)), robot_trans=1e-3, sensor_rot=float(np.radians(0.1)),
             sensor_trans=(3e-4, 3e-4, 1.5e-3))


def cv_methods():
    import cv2
    return {"TSAI": cv2.CALIB_HAND_EYE_TSAI, "PARK": cv2.CALIB_HAND_EYE_PARK,
            "HORAUD": cv2.CALIB_HAND_EYE_HORAUD, "ANDREFF": cv2.CALIB_HAND_EYE_ANDREFF,
            "DANIILIDIS": cv2.CALIB_HAND_EYE_DANIILIDIS}


def cv_calibrate(G, C, method):
    """cv2.calibrateHandEye(R_gripper2base, t_gripper2base, R_target2cam, t_target2cam) ->
    R_cam2gripper, t_cam2gripper, i.e. base_T_gripper, cam_T_target -> gripper_T_cam = X."""
    import cv2
    Rx, tx = cv2.calibrateHandEye(list(G[:, :3, :3]), list(G[:, :3, 3:]), list(C[:, :3, :3]),
                                  list(C[:, :3, 3:]), method=method)
    return se3.make(Rx, np.ravel(tx))


def pnp_cov(tilt, lateral) -> np.ndarray:
    return np.diag(np.r_[tilt, tilt, tilt / 3, lateral, lateral, 5 * lateral] ** 2)


def robot_error_sigmas(st) -> tuple[float, float]:
    """Per-axis rms of the reported-vs-true robot pose error in the refinement's frames (rotation
    in the gripper frame, translation in the base frame), its constant part removed."""
    Gr, Gt = st.base_T_gripper, st.base_T_gripper_true
    rot = se3.log_so3(np.swapaxes(Gr[:, :3, :3], -1, -2) @ Gt[:, :3, :3])
    tr = Gt[:, :3, 3] - Gr[:, :3, 3]
    return float(np.sqrt(np.mean(np.var(rot, 0)))), float(np.sqrt(np.mean(np.var(tr, 0))))


def covered(cal, X_ref) -> tuple[bool, bool]:
    u = cal.to_dict()["uncertainty"]["X"]
    er, et = se3.pose_error(cal.X, X_ref)
    return bool(er <= u["bound_rotation_deg"]), bool(et <= u["bound_translation_mm"])


def run_arm(arms: int, seed: int, stations=STATIONS):
    """Per station count: errors (deg, mm) of every estimator against the reference, coverage of
    every estimated model."""
    rng = np.random.default_rng(seed)
    cvm = cv_methods()
    names = ["default (auto)", "oracle"] + [f"cv2 {k}" for k in cvm]
    err = {n: {k: [] for k in names} for n in stations}
    cov = {n: {m: [] for m in MODELS} for n in stations}
    cov_phys = {n: [] for n in stations}
    failed = {n: 0 for n in stations}
    for _ in range(arms):
        big = simulate.arm_stations(rng, REF_STATIONS + sum(stations))
        big = simulate.add_pnp_noise(rng, big, sensor_rot=TILT, sensor_trans=LATERAL)
        ref = handeye.calibrate(big.base_T_gripper[:REF_STATIONS], big.cam_T_target[:REF_STATIONS])
        sr, stt = robot_error_sigmas(big)
        oracle = dict(robot_rot=sr, robot_trans=stt, sensor_cov=pnp_cov(TILT, LATERAL))
        start = REF_STATIONS
        for n in stations:
            G, C = big.base_T_gripper[start:start + n], big.cam_T_target[start:start + n]
            start += n
            try:
                cals = {m: handeye.calibrate(G, C, noise=m) for m in MODELS}
                orc = handeye.calibrate(G, C, noise=oracle)
            except handeye.HandEyeError:
                failed[n] += 1
                continue
            for m in MODELS:
                cov[n][m].append(covered(cals[m], ref.X))
            cov_phys[n].append(covered(cals["auto"], big.X))
            err[n]["default (auto)"].append(se3.pose_error(cals["auto"].X, ref.X))
            err[n]["oracle"].append(se3.pose_error(orc.X, ref.X))
            for k, v in cvm.items():
                err[n][f"cv2 {k}"].append(se3.pose_error(cv_calibrate(G, C, v), ref.X))
    return err, cov, cov_phys, failed


def run_simple(trials: int, seed: int, kind: str, stations=STATIONS):
    rng = np.random.default_rng(seed)
    cvm = cv_methods()
    names = ["default (auto)", "oracle"] + [f"cv2 {k}" for k in cvm]
    err = {n: {k: [] for k in names} for n in stations}
    cov = {n: [] for n in stations}
    noise = PNP if kind == "pnp" else PLAIN
    if kind == "pnp":
        oracle = dict(robot_rot=PNP["robot_rot"], robot_trans=PNP["robot_trans"],
                      sensor_cov=pnp_cov(PNP["sensor_rot"], PNP["sensor_trans"]))
    else:
        oracle = PLAIN
    for n in stations:
        for _ in range(trials):
            st = simulate.stations(rng, n)
            ns = simulate.add_pnp_noise(rng, st, **noise) if kind == "pnp" else simulate.add_noise(rng, st, **noise)
            G, C = ns.base_T_gripper, ns.cam_T_target
            cal = handeye.calibrate(G, C)
            cov[n].append(covered(cal, st.X))
            err[n]["default (auto)"].append(se3.pose_error(cal.X, st.X))
            err[n]["oracle"].append(se3.pose_error(handeye.calibrate(G, C, noise=oracle).X, st.X))
            for k, v in cvm.items():
                err[n][f"cv2 {k}"].append(se3.pose_error(cv_calibrate(G, C, v), st.X))
    return err, cov


def rms(v) -> np.ndarray:
    return np.sqrt(np.mean(np.square(np.asarray(v, float)), axis=0))


def error_rows(err) -> list:
    rows = []
    for n, e in err.items():
        r = {k: rms(v) for k, v in e.items()}
        cv = {k: v for k, v in r.items() if k.startswith("cv2")}
        best_r = min(cv, key=lambda k: cv[k][0])
        best_t = min(cv, key=lambda k: cv[k][1])
        d, o = r["default (auto)"], r["oracle"]
        rows.append([n, len(e["default (auto)"]), float(d[0]), float(d[1]), float(o[0]), float(o[1]),
                     f"{cv[best_r][0]:.4g} ({best_r[4:]})", f"{cv[best_t][1]:.4g} ({best_t[4:]})",
                     float(d[0] / o[0]), float(d[1] / o[1]), float(d[0] / cv[best_r][0]), float(d[1] / cv[best_t][1])])
    return rows


ERR_HEADER = ["stations", "trials", "default rot [deg]", "default trans [mm]", "oracle rot", "oracle trans",
              "best cv2 rot", "best cv2 trans", "rot / oracle", "trans / oracle", "rot / best cv2",
              "trans / best cv2"]


def fmt_cov(v) -> str:
    a = np.asarray(v, float)
    if len(a) == 0:
        return "-"
    m = a.mean(0)
    se = np.sqrt(np.clip(m * (1 - m), 0, None) / len(a))
    return f"{m[0]:.3f} / {m[1]:.3f} (+-{max(se):.3f})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--arms", type=int, default=120, help="robots (arm scenario), one subset per station count each")
    ap.add_argument("--trials", type=int, default=200, help="trials per station count (PnP and plain scenarios)")
    ap.add_argument("--seed", type=int, default=10)
    ap.add_argument("--quick", action="store_true", help="smoke run (few trials), nothing written")
    args = ap.parse_args()
    if args.quick:
        args.arms, args.trials = 4, 5
    warnings.simplefilter("ignore")
    t0 = time.time()
    err_a, cov_a, cov_phys, failed = run_arm(args.arms, args.seed)
    t1 = time.time()
    err_p, cov_p = run_simple(args.trials, args.seed + 1, "pnp")
    err_q, cov_q = run_simple(args.trials, args.seed + 2, "plain")
    t2 = time.time()
    cmd = ("`python benchmarks/bench_realdata.py" + (f" --arms {args.arms}" if args.arms != 120 else "")
           + (f" --trials {args.trials}" if args.trials != 200 else "") + "`")
    cov_rows = []
    for n in STATIONS:
        cov_rows.append([n, fmt_cov(cov_a[n]["auto"]), fmt_cov(cov_p[n]), fmt_cov(cov_q[n]),
                         fmt_cov(cov_phys[n])])
    model_rows = [[n] + [fmt_cov(cov_a[n][m]) for m in MODELS] for n in STATIONS]
    md = f"""
## Realistic imperfections: arm kinematic error, PnP-like noise, few stations (issue 10)

{cmd} — {machine()}; {t1 - t0:.0f} s arm scenario ({args.arms} robots), {t2 - t1:.0f} s PnP and plain
scenarios ({args.trials} trials per station count).  Scenarios and references: see the script's
docstring.  Errors are rms over trials against the reference (arm) or the truth; "best cv2" is
the best of the five `cv2.calibrateHandEye` methods on that column, run on the same data.

### 95 % coverage of the default (`noise="auto"`, noise estimated), rotation / translation

Fraction of trials whose reported 95 % bound (`result.uncertainty`: `bound_rotation_deg`,
`bound_translation_mm`) holds the reference; +- is the larger binomial standard error.  Target
0.92-0.98 at 6, 8, 10, 15 stations.  The last column judges the arm scenario against the
physical X instead of the robot's own large-sample answer: the constant part of the last link's
error is indistinguishable from X, so no estimator can cover it as stations grow.

{table(["stations", "arm + PnP", "PnP only", "plain", "arm + PnP vs physical X"], cov_rows)}

### Coverage of every estimated noise model with pose-dependent robot error (arm + PnP)

{table(["stations"] + list(MODELS), model_rows)}

### Error of X, arm + PnP (against the robot's 300-station answer)

{table(ERR_HEADER, error_rows(err_a))}

### Error of X, PnP only (against the truth)

{table(ERR_HEADER, error_rows(err_p))}

### Error of X, plain noise (against the truth)

{table(ERR_HEADER, error_rows(err_q))}

Datasets that raised (arm scenario): {sum(failed.values())}.
"""
    print(md)
    if not args.quick:
        write_section("realdata", md)


if __name__ == "__main__":
    main()
