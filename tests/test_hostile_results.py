"""Issue 24, section 2: result files are input too, compare's bound and test on one model, given
values get the data's checks, and no export of a wrong transform.

Every refusal is checked the same way (:func:`refused`): exit status 1, one line on stderr that
names the file (or option) and the field, and the outputs asked for are not written: a previous
file at each output path is left as it was.
"""

from __future__ import annotations

import json
import re
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml

from conftest import seeded
from handeye import se3, simulate
from handeye.cli import main
from handeye.errors import HandEyeError, InputFileError
from handeye.io import load_calibration, read_export, read_result
from handeye.result import norm_bound, uncertainty
from test_cli import write_csv

PREVIOUS = "previous output, to be kept\n"


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def previous(*paths) -> list:
    """Put a previous output at each path (to be found intact after a refused command)."""
    for p in paths:
        Path(p).write_text(PREVIOUS)
    return list(paths)


def refused(code, err, outputs, *words, status=1) -> None:
    """The command was refused as bad input: ``status``, one line naming ``words``, outputs intact."""
    assert code == status, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    for w in words:
        assert w in lines[0], (w, lines[0])
    for p in outputs:
        assert Path(p).read_text() == PREVIOUS, p


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("hostile")
    rng = seeded(3)
    st = simulate.add_noise(rng, simulate.stations(rng, 10), robot_rot=1e-4, sensor_rot=1e-3, sensor_trans=1e-3)
    write_csv(d / "robot.csv", st.base_T_gripper)
    write_csv(d / "sensor.csv", st.cam_T_target)
    assert main(["calibrate", "--robot", str(d / "robot.csv"), "--sensor", str(d / "sensor.csv"), "--setup",
                 "eye-in-hand", "--parent-frame", "tool0", "--child-frame", "camera_optical", "-q",
                 "-o", str(d / "good.yaml")]) == 0
    assert main(["calibrate", "--robot", str(d / "robot.csv"), "--sensor", f"left={d / 'sensor.csv'}", "--sensor",
                 f"right={d / 'sensor.csv'}", "--setup", "eye-in-hand", "-o", str(d / "rig.yaml")]) == 0
    return d, st


def good(files) -> dict:
    return yaml.safe_load((files[0] / "good.yaml").read_text())


def write(path, data) -> Path:
    path = Path(path)
    path.write_text(json.dumps(data) if path.suffix == ".json" else yaml.safe_dump(data, sort_keys=False))
    return path


# --------------------------------------------------------------- 1. result files are input too


@pytest.mark.parametrize("version", [2, 99, 0])
def test_an_unknown_result_version_is_refused(files, tmp_path, capsys, version):
    data = good(files)
    data["handeye_result"] = version
    bad = write(tmp_path / "r.yaml", data)
    outs = previous(tmp_path / "x.urdf")
    code, _, err = run(capsys, "export", bad, "-o", outs[0])
    refused(code, err, outs, str(bad), "handeye_result", str(version))
    with pytest.raises(InputFileError, match="handeye_result"):
        read_result(bad)


def test_the_known_version_is_read(files):
    assert read_result(files[0] / "good.yaml")["handeye_result"] == 1


@pytest.mark.parametrize("version", [2, 7])
def test_an_unknown_rig_result_version_is_refused(files, tmp_path, capsys, version):
    data = yaml.safe_load((files[0] / "rig.yaml").read_text())
    assert data["handeye_rig_result"] == 1
    data["handeye_rig_result"] = version
    bad = write(tmp_path / "rig.yaml", data)
    outs = previous(tmp_path / "rig.urdf")
    code, _, err = run(capsys, "export", bad, "-o", outs[0])
    refused(code, err, outs, str(bad), "handeye_rig_result", str(version))


def test_a_yaml_key_given_twice_is_refused_with_its_line(files, tmp_path, capsys):
    text = (files[0] / "good.yaml").read_text()
    lines = text.splitlines(keepends=True)
    k = next(i for i, ln in enumerate(lines) if ln.startswith("method:"))
    bad = tmp_path / "dup.yaml"
    bad.write_text("".join(lines[:k + 1] + ["method: tsai_lenz\n"] + lines[k + 1:]))
    outs = previous(tmp_path / "x.urdf")
    code, _, err = run(capsys, "export", bad, "-o", outs[0])
    refused(code, err, outs, str(bad), "'method'", f"line {k + 2}", "twice")


def test_a_nested_yaml_key_given_twice_is_refused(files, tmp_path):
    text = (files[0] / "good.yaml").read_text()
    bad = tmp_path / "dup.yaml"
    bad.write_text(text.replace("  parent_frame: tool0\n", "  parent_frame: tool0\n  parent_frame: base\n", 1))
    with pytest.raises(InputFileError, match="'parent_frame' is given twice"):
        read_result(bad)


def test_a_json_key_given_twice_is_refused_with_its_line(files, tmp_path, capsys):
    data = good(files)
    text = json.dumps(data, indent=2)
    assert '\n  "setup": "eye_in_hand",\n' in text
    bad = tmp_path / "dup.json"
    bad.write_text(text.replace('\n  "setup": "eye_in_hand",\n', '\n  "setup": "eye_in_hand",\n  "setup": "eye_to_hand",\n'))
    line = bad.read_text().splitlines().index('  "setup": "eye_to_hand",') + 1
    outs = previous(tmp_path / "x.urdf")
    code, _, err = run(capsys, "export", bad, "-o", outs[0])
    refused(code, err, outs, str(bad), "'setup'", f"line {line}", "twice")
    ok = tmp_path / "ok.json"
    ok.write_text(text)
    assert read_result(ok)["setup"] == "eye_in_hand"


def test_a_pose_file_with_a_key_given_twice_is_refused(files, tmp_path, capsys):
    """The one YAML loader: pose files too (a station's x given twice)."""
    _, st = files
    poses = [{"x": float(T[0, 3]), "y": float(T[1, 3]), "z": float(T[2, 3]),
              **dict(zip(("qx", "qy", "qz", "qw"), map(float, se3.quat_from_matrix(T[:3, :3]))))}
             for T in st.base_T_gripper]
    text = yaml.safe_dump({"units": "m", "poses": poses}, sort_keys=False)
    bad = tmp_path / "robot.yaml"
    assert "\n  y: " in text
    bad.write_text(text.replace("\n  y: ", "\n  y: 0.5\n  y: ", 1))
    outs = previous(tmp_path / "r.yaml")
    code, _, err = run(capsys, "calibrate", "--robot", bad, "--sensor", files[0] / "sensor.csv", "--setup",
                       "eye-in-hand", "-o", outs[0])
    refused(code, err, outs, str(bad), "'y'", "line 5", "twice")


def _with_cov(data, key, cov, *, derived=True):
    u = data["uncertainty"][key]
    cov = np.asarray(cov, float)
    if derived:       # the std and bounds written beside it, as the writer would
        T = np.array(data[key]["matrix"])
        u.update(uncertainty(T, 0.5 * (cov + cov.T), 0.95, (u.get("dof_rotation"), u.get("dof_translation"))))
    u["covariance"] = cov.tolist()
    return data


def _cov_of(data, key):
    return np.array(data["uncertainty"][key]["covariance"])


BAD_COVARIANCES = {
    "all zero": (lambda c: np.zeros((6, 6)), "all zero"),
    "not PSD": (lambda c: c - 2 * np.linalg.eigvalsh(c).max() * np.outer(np.eye(6)[0], np.eye(6)[0]),
                "not positive semi-definite"),
    "asymmetric": (lambda c: c + 0.5 * np.abs(c).max() * np.triu(np.ones((6, 6)), 1), "not symmetric"),
}


@pytest.mark.parametrize("what", sorted(BAD_COVARIANCES))
@pytest.mark.parametrize("key", ["X", "Z"])
def test_a_covariance_that_is_not_one_is_refused(files, tmp_path, capsys, what, key):
    change, words = BAD_COVARIANCES[what]
    data = good(files)
    bad = write(tmp_path / "r.yaml", _with_cov(data, key, change(_cov_of(data, key)), derived=what != "not PSD"))
    outs = previous(tmp_path / "x.urdf")
    code, _, err = run(capsys, "export", bad, "-o", outs[0])
    refused(code, err, outs, str(bad), f"uncertainty.{key}.covariance", words)


def test_std_fields_that_disagree_with_the_covariance_are_refused(files, tmp_path, capsys):
    data = good(files)
    data["uncertainty"]["X"]["std_translation_mm"][1] *= 1e-6          # edited to look precise
    bad = write(tmp_path / "r.yaml", data)
    outs = previous(tmp_path / "x.urdf")
    code, _, err = run(capsys, "export", bad, "-o", outs[0])
    refused(code, err, outs, str(bad), "uncertainty.X.std_translation_mm", "[1]", "disagrees")


def test_a_rig_covariance_that_is_all_zero_is_refused(files, tmp_path, capsys):
    data = yaml.safe_load((files[0] / "rig.yaml").read_text())
    data["covariance"]["matrix"] = np.zeros_like(np.array(data["covariance"]["matrix"])).tolist()
    bad = write(tmp_path / "rig.yaml", data)
    outs = previous(tmp_path / "rig.urdf")
    code, _, err = run(capsys, "export", bad, "-o", outs[0])
    refused(code, err, outs, str(bad), "covariance.matrix", "all zero")


@pytest.mark.parametrize("field,value,words", [
    ("X.matrix", "reflect", "X.matrix"),
    ("Z.matrix", "scaled", "Z.matrix"),
    ("X.child_frame", "tool0", "X.child_frame"),
    ("samples.base_T_gripper.0", [0, 0, 0, 0, 0, 0, 0.5], "samples.base_T_gripper[0]"),
    ("sensor_scale", {"value": -1.0, "std": 0.01}, "sensor_scale.value"),
    ("sensor_scale", {"value": 1.0, "std": -0.01}, "sensor_scale.std"),
    ("given", {"dof": 4, "camera_z_m": 0.1, "frame": "gripper", "what": "z", "axis_X": [0, 0, 2],
               "axis_Z": [0, 0, 1]}, "given.axis_X"),
])
def test_shapes_orthonormality_and_frames_are_checked_where_read(files, tmp_path, capsys, field, value, words):
    data = good(files)
    if value == "reflect":
        M = np.array(data["X"]["matrix"])
        M[:3, 0] *= -1
        data["X"]["matrix"] = M.tolist()
    elif value == "scaled":
        M = np.array(data["Z"]["matrix"])
        M[:3, :3] *= 1.01
        data["Z"]["matrix"] = M.tolist()
    else:
        d = data
        keys = field.split(".")
        for k in keys[:-1]:
            d = d[k]
        d[int(keys[-1]) if isinstance(d, list) else keys[-1]] = value
    bad = write(tmp_path / "r.yaml", data)
    outs = previous(tmp_path / "x.urdf")
    code, _, err = run(capsys, "export", bad, "-o", outs[0])
    refused(code, err, outs, str(bad), words)


# --------------------------------------------------- 2. compare: one model for bound and test


def _tampered(data, factor, *, turn_deg=0.0):
    """The file with its covariances (and the std/bounds beside them) scaled by ``factor``, and
    X turned by ``turn_deg``: a consistent-looking edit."""
    data = yaml.safe_load(yaml.safe_dump(data))
    if turn_deg:
        X = np.array(data["X"]["matrix"]) @ se3.make(se3.rot([0, 0, 1], np.radians(turn_deg)), [0, 0, 0])
        data["X"]["matrix"] = X.tolist()
    for key in ("X", "Z"):
        _with_cov(data, key, factor * _cov_of(data, key))
    return data


def test_compare_prints_the_bound_of_the_model_it_tests_with(files, tmp_path, capsys):
    old = write(tmp_path / "old.yaml", _tampered(good(files), 1e-14))
    new = write(tmp_path / "new.yaml", _tampered(good(files), 1e-14, turn_deg=0.03))
    code, out, err = run(capsys, "compare", old, new, "-o", tmp_path / "c.json")
    assert code == 0, err
    c = json.loads((tmp_path / "c.json").read_text())["X"]
    # the test weighs the difference with the stations' models, so does the bound: not the
    # 1e-14-scaled covariances of the files (which printed "0.0000 deg allowed" and "did not move")
    assert c["consistent"] and c["bound_rotation_deg"] > c["rotation_deg"] > 0.02
    assert "stations" in c["bound_covariance"] and "was a file edited" in c["note"]
    assert "note: the covariance of X recorded in the old and the new calibrations" in out
    from handeye import validation as V

    models = [V.model_of(load_calibration(p)) for p in (old, new)]
    S = sum(V._statistic_cov(m)[:6, :6] for m in models)
    assert c["bound_rotation_deg"] == pytest.approx(np.degrees(norm_bound(0.5 * (S + S.T)[:3, :3], 0.95,
                                                                           c["dof_noise"])), rel=1e-9)


def test_compare_of_clean_files_has_no_note(files, tmp_path, capsys):
    g = files[0] / "good.yaml"
    code, out, err = run(capsys, "compare", g, g, "-o", tmp_path / "c.json")
    assert code == 0, err
    c = json.loads((tmp_path / "c.json").read_text())["X"]
    assert "note" not in c and c["bound_rotation_deg"] > 0 and "note:" not in out


def test_compare_refuses_an_all_zero_covariance(files, tmp_path, capsys):
    data = good(files)
    bad = write(tmp_path / "zero.yaml", _with_cov(data, "X", np.zeros((6, 6))))
    outs = previous(tmp_path / "c.json")
    code, _, err = run(capsys, "compare", files[0] / "good.yaml", bad, "-o", outs[0])
    refused(code, err, outs, str(bad), "uncertainty.X.covariance", "all zero")


def test_the_library_compare_refuses_an_invalid_covariance(files):
    from dataclasses import replace

    from handeye.validation import compare

    cal = load_calibration(files[0] / "good.yaml")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(HandEyeError, match="new calibration's covariance of X is all zero"):
            compare(cal, replace(cal, covariance=np.zeros((6, 6))), draws=0)
        bad = np.eye(6)
        bad[0, 0] = -1.0
        with pytest.raises(HandEyeError, match="old calibration's covariance of X.*not positive semi-definite"):
            compare(replace(cal, covariance=bad), cal, draws=0)


# ---------------------------------------------------------- 3. given values get data's checks


@pytest.fixture(scope="module")
def scara(tmp_path_factory):
    d = tmp_path_factory.mktemp("scara")
    rng = seeded(97)
    st = simulate.add_noise(rng, simulate.planar_stations(rng, 10), robot_rot=np.radians(0.02), robot_trans=2e-4,
                            sensor_rot=np.radians(0.05), sensor_trans=(3e-4, 3e-4, 9e-4))
    return st, write_csv(d / "robot.csv", st.base_T_gripper), write_csv(d / "sensor.csv", st.cam_T_target)


def test_camera_z_in_millimetres_typed_as_metres_is_refused(scara, tmp_path, capsys):
    st, robot, sensor = scara
    mm = round(1000 * st.X[2, 3])
    outs = previous(tmp_path / "r.yaml", tmp_path / "x.urdf")
    code, _, err = run(capsys, "calibrate", "--robot", robot, "--sensor", sensor, "--setup", "eye-in-hand",
                       "--dof", "4", "--camera-z", mm, "-o", outs[0], "--export", outs[1])
    refused(code, err, outs, f"--camera-z {mm}", "implausible", f"give {mm / 1000:g}")
    # the same value in metres is taken
    code, _, err = run(capsys, "calibrate", "--robot", robot, "--sensor", sensor, "--setup", "eye-in-hand",
                       "--dof", "4", "--camera-z", f"{mm / 1000:g}", "-o", tmp_path / "ok.yaml")
    assert code == 0, err
    assert read_result(tmp_path / "ok.yaml")["given"]["camera_z_m"] == pytest.approx(mm / 1000)


def test_the_library_refuses_an_implausible_camera_z(scara):
    import handeye
    from handeye.errors import OptionError

    st = scara[0]
    with pytest.raises(OptionError, match=r"camera_z=-85 \(metres\) is implausible.*give -0.085"):
        handeye.calibrate(st.base_T_gripper, st.cam_T_target, dof=4, camera_z=-85.0)


VISP = """<?xml version="1.0"?>
<root>
{cameras}</root>
"""
CAMERA = """  <camera>
    <name>{name}</name>
    <image_width>640</image_width>
    <image_height>480</image_height>
    <model>
      <type>perspectiveProjWithDistortion</type>
      <px>{px}</px>
      <py>601.0</py>
      <u0>{u0}</u0>
      <v0>239.0</v0>
      <kud>{kud}</kud>
      <kdu>0.125</kdu>
    </model>
  </camera>
"""


def _visp(path, *cams) -> Path:
    path.write_text(VISP.format(cameras="".join(CAMERA.format(**{"px": 600.0, "u0": 321.0, "kud": -0.12, **c})
                                                for c in cams)))
    return path


def _touch(capsys, files, intrinsics, out):
    return run(capsys, "touch", files[0] / "good.yaml", "--pixel", "320,240", "--depth", "0.5", "--intrinsics",
               intrinsics, "--robot-point", "0.1,0.2,0.3", "-o", out)


@pytest.mark.parametrize("change,words", [
    ({"kud": "1e300"}, "<kud>"),
    ({"px": "0.01"}, "fx"),
    ({"u0": "5000"}, "cx"),
])
def test_absurd_intrinsics_are_refused(files, tmp_path, capsys, change, words):
    bad = _visp(tmp_path / "cam.xml", {"name": "Camera", **change})
    outs = previous(tmp_path / "t.json")
    code, _, err = _touch(capsys, files, bad, outs[0])
    refused(code, err, outs, str(bad), words, "implausible" if "kud" in change or "px" in change else "outside")


def test_plausible_intrinsics_are_read(tmp_path):
    from handeye.vision.intrinsics import load_intrinsics

    intr = load_intrinsics(str(_visp(tmp_path / "cam.xml", {"name": "Camera"})))
    assert intr.dist[0] == -0.12 and intr.size == (640, 480)


def test_absurd_intrinsics_in_an_opencv_file_name_the_coefficient(tmp_path):
    from handeye.vision.intrinsics import load_intrinsics

    p = tmp_path / "cam.yaml"
    p.write_text("camera_matrix: [[600, 0, 320], [0, 600, 240], [0, 0, 1]]\n"
                 "distortion_coefficients: [0.1, 0.0, 3.0, 0.0]\nimage_width: 640\nimage_height: 480\n")
    with pytest.raises(InputFileError, match=r"cam.yaml: distortion coefficient p1 = 3 is implausible"):
        load_intrinsics(str(p))


def test_a_visp_file_with_two_cameras_is_refused_naming_them(files, tmp_path, capsys):
    from handeye.vision.intrinsics import read_visp_camera_xml

    two = _visp(tmp_path / "two.xml", {"name": "left"}, {"name": "right", "px": 700.0})
    outs = previous(tmp_path / "t.json")
    code, _, err = _touch(capsys, files, two, outs[0])
    refused(code, err, outs, str(two), "2 <camera> elements", "'left'", "'right'")
    assert read_visp_camera_xml(two, camera="right").K[0, 0] == 700.0
    same = _visp(tmp_path / "same.xml", {"name": "left"}, {"name": "left", "px": 700.0})
    with pytest.raises(InputFileError, match="2 <camera> elements named 'left'"):
        read_visp_camera_xml(same, camera="left")


@pytest.fixture(scope="module")
def streams(tmp_path_factory):
    from test_cli_io import _write_csv

    from handeye.io import write_tum
    from handeye.io.trajectories import Trajectory

    d = tmp_path_factory.mktemp("streams")
    s = simulate.streams(seeded(21), 6, offset=0.037, dwell=0.8, move=1.0)
    write_tum(d / "robot.tum", Trajectory(s.robot_stamps, s.base_T_gripper, "x", "base_T_gripper"))
    _write_csv(d / "camera.csv", s.cam_T_target, s.sensor_stamps)
    return d


@pytest.mark.parametrize("flag,value", [("--max-offset", "-1"), ("--max-offset", "nan"), ("--max-offset", "inf"),
                                        ("--offset", "nan")])
def test_a_negative_or_non_finite_clock_offset_is_refused(streams, tmp_path, capsys, flag, value):
    outs = previous(tmp_path / "r.yaml")
    code, _, err = run(capsys, "calibrate", "--robot", streams / "robot.tum", "--sensor", streams / "camera.csv",
                       "--sync", "--setup", "eye-in-hand", flag, value, "-o", outs[0])
    refused(code, err, outs, f"{flag} {value}", "seconds")


# ------------------------------------------------------------- 4. no export of a wrong transform


def test_the_measured_frame_as_camera_frame_exports_x_itself(files, tmp_path, capsys):
    g = files[0] / "good.yaml"
    code, _, err = run(capsys, "export", g, "-o", tmp_path / "a.urdf", "--camera-frame", "camera_optical")
    assert code == 0, err
    code, _, err = run(capsys, "export", g, "-o", tmp_path / "b.urdf")
    assert code == 0, err
    assert (tmp_path / "a.urdf").read_text() == (tmp_path / "b.urdf").read_text()
    T, parent, child = read_export(tmp_path / "a.urdf")[2], *read_export(tmp_path / "a.urdf")[:2]
    assert (parent, child) == ("tool0", "camera_optical")
    assert np.allclose(T, read_result(g)["X"]["matrix"], atol=1e-12)


def test_the_measured_frame_with_a_transform_that_is_not_identity_is_refused(files, tmp_path, capsys):
    outs = previous(tmp_path / "x.urdf")
    code, _, err = run(capsys, "export", files[0] / "good.yaml", "-o", outs[0], "--camera-frame", "camera_optical",
                       "--camera-transform", "0,0,0.1,0,0,0,1")
    refused(code, err, outs, "--camera-frame camera_optical", "measured frame", "identity")


@pytest.mark.parametrize("frame,role", [("tool0", "X's parent frame"), ("base", "Z's parent frame"),
                                        ("target", "Z's child frame")])
def test_a_camera_frame_already_in_the_chain_is_refused(files, tmp_path, capsys, frame, role):
    outs = previous(tmp_path / "x.urdf")
    code, _, err = run(capsys, "export", files[0] / "good.yaml", "-o", outs[0], "--camera-frame", frame,
                       "--camera-transform", "0,0,0.01,0,0,0,1")
    refused(code, err, outs, f"--camera-frame {frame}", role)
    d = files[0]
    outs = previous(tmp_path / "r.yaml", tmp_path / "y.urdf")
    code, _, err = run(capsys, "calibrate", "--robot", d / "robot.csv", "--sensor", d / "sensor.csv", "--setup",
                       "eye-in-hand", "--parent-frame", "tool0", "--child-frame", "camera_optical", "-o", outs[0],
                       "--export", outs[1], "--camera-frame", frame, "--camera-transform", "0,0,0.01,0,0,0,1")
    refused(code, err, outs, f"--camera-frame {frame}", role)


def test_a_camera_frame_off_the_chain_is_composed(files, tmp_path, capsys):
    code, _, err = run(capsys, "export", files[0] / "good.yaml", "-o", tmp_path / "x.urdf", "--camera-frame",
                       "camera_link", "--camera-transform", "0,0,0.01,0,0,0,1")
    assert code == 0, err
    parent, child, T = read_export(tmp_path / "x.urdf")
    X = np.array(read_result(files[0] / "good.yaml")["X"]["matrix"])
    assert (parent, child) == ("tool0", "camera_link")
    assert np.allclose(T, X @ se3.inv(se3.make(np.eye(3), [0, 0, 0.01])), atol=1e-12)


@pytest.mark.parametrize("camera,extra", [("gripper", []), ("tool0", ["--parent-frame", "tool0"]),
                                          ("base", [])])
def test_a_rig_camera_named_like_a_frame_of_the_chain_is_refused(files, tmp_path, capsys, camera, extra):
    d = files[0]
    outs = previous(tmp_path / "rig.yaml", tmp_path / "rig.urdf")
    code, _, err = run(capsys, "calibrate", "--robot", d / "robot.csv", "--sensor", f"{camera}={d / 'sensor.csv'}",
                       "--sensor", f"left={d / 'sensor.csv'}", "--setup", "eye-in-hand", *extra, "-o", outs[0],
                       "--export", outs[1])
    refused(code, err, outs, f"camera name {camera!r}", "parent frame", f"{camera} -> {camera}")


def test_a_rig_file_whose_camera_is_its_own_parent_is_refused(files, tmp_path, capsys):
    data = yaml.safe_load((files[0] / "rig.yaml").read_text())
    cam = data["cameras"][0]
    cam["name"] = cam["X"]["child_frame"] = cam["X"]["parent_frame"]
    bad = write(tmp_path / "rig.yaml", data)
    outs = previous(tmp_path / "rig.urdf")
    code, _, err = run(capsys, "export", bad, "-o", outs[0])
    refused(code, err, outs, str(bad), "X.child_frame", "also the parent frame")
    assert re.search(r"rig result file field", err)


@pytest.mark.parametrize("names,words", [
    (["--parent-frame", "tool0", "--child-frame", "tool0"], "the gripper and the cam frames are both named 'tool0'"),
    (["--child-frame", "base"], "the base and the cam frames are both named 'base'"),
])
def test_frame_names_that_make_a_frame_its_own_parent_are_refused(files, tmp_path, capsys, names, words):
    d = files[0]
    outs = previous(tmp_path / "r.yaml", tmp_path / "x.urdf")
    code, _, err = run(capsys, "calibrate", "--robot", d / "robot.csv", "--sensor", d / "sensor.csv", "--setup",
                       "eye-in-hand", *names, "-o", outs[0], "--export", outs[1])
    refused(code, err, outs, words)
