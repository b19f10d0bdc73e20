"""A 4-axis robot whose tool only turns about the axis: X's rotation about it given (camera_yaw).

When the tool turns about the axis without moving around it, the translations no longer fix X's
rotation about the axis (handeye.reduced: the family ``Rot(L', d) X`` fits the data equally well);
``calibrate(dof=4, camera_z=..., camera_yaw=...)`` takes that angle from the user as the yaw of X's
rotation (ROS rpy).  Laws: exact recovery on noise-free data (both setups); the given yaw is held
exactly and the data fit every yaw equally well; the covariance is zero along both given
directions; the 95 % regions cover the truth; files, summary and report say it was given; bad
values are refused.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from conftest import seeded

import handeye
from handeye import cli, reduced, se3, simulate
from handeye.errors import DegenerateMotionError, InputFileError, OptionError

NOISE = dict(robot_rot=np.radians(0.02), robot_trans=2e-4, sensor_rot=np.radians(0.05),
             sensor_trans=(3e-4, 3e-4, 9e-4))


def _in_place(rng, n, setup):
    """The tool turns about one vertical line (and moves along it): SCARA joints 3 and 4 only."""
    st = simulate.planar_stations(rng, n, reach=0.0)
    if setup == "eye_in_hand":
        return st
    G = st.base_T_gripper
    X = se3.make(se3.rot(np.array([1.0, 0.1, 0.0]), np.pi - 0.2), np.array([0.5, 0.05, 1.1]))
    Z = se3.make(se3.rot(rng.normal(size=3), 0.3), rng.uniform(-0.03, 0.03, 3) + [0.0, 0.0, 0.06])
    return simulate.Stations(G, se3.inv(X) @ G @ Z, X, Z, "eye_to_hand")


def _yaw(X):
    return float(reduced.yaw(X[:3, :3]))


@pytest.mark.parametrize("setup", ["eye_in_hand", "eye_to_hand"])
@pytest.mark.parametrize("seed", range(3))
def test_turning_in_place_needs_the_yaw_and_recovers_x_with_it(setup, seed):
    st = _in_place(seeded(seed), 8, setup)
    with pytest.raises(DegenerateMotionError, match="camera_yaw"):
        handeye.calibrate(st.base_T_gripper, st.cam_T_target, setup=setup, dof=4, camera_z=st.X[2, 3])
    cal = handeye.calibrate(st.base_T_gripper, st.cam_T_target, setup=setup, dof=4, camera_z=st.X[2, 3],
                            camera_yaw=_yaw(st.X))
    for est, true in ((cal.X, st.X), (cal.Z, st.Z)):
        r, t = se3.pose_error(est, true)
        assert r < 1e-7 and t < 1e-6
    assert cal.given["camera_yaw_deg"] == pytest.approx(np.degrees(_yaw(st.X)))


@pytest.mark.parametrize("setup", ["eye_in_hand", "eye_to_hand"])
def test_the_given_yaw_is_held_exactly_and_every_yaw_fits_alike(setup):
    """Stations turning in place with noisy sensor poses, the robot's exact (then the family of
    solutions is exact: robot noise moves the flange off the line, and its scatter fixes the angle
    weakly): a yaw 5 deg off gives the same residuals, X's yaw equal to the value given to 1e-10,
    X turned about the axis only, and a covariance with zero variance along both held directions."""
    rng = seeded(20)
    noise = dict(NOISE, robot_rot=0.0, robot_trans=0.0)
    st = simulate.add_noise(rng, _in_place(rng, 10, setup), **noise)
    y0 = _yaw(st.X)
    kw = dict(setup=setup, dof=4, camera_z=st.X[2, 3], noise=noise)
    a = handeye.calibrate(st.base_T_gripper, st.cam_T_target, camera_yaw=y0, **kw)
    b = handeye.calibrate(st.base_T_gripper, st.cam_T_target, camera_yaw=y0 + np.radians(5.0), **kw)
    assert _yaw(a.X) == pytest.approx(y0, abs=1e-10) and _yaw(b.X) == pytest.approx(y0 + np.radians(5.0), abs=1e-10)
    assert a.X[2, 3] == pytest.approx(st.X[2, 3], abs=1e-12) and b.X[2, 3] == pytest.approx(st.X[2, 3], abs=1e-12)
    np.testing.assert_allclose(b.residual_trans_mm, a.residual_trans_mm, atol=1e-5)
    np.testing.assert_allclose(b.residual_rot_deg, a.residual_rot_deg, atol=1e-7)
    # the rotations differ by a turn about the axis
    k = np.array(a.given["axis_X"])
    w = se3.log_so3(b.X[:3, :3] @ a.X[:3, :3].T)
    assert np.linalg.norm(np.cross(w, k)) < 1e-8 and abs(abs(w @ k) - np.radians(5.0)) < 0.2 * np.radians(5.0)
    F = reduced.fixed_directions(12, a.X)[:, :6]
    for row in F:
        assert abs(row @ a.covariance[:6, :6] @ row) < 1e-16 * np.abs(a.covariance).max() + 1e-24
    assert np.sum(np.linalg.eigvalsh(a.covariance[:6, :6]) > 1e-12 * np.abs(a.covariance).max()) == 4


def test_the_95_percent_regions_cover_the_estimated_part_with_the_yaw_given():
    """40 noisy data sets turning in place, 8 stations, noise estimated.  A correct error bar covers
    95 %: at least 32 of 40 fail with probability < 1e-4 (binomial); an error bar that ignored the
    held directions' coupling (or counted them as estimated) fails it."""
    rng = seeded(30)
    hit_r = hit_t = 0
    for _ in range(40):
        st = simulate.add_noise(rng, _in_place(rng, 8, "eye_in_hand"), **NOISE)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cal = handeye.calibrate(st.base_T_gripper, st.cam_T_target, dof=4, camera_z=st.X[2, 3],
                                    camera_yaw=_yaw(st.X))
        u = cal.to_dict()["uncertainty"]["X"]
        r, t = se3.pose_error(cal.X, st.X)
        hit_r += r <= u["bound_rotation_deg"]
        hit_t += t <= u["bound_translation_mm"]
    assert hit_r >= 32 and hit_t >= 32, (hit_r, hit_t)


def test_moving_scara_with_the_yaw_given_holds_it_and_tightens_the_rotation_about_the_axis():
    rng = seeded(40)
    st = simulate.add_noise(rng, simulate.planar_stations(rng, 10), **NOISE)
    free = handeye.calibrate(st.base_T_gripper, st.cam_T_target, dof=4, camera_z=st.X[2, 3])
    held = handeye.calibrate(st.base_T_gripper, st.cam_T_target, dof=4, camera_z=st.X[2, 3], camera_yaw=_yaw(st.X))
    assert _yaw(held.X) == pytest.approx(_yaw(st.X), abs=1e-10)
    k = np.array(held.given["axis_X"])
    assert k @ held.covariance[:3, :3] @ k < 0.1 * (k @ free.covariance[:3, :3] @ k)


def test_result_file_summary_report_and_cli(tmp_path, capsys):
    rng = seeded(50)
    st = simulate.add_noise(rng, _in_place(rng, 8, "eye_in_hand"), **NOISE)
    y = float(np.degrees(_yaw(st.X)))
    cal = handeye.calibrate(st.base_T_gripper, st.cam_T_target, dof=4, camera_z=st.X[2, 3], camera_yaw=np.radians(y))
    assert "yaw of X's rotation" in cal.summary() and "GIVEN, not estimated" in cal.summary()
    rows = lambda T: "\n".join(",".join(f"{v:.12g}" for v in r) for r in T.reshape(-1, 16)) + "\n"  # noqa: E731
    robot, sensor, out = tmp_path / "r.csv", tmp_path / "s.csv", tmp_path / "res.yaml"
    robot.write_text(rows(st.base_T_gripper))
    sensor.write_text(rows(st.cam_T_target))
    base = ["calibrate", "--robot", str(robot), "--sensor", str(sensor), "--setup", "eye-in-hand"]
    assert cli.main(base + ["--dof", "4", "--camera-z", repr(float(st.X[2, 3])), "--camera-yaw", repr(y),
                            "-o", str(out)]) == 0
    assert "yaw of X's rotation" in capsys.readouterr().out
    loaded = handeye.io.load_calibration(out)
    assert loaded.given["camera_yaw_deg"] == pytest.approx(y) and _yaw(loaded.X) == pytest.approx(np.radians(y), abs=1e-9)
    html = tmp_path / "r.html"
    assert cli.main(["report", str(out), "-o", str(html)]) == 0
    assert "yaw of X" in html.read_text()
    # without the yaw the same data are refused, naming the option; the yaw without --dof 4 is refused
    assert cli.main(base + ["--dof", "4", "--camera-z", repr(float(st.X[2, 3]))]) != 0
    assert "--camera-yaw" in capsys.readouterr().err
    assert cli.main(base + ["--camera-yaw", "10"]) != 0
    assert "--camera-yaw goes with --dof 4" in capsys.readouterr().err
    # a hostile file: the given yaw must be a number of degrees
    text = out.read_text().replace(f"camera_yaw_deg: {loaded.given['camera_yaw_deg']!r}", "camera_yaw_deg: yes")
    assert "camera_yaw_deg: yes" in text
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    with pytest.raises(InputFileError, match="camera_yaw_deg"):
        handeye.io.load_calibration(bad)


def test_bad_yaw_values_are_refused():
    rng = seeded(60)
    st = _in_place(rng, 6, "eye_in_hand")
    for v, what in ((float("nan"), "finite"), ("east", "number"), (10.0, "finite")):
        with pytest.raises(OptionError, match=what):
            handeye.calibrate(st.base_T_gripper, st.cam_T_target, dof=4, camera_z=st.X[2, 3], camera_yaw=v)
    with pytest.raises(OptionError, match="only with dof=4"):
        handeye.calibrate(st.base_T_gripper, st.cam_T_target, camera_yaw=0.1)
    d = json.loads(json.dumps(handeye.calibrate(st.base_T_gripper, st.cam_T_target, dof=4, camera_z=st.X[2, 3],
                                                camera_yaw=0.3).to_dict()))
    assert d["given"]["camera_yaw_deg"] == pytest.approx(np.degrees(0.3))


def test_sensitivity_with_the_yaw_given_matches_its_first_order_prediction():
    """Stations turning in place: the 4-DOF study needs the yaw; with it, the per-axis std of X's
    error over 3,000 trials (relative sd 1.3 %) agrees with the first-order prediction within 10 %
    (a prediction of another pipeline, e.g. with the angle estimated, differs by far more)."""
    from handeye.study import sensitivity

    st = _in_place(seeded(70), 10, "eye_in_hand")
    kw = dict(noise=NOISE, X=st.X, Z=st.Z, dof=4, influence=False, seed=int(seeded(71).integers(1 << 30)))
    with pytest.raises(DegenerateMotionError, match="camera_yaw"):
        sensitivity(st.base_T_gripper, trials=50, **kw)
    res = sensitivity(st.base_T_gripper, trials=3000, camera_yaw=_yaw(st.X), **kw)
    p = res.prediction
    np.testing.assert_allclose(res.rot_axis_deg.std(0)[:2], p.std_rot_deg[:2], rtol=0.10)
    np.testing.assert_allclose(res.trans_axis_mm.std(0)[:2], p.std_trans_mm[:2], rtol=0.10)
    assert "yaw of X's rotation" in res.summary() and res.given["camera_yaw_deg"] == pytest.approx(np.degrees(_yaw(st.X)))


def test_cli_sensitivity_with_the_yaw_from_recorded_data(tmp_path, capsys):
    """handeye sensitivity --dof 4 --camera-z --camera-yaw on recorded stations turning in place: X
    from calibrate(dof=4) with both values, the study with both held; the yaw refused without --dof 4
    and by plan evaluate (which takes no yaw)."""
    rng = seeded(80)
    st = simulate.add_noise(rng, _in_place(rng, 8, "eye_in_hand"), **NOISE)
    rows = lambda T: "\n".join(",".join(f"{v:.12g}" for v in r) for r in T.reshape(-1, 16)) + "\n"  # noqa: E731
    robot, sensor, out = tmp_path / "r.csv", tmp_path / "s.csv", tmp_path / "sens.json"
    robot.write_text(rows(st.base_T_gripper))
    sensor.write_text(rows(st.cam_T_target))
    y = float(np.degrees(_yaw(st.X)))
    base = ["--robot", str(robot), "--sensor", str(sensor), "--setup", "eye-in-hand"]
    args = base + ["--dof", "4", "--camera-z", repr(float(st.X[2, 3])), "--camera-yaw", repr(y)]
    assert cli.main(["sensitivity", *args, "--trials", "200", "--no-influence", "-o", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["given"]["camera_yaw_deg"] == pytest.approx(y) and d["given"]["assumed_yaw_deg"] == pytest.approx(y)
    assert "yaw of X's rotation" in capsys.readouterr().out
    assert cli.main(["sensitivity", *base, "--camera-yaw", "3", "--trials", "20"]) != 0
    assert "--camera-yaw goes with --dof 4" in capsys.readouterr().err
    with pytest.raises(SystemExit):                 # an option plan evaluate does not have
        cli.main(["plan", "evaluate", *args])
    assert "--camera-yaw" in capsys.readouterr().err
