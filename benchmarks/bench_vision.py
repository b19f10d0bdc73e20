"""Benchmark of the image pipeline (handeye[vision]) on rendered images with ground truth.

Accuracy: 15 stations eye-in-hand, rendered 640x480 with blur, lighting gradient, vignetting,
lens distortion and image noise set so that the detected corners scatter by about 0.3 px (the
measured value is reported).  ``handeye`` (IPPE + Zhuang-Roth initial estimate + reprojection
refinement of X and Z) against ``cv2.calibrateHandEye(method=PARK)`` fed with ``cv2.solvePnP``
poses computed from the *same* detected pixels, so the comparison isolates pose estimation and
hand-eye estimation.  Speed: detection + PnP + calibration + refinement of 20 images, timed
interleaved with OpenCV's detection + solvePnP + calibrateHandEye on the same images.

Robot error: stations recorded by a UR10e-like arm with kinematic error (joint offsets, link
lengths and twists off, :func:`handeye.simulate.arm_stations`: 0.8-4 mm, 0.05-0.2 deg, different
at every pose), rendered from the true poses; the image path (robot error estimated jointly)
against the pose path (``handeye.calibrate`` on the PnP poses of the same accepted images), the
image path with the robot taken as exact (the old model) and cv2 PARK; 95 % coverage of the
reported bounds (rotation and translation error of X), over ``--robot-trials`` datasets.

Run: ``PYTHONPATH=src python benchmarks/bench_vision.py [--trials N] [--robot-trials M]``
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np

# one BLAS thread: the problems are small, and threads only fight on a shared machine
for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import cv2  # noqa: E402

from _report import machine, table, write_section  # noqa: E402
from handeye import calibrate, se3  # noqa: E402
from handeye.vision.pipeline import calibrate_images  # noqa: E402
from handeye.vision.refine_reprojection import refine_reprojection  # noqa: E402
from handeye.vision.render import default_camera, project_points, render_arm_dataset, render_dataset  # noqa: E402
from handeye.vision.targets import parse_target  # noqa: E402

#: target spec -> (image noise in grey levels, blur sigma px) giving ~0.3 px corner scatter
TARGETS = {
    "chessboard:9x6:0.025": (26.0, 1.5),
    "charuco:7x5:0.035:0.026": (22.0, 1.5),
}


def opencv_park(dets, intr, G):
    """cv2.solvePnP per image on the same pixels, then cv2.calibrateHandEye (PARK)."""
    Rs, ts = [], []
    for d in dets:
        ok, rv, tv = cv2.solvePnP(d.object_points, d.image_points, intr.K, intr.dist)
        Rs.append(cv2.Rodrigues(rv)[0])
        ts.append(tv.ravel())
    R, t = cv2.calibrateHandEye(list(G[:, :3, :3]), list(G[:, :3, 3]), Rs, ts, method=cv2.CALIB_HAND_EYE_PARK)
    return se3.make(R, t.ravel())


def accuracy(trials: int, n_stations: int = 15):
    intr = default_camera()
    rows, raw = [], {}
    for spec, (noise, blur) in TARGETS.items():
        tgt = parse_target(spec)
        ours, cv, init, corner, nused, sd = [], [], [], [], [], []
        for trial in range(trials):
            rng = np.random.default_rng(1000 + trial)
            ds = render_dataset(rng, n_stations, tgt, intr, noise=noise, blur_px=blur)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = calibrate_images(ds.base_T_gripper, ds.images, tgt, intr)
            used = [k for k, r in enumerate(res.images) if r.accepted]
            dets = [res.images[k].detection for k in used]
            for k, d in zip(used, dets):
                tr = project_points(tgt, intr, ds.cam_T_target[k])[[tgt._index[i] for i in d.ids]]
                corner.append(d.image_points - tr)
            ours.append(se3.pose_error(res.X, ds.X))
            init.append(se3.pose_error(res.initial_X, ds.X))
            cv.append(se3.pose_error(opencv_park(dets, intr, ds.base_T_gripper[used]), ds.X))
            nused.append(len(used))
            sd.append(res.reprojection.std_X)
        ours, cv, init, sd = np.array(ours), np.array(cv), np.array(init), np.array(sd)
        c = np.concatenate(corner)
        rms_axis = float(np.sqrt(np.mean(c**2)))
        med = np.median(ours, 0)
        medcv = np.median(cv, 0)
        raw[spec] = dict(ours=med, cv=medcv, ratio=med[1] / medcv[1], corner=rms_axis)
        rows.append([spec, f"{rms_axis:.3f}", f"{np.mean(nused):.1f}", f"{med[0]:.4f}", f"{med[1]:.3f}",
                     f"{np.median(sd[:, 0]):.4f}", f"{np.median(sd[:, 1]):.3f}",
                     f"{np.median(init, 0)[0]:.4f}", f"{np.median(init, 0)[1]:.3f}",
                     f"{medcv[0]:.4f}", f"{medcv[1]:.3f}", f"{med[1] / medcv[1]:.3f}"])
        print(rows[-1], flush=True)
    header = ["target", "corner RMS per axis [px]", "images used", "handeye X rot [deg]", "handeye X trans [mm]",
              "predicted 1-sigma rot [deg]", "predicted 1-sigma trans [mm]",
              "IPPE+Zhuang-Roth init rot [deg]", "init trans [mm]",
              "cv2 PARK rot [deg]", "cv2 PARK trans [mm]", "trans ratio handeye/cv2"]
    return table(header, rows), raw


def _bounds(cal):
    u = cal.to_dict()["uncertainty"]["X"]
    return u["bound_rotation_deg"], u["bound_translation_mm"]


def limit_X(ds, rng, n: int = 300):
    """The X that infinitely many exact images from this arm would give (pose-level refinement on
    n noise-free stations of the same arm, views and target): robot error that is constant in the
    gripper frame (last-link parameters) is indistinguishable from X, so this, not the physical
    X, is what any calibration from this robot converges to."""
    from handeye import simulate

    span = float(np.linalg.norm(np.ptp(ds.target.points[:, :2], axis=0)))
    f = float(np.mean(np.diag(ds.intrinsics.K)[:2]))
    dist = (f * span / min(ds.intrinsics.size), f * span / (0.6 * min(ds.intrinsics.size)))
    big = simulate.arm_stations(rng, n, distance=dist, cone_deg=35.0, X=ds.X, arm=ds.arms[0], arm_true=ds.arms[1])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return calibrate(big.base_T_gripper, big.cam_T_target).X


def robot_error(trials: int, n_stations: int, spec: str = "chessboard:9x6:0.025"):
    """Image path vs pose path on rendered images of an arm with kinematic error."""
    intr = default_camera()
    tgt = parse_target(spec)
    noise, blur = TARGETS[spec]
    rec = {k: [] for k in ("img", "pose", "exact", "cv")}
    cover = {"img": [], "pose": [], "img_lim": [], "pose_lim": []}
    bias = []
    robot_fits, robot_err, sig = [], [], []
    t0 = time.time()
    for trial in range(trials):
        rng = np.random.default_rng(5000 + 7919 * n_stations + trial)
        ds = render_arm_dataset(rng, n_stations, tgt, intr, noise=noise, blur_px=blur, supersample=2)
        robot_err.append(se3.pose_error(ds.base_T_gripper, ds.base_T_gripper_true)[1])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = calibrate_images(ds.base_T_gripper, ds.images, tgt, intr)
            pose = calibrate(res.base_T_gripper, res.cam_T_target)
            used = [r for r in res.images if r.accepted]
            exact = refine_reprojection(res.base_T_gripper, [r.detection for r in used], intr, res.initial_X,
                                        pose.Z, robot_noise="exact")
        e_img, e_pose = se3.pose_error(res.X, ds.X), se3.pose_error(pose.X, ds.X)
        X_lim = limit_X(ds, rng)
        bias.append(se3.pose_error(X_lim, ds.X))
        rec["img"].append(e_img)
        rec["pose"].append(e_pose)
        rec["exact"].append(se3.pose_error(exact.X, ds.X))
        rec["cv"].append(se3.pose_error(opencv_park([r.detection for r in used], intr, res.base_T_gripper), ds.X))
        for key, cal, e in (("img", res, e_img), ("pose", pose, e_pose)):
            br, bt = _bounds(cal)
            cover[key].append((e[0] <= br, e[1] <= bt))
            el = se3.pose_error(cal.X, X_lim)
            cover[key + "_lim"].append((el[0] <= br, el[1] <= bt))
        robot_fits.append(res.reprojection.consistency["robot_fits"])
        sig.append(res.reprojection.robot_sigma)
        if trial % 10 == 9:
            print(f"  {n_stations} stations: {trial + 1}/{trials} trials, {time.time() - t0:.0f} s", flush=True)
    out = {k: np.array(v) for k, v in rec.items()}
    cov = {k: np.array(v, float).mean(0) for k, v in cover.items()}
    rob = np.concatenate(robot_err)
    return dict(err=out, cover=cov, robot_fits=float(np.mean(robot_fits)), robot_mm=np.percentile(rob, [5, 50, 95]),
                bias=np.median(np.array(bias), 0),
                sigma=np.median(np.array(sig), 0), trials=trials, n=n_stations)


def robot_error_section(trials: int, counts=(10,)):
    acc_rows, cov_rows, verdict, raw = [], [], [], {}
    for n in counts:
        r = robot_error(trials, n)
        raw[n] = r
        med = {k: np.median(v, 0) for k, v in r["err"].items()}
        ratio = med["img"] / med["pose"]
        c = r["cover"]
        acc_rows.append([n, trials, f"{r['robot_mm'][1]:.2f} ({r['robot_mm'][0]:.2f}-{r['robot_mm'][2]:.2f})",
                         f"{med['img'][0]:.4f}", f"{med['img'][1]:.3f}", f"{med['pose'][0]:.4f}", f"{med['pose'][1]:.3f}",
                         f"{ratio[0]:.3f}", f"{ratio[1]:.3f}", f"{med['exact'][0]:.4f}", f"{med['exact'][1]:.3f}",
                         f"{med['cv'][0]:.4f}", f"{med['cv'][1]:.3f}"])
        cov_rows.append([n, trials, f"{c['img'][0]:.3f}", f"{c['img'][1]:.3f}", f"{c['pose'][0]:.3f}",
                         f"{c['pose'][1]:.3f}", f"{r['bias'][0]:.4f} / {r['bias'][1]:.3f}",
                         f"{c['img_lim'][0]:.3f}", f"{c['img_lim'][1]:.3f}", f"{c['pose_lim'][0]:.3f}",
                         f"{c['pose_lim'][1]:.3f}", f"{1 - r['robot_fits']:.2f}"])
        print(acc_rows[-1], cov_rows[-1], flush=True)
        ok_ratio = ratio.max() <= 1.05
        ok_cov = all(0.92 <= v <= 0.98 for v in c["img"])
        ok_lim = all(0.92 <= v <= 0.98 for v in c["img_lim"])
        verdict.append(f"- {n} stations with robot kinematic error: image path no worse than the pose path by more "
                       f"than 5 % (median rotation and translation error of X): **{'met' if ok_ratio else 'not met'}** "
                       f"({ratio[0]:.3f}x, {ratio[1]:.3f}x); its 95 % bounds cover the physical X 92-98 %: "
                       f"**{'met' if ok_cov else 'not met'}** (rotation {c['img'][0]:.3f}, translation "
                       f"{c['img'][1]:.3f}); they cover the limit X 92-98 %: **{'met' if ok_lim else 'not met'}** "
                       f"(rotation {c['img_lim'][0]:.3f}, translation {c['img_lim'][1]:.3f}); {trials} trials, "
                       f"binomial standard error {np.sqrt(0.95 * 0.05 / trials):.3f}")
    acc_header = ["stations", "trials", "robot error median (5-95 %) [mm]", "image path rot [deg]",
                  "image path trans [mm]", "pose path rot [deg]", "pose path trans [mm]", "ratio rot image/pose",
                  "ratio trans image/pose", "robot exact: rot [deg]", "robot exact: trans [mm]",
                  "cv2 PARK rot [deg]", "cv2 PARK trans [mm]"]
    cov_header = ["stations", "trials", "image: physical X rot", "image: physical X trans", "pose: physical X rot",
                  "pose: physical X trans", "limit X - physical X [deg / mm]", "image: limit X rot",
                  "image: limit X trans", "pose: limit X rot", "pose: limit X trans", "'robot poses exact' rejected"]
    return table(acc_header, acc_rows) + "\n\n95 % coverage:\n\n" + table(cov_header, cov_rows), verdict, raw


def speed(repeats: int = 3, n_images: int = 20):
    intr = default_camera()
    rows, raw = [], {}
    for spec, (noise, blur) in TARGETS.items():
        tgt = parse_target(spec)
        ds = render_dataset(np.random.default_rng(7), n_images, tgt, intr, noise=noise, blur_px=blur)
        t_ours, t_cv = [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                calibrate_images(ds.base_T_gripper, ds.images, tgt, intr)
            t1 = time.perf_counter()
            dets = [tgt.detect(im) for im in ds.images]
            ok = [k for k, d in enumerate(dets) if d is not None]
            opencv_park([dets[k] for k in ok], intr, ds.base_T_gripper[ok])
            t2 = time.perf_counter()
            t_ours.append(t1 - t0)
            t_cv.append(t2 - t1)
        a, b = float(np.median(t_ours)), float(np.median(t_cv))
        raw[spec] = a
        rows.append([spec, n_images, f"{a:.3f}", f"{b:.3f}", f"{a / b:.2f}"])
        print(rows[-1], flush=True)
    header = ["target", "images (640x480)", "handeye: detect + PnP + calibrate + refine [s]",
              "OpenCV: detect + solvePnP + calibrateHandEye [s]", "ratio"]
    return table(header, rows), raw


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=12)
    ap.add_argument("--robot-trials", type=int, default=100)
    ap.add_argument("--only-robot", action="store_true", help="run only the robot-error study (prints, writes nothing)")
    args = ap.parse_args(argv)
    t0 = time.time()
    rob_md, rob_verdict, _ = robot_error_section(args.robot_trials)
    if args.only_robot:
        print(rob_md)
        print("\n".join(rob_verdict))
        return
    acc_md, acc = accuracy(args.trials)
    spd_md, spd = speed()
    verdict = []
    for spec, r in acc.items():
        ok_x = r["ours"][1] <= 0.5 and r["ours"][0] <= 0.05
        verdict.append(f"- {spec}: X within 0.5 mm and 0.05 deg median: **{'met' if ok_x else 'not met'}** "
                       f"({r['ours'][1]:.3f} mm, {r['ours'][0]:.4f} deg); translation error <= 0.5x cv2 PARK: "
                       f"**{'met' if r['ratio'] <= 0.5 else 'not met'}** ({r['ratio']:.3f}x)")
    for spec, s in spd.items():
        verdict.append(f"- {spec}: 20 images in under 5 s: **{'met' if s < 5 else 'not met'}** ({s:.2f} s)")
    md = f"""## Vision: from rendered images to X (`benchmarks/bench_vision.py`)

{machine()}; {args.trials} trials of 15 eye-in-hand stations per target, 640x480 camera with
barrel distortion (k1 = -0.12), blur, lighting gradient, vignetting and image noise tuned for about
0.3 px corner scatter (the measured per-axis RMS of detected minus true corners is in the table).
Errors are medians over trials of the angle of `R_est R_true^T` and of `|t_est - t_true|`.
OpenCV's baseline uses the same detected pixels: `cv2.solvePnP` (iterative) per image, then
`cv2.calibrateHandEye(..., method=CALIB_HAND_EYE_PARK)`.

{acc_md}

### With robot kinematic error

Eye-in-hand stations recorded by a UR10e-like arm whose joint offsets (0.05 deg), link lengths
(0.7 mm) and twists (0.03 deg) are off (`handeye.simulate.arm_stations`, reported poses = nominal
forward kinematics), images rendered from the true poses (chessboard 9x6, 0.3 px corners).
Image path: `calibrate_images` (robot pose error estimated jointly, default). Pose path:
`handeye.calibrate` on the PnP poses of the same accepted images (default refinement). "Robot
exact": the same reprojection refinement with `robot_noise="exact"` (the model before). Errors
are medians over trials; coverage is the fraction of trials whose X error lies within the
reported 95 % bound (rotation and translation separately). Coverage is given for two truths: the
physical X, and the *limit X* - what a pose-level refinement on 300 exact images of the same
arm converges to. They differ because kinematic error that is constant in the gripper frame
(the last link's offset, length and twist errors) is indistinguishable from X: no calibration
from this robot's reported poses can find the physical X closer than that (the column "limit X -
physical X"); only a kinematic calibration of the arm can. The last column is how often the F
test rejected "robot poses exact" (it should: the robot error is millimetres, the corner noise
0.3 px). Rendered at 2x2 supersampling per pixel to keep the run short.

{rob_md}

Speed (median of 3 runs, interleaved in one process; includes target detection on every image):

{spd_md}

Targets:

{chr(10).join(verdict + rob_verdict)}

Run time of this script: {time.time() - t0:.0f} s.  Re-run: `PYTHONPATH=src python benchmarks/bench_vision.py`.
"""
    write_section("vision", md)
    print(md)


if __name__ == "__main__":
    main()
