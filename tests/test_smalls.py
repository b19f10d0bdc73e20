"""Small silent behaviours of issue 24, each checked where a user meets it.

- ``dof=4`` refuses a six-axis ``method`` / ``pairing`` it cannot honour and reports the method
  it used (``"reduced"``, the 4-DOF closed form), in the library and on the command line;
- ``validate`` on (some of) the calibration's own stations says it is no independent check;
- robust mode on 3-5 stations falls back to the plain fit with a warning;
- ``handeye sensitivity`` numbers stations from 1;
- ``sensitivity`` / ``plan`` with ``--calibration`` assume the calibration's estimated noise and
  say which noise they assumed;
- the sensitivity study's trials are processed in chunks: the same numbers for any chunk size.
"""

from __future__ import annotations

import json
import re
import warnings

import numpy as np
import pytest
import yaml
from conftest import seeded
from scipy.spatial.transform import Rotation

import handeye
from handeye import simulate
from handeye.cli import main
from handeye.errors import HandEyeWarning, OptionError

from test_cli_validation import write_csv  # noqa: E402  (the one CSV writer of the CLI tests)

SR, ST = np.radians(0.05), 0.0003


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _noisy(rng, n, X=None, Z=None):
    return simulate.add_pnp_noise(rng, simulate.stations(rng, n, X=X, Z=Z), sensor_rot=SR, sensor_trans=ST,
                                  robot_rot=np.radians(0.03), robot_trans=5e-4)


def _quiet(fn, *a, **k):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fn(*a, **k)


# ------------------------------------------------------------------ 1. dof=4, method and pairing


def _scara(seed=0, n=8):
    st = simulate.planar_stations(seeded(seed), n)
    return simulate.add_noise(seeded(seed + 1), st, robot_rot=0.0, robot_trans=2e-4, sensor_rot=np.radians(0.05),
                              sensor_trans=(3e-4, 3e-4, 9e-4))


def test_dof4_reports_the_method_it_used():
    st = _scara()
    cal = _quiet(handeye.calibrate, st.base_T_gripper, st.cam_T_target, setup="eye_in_hand", dof=4,
                 camera_z=st.X[2, 3])
    assert cal.method == "reduced"                      # not the six-axis default it never ran
    assert "method reduced" in cal.summary()
    # asking for the 4-DOF closed form by name gives the same calibration
    same = _quiet(handeye.calibrate, st.base_T_gripper, st.cam_T_target, setup="eye_in_hand", dof=4,
                  camera_z=st.X[2, 3], method="reduced")
    assert np.array_equal(same.X, cal.X)
    # and a six-axis calibration of the same name is refused: "reduced" is not a motion solver
    with pytest.raises(OptionError):
        handeye.calibrate(st.base_T_gripper, st.cam_T_target, setup="eye_in_hand", method="reduced")


@pytest.mark.parametrize("option, value", [("method", "park_martin"), ("method", "tsai_lenz"),
                                           ("pairing", "consecutive"), ("pairing", "all")])
def test_dof4_refuses_six_axis_options_it_cannot_honour(option, value):
    st = _scara()
    with pytest.raises(OptionError, match=rf"{option}='{value}' does not apply with dof=4"):
        handeye.calibrate(st.base_T_gripper, st.cam_T_target, setup="eye_in_hand", dof=4, camera_z=st.X[2, 3],
                          **{option: value})


def test_dof4_plan_choose_refuses_six_axis_options():
    from handeye.plan import choose_poses, generate_candidates
    from handeye.noise import Noise

    st = _scara()
    cand = generate_candidates(40, X=st.X, Z=st.Z, bounds=np.array([[0.2, 0.6], [-0.3, 0.3], [0.1, 0.4]]),
                               setup="eye_in_hand", seed=0, dof=4)
    noise = Noise.from_units(robot_rot_deg=0.02, robot_trans_mm=0.2, sensor_rot_deg=0.05, sensor_trans_mm=0.3)
    with pytest.raises(OptionError, match="method='park_martin'"):
        choose_poses(cand, 6, X=st.X, Z=st.Z, noise=noise, dof=4, method="park_martin")


def test_dof4_command_refuses_method_and_reports_reduced(tmp_path, capsys):
    st = _scara()
    r, s = write_csv(tmp_path / "r.csv", st.base_T_gripper), write_csv(tmp_path / "s.csv", st.cam_T_target)
    z = f"{st.X[2, 3]:.9f}"
    for extra in (["--method", "park_martin"], ["--pairing", "consecutive"]):
        code, out, err = run(capsys, "calibrate", "--robot", r, "--sensor", s, "--setup", "eye-in-hand", "--dof", "4",
                             "--camera-z", z, "-o", tmp_path / "bad.yaml", *extra)
        assert code == 2 and f"{extra[0]} {extra[1]} does not apply with --dof 4" in err, err
        assert not (tmp_path / "bad.yaml").exists()
    res = tmp_path / "res.yaml"
    code, out, err = run(capsys, "calibrate", "--robot", r, "--sensor", s, "--setup", "eye-in-hand", "--dof", "4",
                         "--camera-z", z, "-o", res)
    assert code == 0, err
    assert "method reduced" in out
    data = yaml.safe_load(res.read_text())
    assert data["method"].split(" + ")[0] == "reduced"
    # the result reads back and re-solves (its own 4-DOF method; a six-axis re-solve is refused by
    # the data, not by the method's name)
    cal = handeye.io.load_calibration(res)
    assert cal.method == "reduced"
    code, out, err = run(capsys, "resolve", res, "-o", tmp_path / "again.yaml")
    assert code == 0, err
    assert "method reduced" in out
    code, out, err = run(capsys, "resolve", res, "--dof", "4", "--camera-z", z, "--method", "park_martin")
    assert code == 2 and "--method park_martin does not apply with --dof 4" in err


# ------------------------------------------------------------------ 2. validate on own stations


@pytest.fixture
def own(tmp_path, capsys):
    rng = seeded(2401)
    st = _noisy(rng, 12)
    r, s = write_csv(tmp_path / "robot.csv", st.base_T_gripper), write_csv(tmp_path / "sensor.csv", st.cam_T_target)
    res = tmp_path / "result.yaml"
    code, out, err = run(capsys, "calibrate", "--robot", r, "--sensor", s, "--setup", "eye-in-hand", "-o", res)
    assert code == 0, err
    return st, r, s, res, rng


def test_validate_on_the_calibrations_own_stations_says_so(tmp_path, capsys, own):
    st, r, s, res, rng = own
    out_file = tmp_path / "val.json"
    code, out, err = run(capsys, "validate", res, "--robot", r, "--sensor", s, "-o", out_file)
    assert "not an independent check: all 12 stations are the calibration's own" in out, out
    assert "optimistic" in out
    data = json.loads(out_file.read_text())
    rep = data["calibration_stations_repeated"]
    assert rep["stations"] == list(range(1, 13)) and rep["calibration_stations"] == list(range(1, 13))
    assert any("not an independent check" in n for n in data["notes"])
    code, out, err = run(capsys, "validate", res, "--robot", r, "--sensor", s, "-q")
    assert "not an independent check" in out


def test_validate_names_the_repeated_stations_among_new_ones(tmp_path, capsys, own):
    st, r, s, res, rng = own
    new = _noisy(rng, 5, X=st.X, Z=st.Z)
    G = np.concatenate([new.base_T_gripper[:2], st.base_T_gripper[[6, 3]], new.base_T_gripper[2:]])
    C = np.concatenate([new.cam_T_target[:2], st.cam_T_target[[6, 3]], new.cam_T_target[2:]])
    nr, ns = write_csv(tmp_path / "nr.csv", G), write_csv(tmp_path / "ns.csv", C)
    code, out, err = run(capsys, "validate", res, "--robot", nr, "--sensor", ns, "-o", tmp_path / "v.yaml")
    assert "2 of the 7 stations are the calibration's own" in out and "3 = 7, 4 = 4" in out, out
    data = yaml.safe_load((tmp_path / "v.yaml").read_text())
    assert data["calibration_stations_repeated"]["stations"] == [3, 4]
    assert data["calibration_stations_repeated"]["calibration_stations"] == [7, 4]


def test_validate_on_new_stations_has_no_such_note(own):
    st, r, s, res, rng = own
    cal = handeye.io.load_calibration(res)
    new = _noisy(rng, 6, X=st.X, Z=st.Z)
    with warnings.catch_warnings():
        warnings.simplefilter("error", HandEyeWarning)
        v = handeye.validate(cal, new.base_T_gripper, new.cam_T_target)
    assert v.own_stations == [] and not any("independent" in n for n in v.notes)
    assert "calibration_stations_repeated" not in v.to_dict()
    # the same robot poses re-measured by the camera are new measurements, not repeats
    again = simulate.add_pnp_noise(rng, simulate.Stations(st.base_T_gripper, st.cam_T_target, st.X, st.Z,
                                                          "eye_in_hand"), sensor_rot=SR, sensor_trans=ST)
    assert handeye.validate(cal, st.base_T_gripper, again.cam_T_target).own_stations == []
    # and the library warns on its own stations (in memory, the calibration's arrays)
    with pytest.warns(HandEyeWarning, match="not an independent check"):
        v = handeye.validate(cal, cal.base_T_gripper, cal.cam_T_target)
    assert len(v.own_stations) == 12


# ------------------------------------------------------------------ 4. robust mode on few stations


@pytest.mark.parametrize("n", [3, 4, 5])
@pytest.mark.parametrize("refine", [True, False])
def test_robust_on_too_few_stations_falls_back_to_the_plain_fit(n, refine):
    st = _noisy(seeded(40 + n), n)
    plain = _quiet(handeye.calibrate, st.base_T_gripper, st.cam_T_target, refine=refine)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        rob = handeye.calibrate(st.base_T_gripper, st.cam_T_target, robust=True, refine=refine)
    assert any(issubclass(w.category, HandEyeWarning) and "robust rejection needs at least 6 stations" in
               str(w.message) and f"got {n}: it was not done" in str(w.message) for w in rec)
    assert np.array_equal(rob.X, plain.X) and np.array_equal(rob.Z, plain.Z)
    assert rob.inliers is None                          # nothing was screened, so nothing is claimed
    assert any("not done" in w for w in rob.warnings)


def test_robust_on_too_few_stations_on_the_command_line(tmp_path, capsys):
    st = _noisy(seeded(45), 5)
    r, s = write_csv(tmp_path / "r.csv", st.base_T_gripper), write_csv(tmp_path / "s.csv", st.cam_T_target)
    code, out, err = run(capsys, "calibrate", "--robot", r, "--sensor", s, "--setup", "eye-in-hand", "--robust",
                         "-o", tmp_path / "res.yaml")
    assert code == 0, err
    assert "--robust: robust rejection needs at least 6 stations" in out + err
    assert any("it was not done" in w for w in yaml.safe_load((tmp_path / "res.yaml").read_text())["warnings"])


# ------------------------------------------------------------------ 5. sensitivity numbers from 1


def _pose_arg(T):
    q = Rotation.from_matrix(T[:3, :3]).as_quat()
    return ",".join(f"{v:.12g}" for v in np.r_[T[:3, 3], q])


def test_sensitivity_numbers_its_stations_from_1(tmp_path, capsys):
    from handeye import se3

    # three stations turn about the gripper z axis; only the fourth tilts about x: without it X
    # is not determined, so it is the one essential station, and it is station 4
    G0 = se3.make(np.eye(3), [0.5, 0.0, 0.4])
    R = se3.rot(np.array([[0, 0, 1.0]] * 3 + [[1.0, 0, 0]]), np.radians([0, 40, 80, 40]))
    G = G0 @ se3.make(R, np.zeros(3))
    G[3] = G[1] @ se3.make(se3.rot([1.0, 0, 0], np.radians(40)), np.zeros(3))
    X, Z = simulate.stations(seeded(0), 3).X, se3.make(np.eye(3), [0.5, 0, -0.2])
    r = write_csv(tmp_path / "r.csv", G)
    out_file = tmp_path / "sens.yaml"
    code, out, err = run(capsys, "sensitivity", "--robot", r, "--setup", "eye-in-hand", "--X", _pose_arg(X),
                         "--Z", _pose_arg(Z), "--trials", 50, "--no-progress", "-o", out_file)
    assert code == 0, err
    data = yaml.safe_load(out_file.read_text())
    assert data["station_index_base"] == 1
    assert sorted(row["station"] for row in data["influence"]) == [1, 2, 3, 4]
    assert [row["station"] for row in data["influence"] if row["essential"]] == [4]
    # the summary names the same stations as the file, with the same numbers
    rows = {row["station"]: row for row in data["influence"]}
    named = re.findall(r"station (\d+): influence rotation ([-+0-9.]+)%", out)
    assert len(named) == 3, out
    for k, pct in named:
        assert float(pct) == pytest.approx(100 * rows[int(k)]["influence_rot"], abs=0.06)


def test_sensitivity_data_influence_numbers_from_1():
    from handeye.noise import Noise

    st = _noisy(seeded(55), 6)
    noise = Noise.from_units(robot_rot_deg=0.02, robot_trans_mm=0.1, sensor_rot_deg=0.05, sensor_trans_mm=0.3)
    res = handeye.sensitivity(st.base_T_gripper, st.cam_T_target, noise=noise, trials=30, influence_trials=30,
                              progress=False)
    assert sorted(r["station"] for r in res.data_influence) == list(range(1, 7))
    assert sorted(r["station"] for r in res.influence) == list(range(1, 7))
    top = res.data_influence[0]["station"]
    assert f"leaving out station {top} moves X the most" in res.summary()


# ------------------------------------------------------------------ 6. the noise a study assumes


def test_studies_with_a_calibration_assume_its_estimated_noise_and_say_so(tmp_path, capsys, own):
    from handeye.noise import Noise
    from handeye.validation import model_of

    st, r, s, res, rng = own
    m = model_of(handeye.io.load_calibration(res))
    est = Noise.from_components(m.kind, np.sqrt(m.theta))
    sens = tmp_path / "sens.yaml"
    code, out, err = run(capsys, "sensitivity", "--robot", r, "--setup", "eye-in-hand", "--calibration", res,
                         "--trials", 60, "--no-influence", "--no-progress", "-o", sens)
    assert code == 0, err
    assert f"the calibration's estimated noise model, from {res}" in out, out
    data = yaml.safe_load(sens.read_text())
    assert data["noise_source"] == f"the calibration's estimated noise model, from {res}"
    np.testing.assert_allclose(data["noise"]["robot_trans_mm"], 1e3 * est.robot_trans, rtol=1e-9)
    np.testing.assert_allclose(data["noise"]["sensor_trans_mm"], 1e3 * est.sensor_trans, rtol=1e-9)
    # it is not the default noise (0.1 mm robot, 0.3/0.3/1.5 mm sensor)
    assert not np.allclose(data["noise"]["sensor_trans_mm"], [0.3, 0.3, 1.5], rtol=0.05)
    # the plan's evaluation assumes the same noise, and says so in its output and its file
    ev = tmp_path / "ev.json"
    code, out, err = run(capsys, "plan", "evaluate", "--robot", r, "--setup", "eye-in-hand", "--calibration", res,
                         "-o", ev)
    assert code == 0, err
    assert (f"noise assumed (1 sigma): robot {np.degrees(est.robot_rot[0]):.4g} deg / "
            f"{1e3 * est.robot_trans[0]:.4g} mm") in out, out
    assert f"the calibration's estimated noise model, from {res}" in out
    pe = json.loads(ev.read_text())
    assert pe["noise_source"].startswith("the calibration's estimated noise model")
    np.testing.assert_allclose(pe["noise"]["sensor_rot_deg"], np.degrees(est.sensor_rot), rtol=1e-9)


def test_studies_say_when_they_assume_the_default_or_the_given_noise(tmp_path, capsys, own):
    st, r, s, res, rng = own
    code, out, err = run(capsys, "sensitivity", "--robot", r, "--sensor", s, "--setup", "eye-in-hand",
                         "--trials", 40, "--no-influence", "--no-progress")
    assert code == 0, err
    assert ("noise assumed (1 sigma): robot 0.02 deg / 0.1 mm, sensor 0.1 deg / 0.3,0.3,1.5 mm; the default noise"
            in out), out
    code, out, err = run(capsys, "sensitivity", "--robot", r, "--setup", "eye-in-hand", "--calibration", res,
                         "--trials", 40, "--no-influence", "--no-progress", "--robot-trans", "0.25", "-o",
                         tmp_path / "g.yaml")
    assert code == 0, err
    assert "robot 0.02 deg / 0.25 mm" in out and "given on the command line: --robot-trans 0.25" in out
    assert yaml.safe_load((tmp_path / "g.yaml").read_text())["noise"]["robot_trans_mm"] == [0.25] * 3
    # a calibration whose noise is not recorded (closed form only): the default, and why
    nr = tmp_path / "closed.yaml"
    assert run(capsys, "calibrate", "--robot", r, "--sensor", s, "--setup", "eye-in-hand", "--no-refine",
               "-o", nr)[0] == 0
    code, out, err = run(capsys, "plan", "evaluate", "--robot", r, "--setup", "eye-in-hand", "--calibration", nr)
    assert code == 0, err
    assert "the default noise" in out and f"{nr} gives no noise to assume" in out and "not refined" in out


# ------------------------------------------------------------------ 7. sensitivity in chunks


@pytest.mark.parametrize("chunk", [1, 7 * 10, 333 * 10, 16 * 10, None])
def test_sensitivity_does_not_depend_on_the_chunk_size(chunk, monkeypatch):
    from handeye.noise import Noise
    from handeye.study import montecarlo

    st = simulate.stations(seeded(70), 10)
    noise = Noise.from_units(robot_rot_deg=0.02, robot_trans_mm=0.1, sensor_rot_deg=0.1, sensor_trans_mm=[0.3, 0.3, 1.5])
    kw = dict(noise=noise, X=st.X, Z=st.Z, trials=701, seed=5, influence_trials=40, progress=False)
    one = handeye.sensitivity(st.base_T_gripper, **kw, chunk_stations=10 ** 9)       # one chunk: one draw
    if chunk is None:
        monkeypatch.setattr(montecarlo, "CHUNK_STATIONS", 10 * 64)    # the default bound: 64 trials a chunk
    got = handeye.sensitivity(st.base_T_gripper, **kw, chunk_stations=chunk)
    for a in ("rot_deg", "trans_mm", "rot_axis_deg", "trans_axis_mm"):
        assert np.array_equal(getattr(got, a), getattr(one, a)), a
    assert got.influence == one.influence                # the influence's common random numbers too
    assert got.to_dict()["rotation_deg"] == one.to_dict()["rotation_deg"]
    # and the trials are those of the one draw of Noise.draw (the seed's stream, station by station)
    z = noise.draw(np.random.default_rng(5), (701, 10))
    from handeye.study import apply_noise, solve_batch, station_pairs
    from handeye.study.batch import x_errors

    Gn, Cn = apply_noise(st.base_T_gripper, st.cam_T_target, z[:3])
    er, _ = x_errors(solve_batch(Gn, Cn, station_pairs(st.base_T_gripper, st.cam_T_target, "auto"),
                                 setup="eye_in_hand", method="zhuang_roth"), st.X)
    np.testing.assert_allclose(got.rot_axis_deg[:3], er, rtol=1e-9, atol=1e-12)


def test_reduced_sensitivity_does_not_depend_on_the_chunk_size():
    from handeye.noise import Noise

    st = simulate.planar_stations(seeded(71), 8)
    noise = Noise.from_units(robot_rot_deg=0.0, robot_trans_mm=0.2, sensor_rot_deg=0.05, sensor_trans_mm=0.3)
    kw = dict(noise=noise, X=st.X, Z=st.Z, trials=300, seed=2, influence_trials=30, progress=False, dof=4)
    one = handeye.sensitivity(st.base_T_gripper, **kw, chunk_stations=10 ** 9)
    got = handeye.sensitivity(st.base_T_gripper, **kw, chunk_stations=8 * 13)
    for a in ("rot_deg", "trans_mm", "rot_axis_deg", "trans_axis_mm"):
        assert np.array_equal(getattr(got, a), getattr(one, a)), a
    assert got.influence == one.influence


# ------------------------------------------------------------------ 3. "robot pose is off" on rendered images


def _rendered_example():
    """The rendered ChArUco data set of examples/images_example.py (12 images, exact robot poses)."""
    pytest.importorskip("cv2")
    from handeye import se3
    from handeye.vision.render import default_camera, render_dataset
    from handeye.vision.targets import parse_target

    X = se3.make(se3.rot([0.2, -0.3, 1.0], np.radians(35.0)), [0.03, -0.05, 0.11])
    return render_dataset(np.random.default_rng(2026), 12, parse_target("charuco:7x5:0.035:0.026"),
                          default_camera(), X=X, noise=4.0, blur_px=0.8)


@pytest.fixture(scope="module")
def rendered():
    return _rendered_example()


def _off_warnings(res):
    return [w for w in res.warnings if "its robot pose is off by" in w]


def test_exact_robot_poses_on_rendered_images_draw_no_off_pose_warning(rendered):
    from handeye.vision.pipeline import calibrate_images

    ds = rendered
    res = _quiet(calibrate_images, ds.base_T_gripper, ds.images, ds.target, ds.intrinsics, setup="eye_in_hand")
    assert _off_warnings(res) == [], res.warnings
    # the pixel model alone calls a station off here (the images' own pose errors are beyond white
    # pixel noise); the scatter of the other stations' corrections says it is not
    tests = res.reprojection.station_tests
    assert tests and all(t["fits"] for t in tests)
    assert any(t["p_model"] < 1e-3 <= t["p_scatter"] for t in tests), tests


@pytest.mark.parametrize("station, deg, mm", [(4, 0.5, 2.0), (0, 0.0, 2.0)])
def test_a_jolted_robot_pose_is_still_named(rendered, station, deg, mm):
    from handeye import se3
    from handeye.vision.pipeline import calibrate_images

    ds = rendered
    G = ds.base_T_gripper.copy()
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    G[station] = G[station] @ se3.make(se3.rot(axis, np.radians(deg)), mm * 1e-3 * np.array([0.6, 0.0, -0.8]))
    res = _quiet(calibrate_images, G, ds.images, ds.target, ds.intrinsics, setup="eye_in_hand")
    off = _off_warnings(res)
    assert len(off) == 1 and off[0].startswith(f"station {station + 1} "), res.warnings


def test_the_scatter_test_holds_its_level_for_any_correlation_and_finds_a_jolt():
    from handeye.vision.refine_reprojection import _scatter_test

    rng = seeded(2403)
    # corrections with a strongly correlated covariance of mixed units (rad and m): the shape the
    # pixel model gets wrong; under it the test rejects no more often than its level
    A = rng.normal(size=(6, 6)) * np.r_[[3e-4] * 3, [2e-4] * 3]
    L = np.linalg.cholesky(A @ A.T + np.diag(np.r_[[1e-10] * 3, [1e-10] * 3]))
    draws, m, level = 2000, 11, 0.05
    rejected = 0
    for _ in range(draws):
        d = rng.standard_normal((m + 1, 6)) @ L.T
        rejected += _scatter_test(d[0], d[1:], 1)[1] < level
    # binomial tail at 1e-4 above the level
    assert rejected / draws <= level + 3.7 * np.sqrt(level * (1 - level) / draws), rejected / draws
    # a correction 12 standard deviations out along one coordinate is found after testing 12 stations
    d = rng.standard_normal((m + 1, 6)) @ L.T
    d[0] = 12.0 * np.sqrt(np.diag(L @ L.T)) * np.eye(6)[3]
    assert _scatter_test(d[0], d[1:], 12)[1] < 1e-3
    assert _scatter_test(d[0], d[1:2], 12) is None          # too few others to show a scatter
