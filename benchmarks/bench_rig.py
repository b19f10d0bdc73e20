"""Rig benchmark (issue 15, part 3): several cameras at the same stations, calibrated jointly
(:func:`handeye.calibrate_rig`) against K independent single-camera calibrations
(:func:`handeye.calibrate`) and OpenCV's ``calibrateHandEye`` on the same data.

Data: :func:`handeye.simulate.rig_stations` - a UR10e-like arm with kinematic error (joint
offsets, link lengths and twists off: the pose-dependent robot error of real arms, 1-4 mm), three
cameras 6-15 cm apart looking at one board, PnP-like sensor noise (0.05 deg tilts, 0.2 mm
lateral, 1 mm depth), each of the two extra cameras missing a station with probability 0.15.

* accuracy at 6, 8 and 10 stations: median X errors of the joint, the separate and OpenCV's
  calibrations against the arm's 300-station reference, and of the camera-to-camera transforms
  (joint vs composing the separate ones) against the truth;
* coverage at 6, 8 and 10 stations: how often the reference (and the physical X) lies within the
  95 % bounds (rotation angle, translation distance; Student-t / F quantiles with the effective
  dof) of every X_k, and the truth within those of the camera-to-camera transforms, next to the
  single-camera calibration's coverage on the first camera of the same rigs.

Writes the ``rig`` section of docs/benchmarks.md.

    PYTHONPATH=src python benchmarks/bench_rig.py            # full run (about 5 minutes on 2 cores)
    PYTHONPATH=src python benchmarks/bench_rig.py --quick    # smoke run, not written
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
from handeye.errors import HandEyeError  # noqa: E402
from handeye.result import uncertainty  # noqa: E402
from _report import machine, table, write_section  # noqa: E402

PNP = dict(sensor_rot=float(np.radians(0.05)), sensor_trans=2e-4)
CAMS = ("a", "b", "c")
MISS = 0.15


def quiet(fn, *a, **k):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fn(*a, **k)


def opencv_X(G, C, setup):
    """OpenCV's Park & Martin (its most accurate method in bench_solvers) on one camera."""
    import cv2

    if setup == "eye_to_hand":
        G = se3.inv(G)
    R, t = cv2.calibrateHandEye(list(G[:, :3, :3]), list(G[:, :3, 3:]), list(C[:, :3, :3]), list(C[:, :3, 3:]),
                                method=cv2.CALIB_HAND_EYE_PARK)
    return se3.make(R, np.ravel(t))


def inside(T, T_true, cov, dof) -> tuple[bool, bool]:
    u = uncertainty(T, cov, 0.95, dof)
    e = se3.pose_error(T, T_true)
    return e[0] <= u["bound_rotation_deg"], e[1] <= u["bound_translation_mm"]


#: Stations of the reference calibration of each simulated arm (its "limit X").
REF_STATIONS = 300
STATIONS = (6, 8, 10)
#: The reference's noise is given (REML on 300 stations takes seconds and moves X by < 0.002 deg).
REF_NOISE = handeye.Noise(robot_rot=np.radians(0.05), robot_trans=2e-3, sensor_rot=np.radians(0.05),
                          sensor_trans=(2e-4, 2e-4, 1e-3))


def arm_recordings(rng, setup, arms):
    """Per simulated arm: its rig stations, the reference calibration on its REF_STATIONS first
    stations, and per station count of STATIONS the next stations ``(n, G, stacks)``."""
    for _ in range(arms):
        rs = simulate.rig_stations(rng, REF_STATIONS + sum(STATIONS), setup=setup, cameras=CAMS, miss=MISS, **PNP)
        cut = slice(0, REF_STATIONS)
        ref = quiet(handeye.calibrate_rig, rs.base_T_gripper[cut], {k: v[cut] for k, v in rs.cam_T_target.items()},
                    setup=setup, noise=REF_NOISE)
        recordings, start = [], REF_STATIONS
        for n in STATIONS:
            cut, start = slice(start, start + n), start + n
            recordings.append((n, rs.base_T_gripper[cut], {k: v[cut] for k, v in rs.cam_T_target.items()}))
        yield rs, ref, recordings


def run(setup, arms, seed):
    """Per station count: errors against the reference and coverage against the reference and the
    physical truth, of the joint, separate and OpenCV calibrations of ``arms`` simulated rigs."""
    rng = np.random.default_rng(seed)
    keys = ("joint_X", "sep_X", "cv_X", "joint_rel", "sep_rel", "cv_rel")
    err = {n: {k: [] for k in keys} for n in STATIONS}
    cover = {n: {k: [] for k in ("joint_X", "joint_X_phys", "joint_rel", "single_X", "single_X_phys")}
             for n in STATIONS}
    refused = {n: 0 for n in STATIONS}
    t0 = time.perf_counter()
    for rs, ref, recordings in arm_recordings(rng, setup, arms):
        for n, G, stacks in recordings:
            try:
                joint = quiet(handeye.calibrate_rig, G, stacks, setup=setup)
                sep, cv = {}, {}
                for c in CAMS:
                    stack = stacks[(c, "target")]
                    seen = ~np.isnan(stack).all(axis=(1, 2))
                    sep[c] = quiet(handeye.calibrate, G[seen], stack[seen], setup=setup)
                    cv[c] = opencv_X(G[seen], stack[seen], setup)
            except HandEyeError:
                refused[n] += 1
                continue
            e, cv_ = err[n], cover[n]
            for c in CAMS:
                e["joint_X"].append(se3.pose_error(joint.X[c], ref.X[c]))
                e["sep_X"].append(se3.pose_error(sep[c].X, ref.X[c]))
                e["cv_X"].append(se3.pose_error(cv[c], ref.X[c]))
                cv_["joint_X"].append(inside(joint.X[c], ref.X[c], joint.covariance_of(c), joint.dof[c]))
                cv_["joint_X_phys"].append(inside(joint.X[c], rs.X[c], joint.covariance_of(c), joint.dof[c]))
            s = sep["a"]
            dof = (s.noise["dof_effective"]["X_rotation"], s.noise["dof_effective"]["X_translation"])
            cv_["single_X"].append(inside(s.X, ref.X["a"], s.covariance, dof))
            cv_["single_X_phys"].append(inside(s.X, rs.X["a"], s.covariance, dof))
            for b in CAMS[1:]:
                truth = se3.inv(rs.X["a"]) @ rs.X[b]
                T, cov, dof = joint.relative("a", b)
                e["joint_rel"].append(se3.pose_error(T, truth))
                e["sep_rel"].append(se3.pose_error(se3.inv(sep["a"].X) @ sep[b].X, truth))
                e["cv_rel"].append(se3.pose_error(se3.inv(cv["a"]) @ cv[b], truth))
                cv_["joint_rel"].append(inside(T, truth, cov, dof))
    arr = {n: ({k: np.array(v) for k, v in err[n].items()}, {k: np.array(v) for k, v in cover[n].items()})
           for n in STATIONS}
    return arr, refused, time.perf_counter() - t0


#: Wrong-scale scenarios: (label, factor on camera b's translations, factor on every camera's).
SCALES = (("clean", 1.0, 1.0), ("camera b x 0.98", 0.98, 1.0), ("camera b x 1.02", 1.02, 1.0),
          ("target x 0.98 (all cameras)", 1.0, 0.98), ("target x 1.02 (all cameras)", 1.0, 1.02))
#: Scenarios also calibrated with estimate_scale=True.
ESTIMATED = ("clean", "camera b x 1.02", "target x 0.98 (all cameras)")


def scaled(stacks, cam_factor, all_factor):
    out = {}
    for (c, t), C in stacks.items():
        C = C.copy()
        C[:, :3, 3] *= all_factor * (cam_factor if c == "b" else 1.0)
        out[(c, t)] = C
    return out


def run_scale(setup, arms, seed):
    """Per station count and scenario: how often the scale check flags the scaled cameras
    (detection) and the others (false alarms), and with estimate_scale=True the X error against
    the reference, the coverage of X's bounds and of the scale's 95 % interval."""
    from scipy.stats import t as student

    rng = np.random.default_rng(seed)
    out = {(n, lab): {"flag": [], "false": [], "err": [], "cover": [], "scale_cover": [], "scale_err": []}
           for n in STATIONS for lab, _, _ in SCALES}
    refused = 0
    t0 = time.perf_counter()
    for rs, ref, recordings in arm_recordings(rng, setup, arms):
        for n, G, stacks in recordings:
            for lab, fb, fa in SCALES:
                o = out[(n, lab)]
                data = scaled(stacks, fb, fa)
                try:
                    rig = quiet(handeye.calibrate_rig, G, data, setup=setup)
                    est = quiet(handeye.calibrate_rig, G, data, setup=setup, estimate_scale=True) \
                        if lab in ESTIMATED else None
                except HandEyeError:
                    refused += 1
                    continue
                for v in rig.scale_check:
                    off = fa * (fb if v["camera"] == "b" else 1.0) != 1.0
                    (o["flag"] if off else o["false"]).append(not v["consistent"])
                if est is None:
                    continue
                for c in CAMS:
                    o["err"].append(se3.pose_error(est.X[c], ref.X[c]))
                    o["cover"].append(inside(est.X[c], ref.X[c], est.covariance_of(c), est.dof[c]))
                    sc, sd = est.scale_of(c)
                    f = fa * (fb if c == "b" else 1.0)
                    q = student.isf(0.025, max(est.scale_dof[(c, "target")], 1.0))
                    o["scale_err"].append(abs(sc * f - 1.0))
                    o["scale_cover"].append(abs(sc - 1.0 / f) <= q * sd)
    res = {k: {kk: np.array(vv, float) for kk, vv in v.items()} for k, v in out.items()}
    return res, refused, time.perf_counter() - t0


def med(a) -> str:
    return f"{np.median(a[:, 0]):.4f} / {np.median(a[:, 1]):.3f}"


def pct(a) -> str:
    return f"{100 * a[:, 0].mean():.1f} / {100 * a[:, 1].mean():.1f}"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--arms", type=int, default=60)
    ap.add_argument("--scale-arms", type=int, default=40)
    args = ap.parse_args()
    arms = 3 if args.quick else args.arms
    scale_arms = 2 if args.quick else args.scale_arms
    acc_rows, cov_rows, total = [], [], 0.0
    for setup in ("eye_in_hand", "eye_to_hand"):
        res, refused, sec = run(setup, arms, 17 + len(setup))
        total += sec
        label = setup.replace("_", "-")
        for n in STATIONS:
            err, cover = res[n]
            k = len(cover["single_X"])
            acc_rows.append([label, n, k, med(err["joint_X"]), med(err["sep_X"]), med(err["cv_X"]),
                             med(err["joint_rel"]), med(err["sep_rel"]), med(err["cv_rel"])])
            cov_rows.append([label, n, k, refused[n], pct(cover["joint_X"]), pct(cover["single_X"]),
                             pct(cover["joint_rel"]), pct(cover["joint_X_phys"]), pct(cover["single_X_phys"])])
            print(acc_rows[-1], cov_rows[-1], flush=True)
    scale_rows, scale_sec = [], 0.0
    for setup in ("eye_in_hand", "eye_to_hand"):
        res, refused, sec = run_scale(setup, scale_arms, 29 + len(setup))
        scale_sec += sec
        label = setup.replace("_", "-")
        for n in STATIONS:
            for lab, _, _ in SCALES:
                o = res[(n, lab)]

                def frac(a):
                    return f"{int(a.sum())} / {len(a)}" if len(a) else "-"

                est = lab in ESTIMATED and len(o["err"])
                scale_rows.append([label, n, lab, frac(o["flag"]), frac(o["false"]),
                                   med(o["err"]) if est else "-", pct(o["cover"]) if est else "-",
                                   f"{100 * np.median(o['scale_err']):.2f} %" if est else "-",
                                   f"{100 * o['scale_cover'].mean():.1f}" if est else "-"])
                print(scale_rows[-1], flush=True)
        if refused:
            print(f"{label}: {refused} scenario fits refused", flush=True)
    total += scale_sec
    se = 100 * np.sqrt(0.95 * 0.05 / max(arms, 1))
    text = f"""## Camera rigs: joint calibration against separate ones

`python benchmarks/bench_rig.py --arms {arms} --scale-arms {scale_arms}` ({machine()}; {total:.0f} s).  Three cameras
6-15 cm apart on one wrist (eye-in-hand) or beside each other in the cell (eye-to-hand), one
board; per simulated arm a UR10e-like robot with kinematic error (`simulate.rig_stations` on
`simulate.arm_stations`: joint offsets 0.05 deg, link lengths 0.7 mm, twists 0.03 deg - 1-4 mm
of pose-dependent robot error) and PnP-like sensor noise (0.05 deg tilts, 0.2 mm lateral, 1 mm
depth); the second and third camera each miss a station with probability {MISS}.  Each arm
records {REF_STATIONS} reference stations and then 6, 8 and 10 stations for the calibrations.
Joint: `handeye.calibrate_rig` (one Z shared, the robot noise of a station shared by its
observations, REML noise model, default options); separate: `handeye.calibrate` per camera on
the stations it saw; OpenCV: `cv2.calibrateHandEye` (Park) per camera.  Camera-to-camera `a_T_b`:
the joint estimate, or `inv(X_a) X_b` of the separate ones.

X is judged against the *reference X*: `calibrate_rig` on the arm's {REF_STATIONS} reference
stations.  An arm's kinematic error that is constant in the gripper frame (the last link's
offset, length and twist) is indistinguishable from X, the same for every camera, so no
calibration from the reported poses converges to the physical X (the reference is 0.04 deg /
0.8 mm from it, as for one camera in the `realdata` section); it cancels in `a_T_b`, which is
judged against the physical truth.

Accuracy (median error, deg / mm, over the 3 cameras or 2 camera pairs of every arm):

{table(["setup", "stations", "arms", "X joint", "X separate", "X OpenCV", "a_T_b joint", "a_T_b separate",
        "a_T_b OpenCV"], acc_rows)}

Coverage of the 95 % bounds (% of rotation / translation errors within the bound; Student-t / F
quantiles with the Satterthwaite dof of the estimated noise): the joint X of every camera and the
single-camera calibration of camera `a` against the reference X; the joint `a_T_b` against the
truth; and both X against the physical X.  Binomial standard error about {se:.1f} % for the
single camera ({arms} arms; the joint X and `a_T_b` pool 3 and 2 correlated checks per arm).
"Refused": arms where a camera saw the board at fewer than 3 of the stations.

{table(["setup", "stations", "arms", "refused", "X joint vs reference", "X single camera vs reference",
        "a_T_b joint", "X joint vs physical", "X single camera vs physical"], cov_rows)}

### Wrong target scale ({scale_arms} arms per setup, {scale_sec:.0f} s)

The same simulated rigs (arm kinematic error, PnP-like noise, cameras missing stations), with
camera `b`'s translations scaled by 0.98 or 1.02 (its intrinsics or its own target size off) or
every camera's (the shared board printed at the wrong size).  Default `calibrate_rig`: the
scale check of every camera (one scale per camera, the single-camera model and thresholds:
flagged beyond 1 % and beyond its 99.9 % interval; below 10 stations the std is at least the
jackknife's).  "Flagged": scaled cameras flagged / scaled cameras checked; "false alarms":
unscaled cameras flagged / unscaled cameras checked.  With `estimate_scale=True` (three of the
scenarios): the median X error against the clean reference (deg / mm), the coverage of X's 95 %
bounds (rotation / translation), the median error of the estimated scale and the coverage of its
95 % interval (Student t on its Satterthwaite dof).

{table(["setup", "stations", "scenario", "flagged", "false alarms", "X error, scale estimated",
        "X coverage, scale estimated", "scale error", "scale 95 % interval covers"], scale_rows)}
"""
    if args.quick:
        print(text)
    else:
        write_section("rig", text)
        print("written: docs/benchmarks.md (rig)")


if __name__ == "__main__":
    main()
