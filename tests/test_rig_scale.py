"""The scale check and the estimated scale of a camera rig (handeye.calibrate_rig): the
single-camera check (same model, same thresholds) once per camera and target it sees."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from conftest import RIG_CAMS, RIG_PNP, RIG_WHITE, quiet, seeded, write_rig_csv

import handeye
from handeye import simulate
from handeye.cli import main
from handeye.errors import InputFileError, OptionError
from handeye.io.rig import check_rig_result, read_rig_result, rig_result_dict
from handeye.rig import calibrate_rig

PNP, WHITE, CAMS = RIG_PNP, RIG_WHITE, RIG_CAMS


def checks(rig) -> dict:
    return {c["camera"]: c for c in rig.scale_check}


@pytest.mark.parametrize("setup", ["eye_in_hand", "eye_to_hand"])
def test_one_camera_rig_checks_and_estimates_the_scale_as_one_camera_does(setup):
    """K = 1, T = 1: the rig's scale check is the single-camera check (scale, std, dof, verdict,
    jackknife below 10 stations), and estimate_scale gives the single-camera scale, std and X."""
    rng = seeded(41)
    for n, factor in ((7, 1.0), (8, 1.03), (14, 0.97)):
        st = simulate.add_pnp_noise(rng, simulate.arm_stations(rng, n, setup=setup, target_scale=factor), **PNP)
        one = quiet(handeye.calibrate, st.base_T_gripper, st.cam_T_target, setup=setup)
        rig = quiet(calibrate_rig, st.base_T_gripper, {"cam": st.cam_T_target}, setup=setup)
        a, b = one.diagnostics.scale_check, checks(rig)["cam"]
        # the same fixed point, to the iteration's tolerance (variance components to 1e-5 per step;
        # from different starts the REML iteration stops within a few % of a std of each other)
        assert abs(b["scale"] - a["scale"]) < 0.05 * a["std"]
        assert b["std"] == pytest.approx(a["std"], rel=5e-2)
        assert b["z"] == pytest.approx(a["z"], rel=5e-2)
        assert (b["method"], b["consistent"]) == (a["method"], a["consistent"])
        assert any(i["check"] == "scale" for i in rig.implausible) == (not a["consistent"])
        one = quiet(handeye.calibrate, st.base_T_gripper, st.cam_T_target, setup=setup, estimate_scale=True)
        rig = quiet(calibrate_rig, st.base_T_gripper, {"cam": st.cam_T_target}, setup=setup, estimate_scale=True)
        s, sd = rig.scale_of("cam")
        assert abs(s - one.scale) < 0.05 * one.scale_std and sd == pytest.approx(one.scale_std, rel=5e-2)
        sd_rot = np.degrees(np.sqrt(np.trace(one.covariance[:3, :3])))
        sd_mm = 1000 * np.sqrt(np.trace(one.covariance[3:, 3:]))
        e = handeye.se3.pose_error(rig.X["cam"], one.X)
        assert e[0] < 0.05 * sd_rot and e[1] < 0.05 * sd_mm
        for b in (slice(0, 3), slice(3, 6)):
            d = rig.covariance_of("cam")[b, b] - one.covariance[b, b]
            assert np.abs(d).max() < 0.05 * np.abs(one.covariance[b, b]).max()
        assert rig.scale_check == [] and not any(i["check"] == "scale" for i in rig.implausible)


def test_a_camera_or_a_shared_target_off_by_2_to_3_percent_is_detected():
    """30 rigs (white noise, 20 stations, both setups), each with a scale error of 2-3 % (either
    sign) on one camera or on the board all cameras see: every scaled pair is flagged, no other
    camera is, and a shared board is named as the likely cause.  The scale's std here is about
    0.2 %, so a miss needs 5 sigma beyond the 1 % tolerance and a false flag 5 sigma."""
    rng = seeded(42)
    for k in range(30):
        setup = ("eye_in_hand", "eye_to_hand")[k % 2]
        err = rng.uniform(0.02, 0.03) * rng.choice([-1.0, 1.0])
        on_target = k % 3 == 0
        bad = CAMS[int(rng.integers(3))]
        kw = dict(target_scale=1 + err) if on_target else dict(camera_scale={bad: 1 + err})
        rs = simulate.rig_stations(rng, 20, setup=setup, cameras=CAMS, miss=0.1, **WHITE, **kw)
        rig = quiet(calibrate_rig, rs.base_T_gripper, rs.cam_T_target, setup=setup)
        flagged = {c for c, v in checks(rig).items() if not v["consistent"]}
        assert flagged == (set(CAMS) if on_target else {bad}), (k, rig.scale_check)
        for c in flagged:
            v = checks(rig)[c]
            assert abs(v["scale"] - (1 + err)) < 0.01 and f"camera {c!r}" in v["message"]
            assert {"check": "scale", "camera": c, "reason": v["message"]} in rig.implausible
        assert any("every camera that sees target 'target'" in w for w in rig.warnings) == on_target


def test_clean_rigs_raise_no_false_alarm_and_the_scale_std_is_calibrated():
    """40 clean rigs (6-20 stations, both setups, white noise and arm kinematic error): the
    check's stated false-alarm rate is under 0.1 % per camera, so more than 3 alarms in 120
    checks would have probability < 1e-5; at 12 and 20 stations (no jackknife) the z-scores
    (scale - 1) / std have the spread of a standard normal (median |z| 0.67; measured 0.57 and
    0.77 on 120 each); below 10 the jackknife makes them smaller (0.27-0.35)."""
    rng = seeded(43)
    z, alarms = [], 0
    for k in range(40):
        setup = ("eye_in_hand", "eye_to_hand")[k % 2]
        n = (6, 8, 12, 20)[k % 4]
        extra = WHITE if k % 8 < 4 else PNP
        rs = simulate.rig_stations(rng, n, setup=setup, cameras=CAMS, miss=0.1, **extra)
        rig = quiet(calibrate_rig, rs.base_T_gripper, rs.cam_T_target, setup=setup)
        for v in rig.scale_check:
            alarms += not v["consistent"]
            if n >= 12:
                z.append((v["scale"] - 1.0) / v["std"])
    assert alarms <= 3
    assert 0.45 < np.median(np.abs(z)) < 1.0, np.median(np.abs(z))


def test_estimated_scales_recover_any_factor_per_camera_and_target():
    """estimate_scale: sensor translations known only up to scale (2.5 for one camera, 0.4 for
    another): every pair's scale is recovered, X's translation with it, and no scale check runs."""
    rng = seeded(44)
    for setup in ("eye_in_hand", "eye_to_hand"):
        rs = simulate.rig_stations(rng, 15, setup=setup, cameras=CAMS, targets=("t1", "t2"), miss=0.05, **WHITE,
                                   camera_scale={"a": 2.5, "c": 0.4}, target_scale={"t2": 1.1})
        rig = quiet(calibrate_rig, rs.base_T_gripper, rs.cam_T_target, setup=setup, estimate_scale=True)
        truth = {"a": 2.5, "b": 1.0, "c": 0.4}
        for (cam, tgt), s in rig.scale.items():
            f = truth[cam] * (1.1 if tgt == "t2" else 1.0)
            assert abs(s * f - 1.0) < max(0.01, 5 * rig.scale_std[(cam, tgt)] * f), (cam, tgt, s * f)
        for c in CAMS:
            assert np.linalg.norm(rig.X[c][:3, 3] - rs.X[c][:3, 3]) < 0.01
        assert rig.scale_check == [] and not rig.implausible
        assert "sensor scale of camera a (target t1)" in rig.summary()
        # the scales are in the result file, checked where read
        data = rig_result_dict(rig)
        assert {(d["camera"], d["target"]) for d in data["scales"]} == set(rig.scale)
        check_rig_result(copy.deepcopy(data))
        for edit, pattern in ((lambda d: d["scales"][0].__setitem__("scale", -1.0), r"scales\[0\].scale"),
                              (lambda d: d["scales"][1].__setitem__("std", float("nan")), r"scales\[1\].std"),
                              (lambda d: d["scales"][0].__setitem__("camera", "zz"), "not a camera"),
                              (lambda d: d["scales"].__setitem__(0, 3), r"scales\[0\]"),
                              (lambda d: d["diagnostics"]["scale_check"].append({"scale": "x"}), "scale_check")):
            d = copy.deepcopy(data)
            edit(d)
            with pytest.raises(InputFileError, match=pattern):
                check_rig_result(d, "r.yaml")


def test_hostile_scale_inputs():
    rng = seeded(45)
    rs = simulate.rig_stations(rng, 10, cameras=("a", "b"), targets=("t1", "t2"), miss=0.0, **WHITE)
    with pytest.raises(OptionError, match="estimate_scale"):
        calibrate_rig(rs.base_T_gripper, rs.cam_T_target, estimate_scale="yes")
    rig = quiet(calibrate_rig, rs.base_T_gripper, rs.cam_T_target)
    with pytest.raises(OptionError, match="not estimated"):
        rig.scale_of("a")
    est = quiet(calibrate_rig, rs.base_T_gripper, rs.cam_T_target, estimate_scale=True)
    with pytest.raises(OptionError, match="name one target"):
        est.scale_of("a")
    assert est.scale_of("a", "t2")[0] > 0
    # a camera that sees its second board at 2 stations only: its pair's scale is checked (from the
    # joint fit: Z and X come from the other observations), without the jackknife
    obs = handeye.Observations.from_stacks({k: v for k, v in rs.cam_T_target.items()})
    keep = ~((obs.camera == 1) & (obs.target == 1) & (obs.station >= 2))
    rig = quiet(calibrate_rig, rs.base_T_gripper, obs.select(keep))
    few = [v for v in rig.scale_check if (v["camera"], v["target"]) == ("b", "t2")][0]
    assert few["n_stations"] == 2 and few["scale"] is not None and "jackknife" not in few["method"]
    # millimetres read as metres on one camera: implausible by name (units and scale), no traceback
    C = {k: v.copy() for k, v in rs.cam_T_target.items()}
    C[("b", "t1")][:, :3, 3] *= 1000.0
    C[("b", "t2")][:, :3, 3] *= 1000.0
    rig = quiet(calibrate_rig, rs.base_T_gripper, C)
    assert {(i["camera"], i["check"]) for i in rig.implausible} >= {("b", "units"), ("b", "scale")}
    assert all(900 < v["scale"] < 1100 for v in rig.scale_check if v["camera"] == "b")


def test_cli_rig_scale_check_exits_3_and_estimate_scale_runs(tmp_path, capsys, monkeypatch):
    """A camera whose translations are 3 % long (20 stations): 'handeye calibrate' names it,
    exits 3 and withholds the exports; --estimate-scale calibrates it and prints its scale."""
    rng = seeded(46)
    rs = simulate.rig_stations(rng, 20, cameras=("left", "right"), miss=0.1, **WHITE, camera_scale={"right": 1.03})
    write_rig_csv(tmp_path, rs, ("left", "right"))
    monkeypatch.chdir(tmp_path)
    argv = ["calibrate", "--robot", "robot.csv", "--sensor", "left=left.csv", "--sensor", "right=right.csv",
            "--setup", "eye-in-hand", "-o", "rig.yaml", "--export", "rig.urdf"]
    code = main(argv)
    out, err = capsys.readouterr()
    assert code == 3 and "camera 'right'" in err and "square or tag size" in err
    assert not (tmp_path / "rig.urdf").exists()
    data = read_rig_result("rig.yaml")
    assert [(c["camera"], c["consistent"]) for c in data["diagnostics"]["scale_check"]] == [("left", True),
                                                                                         ("right", False)]
    code = main(argv + ["--estimate-scale"])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "sensor scale of camera right" in out and (tmp_path / "rig.urdf").exists()
    s = {d["camera"]: d["scale"] for d in read_rig_result("rig.yaml")["scales"]}
    assert abs(s["right"] * 1.03 - 1) < 0.01 and abs(s["left"] - 1) < 0.01
