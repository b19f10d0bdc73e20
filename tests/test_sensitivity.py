"""Monte Carlo sensitivity (handeye.sensitivity): batching, reproducibility, noise validation,
first-order prediction, sweeps, plots."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from conftest import seeded, shifted
import handeye
from handeye import se3, simulate
from handeye.errors import HandEyeError
from handeye.study import (NoiseModel, apply_noise, orbit_stations, predict, solve_batch,
                                 station_pairs, sweep, x_errors)

NOISE = NoiseModel.from_units(robot_rot_deg=0.02, robot_trans_mm=0.1, sensor_rot_deg=0.1,
                              sensor_trans_mm=[0.3, 0.3, 1.5])


@pytest.fixture(scope="module")
def st():
    return simulate.stations(seeded(7), 10)


def _one_at_a_time(G, C, z, setup, method, pairing):
    out = []
    for t in range(len(z)):
        Gn, Cn = apply_noise(G, C, z[t])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            out.append(handeye.calibrate(Gn, Cn, setup=setup, method=method, pairing=pairing, refine=False).X)
    return np.array(out)


@pytest.mark.parametrize("method", handeye.solvers.names())
@pytest.mark.parametrize("setup", ["eye_in_hand", "eye_to_hand"])
def test_batched_equals_one_at_a_time(method, setup):
    s = simulate.stations(seeded(3), 8, setup=setup)
    z = seeded(4).standard_normal((6, 8, 12)) * NOISE.sigmas
    Gn, Cn = apply_noise(s.base_T_gripper, s.cam_T_target, z)
    pairs = station_pairs(s.base_T_gripper, s.cam_T_target, "all")
    try:
        batched = solve_batch(Gn, Cn, pairs, setup=setup, method=method, chunk_motions=60)  # several chunks
    except HandEyeError:
        # a documented restriction (zhuang_roth_tan with X near 180 deg, as simulate's eye-to-hand X
        # is at seed offset 2000): then solving the trials one at a time must refuse as well
        with pytest.raises(HandEyeError):
            _one_at_a_time(s.base_T_gripper, s.cam_T_target, z, setup, method, "all")
        return
    single = _one_at_a_time(s.base_T_gripper, s.cam_T_target, z, setup, method, "all")
    np.testing.assert_allclose(batched, single, atol=1e-9)


def test_sensitivity_errors_match_per_trial_calibration(st):
    res = handeye.sensitivity(st.base_T_gripper, noise=NOISE, X=st.X, Z=st.Z, trials=5, seed=shifted(11),
                              influence=False, predict_first_order=False)
    z = seeded(11).standard_normal((5, 10, 12)) * NOISE.sigmas
    X1 = _one_at_a_time(st.base_T_gripper, st.cam_T_target, z, "eye_in_hand", "zhuang_roth", "auto")
    r, t = se3.pose_error(X1, st.X[None])
    np.testing.assert_allclose(res.rot_deg, r, atol=1e-8)
    np.testing.assert_allclose(res.trans_mm, t, atol=1e-6)
    er, et = x_errors(X1, st.X)
    np.testing.assert_allclose(res.rot_axis_deg, er, atol=1e-8)
    np.testing.assert_allclose(res.trans_axis_mm, et, atol=1e-6)


@pytest.mark.parametrize("n", [8, 45])
@pytest.mark.parametrize("pairing", handeye.motions.PAIRINGS)
@pytest.mark.parametrize("setup", ["eye_in_hand", "eye_to_hand"])
def test_study_pairs_stations_as_calibrate_does(setup, pairing, n, rng):
    """Law: for every pairing and any station order, each Monte Carlo trial of the study is the X
    that calibrate(refine=False) finds on the same noisy stations (so the study describes the
    calibration the user runs; 45 stations take "auto" to the strided pairing)."""
    s = simulate.stations(rng, n, setup=setup)
    perm = rng.permutation(n)
    G = s.base_T_gripper[perm]
    C = s.cam_T_target[perm]
    seed = int(rng.integers(1 << 31))
    trials = 3
    res = handeye.sensitivity(G, noise=NOISE, X=s.X, Z=s.Z, setup=setup, pairing=pairing, trials=trials, seed=seed,
                              influence=False, predict_first_order=False)
    z = np.random.default_rng(seed).standard_normal((trials, n, 12)) * NOISE.sigmas
    X_cal = _one_at_a_time(G, C, z, setup, "zhuang_roth", pairing)
    X_study = se3.make(se3.exp_so3(np.radians(res.rot_axis_deg)) @ s.X[:3, :3], s.X[:3, 3] + 1e-3 * res.trans_axis_mm)
    np.testing.assert_allclose(X_study, X_cal, atol=1e-9)
    assert res.n_motions == len(handeye.motions.station_pairs(n, pairing))


def test_seeded_runs_are_reproducible(st):
    kw = dict(noise=NOISE, X=st.X, Z=st.Z, trials=200, influence=True, influence_trials=50)
    a = handeye.sensitivity(st.base_T_gripper, seed=shifted(5), **kw)
    b = handeye.sensitivity(st.base_T_gripper, seed=shifted(5), **kw)
    c = handeye.sensitivity(st.base_T_gripper, seed=shifted(6), **kw)
    np.testing.assert_array_equal(a.rot_deg, b.rot_deg)
    np.testing.assert_array_equal(a.trans_axis_mm, b.trans_axis_mm)
    assert a.to_dict() == b.to_dict()
    assert not np.array_equal(a.rot_deg, c.rot_deg)


def test_recorded_data_estimates_x_and_reports_data_influence(st):
    noisy = simulate.add_noise(seeded(1), st, robot_rot=1e-4, robot_trans=1e-4,
                               sensor_rot=1e-3, sensor_trans=5e-4)
    res = handeye.sensitivity(noisy.base_T_gripper, noisy.cam_T_target, noise=NOISE, trials=100)
    assert res.data_influence is not None and len(res.data_influence) == 10
    assert res.data_influence[0]["change_trans_mm"] > 0
    assert se3.pose_error(res.X, st.X)[1] < 5.0      # X was estimated from the data
    text = res.summary()
    assert "median" in text and "recorded data" in text


@pytest.mark.parametrize("bad, match", [
    (dict(robot_rot=-0.01), "robot_rot.*>= 0"),
    (dict(sensor_trans=[0.001, 0.002]), "sensor_trans.*shape \\(2,\\)"),
    (dict(sensor_rot=np.ones((3, 3))), "sensor_rot.*shape \\(3, 3\\)"),
    (dict(robot_trans=float("nan")), "robot_trans.*finite"),
    (dict(robot_trans="abc"), "robot_trans"),
    (dict(), "every sigma is zero"),
])
def test_bad_noise_specs_raise_clear_errors(bad, match):
    with pytest.raises(HandEyeError, match=match):
        NoiseModel(**bad)


def test_bad_noise_dict_and_bad_arguments(st):
    with pytest.raises(HandEyeError, match="unknown keys.*robot_rotation"):
        handeye.sensitivity(st.base_T_gripper, noise={"robot_rotation": 0.1}, X=st.X, Z=st.Z)
    with pytest.raises(HandEyeError, match="give the assumed X and Z"):
        handeye.sensitivity(st.base_T_gripper, noise=NOISE)
    with pytest.raises(HandEyeError, match="trials"):
        handeye.sensitivity(st.base_T_gripper, noise=NOISE, X=st.X, Z=st.Z, trials=1)


def test_anisotropic_sensor_depth_noise_dominates_depth_error(st):
    deep = NoiseModel(sensor_trans=[1e-4, 1e-4, 2e-3])
    flat = NoiseModel(sensor_trans=[2e-3, 2e-3, 1e-4])
    a = handeye.sensitivity(st.base_T_gripper, noise=deep, X=st.X, Z=st.Z, trials=300, influence=False)
    b = handeye.sensitivity(st.base_T_gripper, noise=flat, X=st.X, Z=st.Z, trials=300, influence=False)
    assert not np.allclose(a.trans_axis_mm.std(0), b.trans_axis_mm.std(0), rtol=0.2)


def test_first_order_prediction_agrees_with_monte_carlo(st):
    res = handeye.sensitivity(st.base_T_gripper, noise=NOISE, X=st.X, Z=st.Z, trials=3000, seed=shifted(2),
                              influence=False)
    p = predict(st.base_T_gripper, X=st.X, Z=st.Z, noise=NOISE)
    np.testing.assert_allclose(res.prediction.cov, p.cov, rtol=1e-9, atol=1e-20)
    np.testing.assert_allclose(res.rot_axis_deg.std(0), p.std_rot_deg, rtol=0.15)
    np.testing.assert_allclose(res.trans_axis_mm.std(0), p.std_trans_mm, rtol=0.15)
    assert abs(np.median(res.rot_deg) / p.median_rot_deg - 1) < 0.15


def test_prediction_scales_linearly_with_noise(st):
    p1 = predict(st.base_T_gripper, X=st.X, Z=st.Z, noise=NOISE)
    p3 = predict(st.base_T_gripper, X=st.X, Z=st.Z, noise=NOISE.scaled(3.0))
    np.testing.assert_allclose(p3.cov, 9.0 * p1.cov, rtol=1e-5)


def test_essential_station_is_flagged_by_leave_one_out():
    # three stations turn about the gripper z-axis; only station 3 tilts about x
    G0 = se3.make(np.eye(3), [0.5, 0.0, 0.4])
    R = se3.rot(np.array([[0, 0, 1.0]] * 3 + [[1.0, 0, 0]]), np.radians([0, 40, 80, 40]))
    G = G0 @ se3.make(R, np.zeros(3))
    G[3] = G[1] @ se3.make(se3.rot([1.0, 0, 0], np.radians(40)), np.zeros(3))
    X, Z = simulate.stations(seeded(0), 3).X, se3.make(np.eye(3), [0.5, 0, -0.2])
    res = handeye.sensitivity(G, noise=NOISE, X=X, Z=Z, trials=50, influence_trials=50)
    essential = [r["station"] for r in res.influence if r["essential"]]
    assert 4 in essential                     # station 4 (index 3): stations are named from 1


def test_orbit_stations_have_the_requested_motions():
    G, C = orbit_stations(np.radians([30.0, 180.0]), [[1.0, 0, 0], [0, 1.0, 0]], distance=0.4)
    A = se3.inv(G[0]) @ G[1:]
    np.testing.assert_allclose(np.degrees(se3.rotation_angle(A[:, :3, :3])), [30.0, 180.0], atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(C[:, :3, 3], axis=1), 0.4)


def test_sweeps_show_tsai_lenz_guidelines():
    kw = dict(noise=NOISE, trials=300, n_stations=6)
    ang = sweep("angle", [10, 90, 180], **kw)
    med = [r["median_rot_deg"] for r in ang.rows]
    assert med[0] > 3 * med[1]                                 # large rotations help
    axes = sweep("axes", [0, 10, 90], **kw)
    assert axes.rows[0]["degenerate"] and "Lemma 2" in axes.rows[0]["reason"]
    assert axes.rows[1]["median_rot_deg"] > 2 * axes.rows[2]["median_rot_deg"]   # spread axes help
    dist = sweep("distance", [0.2, 1.0], **kw)
    assert dist.rows[1]["median_trans_mm"] > 1.5 * dist.rows[0]["median_trans_mm"]  # close target helps
    assert "degenerate" in axes.summary()
    with pytest.raises(HandEyeError, match="unknown sweep"):
        sweep("speed", [1], noise=NOISE)


def test_station_count_and_noise_sweeps(st):
    s = sweep("stations", [4, 10], noise=NOISE, trials=200, base_T_gripper=st.base_T_gripper, X=st.X, Z=st.Z)
    assert s.rows[0]["median_rot_deg"] > s.rows[1]["median_rot_deg"]
    n = sweep("noise", [1, 2], noise=NOISE, trials=200, base_T_gripper=st.base_T_gripper, X=st.X, Z=st.Z)
    assert n.rows[1]["median_rot_deg"] == pytest.approx(2 * n.rows[0]["median_rot_deg"], rel=0.05)
    with pytest.raises(HandEyeError, match="station counts"):
        sweep("stations", [2, 50], noise=NOISE, base_T_gripper=st.base_T_gripper, X=st.X, Z=st.Z)


def test_sweep_plots_png_and_svg(tmp_path):
    pytest.importorskip("matplotlib")
    s = sweep("angle", [30, 120], noise=NOISE, trials=50, n_stations=4)
    s.plot(tmp_path / "a.png")
    s.plot(tmp_path / "a.svg")
    assert (tmp_path / "a.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "<svg" in (tmp_path / "a.svg").read_text()
    with pytest.raises(HandEyeError, match=".png or .svg"):
        s.plot(tmp_path / "a.pdf")


def test_leave_one_out_equals_separate_runs_on_the_same_draws(st):
    res = handeye.sensitivity(st.base_T_gripper, noise=NOISE, X=st.X, Z=st.Z, trials=40, seed=shifted(3),
                              influence_trials=40, predict_first_order=False)
    z = seeded(3).standard_normal((40, 10, 12)) * NOISE.sigmas
    rows = {r["station"] - 1: r for r in res.influence}      # rows name stations from 1
    for s in (0, 7):
        keep = np.delete(np.arange(10), s)
        G, C = st.base_T_gripper[keep], st.cam_T_target[keep]
        Gn, Cn = apply_noise(G, C, z[:, keep])
        X = solve_batch(Gn, Cn, station_pairs(G, C, "auto"), setup="eye_in_hand", method="zhuang_roth")
        r, t = se3.pose_error(X, st.X[None])
        assert rows[s]["median_rot_deg_without"] == pytest.approx(np.median(r), rel=1e-9)
        assert rows[s]["median_trans_mm_without"] == pytest.approx(np.median(t), rel=1e-9)
