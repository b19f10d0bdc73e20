"""Motion planning (handeye.plan) and the `handeye sensitivity` / `handeye plan` commands."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from conftest import seeded, shifted
from handeye import cli, se3, simulate
from handeye.errors import HandEyeError
from handeye.io import read_poses
from handeye.plan import (_lever, _prior, check_bounds, choose_poses, design_criterion, evaluate_plan, generate_candidates,
                          in_bounds, next_best_pose, robot_poses_csv, station_information, write_robot_poses, x_covariance)
from handeye.study import DEFAULT_X as X, DEFAULT_Z as Z, NoiseModel, ideal_stations

NOISE = NoiseModel.from_units(robot_rot_deg=0.02, robot_trans_mm=0.1, sensor_rot_deg=0.1,
                              sensor_trans_mm=[0.3, 0.3, 1.5])
BOX = [[-0.5, 1.5], [-1.0, 1.0], [-1.0, 1.0]]


def about(axis, degrees):
    """Robot poses turning the gripper about one of its own axes, the gripper pointing down at the
    target on the table (the camera sees the target's front: its z axis points down, into the board)."""
    G0 = se3.make(se3.rot([1.0, 0.0, 0.0], np.pi), [0.5, 0.0, 0.4])
    R = se3.rot(np.broadcast_to(np.asarray(axis, float), (len(degrees), 3)), np.radians(degrees))
    return G0 @ se3.make(R, np.zeros(3))


@pytest.fixture(scope="module")
def candidates():
    return generate_candidates(120, X=X, Z=Z, bounds=BOX, seed=shifted(1))


@pytest.mark.parametrize("axis, name, fix", [([0, 0, 1], "z", "x"), ([1, 0, 0], "x", "y")])
def test_single_axis_plan_is_flagged_with_the_right_explanation(axis, name, fix):
    ev = evaluate_plan(about(axis, [0, 30, 60, 90, 120]), X=X, Z=Z, noise=NOISE)
    assert ev.degenerate and not ev.ok
    text = " ".join(ev.explanations)
    assert "all rotations are about nearly parallel axes" in text
    assert f"(gripper {name})" in text and f"add a rotation about {fix}" in text
    assert "DEGENERATE" in ev.summary()
    assert ev.to_dict()["degenerate"] is True


def test_nearly_single_axis_plan_is_weak_with_axis_named():
    G = about([0, 0, 1], [0, 30, 60, 90, 120])
    G[1:] = G[1:] @ se3.make(se3.rot([1.0, 0, 0], np.radians(3.0)), np.zeros(3))
    ev = evaluate_plan(G, X=X, Z=Z, noise=NOISE)
    assert not ev.degenerate and not ev.ok
    text = " ".join(ev.explanations)
    assert "nearly parallel axes (gripper z" in text and "add a rotation about x" in text
    assert "rotation of X about gripper z is poorly determined" in text
    assert ev.prediction.std_rot_deg[2] > 10 * ev.prediction.std_rot_deg[0]


def test_good_plan_is_ok_and_small_rotations_are_explained(candidates):
    ev = evaluate_plan(candidates[:12], X=X, Z=Z, noise=NOISE)
    assert ev.ok and not ev.degenerate and ev.prediction.median_rot_deg < 0.2
    G = candidates[0] @ se3.make(se3.rot(np.eye(3)[[0, 1, 2, 0]], np.radians([0, 4, 4, 6])), np.zeros(3))
    small = evaluate_plan(G, X=X, Z=Z, noise=NOISE)
    assert any("rotations between stations are small" in e for e in small.explanations)


def test_too_few_stations():
    ev = evaluate_plan(about([0, 0, 1], [0, 30]), X=X, Z=Z, noise=NOISE)
    assert ev.degenerate and "at least 3 stations" in ev.explanations[0]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_planner_never_picks_outside_the_bounds(seed):
    cand = generate_candidates(150, X=X, Z=Z, bounds=BOX, seed=shifted(seed))
    assert in_bounds(cand, BOX).all()
    # tighter bounds than the candidates: best candidates outside them must not be chosen
    p = cand[:, :3, 3]
    tight = np.stack([np.percentile(p, 20, axis=0), np.percentile(p, 80, axis=0)], 1)
    free = choose_poses(cand, 8, X=X, Z=Z, noise=NOISE, exchange_passes=0)
    assert not in_bounds(free.base_T_gripper, tight).all()     # the bounds do bind
    ch = choose_poses(cand, 8, X=X, Z=Z, noise=NOISE, bounds=tight, exchange_passes=int(seed == 0))
    assert in_bounds(ch.base_T_gripper, tight).all()
    assert in_bounds(cand[ch.indices], tight).all()
    nxt = next_best_pose(cand[:3], cand, X=X, Z=Z, noise=NOISE, bounds=tight)
    assert in_bounds(nxt.base_T_gripper, tight).all()


def test_too_few_candidates_in_bounds_raises(candidates):
    with pytest.raises(HandEyeError, match="only 0 of 120 candidates lie inside the bounds"):
        choose_poses(candidates, 3, X=X, Z=Z, noise=NOISE, bounds=[[5, 6], [5, 6], [5, 6]])
    with pytest.raises(HandEyeError, match="lie inside the bounds"):
        generate_candidates(10, X=X, Z=Z, bounds=[[5, 6], [5, 6], [5, 6]], max_draws=5000)
    with pytest.raises(HandEyeError, match="min must be <= its max"):
        check_bounds([1, 0, 0, 1, 0, 1])
    with pytest.raises(HandEyeError, match="6 numbers"):
        check_bounds([1, 2, 3])


def test_choice_beats_random_subsets_and_exchange_reaches_a_local_optimum(candidates):
    """The exchange passes end at a set no single swap improves (Fedorov's exchange; checked over
    all 8 x 112 swaps).  This replaces "exchange <= greedy", which could not fail: the exchange
    only accepts swaps that lower the criterion."""
    Gc, Cc = ideal_stations(candidates, X, Z)
    F = station_information(Gc, Cc, X, Z, "eye_in_hand", NOISE)
    lever = _lever(Cc)
    ch = choose_poses(candidates, 8, X=X, Z=Z, noise=NOISE, exchange_passes=0)
    rng = seeded(0)
    prior = _prior(F)
    assert ch.n_eligible == len(candidates)
    chosen = np.array(ch.indices)
    crit = lambda F_: design_criterion(x_covariance(F_), "A", lever)  # noqa: E731
    assert np.isclose(float(crit(F[chosen].sum(0) + prior)), ch.criterion_value, rtol=1e-9)
    others = np.setdiff1d(np.arange(len(F)), chosen)
    swapped = (F[chosen].sum(0) + prior)[None, None] - F[chosen][:, None] + F[others][None, :]
    assert np.min(crit(swapped)) >= ch.criterion_value * (1 - 1e-9)
    rand = [float(crit(F[rng.choice(len(F), 8, replace=False)].sum(0) + prior)) for _ in range(50)]
    assert ch.criterion_value < min(rand)
    assert len(set(ch.indices)) == 8
    d = choose_poses(candidates, 8, X=X, Z=Z, noise=NOISE, criterion="D", exchange_passes=0)
    assert d.evaluation.ok


def test_solver_aware_refinement_lowers_the_solver_criterion(candidates):
    from handeye.plan import design_criterion
    from handeye.study import predict

    ml = choose_poses(candidates, 6, X=X, Z=Z, noise=NOISE, exchange_passes=0)
    ref = choose_poses(candidates, 6, X=X, Z=Z, noise=NOISE, exchange_passes=2)
    lever = _lever(ideal_stations(candidates, X, Z)[1])
    crit = [float(design_criterion(predict(c.base_T_gripper, X=X, Z=Z, noise=NOISE).cov, "A", lever)) for c in (ml, ref)]
    # strictly: "<=" could not fail (the passes only accept swaps that lower this criterion).
    # Measured on 8 other candidate sets: 2 solver-aware swaps each, criterion lowered by 6-11 %.
    assert crit[1] < crit[0] * (1 - 1e-6), crit
    assert ref.exchanges > ml.exchanges


def test_information_matches_the_solver_prediction_scale(candidates):
    # The ML bound can only be below the closed-form solver's first-order covariance.
    ev = evaluate_plan(candidates[:10], X=X, Z=Z, noise=NOISE)
    assert (np.array(ev.bound_std_rot_deg) <= ev.prediction.std_rot_deg * 1.02).all()
    assert (np.array(ev.bound_std_trans_mm) <= ev.prediction.std_trans_mm * 1.02).all()


def _finite_difference_information(G, C, X_, Z_, setup, noise, h=1e-6):
    """Reference information by central differences of an independent residual
    ``Log / t of Z^-1 P X C`` under the study's own noise application (apply_noise)."""
    from handeye.study import apply_noise

    def residual(Gs, Cs, Xs, Zs):
        P = Gs if setup == "eye_in_hand" else se3.inv(Gs)
        E = se3.inv(Zs)[..., None, :, :] @ P @ Xs[..., None, :, :] @ Cs
        return np.concatenate([se3.log_so3(E[..., :3, :3]), E[..., :3, 3]], -1)

    def left(T, d):
        return se3.make(se3.exp_so3(d[..., :3]) @ T[:3, :3], T[:3, 3] + d[..., 3:])

    n, dirs = len(G), np.concatenate([np.eye(12) * h, -np.eye(12) * h])
    r = residual(G[None], C[None], left(X_, dirs[:, :6]), left(Z_, dirs[:, 6:]))
    Jp = np.moveaxis((r[:12] - r[12:]) / (2 * h), 0, -1)
    Gn, Cn = apply_noise(G, C, np.broadcast_to(dirs[:, None, :], (24, n, 12)))
    rn = residual(Gn, Cn, X_, Z_)
    Jn = np.moveaxis((rn[:12] - rn[12:]) / (2 * h), 0, -1)
    S = (Jn * noise.sigmas**2) @ np.swapaxes(Jn, -1, -2)
    return np.swapaxes(Jp, -1, -2) @ np.linalg.inv(S) @ Jp


@pytest.mark.parametrize("setup", ["eye_in_hand", "eye_to_hand"])
def test_station_information_is_the_refinement_information(setup, rng):
    """One model of the ML information: the planner's (sum F_i)^-1 is the covariance that
    handeye.refinement.refine reports for the same stations and given noise, and it agrees with
    central differences of an independent residual under the study's noise convention."""
    from handeye.refinement import Noise, refine

    for _ in range(3):
        s = simulate.stations(rng, int(rng.integers(4, 12)), setup=setup)
        G, C = ideal_stations(s.base_T_gripper, s.X, s.Z, setup)
        var = NOISE.sigmas**2
        F = station_information(G, C, s.X, s.Z, setup, NOISE)
        rf = refine(G, C, s.X, s.Z, setup=setup,
                    noise=Noise(robot_cov=np.diag(var[:6]), sensor_cov=np.diag(var[6:])))
        np.testing.assert_allclose(np.linalg.inv(F.sum(0)), rf.covariance_full,
                                   rtol=1e-6, atol=1e-9 * np.abs(rf.covariance_full).max())
        Fd = _finite_difference_information(G, C, s.X, s.Z, setup, NOISE)
        cov, cov_d = x_covariance(F.sum(0)), x_covariance(Fd.sum(0))
        np.testing.assert_allclose(cov, cov_d, rtol=1e-5, atol=1e-6 * np.abs(cov_d).max())


def test_one_design_criterion_scores_information_and_covariance(candidates, rng):
    """design_criterion(x_covariance(F)) is the criterion of the X block of F^-1, for both kinds."""
    Gc, Cc = ideal_stations(candidates, X, Z, "eye_in_hand")
    F = station_information(Gc, Cc, X, Z, "eye_in_hand", NOISE)
    sets = np.stack([F[rng.choice(len(F), 6, replace=False)].sum(0) for _ in range(5)])
    cov = np.linalg.inv(sets)[:, :6, :6]
    lever = _lever(Cc)
    a = design_criterion(x_covariance(sets), "A", lever)
    np.testing.assert_allclose(a, lever**2 * np.trace(cov[:, :3, :3], axis1=1, axis2=2)
                               + np.trace(cov[:, 3:, 3:], axis1=1, axis2=2), rtol=1e-12)
    np.testing.assert_allclose(design_criterion(x_covariance(sets), "D", lever),
                               np.linalg.slogdet(cov)[1], rtol=1e-12)
    assert design_criterion(-np.eye(6)[None] * np.array([1, 1, 1, 1, 1, -1.0]), "D", lever)[0] == np.inf


def test_next_best_pose_repairs_a_single_axis_set(candidates):
    recorded = about([0, 0, 1], [0, 40, 80])
    tilted = recorded[1] @ se3.make(se3.rot([1.0, 0, 0], np.radians(40)), np.zeros(3))
    cand = np.concatenate([about([0, 0, 1], [20, 60, 100, 140]), tilted[None]])
    ch = next_best_pose(recorded, cand, X=X, Z=Z, noise=NOISE)
    assert ch.indices == [4] and ch.n_fixed == 3
    assert not ch.evaluation.degenerate


def test_robot_pose_csv_round_trip(tmp_path, candidates):
    text = robot_poses_csv(candidates[:5])
    assert text.startswith("# handeye plan: robot poses base_T_gripper")
    assert "metres" in text and "qx, qy, qz, qw (scalar last" in text
    path = tmp_path / "plan.csv"
    write_robot_poses(path, candidates[:5])
    back = read_poses(path).poses
    np.testing.assert_allclose(back, candidates[:5], atol=1e-8)


def test_eye_to_hand_planning():
    s = simulate.stations(seeded(2), 3, setup="eye_to_hand")
    cand = generate_candidates(60, X=s.X, Z=s.Z, setup="eye_to_hand", bounds=[[-3, 3]] * 3, seed=shifted(0))
    ch = choose_poses(cand, 6, X=s.X, Z=s.Z, noise=NOISE, setup="eye_to_hand", exchange_passes=0)
    assert ch.evaluation.ok and ch.evaluation.motion_frame == "base"


# ---- command line -------------------------------------------------------------------------------

def _pose_text(T):
    q = se3.quat_from_matrix(T[:3, :3])
    return ",".join(f"{v:.12f}" for v in np.concatenate([T[:3, 3], q]))


@pytest.fixture()
def files(tmp_path):
    st = simulate.stations(seeded(5), 8, X=X, Z=Z)
    robot, sensor = tmp_path / "robot.csv", tmp_path / "sensor.csv"
    write_robot_poses(robot, st.base_T_gripper)
    write_robot_poses(sensor, st.cam_T_target)
    return tmp_path, robot, sensor


def test_cli_sensitivity_end_to_end(files, capsys):
    tmp, robot, sensor = files
    out = tmp / "rep.yaml"
    rc = cli.main(["sensitivity", "--robot", str(robot), "--sensor", str(sensor), "--setup", "eye-in-hand",
                   "--trials", "100", "--sweep", "angle=30,120", "--sensor-trans", "0.3,0.3,1.5",
                   "-o", str(out), "--no-progress"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "X rotation error [deg]" in text and "motion angle" in text
    data = yaml.safe_load(out.read_text())
    assert data["trials"] == 100 and data["noise"]["sensor_trans_mm"] == [0.3, 0.3, 1.5]
    assert len(data["sweeps"][0]["rows"]) == 2


def test_cli_plan_choose_evaluate_next(files, capsys):
    tmp, robot, sensor = files
    Xs, Zs = _pose_text(X), _pose_text(Z)
    out = tmp / "chosen.csv"
    rc = cli.main(["plan", "choose", "-k", "6", "--setup", "eye-in-hand", "--X", Xs, "--Z", Zs,
                   "--generate", "80", "--refine", "0", "--bounds", "0.0,1.2,-0.6,0.6,0.0,0.8", "-o", str(out),
                   "--report", str(tmp / "plan.json")])
    assert rc == 0
    chosen = read_poses(out).poses
    assert len(chosen) == 6 and in_bounds(chosen, [[0, 1.2], [-0.6, 0.6], [0.0, 0.8]]).all()
    rc = cli.main(["plan", "evaluate", "--robot", str(out), "--setup", "eye-in-hand", "--X", Xs, "--Z", Zs])
    assert rc == 0 and "predicted X error" in capsys.readouterr().out
    rc = cli.main(["plan", "next", "--robot", str(robot), "--sensor", str(sensor), "--setup", "eye-in-hand",
                   "--candidates", str(out), "-o", str(tmp / "next.csv")])
    assert rc == 0 and len(read_poses(tmp / "next.csv").poses) == 1


@pytest.mark.parametrize("argv, message, code", [
    (["sensitivity", "--robot", "{robot}", "--sensor", "{sensor}", "--setup", "eye-in-hand", "--robot-rot", "-1"],
     "sigmas must be >= 0", 1),
    (["sensitivity", "--robot", "{robot}", "--sensor", "{sensor}", "--setup", "eye-in-hand", "--sensor-trans", "1,2"],
     "expected 1 or 3 numbers", 1),
    (["sensitivity", "--robot", "{robot}", "--setup", "eye-in-hand"], "give --sensor", 2),
    (["plan", "choose", "-k", "3", "--setup", "eye-in-hand", "--X", "0,0,0,0,0,0,1", "--Z", "0,0,0,0,0,0,1",
      "--generate", "10", "-o", "{tmp}/c.csv"], "--generate needs --bounds", 2),
    (["plan", "choose", "-k", "3", "--setup", "eye-in-hand", "--X", "0,0,0,0,0,0,2", "--Z", "0,0,0,0,0,0,1",
      "--candidates", "{robot}", "-o", "{tmp}/c.csv"], "quaternion", 1),
    (["plan", "next", "--robot", "{robot}", "--sensor", "{sensor}", "--setup", "eye-in-hand",
      "--candidates", "{robot}", "-o", "{robot}"], "refusing to overwrite an input file", 1),
])
def test_cli_bad_input_exits_1_with_one_line(files, capsys, argv, message, code):
    """Bad data exit 1; conflicting or incomplete options are usage errors, exit 2."""
    tmp, robot, sensor = files
    argv = [a.format(robot=robot, sensor=sensor, tmp=tmp) for a in argv]
    before = robot.read_text()
    assert cli.main(argv) == code
    err = capsys.readouterr().err
    assert err.startswith("handeye: error: ") and err.count("\n") == 1 and message in err
    assert robot.read_text() == before


def test_cli_wrong_command_line_exits_2(files):
    with pytest.raises(SystemExit) as e:
        cli.main(["plan", "choose", "--setup", "eye-in-hand"])
    assert e.value.code == 2


def test_the_perpendicular_axis_does_not_depend_on_rounding_level_components():
    from handeye.plan.evaluation import _perpendicular

    for axis, want in (([0, 0, 1], "x"), ([1, 0, 0], "y"), ([0, 1, 0], "x")):
        a = np.array(axis, float)
        for eps in ([1e-17, 0, 0], [0, 1e-17, 0], [0, 0, 1e-17], [-1e-16, 3e-17, -2e-17]):
            assert _perpendicular(a + np.array(eps)) == want
    assert _perpendicular(np.array([0.1, 0.9, 0.4])) == "x"
    assert _perpendicular(np.array([0.5, 0.05, 0.86])) == "y"
