"""handeye.plan for robots with fewer than six axes (dof=4, docs/reduced.md): the poses a SCARA
reaches, the information of what such data determine, the refusal of the full problem, the CLI.

Laws: generated 4-axis candidates only turn about the vertical with the tool down and see the
target; the dof=4 covariance of a plan is the one calibrate(dof=4) reports for the same
stations (the same maximum-likelihood model, X's z given), zero along the given direction; the
full problem on the same candidates is refused, naming dof=4.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from conftest import seeded
from scipy.spatial.transform import Rotation

import handeye
from handeye import cli, se3, simulate
from handeye.errors import HandEyeError
from handeye.plan import choose_poses, generate_candidates, in_bounds, x_covariance
from handeye.study import NoiseModel, ideal_stations

NOISE = NoiseModel(robot_rot=np.radians(0.02), robot_trans=2e-4, sensor_rot=np.radians(0.05), sensor_trans=3e-4)
BOUNDS = np.array([[0.3, 0.7], [-0.2, 0.2], [0.35, 0.55]])
# a camera on a SCARA's flange looking down past the tool, a target on the table (z into the table)
X = se3.make(se3.rot([0.2, 1.0, 0.1], 0.15) @ se3.rot([0, 0, 1], 0.4), [0.04, 0.01, 0.09])
Z = se3.make(se3.rot([1.0, 0.0, 0.0], np.pi) @ se3.rot([0, 0, 1], 0.7), [0.5, 0.02, 0.0])


def _pose_text(T):
    return ",".join(f"{v:.12g}" for v in np.r_[T[:3, 3], Rotation.from_matrix(T[:3, :3]).as_quat()])


def test_scara_candidates_turn_about_the_vertical_only():
    G = generate_candidates(300, X=X, Z=Z, bounds=BOUNDS, dof=4, seed=1)
    assert G.shape == (300, 4, 4) and in_bounds(G, BOUNDS).all()
    assert np.allclose(G[:, :3, 2], [0.0, 0.0, -1.0], atol=1e-12)        # tool down: gripper z along -z
    yaw = np.arctan2(G[:, 1, 0], G[:, 0, 0])
    assert np.ptp(yaw) > np.radians(300)                                 # turned about the vertical
    C = ideal_stations(G, X, Z, "eye_in_hand")[1]
    assert simulate.sees_front(C).all()
    d = np.linalg.norm(C[:, :3, 3], axis=1)
    assert (d >= 0.3 - 1e-9).all() and (d <= 0.7 + 1e-9).all()
    with pytest.raises(HandEyeError, match="dof must be one of"):
        generate_candidates(10, X=X, Z=Z, bounds=BOUNDS, dof=5)


def test_dof4_plan_predicts_what_calibrate_reports_and_dof6_is_refused():
    rng = seeded(401)
    cand = generate_candidates(400, X=X, Z=Z, bounds=BOUNDS, dof=4, seed=int(rng.integers(1000)))
    with pytest.raises(HandEyeError, match="dof=4"):
        choose_poses(cand, 8, X=X, Z=Z, noise=NOISE, bounds=BOUNDS)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ch = choose_poses(cand, 10, X=X, Z=Z, noise=NOISE, bounds=BOUNDS, dof=4)
    assert ch.dof == 4 and ch.x_std[5] == 0.0 and (ch.x_std[:5] > 0).all()
    # the plan's evaluation is the 4-DOF one: not degenerate, its ML bound the plan's own x_std
    ev = ch.evaluation
    assert ev.dof == 4 and not ev.degenerate and ev.method == "reduced"
    np.testing.assert_allclose(np.radians(ev.bound_std_rot_deg), ch.x_std[:3], rtol=1e-6)
    np.testing.assert_allclose(np.array(ev.bound_std_trans_mm) / 1000, ch.x_std[3:], rtol=1e-6, atol=1e-12)
    d = ch.to_dict()
    assert d["dof"] == 4 and "given" in d and d["predicted_std_X"]["translation_mm"][2] == 0.0
    assert "z given" in ch.summary()
    # the chosen plan's predicted covariance is the one calibrate(dof=4) reports on its stations
    G = ch.base_T_gripper
    st = simulate.add_noise(rng, simulate.Stations(G, ideal_stations(G, X, Z, "eye_in_hand")[1], X, Z, "eye_in_hand"),
                            robot_rot=NOISE.robot_rot, robot_trans=NOISE.robot_trans, sensor_rot=NOISE.sensor_rot,
                            sensor_trans=NOISE.sensor_trans)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cal = handeye.calibrate(st.base_T_gripper, st.cam_T_target, dof=4, camera_z=float(X[2, 3]), noise=NOISE)
    from handeye.plan import station_information

    Gi, Ci = ideal_stations(G, X, Z, "eye_in_hand")
    pred = x_covariance(station_information(Gi, Ci, X, Z, "eye_in_hand", NOISE).sum(0), dof=4)
    rep = np.asarray(cal.covariance)
    assert np.allclose(pred[5], 0.0) and np.allclose(rep[5], 0.0, atol=1e-18)
    free = [0, 1, 2, 3, 4]
    ratio = np.sqrt(np.diag(rep)[free] / np.diag(pred)[free])
    assert np.all(np.abs(ratio - 1.0) < 0.05), ratio
    # the plan is at least as good as 10 random 4-axis candidates by its own criterion
    pick = rng.choice(len(cand), 10, replace=False)
    Gr, Cr = ideal_stations(cand[pick], X, Z, "eye_in_hand")
    rnd = x_covariance(station_information(Gr, Cr, X, Z, "eye_in_hand", NOISE).sum(0), dof=4)
    assert ch.criterion_value <= float(handeye.plan.design_criterion(rnd, "A", handeye.plan._lever(Cr))) + 1e-15


def test_cli_plan_choose_dof4(tmp_path, capsys):
    b = ",".join(f"{v:g}" for v in BOUNDS.ravel())
    argv = ["plan", "choose", "-k", "8", "--setup", "eye-in-hand", "--X", _pose_text(X), "--Z", _pose_text(Z),
            "--generate", "300", "--bounds", b, "-o", str(tmp_path / "p.csv"), "--report", str(tmp_path / "p.yaml")]
    assert cli.main(argv + ["--dof", "4"]) == 0
    out = capsys.readouterr().out
    assert "z given" in out and (tmp_path / "p.csv").exists()
    from handeye.io import read_poses

    chosen = read_poses(tmp_path / "p.csv").poses
    assert len(chosen) == 8 and np.allclose(chosen[:, :3, 2], [0, 0, -1], atol=1e-8)
    # the same candidates without --dof 4: the generated poses are the 6-axis ones; SCARA candidates from a
    # file are refused, naming dof=4
    code = cli.main(["plan", "choose", "-k", "8", "--setup", "eye-in-hand", "--X", _pose_text(X), "--Z", _pose_text(Z),
                     "--candidates", str(tmp_path / "p.csv"), "-o", str(tmp_path / "q.csv")])
    err = capsys.readouterr().err
    assert code == 1 and "dof=4" in err and "Traceback" not in err and not (tmp_path / "q.csv").exists()
