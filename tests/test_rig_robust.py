"""Robust mode of a camera rig (calibrate_rig(robust=True), 'handeye calibrate --sensor ... --robust'):
the single-camera robust mode per camera and target, then the joint calibration on what it kept."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from conftest import RIG_CAMS, RIG_PNP, RIG_WHITE, quiet, seeded

from handeye import robust, se3, simulate
from handeye.cli import main
from handeye.errors import InputFileError, OptionError
from handeye.io.rig import check_rig_result, read_rig_result, rig_result_dict
from handeye.rig import calibrate_rig

PNP, WHITE, CAMS = RIG_PNP, RIG_WHITE, RIG_CAMS


def corrupted(rng, n=15, **kw):
    """A rig with a flipped planar-target pose in camera b and a wrong observation in camera a."""
    rs = simulate.rig_stations(rng, n, cameras=CAMS, miss=0.1, **kw)
    C = {k: v.copy() for k, v in rs.cam_T_target.items()}
    Cb = C[("b", "target")]
    flip = int(rng.choice(np.flatnonzero(~np.isnan(Cb).all(axis=(1, 2)))))
    Cb[flip] = robust.flipped_target_pose(Cb[flip][None])[0]
    wrong = int(rng.integers(n))
    C[("a", "target")][wrong] = C[("a", "target")][wrong] @ se3.make(se3.rot(rng.normal(size=3), np.radians(10)),
                                                                     [0.02, -0.01, 0.0])
    return rs, C, flip, wrong


def test_outlier_observations_are_rejected_by_camera_and_station():
    """A flipped target in one camera and a bad observation in another: the plain fit is
    implausible for both cameras; the robust one rejects exactly those two observations, says
    why, and recovers every X; the result file names them and is checked where read."""
    rng = seeded(51)
    for setup in ("eye_in_hand", "eye_to_hand"):
        rs, C, flip, wrong = corrupted(rng, setup=setup, **WHITE)
        plain = quiet(calibrate_rig, rs.base_T_gripper, C, setup=setup)
        assert {i["camera"] for i in plain.implausible if i["check"] == "poor_fit"} >= {"a", "b"}
        rig = quiet(calibrate_rig, rs.base_T_gripper, C, setup=setup, robust=True)
        got = {(r["camera"], r["station"], r["kind"]) for r in rig.rejected}
        assert got == {("b", flip, "flipped_target"), ("a", wrong, "inconsistent")}, rig.rejected
        assert len(rig.observations.station) == sum((~np.isnan(v).all(axis=(1, 2))).sum() for v in C.values()) - 2
        assert not rig.implausible
        for c in CAMS:
            e = se3.pose_error(rig.X[c], rs.X[c])
            assert e[0] < 0.5 and e[1] < 10.0
        assert "robust: 2 observation(s) rejected" in rig.summary() and f"camera b, station {flip + 1}" in rig.summary()
        data = rig_result_dict(rig)
        assert data["robust"]["n_rejected"] == 2
        check_rig_result(copy.deepcopy(data))
        for edit, pattern in ((lambda d: d["robust"]["rejected"][0].__setitem__("station", 10**6), "station"),
                              (lambda d: d["robust"]["rejected"][1].__setitem__("reason", 3), "reason"),
                              (lambda d: d["robust"].__setitem__("rejected", "all"), "robust.rejected")):
            d = copy.deepcopy(data)
            edit(d)
            with pytest.raises(InputFileError, match=pattern):
                check_rig_result(d, "r.yaml")


def test_clean_rigs_keep_every_observation():
    """10 clean rigs (12 stations, white noise, both setups): each camera's robust test loses a
    good station with probability 0.1 % (family-wise), so 3 or more losses in 30 would have
    probability < 1e-5; the kept fit equals the plain one when nothing is rejected."""
    rng = seeded(52)
    lost = 0
    for k in range(10):
        setup = ("eye_in_hand", "eye_to_hand")[k % 2]
        rs = simulate.rig_stations(rng, 12, setup=setup, cameras=CAMS, miss=0.1, **WHITE)
        rig = quiet(calibrate_rig, rs.base_T_gripper, rs.cam_T_target, setup=setup, robust=True)
        lost += len(rig.rejected)
        if not rig.rejected:
            plain = quiet(calibrate_rig, rs.base_T_gripper, rs.cam_T_target, setup=setup)
            assert all(np.allclose(rig.X[c], plain.X[c], atol=1e-10) for c in CAMS)
    assert lost <= 2


def test_robust_options_and_too_few_stations():
    rng = seeded(53)
    rs = simulate.rig_stations(rng, 10, cameras=("a", "b"), targets=("t1", "t2"), miss=0.0, **WHITE)
    with pytest.raises(OptionError, match="robust"):
        calibrate_rig(rs.base_T_gripper, rs.cam_T_target, robust=1)
    with pytest.raises(OptionError, match="seed"):
        calibrate_rig(rs.base_T_gripper, rs.cam_T_target, seed=3)
    with pytest.raises(OptionError, match="seed"):
        calibrate_rig(rs.base_T_gripper, rs.cam_T_target, robust=True, seed=-1)
    # camera b sees t2 at 1-5 stations: too few to judge, kept whole, said so
    C = {k: v.copy() for k, v in rs.cam_T_target.items()}
    C[("b", "t2")][5:] = np.nan
    m = int((~np.isnan(C[("b", "t2")]).all(axis=(1, 2))).sum())
    if m == 0:
        C[("b", "t2")][0] = rs.cam_T_target[("a", "t2")][0]
        m = 1
    rig = quiet(calibrate_rig, rs.base_T_gripper, C, robust=True)
    assert any(f"camera 'b' sees target 't2' at {m} stations" in w for w in rig.warnings), (m, rig.warnings)
    assert ((rig.observations.camera == 1) & (rig.observations.target == 1)).sum() == m


def test_cli_rig_robust(tmp_path, capsys, monkeypatch):
    rng = seeded(54)
    rs, C, flip, wrong = corrupted(rng, n=14, **WHITE)
    head = "id,x,y,z,qx,qy,qz,qw\n"

    def rows(T):
        return np.concatenate([T[:, :3, 3], se3.quat_from_matrix(T[:, :3, :3])], 1)

    (tmp_path / "robot.csv").write_text(head + "".join(
        f"s{k}," + ",".join(f"{v:.17g}" for v in r) + "\n" for k, r in enumerate(rows(rs.base_T_gripper))))
    args = []
    for c in CAMS:
        seen = np.flatnonzero(~np.isnan(C[(c, "target")]).all(axis=(1, 2)))
        (tmp_path / f"{c}.csv").write_text(head + "".join(
            f"s{k}," + ",".join(f"{v:.17g}" for v in rows(C[(c, "target")][k:k + 1])[0]) + "\n" for k in seen))
        args += ["--sensor", f"{c}={c}.csv"]
    monkeypatch.chdir(tmp_path)
    argv = ["calibrate", "--robot", "robot.csv", *args, "--setup", "eye-in-hand", "-o", "rig.yaml"]
    assert main(argv) == 3                      # the plain fit is implausible (poor fit)
    capsys.readouterr()
    code = main(argv + ["--robust", "--seed", "2"])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "robust: 2 observation(s) rejected" in out and "b.csv line" not in out
    rej = read_rig_result("rig.yaml")["robust"]["rejected"]
    assert {(r["camera"], r["station"]) for r in rej} == {("b", flip), ("a", wrong)}
    assert any(r["source"].startswith("b.csv line") for r in rej)
