"""The sensitivity study and the plan evaluation of a 4-axis robot (``dof=4``, handeye.reduced).

Laws: the first-order prediction of the 4-DOF closed form agrees with its Monte Carlo per axis
(both setups); the given value moves only the translation along the axis; the study's trials
are the closed form ``calibrate(dof=4)`` starts from; options and stations that make no sense
for a 4-axis robot are refused with a clear error, in Python and on the command line.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from conftest import seeded
from test_reduced import _eye_to_hand, _noisy, _stations

import handeye
from handeye import cli, motions, reduced, se3, simulate
from handeye.errors import DegenerateMotionError, HandEyeError, OptionError
from handeye.plan import evaluate_plan
from handeye.study import sensitivity, sweep
from handeye.study.batch import solve_reduced_batch

NOISE = dict(robot_rot=np.radians(0.02), robot_trans=2e-4, sensor_rot=np.radians(0.05),
             sensor_trans=(3e-4, 3e-4, 9e-4))


@pytest.mark.parametrize("setup", ["eye_in_hand", "eye_to_hand"])
def test_first_order_prediction_matches_the_monte_carlo(setup):
    """Per-axis std of X's error, 4,000 trials: the std estimates have a relative sd of
    1/sqrt(2 T) = 1.1 %, so the 10 % tolerance is 9 of them (plus the linearization's own
    error, 1-3 % at this noise): a correct implementation fails with probability far below 1e-4,
    a prediction of the wrong solver, noise or frame (errors of 30 % and more) fails."""
    st = _stations(seeded(3), 10, setup)
    res = sensitivity(st.base_T_gripper, noise=NOISE, X=st.X, Z=st.Z, setup=setup, dof=4, trials=4000,
                      seed=int(seeded(4).integers(1 << 30)), influence=False)
    p = res.prediction
    assert res.dof == 4 and res.method == "reduced" and p.method == "reduced"
    np.testing.assert_allclose(res.rot_axis_deg.std(0), p.std_rot_deg, rtol=0.10)
    np.testing.assert_allclose(res.trans_axis_mm.std(0)[:2], p.std_trans_mm[:2], rtol=0.10)
    # X's z is the given value (here the true one): no error along z, none predicted
    assert np.abs(res.trans_axis_mm[:, 2]).max() < 1e-9 and p.std_trans_mm[2] == 0.0
    # the medians of the norms too (translation: the part perpendicular to the axis)
    assert p.median_rot_deg == pytest.approx(np.median(res.rot_deg), rel=0.10)
    assert p.median_trans_mm == pytest.approx(np.median(res.trans_mm), rel=0.10)


@pytest.mark.parametrize("setup", ["eye_in_hand", "eye_to_hand"])
def test_the_given_value_shifts_only_the_translation_along_the_axis(setup):
    """The same noise draws (seed), camera_z shifted by 20 mm: the rotation errors are identical,
    the errors of the observable translation (perpendicular to the axis) are identical, and the
    whole translation error moves by 20 mm / k_z along the axis k.  Exact when the robot's
    rotations share one axis exactly (robot rotation noise tilts each trial's axis slightly, and
    the shift then follows that trial's axis), so the robot's rotations are noise-free here."""
    st = _stations(seeded(5), 9, setup)
    noise = dict(NOISE, robot_rot=0.0)
    seed = int(seeded(6).integers(1 << 30))
    kw = dict(noise=noise, X=st.X, Z=st.Z, setup=setup, dof=4, trials=300, seed=seed, influence=False)
    a = sensitivity(st.base_T_gripper, **kw)
    b = sensitivity(st.base_T_gripper, camera_z=st.X[2, 3] + 0.02, **kw)
    k = np.array(a.given["axis_X"])
    np.testing.assert_array_equal(b.rot_axis_deg, a.rot_axis_deg)
    np.testing.assert_allclose(b.trans_mm, a.trans_mm, atol=1e-7)
    np.testing.assert_allclose(b.trans_axis_mm - a.trans_axis_mm, np.broadcast_to(20.0 / k[2] * k, (300, 3)), atol=1e-7)
    assert b.given["camera_z_m"] == pytest.approx(st.X[2, 3] + 0.02) and b.given["assumed_z_m"] == st.X[2, 3]
    # with robot rotation noise, the rotations still do not depend on the given value
    c = sensitivity(st.base_T_gripper, **dict(kw, noise=NOISE))
    d = sensitivity(st.base_T_gripper, camera_z=st.X[2, 3] - 0.03, **dict(kw, noise=NOISE))
    np.testing.assert_array_equal(c.rot_deg, d.rot_deg)


def test_the_trials_are_the_closed_form_that_calibrate_starts_from():
    rng = seeded(7)
    st = _noisy(rng, simulate.planar_stations(rng, 8))
    X, phi = solve_reduced_batch(st.base_T_gripper[None], st.cam_T_target[None], setup="eye_in_hand",
                                 camera_z=st.X[2, 3])
    cal = handeye.calibrate(st.base_T_gripper, st.cam_T_target, dof=4, camera_z=st.X[2, 3], refine=False)
    np.testing.assert_allclose(X[0], cal.X, atol=1e-12)
    assert np.isfinite(phi[0]) and phi[0] < reduced.MAX_PHI_STD_DEG


def test_recorded_data_influence_and_summary():
    """Recorded SCARA data: X from calibrate(dof=4) with the given camera_z, the study on the
    stations X and Z predict, leave-one-out influence on both; the summary and the file say
    what was given."""
    rng = seeded(8)
    st = _noisy(rng, simulate.planar_stations(rng, 10))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = sensitivity(st.base_T_gripper, st.cam_T_target, noise=NOISE, dof=4, camera_z=st.X[2, 3], trials=400,
                          influence_trials=100)
    assert res.X[2, 3] == pytest.approx(st.X[2, 3], abs=1e-12)
    assert len(res.influence) == 10 and not any(r["essential"] for r in res.influence)
    assert len(res.data_influence) == 10
    text = res.summary()
    assert "GIVEN, not estimated" in text and "perpendicular" in text
    d = json.loads(json.dumps(res.to_dict()))
    assert d["dof"] == 4 and d["given"]["camera_z_m"] == pytest.approx(st.X[2, 3])
    assert "perpendicular" in d["error_definition"] and "axis" in d["prediction"]
    with pytest.raises(OptionError, match="camera_z"):
        sensitivity(st.base_T_gripper, st.cam_T_target, noise=NOISE, dof=4, trials=10)


def test_combinations_that_make_no_sense_are_refused():
    rng = seeded(9)
    st = simulate.planar_stations(rng, 8)
    kw = dict(noise=NOISE, X=st.X, Z=st.Z, trials=20, influence=False)
    with pytest.raises(OptionError, match="dof"):
        sensitivity(st.base_T_gripper, dof=5, **kw)
    with pytest.raises(OptionError, match="camera_z"):
        sensitivity(st.base_T_gripper, camera_z=0.1, **kw)
    with pytest.raises(OptionError, match="tsai_lenz"):
        sensitivity(st.base_T_gripper, dof=4, method="tsai_lenz", **kw)
    with pytest.raises(OptionError, match="pairing"):
        sensitivity(st.base_T_gripper, dof=4, pairing="strided", **kw)
    with pytest.raises(OptionError, match="camera_z"):
        sensitivity(st.base_T_gripper, dof=4, camera_z=float("nan"), **kw)
    # a 6-DOF study of SCARA stations names dof=4; a 4-DOF study of a tilting robot's names dof=6
    with pytest.raises(DegenerateMotionError, match="dof=4"):
        sensitivity(st.base_T_gripper, **kw)
    tilted = simulate.planar_stations(rng, 8, tilt_deg=30.0)
    with pytest.raises(HandEyeError, match="dof=6"):
        sensitivity(tilted.base_T_gripper, dof=4, **dict(kw, X=tilted.X, Z=tilted.Z))
    # the tool turns in place: the translations do not fix the rotation about the axis
    G = st.base_T_gripper.copy()
    G[:, :2, 3] = G[0, :2, 3]
    with pytest.raises(DegenerateMotionError, match="not determined"):
        sensitivity(G, dof=4, **kw)
    # sweeps: noise and stations of the robot's poses only
    sw = sweep("stations", [6, 8], base_T_gripper=st.base_T_gripper, dof=4, X=st.X, Z=st.Z, noise=NOISE, trials=50)
    assert [r["degenerate"] for r in sw.rows] == [False, False] and sw.method == "reduced"
    with pytest.raises(HandEyeError, match="dof=4"):
        sweep("angle", [30.0], dof=4, noise=NOISE, trials=20)


def test_plan_evaluate_dof4_bound_and_degenerate_plans():
    rng = seeded(10)
    st = simulate.planar_stations(rng, 10)
    ev = evaluate_plan(st.base_T_gripper, X=st.X, Z=st.Z, noise=NOISE, dof=4)
    assert ev.dof == 4 and not ev.degenerate and ev.ok
    assert ev.bound_std_trans_mm[2] == 0.0 and ev.prediction.std_trans_mm[2] == 0.0
    # the ML bound is below the closed form's first-order std on the perpendicular directions
    assert np.all(np.array(ev.bound_std_rot_deg[:2]) <= ev.prediction.std_rot_deg[:2] * 1.01)
    assert "given" in ev.to_dict() and any("given when calibrating" in e for e in ev.explanations)
    G = st.base_T_gripper.copy()
    G[:, :2, 3] = G[0, :2, 3]
    bad = evaluate_plan(G, X=st.X, Z=st.Z, noise=NOISE, dof=4)
    assert bad.degenerate and any("without moving around it" in e for e in bad.explanations)
    tilted = simulate.planar_stations(rng, 10, tilt_deg=30.0)
    assert evaluate_plan(tilted.base_T_gripper, X=tilted.X, Z=tilted.Z, noise=NOISE, dof=4).degenerate
    with pytest.raises(OptionError):
        evaluate_plan(st.base_T_gripper, X=st.X, Z=st.Z, noise=NOISE, dof=4, method="tsai_lenz")


def _pose_arg(T):
    q = se3.quat_from_matrix(T[:3, :3])
    return ",".join(f"{v:.12g}" for v in np.concatenate([T[:3, 3], q]))


def test_cli_sensitivity_and_plan_evaluate_dof4(tmp_path, capsys):
    rng = seeded(12)
    st = _noisy(rng, simulate.planar_stations(rng, 8))
    rows = lambda T: "\n".join(",".join(f"{v:.12g}" for v in r) for r in T.reshape(-1, 16)) + "\n"  # noqa: E731
    robot, sensor = tmp_path / "robot.csv", tmp_path / "sensor.csv"
    robot.write_text(rows(st.base_T_gripper))
    sensor.write_text(rows(st.cam_T_target))
    common = ["--robot", str(robot), "--setup", "eye-in-hand", "--X", _pose_arg(st.X), "--Z", _pose_arg(st.Z),
              "--robot-rot", "0.02", "--robot-trans", "0.2", "--sensor-rot", "0.05", "--sensor-trans", "0.3"]
    out = tmp_path / "sens.json"
    assert cli.main(["sensitivity", *common, "--dof", "4", "--trials", "200", "--no-influence", "-o", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["dof"] == 4 and d["method"] == "reduced" and d["given"]["camera_z_m"] == pytest.approx(st.X[2, 3])
    assert "GIVEN, not estimated" in capsys.readouterr().out
    assert cli.main(["sensitivity", *common, "--dof", "4", "--method", "tsai_lenz", "--trials", "20"]) != 0
    assert "--method" in capsys.readouterr().err
    assert cli.main(["sensitivity", *common, "--camera-z", "0.1", "--trials", "20"]) != 0
    assert "--camera-z" in capsys.readouterr().err
    ev = tmp_path / "ev.json"
    assert cli.main(["plan", "evaluate", *common, "--dof", "4", "-o", str(ev)]) == 0
    assert "4-axis robot (dof=4)" in capsys.readouterr().out
    # the report renders a 4-DOF study and says what was given
    html, result = tmp_path / "r.html", tmp_path / "result.yaml"
    assert cli.main(["calibrate", "--robot", str(robot), "--sensor", str(sensor), "--setup", "eye-in-hand",
                     "--dof", "4", "--camera-z", repr(float(st.X[2, 3])), "-o", str(result)]) == 0
    assert cli.main(["report", str(result), "--sensitivity", str(out), "--plan", str(ev), "-o", str(html)]) == 0
    text = html.read_text()
    assert "sensitivity-given" in text and "4-axis robot (dof=4, X's z given)" in text


def test_reduced_bound_free_robot_is_the_refinement_information_and_the_axis_model_is_lower():
    """reduced_bound(robot="free") eliminates every true robot pose: it must equal the X block of the
    summed station information with X's z held (the refinement's model, plan.x_covariance).  The
    4-axis model (true robot rotations about one axis) has less nuisance: its bound is lower or
    equal in every direction, strictly lower about the axis when the reported robot rotations carry
    noise off the axis, and the same when the robot noise is about the axis only.  Noise-free
    geometry: deterministic, no seed dependence beyond the station draw."""
    from handeye.noise import Noise
    from handeye.plan.information import reduced_bound, station_information, x_covariance

    for setup in ("eye_in_hand", "eye_to_hand"):
        st = _stations(seeded(13), 8, setup)
        for rr, lower in ((np.radians(0.02), True), ((0.0, 0.0, np.radians(0.02)), False)):
            nz = Noise(**dict(NOISE, robot_rot=rr))
            ml = x_covariance(station_information(st.base_T_gripper, st.cam_T_target, st.X, st.Z, setup, nz).sum(0), 4)
            free = reduced_bound(st.base_T_gripper, st.cam_T_target, st.X, st.Z, setup, nz, robot="free")
            axis = reduced_bound(st.base_T_gripper, st.cam_T_target, st.X, st.Z, setup, nz)
            np.testing.assert_allclose(free, ml, rtol=1e-4, atol=1e-16)
            assert np.linalg.eigvalsh(ml - axis).min() > -1e-6 * np.abs(ml).max()
            k = np.array(reduced.robot_axis(motions.robot_poses(st.base_T_gripper, setup))["k_X"])
            gap = 1.0 - (k @ axis[:3, :3] @ k) / (k @ ml[:3, :3] @ k)
            # eye-to-hand the robot's tilts act on the target through the short flange-target lever only
            small = 0.02 if setup == "eye_in_hand" else 1e-4
            assert (gap > small) if lower else (abs(gap) < 1e-3), (setup, gap)


def test_scara_arm_reports_four_axis_poses_and_its_inverse_kinematics_is_exact():
    rng = seeded(14)
    arm = simulate.Arm.scara()
    st = simulate.planar_stations(rng, 12)
    q = arm.scara_ik(st.base_T_gripper, elbow=np.where(rng.uniform(size=12) < 0.5, 1.0, -1.0))
    np.testing.assert_allclose(arm.fk(q), st.base_T_gripper, atol=1e-12)
    # the prismatic joint's Jacobian column moves the flange along its axis, checked by differences
    J, h = arm.jacobian(q[0]), 1e-6
    for j in range(4):
        dq = np.zeros(4)
        dq[j] = h
        Tp, Tm = arm.fk(q[0] + dq), arm.fk(q[0] - dq)
        num = np.concatenate([se3.log_so3(Tp[:3, :3] @ Tm[:3, :3].T), Tp[:3, 3] - Tm[:3, 3]]) / (2 * h)
        np.testing.assert_allclose(J[:, j], num, atol=1e-7)
    rec = simulate.scara_stations(rng, 10)
    assert reduced.robot_axis(rec.base_T_gripper)["off_axis_rms_deg"] < 1e-5          # nominal: exactly 4-axis
    assert 1e-3 < reduced.robot_axis(rec.base_T_gripper_true)["off_axis_rms_deg"] < 0.5  # twist errors tilt it
    err = np.array([se3.pose_error(a, b) for a, b in zip(rec.base_T_gripper, rec.base_T_gripper_true)])
    assert 0.2 < np.median(err[:, 1]) < 10.0 and simulate.sees_front(rec.cam_T_target).all()
    with pytest.raises(HandEyeError, match="scara_ik"):
        arm.ik(rng, st.base_T_gripper[:2])
    six = simulate.arm_planar_stations(rng, 8)
    assert len(six.base_T_gripper) == 8 and reduced.robot_axis(six.base_T_gripper)["off_axis_rms_deg"] > 5.0
    np.testing.assert_allclose(six.cam_T_target, se3.inv(six.X) @ se3.inv(six.base_T_gripper_true) @ six.Z, atol=1e-12)
