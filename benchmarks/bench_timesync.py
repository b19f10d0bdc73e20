"""Clock-offset recovery on simulated streams: 100 Hz robot, 30 Hz camera, 37 ms offset.

Run: ``PYTHONPATH=src python benchmarks/bench_timesync.py`` (writes the ``timesync`` section of
docs/benchmarks.md).  Each seed simulates a robot visiting 12 look-at stations (1 s stops,
1.5 s minimum-jerk moves, about 29 s of data) with independent per-sample pose noise; the
offset is estimated by angular-speed cross-correlation alone (no X), then refined jointly
with X (:func:`handeye.timesync.synchronize`, ``refine_with_X=True``).

Every draw is seeded, so the table is a function of the code: the section names the commit it
was run on.  (The section of 2026-12-12 did not reproduce later because simulate, se3 and noise
changed on 2026-12-15 and it was not re-run: the old tree still gives its numbers bit for bit,
with OPENBLAS_CORETYPE set or unset.)
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from _report import machine, table, write_section  # noqa: E402

from handeye import se3, simulate  # noqa: E402
from handeye.io.trajectories import Trajectory  # noqa: E402
from handeye.calibration import closed_form_X  # noqa: E402
from handeye.timesync import estimate_offset, synchronize  # noqa: E402

OFFSET = 0.037
SEEDS = range(20)
LEVELS = {
    "typical (camera 0.1 deg, 0.3/0.3/1.5 mm)": dict(robot_rot=np.radians(0.005), robot_trans=1e-5,
                                                    sensor_rot=np.radians(0.1), sensor_trans=[3e-4, 3e-4, 1.5e-3]),
    "noisy (camera 0.5 deg, 1/1/5 mm)": dict(robot_rot=np.radians(0.01), robot_trans=2e-5,
                                             sensor_rot=np.radians(0.5), sensor_trans=[1e-3, 1e-3, 5e-3]),
    "typical + dropouts (12 bursts of 5-19 camera frames lost)": dict(
        robot_rot=np.radians(0.005), robot_trans=1e-5, sensor_rot=np.radians(0.1),
        sensor_trans=[3e-4, 3e-4, 1.5e-3], dropouts=12),
}


def drop(rng, n, bursts):
    """Keep-mask with ``bursts`` runs of 5-19 lost frames (the target not seen)."""
    keep = np.ones(n, bool)
    for start in rng.choice(n - 20, bursts, replace=False):
        keep[start:start + rng.integers(5, 20)] = False
    return keep


def run_level(noise: dict):
    noise = dict(noise)
    bursts = noise.pop("dropouts", 0)
    xc, xc_std, joint, joint_std, t_xc, t_joint, x_err = [], [], [], [], [], [], []
    for seed in SEEDS:
        s = simulate.streams(np.random.default_rng(seed), 12, robot_rate=100.0, sensor_rate=30.0, offset=OFFSET, **noise)
        if bursts:
            keep = drop(np.random.default_rng(1000 + seed), len(s.sensor_stamps), bursts)
            s.sensor_stamps, s.cam_T_target = s.sensor_stamps[keep], s.cam_T_target[keep]
        t0 = time.perf_counter()
        est = estimate_offset(s.robot_stamps, s.base_T_gripper, s.sensor_stamps, s.cam_T_target)
        t1 = time.perf_counter()
        sy = synchronize(Trajectory(s.robot_stamps, s.base_T_gripper, "robot"),
                         Trajectory(s.sensor_stamps, s.cam_T_target, "sensor"), refine_with_X=True,
                         solve_X=closed_form_X)
        t2 = time.perf_counter()
        xc.append(est.offset - OFFSET)
        xc_std.append(est.std)
        joint.append(sy.offset.offset - OFFSET)
        joint_std.append(sy.offset.std)
        t_xc.append(t1 - t0)
        t_joint.append(t2 - t1)
        from handeye import calibrate
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cal = calibrate(sy.base_T_gripper, sy.cam_T_target)
        x_err.append(se3.pose_error(cal.X, s.X))
    return (np.array(xc), np.array(xc_std), np.array(joint), np.array(joint_std), np.median(t_xc), np.median(t_joint),
            np.array(x_err))


def row(name, err, std):
    a = np.abs(err) * 1e3
    return [name, float(np.mean(err) * 1e3), float(np.median(a)), float(np.percentile(a, 95)), float(a.max()),
            f"{int(np.sum(a < 2.0))}/{len(a)}", float(np.median(std) * 1e3), float(np.sqrt(np.mean((err / std) ** 2)))]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 epilog="Writes the 'timesync' section of docs/benchmarks.md.")
    ap.parse_args(argv)
    rows, extra = [], []
    for level, noise in LEVELS.items():
        xc, xs, jt, js, txc, tj, xe = run_level(noise)
        rows.append(row(f"{level}: cross-correlation", xc, xs))
        rows.append(row(f"{level}: + joint with X", jt, js))
        extra.append(f"- {level}: X from the settled stations after alignment: median rotation error "
                     f"{np.median(xe[:, 0]):.4f} deg, median translation error {np.median(xe[:, 1]):.3f} mm; "
                     f"median time per estimate {txc * 1e3:.0f} ms (cross-correlation), {tj * 1e3:.0f} ms "
                     "(full synchronize with joint refinement); absolute times on a shared machine, indicative only")
        print(level, "xc max |err| ms", np.abs(xc).max() * 1e3, "joint", np.abs(jt).max() * 1e3)
    md = (f"## Time alignment (`benchmarks/bench_timesync.py`)\n\n{machine()}\n\n"
          f"Simulated streams: robot 100 Hz, camera 30 Hz, true offset {OFFSET * 1e3:.0f} ms "
          f"(`t_robot = t_sensor + offset`), 12 stations, about 29 s, {len(SEEDS)} seeds per row "
          f"(seeds {SEEDS.start}-{SEEDS.stop - 1}, dropouts drawn from 1000 + seed): a re-run on the commit named "
          "above reproduces the table exactly (the times below vary), a run on other code need not. "
          "Errors are estimate minus truth in milliseconds; 'reported std' is the median standard error the "
          "estimator states; 'z rms' is the rms of error / reported std (1 means the stated uncertainty is right, "
          "below 1 conservative).\n\n"
          + table(["noise, estimator", "mean err [ms]", "median |err| [ms]", "95% |err| [ms]", "max |err| [ms]",
                   "within 2 ms", "reported std [ms]", "z rms"], rows)
          + "\n\n" + "\n".join(extra) + "\n\nNo peer implementation is compared: OpenCV has no clock-offset "
          "estimation for hand-eye streams.\n")
    write_section("timesync", md)
    print(md)


if __name__ == "__main__":
    main()
