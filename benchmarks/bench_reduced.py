"""4-axis robots (issue 15, part 2): does ``calibrate(dof=4)`` recover the observable part of X on
SCARA data as well as a 6-DOF calibration recovers it on the data of a robot that tilts - and
where its error is larger, is that the estimator or the information in the data?

For each station count, ``--trials`` data sets of each kind, noise estimated (default options):

* SCARA: every station turns about base z (``simulate.planar_stations``, tilt 0);
  ``calibrate(dof=4, camera_z=<true value>)``;
* 6-DOF reference: the same generator with the tool tilted by up to 30 deg (a 6-axis robot's
  stations), default ``calibrate``;
* fair reference: the same tilted data given the same value (X's z held at the truth in the
  maximum-likelihood refinement, ``refine(fixed=reduced.fixed_directions(12))`` from the 6-DOF
  result), i.e. the 6-DOF estimator with the information the SCARA user supplies;
* OpenCV's Park and Tsai methods on the SCARA data (what users get today).

Coverage of the 95 % bounds of both calibrations; in (B) X is judged against a reference X, the
same calibration on 300 stations of the same simulated arm (as ``bench_rig.py`` does).

Two error models: (A) Gaussian pose noise of the one noise model (robot 0.02 deg / 0.2 mm,
camera 0.05 deg, 0.3 mm lateral, 0.9 mm depth), for which the Cramer-Rao bound (CRB) applies:
4-DOF: ``plan.information.reduced_bound`` (the true robot poses a 4-axis robot's: common axis, a
turn and a position per station as nuisance); 6-DOF: the inverse Fisher information of the
station set (``plan.information.station_information``), X's z held for the fair reference.
(B) the arm kinematic error model of the other benchmarks (``simulate.Arm``: joint offsets 0.05
deg, link lengths 0.7 mm, twists 0.03 deg; the robot reports its nominal forward kinematics) on a
SCARA (``simulate.scara_stations``) and on a UR10e reaching the tilted stations
(``simulate.arm_planar_stations``), camera noise as in (A), no further robot noise.

Errors of the observable part, in X's parent (gripper) frame: rotation about the robot's axis
(gripper z), rotation perpendicular to it, translation perpendicular to it.  Efficiency: median
error / the median the CRB predicts (Gaussian with the CRB of each data set, pooled); 1 is an
estimator that extracts all the information.  Writes the ``reduced`` section of docs/benchmarks.md.

    PYTHONPATH=src python benchmarks/bench_reduced.py            # full run (a few minutes)
    PYTHONPATH=src python benchmarks/bench_reduced.py --quick    # smoke run, not written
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
from handeye import reduced, se3, simulate  # noqa: E402
from handeye.errors import HandEyeError  # noqa: E402
from handeye.noise import Noise  # noqa: E402
from handeye.plan.information import reduced_bound, station_information, x_covariance  # noqa: E402
from handeye.refinement import refine  # noqa: E402
from _report import machine, table, write_section  # noqa: E402

NOISE = dict(robot_rot=np.radians(0.02), robot_trans=2e-4, sensor_rot=np.radians(0.05),
             sensor_trans=(3e-4, 3e-4, 9e-4))
SENSOR = dict(sensor_rot=NOISE["sensor_rot"], sensor_trans=NOISE["sensor_trans"])
KINDS = ("4dof", "6dof", "fair")


def _err(X, X_true):
    """``[e_r (rad), e_t (m)]`` of X, gripper frame."""
    return np.concatenate([se3.log_so3(X[:3, :3] @ X_true[:3, :3].T), X[:3, 3] - X_true[:3, 3]])


def _parts(e):
    """|rotation about z| (deg), |rotation perpendicular| (deg), |rotation| (deg), |translation perp| (mm)."""
    e = np.atleast_2d(e)
    return np.stack([np.degrees(np.abs(e[:, 2])), np.degrees(np.linalg.norm(e[:, :2], axis=1)),
                     np.degrees(np.linalg.norm(e[:, :3], axis=1)), 1e3 * np.linalg.norm(e[:, 3:5], axis=1)], 1)


def _crb_medians(covs, rng):
    """Medians of the four parts under the pooled Gaussians with the given covariances."""
    out = []
    for c in covs:
        lam, V = np.linalg.eigh(c)
        out.append(rng.standard_normal((500, 6)) @ (V * np.sqrt(np.clip(lam, 0.0, None))).T)
    return np.median(_parts(np.concatenate(out)), axis=0)


def _opencv(st, method):
    import cv2

    G, C = st.base_T_gripper, st.cam_T_target
    R, t = cv2.calibrateHandEye(G[:, :3, :3], G[:, :3, 3], C[:, :3, :3], C[:, :3, 3], method=method)
    return se3.make(R, t.ravel())


def _fit(st, ref):
    """4-DOF on the SCARA stations, 6-DOF and the z-given refit on the tilted ones."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cal = handeye.calibrate(st.base_T_gripper, st.cam_T_target, dof=4, camera_z=st.X[2, 3])
        six = handeye.calibrate(ref.base_T_gripper, ref.cam_T_target)
        X0 = six.X.copy()
        X0[2, 3] = ref.X[2, 3]
        fair = refine(ref.base_T_gripper, ref.cam_T_target, X0, six.Z, fixed=reduced.fixed_directions(12))
    return cal, six, fair


def _covered(cal, X_ref):
    u = cal.to_dict()["uncertainty"]["X"]
    r, t = se3.pose_error(cal.X, X_ref)
    return r <= u["bound_rotation_deg"], t <= u["bound_translation_mm"]


#: Reference stations per simulated arm (model B): X judged against the calibration on them.
REFERENCE_STATIONS = 300


def run(counts, trials, seed, model):
    """Model "noise": per station count, ``trials`` fresh data sets (with their CRB).  Model "arm":
    ``trials`` simulated arms (a SCARA and a UR10e each), each recording REFERENCE_STATIONS stations
    (X judged against the calibration on them, as bench_rig does) and one data set per count."""
    import cv2

    nz = Noise(**NOISE)
    acc = {n: {"E": {k: [] for k in KINDS}, "T": {k: [] for k in KINDS}, "B": {k: [] for k in KINDS},
               "cover4": [], "cover6": [], "refused": 0, "park": [], "tsai": []} for n in counts}

    def record(n, st, ref, X4, X6, st0=None, ref0=None):
        a = acc[n]
        try:
            cal, six, fair = _fit(st, ref)
        except HandEyeError:
            a["refused"] += 1
            return
        for k, est, Xr, Xt in (("4dof", cal.X, X4, st.X), ("6dof", six.X, X6, ref.X), ("fair", fair.X, X6, ref.X)):
            a["E"][k].append(_err(est, Xr))
            a["T"][k].append(_err(est, Xt))
        a["cover4"].append(_covered(cal, X4))
        a["cover6"].append(_covered(six, X6))
        a["park"].append(se3.pose_error(_opencv(st, cv2.CALIB_HAND_EYE_PARK), X4))
        a["tsai"].append(se3.pose_error(_opencv(st, cv2.CALIB_HAND_EYE_TSAI), X4))
        if st0 is not None:
            a["B"]["4dof"].append(reduced_bound(st0.base_T_gripper, st0.cam_T_target, st0.X, st0.Z, "eye_in_hand", nz))
            F = station_information(ref0.base_T_gripper, ref0.cam_T_target, ref0.X, ref0.Z, "eye_in_hand", nz).sum(0)
            a["B"]["6dof"].append(x_covariance(F, 6))
            a["B"]["fair"].append(x_covariance(F, 4))

    if model == "noise":
        for n in counts:
            rng = np.random.default_rng(seed + n)
            for _ in range(trials):
                a0, b0 = simulate.planar_stations(rng, n), simulate.planar_stations(rng, n, tilt_deg=30.0)
                st, ref = simulate.add_noise(rng, a0, **NOISE), simulate.add_noise(rng, b0, **NOISE)
                record(n, st, ref, st.X, ref.X, a0, b0)
    else:
        rng = np.random.default_rng(seed + 7919)
        for _ in range(trials):
            sc = simulate.scara_stations(rng, REFERENCE_STATIONS)
            ur = simulate.arm_planar_stations(rng, REFERENCE_STATIONS, tilt_deg=30.0)
            scn, urn = simulate.add_noise(rng, sc, **SENSOR), simulate.add_noise(rng, ur, **SENSOR)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                X4 = handeye.calibrate(scn.base_T_gripper, scn.cam_T_target, dof=4, camera_z=sc.X[2, 3]).X
                X6 = handeye.calibrate(urn.base_T_gripper, urn.cam_T_target).X
            for n in counts:
                st = simulate.add_noise(rng, simulate.scara_stations(rng, n, arm_true=sc.arm_true, X=sc.X, Z=sc.Z),
                                        **SENSOR)
                ref = simulate.add_noise(rng, simulate.arm_planar_stations(rng, n, tilt_deg=30.0, arm_true=ur.arm_true,
                                                                           X=ur.X, Z=ur.Z), **SENSOR)
                record(n, st, ref, X4, X6)
    rows = []
    for n in counts:
        a = acc[n]
        brng = np.random.default_rng(1)
        med = {k: np.median(_parts(np.array(a["E"][k])), axis=0) for k in KINDS}
        truth = {k: np.median(_parts(np.array(a["T"][k])), axis=0) for k in KINDS}
        crb = {k: _crb_medians(a["B"][k], brng) if a["B"][k] else np.full(4, np.nan) for k in KINDS}
        rows.append({"n": n, "sets": len(a["E"]["4dof"]), "med": med, "truth": truth, "crb": crb,
                     "cover4": np.array(a["cover4"], float).mean(0), "cover6": np.array(a["cover6"], float).mean(0),
                     "refused": a["refused"], "park": np.median(np.array(a["park"]), 0),
                     "tsai": np.median(np.array(a["tsai"]), 0)})
        print(n, {k: np.round(med[k], 4).tolist() for k in KINDS}, {k: np.round(crb[k], 4).tolist() for k in KINDS},
              flush=True)
    return rows


def _tables(rows, bound: bool):
    g = lambda v: float(f"{v:.4g}")  # noqa: E731
    comp = []
    for r in rows:
        line = [r["n"], r["sets"]]
        for k in KINDS:
            for j in (0, 1):
                line += [g(r["med"][k][j])] + ([g(r["crb"][k][j]), g(r["med"][k][j] / r["crb"][k][j])] if bound else [])
        comp.append(line)
    head = ["stations", "sets"]
    for k in ("4-DOF", "6-DOF tilted", "6-DOF tilted, z given"):
        for part in ("about axis", "perp."):
            head += [f"{k} rot {part} (deg)"] + (["CRB", "eff."] if bound else [])
    tot = []
    for r in rows:
        m, c = r["med"], r["crb"]
        line = [r["n"], g(m["4dof"][2]), g(m["6dof"][2]), g(m["fair"][2]), g(m["4dof"][2] / m["6dof"][2])]
        if bound:
            line += [g(c["4dof"][2] / c["6dof"][2]), g(m["4dof"][2] / c["4dof"][2]), g(m["6dof"][2] / c["6dof"][2])]
        line += [g(m["4dof"][3]), g(m["6dof"][3]), g(m["4dof"][3] / m["6dof"][3])]
        if bound:
            line += [g(c["4dof"][3] / c["6dof"][3]), g(m["4dof"][3] / c["4dof"][3]), g(m["6dof"][3] / c["6dof"][3])]
        line += [f"{r['cover4'][0]:.2f} / {r['cover4'][1]:.2f}", f"{r['cover6'][0]:.2f} / {r['cover6'][1]:.2f}"]
        if not bound:
            t = r["truth"]
            line += [f"{t['4dof'][2]:.4g} / {t['4dof'][3]:.4g}", f"{t['6dof'][2]:.4g} / {t['6dof'][3]:.4g}"]
        line += [r["refused"], f"{r['park'][0]:.3g} / {r['park'][1]:.4g}", f"{r['tsai'][0]:.3g} / {r['tsai'][1]:.4g}"]
        tot.append(line)
    th = ["stations", "4-DOF rot (deg)", "6-DOF rot (deg)", "6-DOF z given rot (deg)", "ratio rot"]
    if bound:
        th += ["CRB ratio rot", "4-DOF eff. rot", "6-DOF eff. rot"]
    th += ["4-DOF trans perp (mm)", "6-DOF trans perp (mm)", "ratio trans"]
    if bound:
        th += ["CRB ratio trans", "4-DOF eff. trans", "6-DOF eff. trans"]
    th += ["4-DOF coverage rot / trans", "6-DOF coverage rot / trans"]
    if not bound:
        th += ["4-DOF vs true X: rot (deg) / trans perp (mm)", "6-DOF vs true X"]
    th += ["refused", "OpenCV Park on SCARA", "OpenCV Tsai on SCARA"]
    return table(head, comp), table(th, tot)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=100)
    ap.add_argument("--seed", type=int, default=20261215)
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    counts = (6, 10) if a.quick else (6, 8, 10, 20)
    trials = 5 if a.quick else a.trials
    t0 = time.time()
    noise_rows = run(counts, trials, a.seed, "noise")
    arm_rows = run(counts, trials, a.seed, "arm")
    if a.quick:
        return
    a1, a2 = _tables(noise_rows, True)
    b1, b2 = _tables(arm_rows, False)
    md = f"""## reduced: 4-axis (SCARA) robots, `calibrate(dof=4)`

`PYTHONPATH=src python benchmarks/bench_reduced.py --trials {a.trials}`; {machine()}; {time.time() - t0:.0f} s.

Per station count, {a.trials} data sets of each kind, noise estimated, default options.  **SCARA**:
every station turns about base z only (`simulate.planar_stations`, tilt 0), `calibrate(dof=4,
camera_z=<true value>)`.  **6-DOF tilted**: stations of the same generator with the tool tilted by
up to 30 deg (a 6-axis robot), default `calibrate`.  **6-DOF tilted, z given**: the same data and
estimate with X's z held at the true value in the maximum-likelihood refinement (the 6-DOF
estimator given what the SCARA user gives).  Errors of the observable part of X in the gripper
frame: rotation about the robot's axis (gripper z), rotation perpendicular to it, translation
perpendicular to it; medians over the data sets.  **CRB**: the median the Cramer-Rao bound
predicts (each data set's bound at its noise-free stations, pooled): for the 4-DOF problem
`plan.information.reduced_bound` (the true robot poses a 4-axis robot's: a common axis, a turn and
a position per station as nuisance parameters), for the 6-DOF ones the inverse Fisher information
of the stations (X's z held for "z given").  **eff.** = median error / CRB median (1: all the
information extracted).  Coverage: fraction of data sets whose X (true, or the reference in (B))
lies within the result's 95 % bounds (target 0.95), for the 4-DOF and the 6-DOF calibration.
OpenCV's methods get the SCARA data as they are (no 4-DOF mode): rotation deg / translation mm
(whole translation).

### (A) Gaussian pose noise (robot 0.02 deg / 0.2 mm, camera 0.05 deg, 0.3 mm lateral, 0.9 mm depth)

Rotation by component:

{a1}

Totals, ratios 4-DOF / 6-DOF, efficiency:

{a2}

### (B) Arm kinematic error (the other benchmarks' model) and camera noise

SCARA: `simulate.scara_stations` (an RRPR arm, `simulate.Arm.scara`, joint offsets 0.05 deg, link
lengths 0.7 mm, twists 0.03 deg; it reports the nominal forward kinematics, exactly 4-axis poses,
while its true poses tilt by the twist errors); 6-DOF: a UR10e with the same error model reaching
the tilted stations (`simulate.arm_planar_stations`); camera noise as in (A), no further robot noise.
{a.trials} simulated arms of each kind; each records {REFERENCE_STATIONS} reference stations and one
data set per station count.  X is judged against the *reference X*, the same calibration on the
arm's reference stations (as in the rig benchmark: the part of the kinematic error that is constant
in the gripper frame moves X for every calibration of that arm alike; the last columns give the
errors against the true X, which include it).  No CRB: the kinematic error is not the noise model's.

{b1}

{b2}
"""
    write_section("reduced", md)


if __name__ == "__main__":
    main()
