"""handeye.io.rig and the rig form of 'handeye calibrate' / 'handeye export': files with one block
per camera, hostile inputs refused naming the field, names quoted in every export."""

from __future__ import annotations

import ast
import copy
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import yaml
from conftest import RIG_PNP, seeded, write_rig_csv

from handeye import se3, simulate
from handeye.cli import main
from handeye.errors import InputFileError
from handeye.io import read_result
from handeye.io.rig import check_rig_result, read_rig_result, rig_export_text, rig_result_dict
from handeye.rig import calibrate_rig


def write_rig(tmp_path, rng, cams=("left", "right"), miss=0.3):
    rs = simulate.rig_stations(rng, 10, cameras=cams, miss=miss, **RIG_PNP)
    write_rig_csv(tmp_path, rs, cams)
    return rs


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_rig_writes_one_block_per_camera_and_exports_all(tmp_path, capsys, monkeypatch):
    rng = seeded(5)
    rs = write_rig(tmp_path, rng)
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, "calibrate", "--robot", "robot.csv", "--sensor", "left=left.csv", "--sensor",
                         "right=right.csv", "--setup", "eye-in-hand", "--parent-frame", "tool0", "-o", "rig.yaml",
                         "--export", "rig.sh", "--export", "rig.urdf", "--export", "launch:rig.launch.py")
    assert code == 0, err
    assert "tool0_T_left" in out and "left_T_right" in out
    data = read_rig_result("rig.yaml")
    assert [c["name"] for c in data["cameras"]] == ["left", "right"]
    assert data["cameras"][0]["X"]["name"] == "tool0_T_left"
    for c in data["cameras"]:
        e = se3.pose_error(np.array(c["X"]["matrix"]), rs.X[c["name"]])
        assert e[0] < 1.0 and e[1] < 20.0
    sh = (tmp_path / "rig.sh").read_text()
    assert sh.count("static_transform_publisher") == 2 and "--child-frame-id right" in sh
    root = ET.fromstring((tmp_path / "rig.urdf").read_text())
    assert sorted(j.find("child").get("link") for j in root.iter("joint")) == ["left", "right"]
    ast.parse((tmp_path / "rig.launch.py").read_text())
    # the single-camera reader refuses a rig file by name; 'handeye export' exports every camera
    with pytest.raises(InputFileError, match="camera-rig result"):
        read_result(tmp_path / "rig.yaml")
    code, out, err = run(capsys, "export", "rig.yaml", "-o", "again.txt")
    assert code == 0, err
    assert (tmp_path / "again.txt").read_text().count("tool0_T_") == 2


def test_cli_rig_errors_name_file_line_and_camera(tmp_path, capsys, monkeypatch):
    rng = seeded(7)
    write_rig(tmp_path, rng)
    monkeypatch.chdir(tmp_path)
    lines = (tmp_path / "right.csv").read_text().splitlines()
    (tmp_path / "bad.csv").write_text("\n".join(lines[:3] + ["s99" + lines[3][lines[3].index(","):]] + lines[4:]) + "\n")
    code, _, err = run(capsys, "calibrate", "--robot", "robot.csv", "--sensor", "left=left.csv", "--sensor",
                       "right=bad.csv", "--setup", "eye-in-hand")
    assert code == 1 and "bad.csv" in err and ":4" in err and "s99" in err
    (tmp_path / "few.csv").write_text("\n".join(lines[:3]) + "\n")
    code, _, err = run(capsys, "calibrate", "--robot", "robot.csv", "--sensor", "left=left.csv", "--sensor",
                       "right=few.csv", "--setup", "eye-in-hand")
    assert code == 1 and "camera 'right'" in err and "Traceback" not in err
    code, _, err = run(capsys, "calibrate", "--robot", "robot.csv", "--sensor", "left=left.csv", "--sensor",
                       "right=right.csv", "--setup", "eye-in-hand", "--no-refine")
    assert code == 2 and "--no-refine" in err        # (--robust and --estimate-scale now apply to rigs)
    code, _, err = run(capsys, "calibrate", "--robot", "robot.csv", "--sensor", "left=left.csv", "--sensor",
                       "bad name=right.csv", "--setup", "eye-in-hand")
    assert code in (1, 2) and "ROS frame name" in err


def test_rig_file_hostile_fields_are_refused(tmp_path):
    rng = seeded(9)
    rs = simulate.rig_stations(rng, 8, cameras=("a", "b"), **RIG_PNP)
    data = rig_result_dict(calibrate_rig(rs.base_T_gripper, rs.cam_T_target))
    check_rig_result(copy.deepcopy(data))
    cases = [
        (lambda d: d["cameras"][1]["X"]["matrix"][0].__setitem__(3, float("nan")), r"cameras\[1\]|X.matrix"),
        (lambda d: d["cameras"][0].__setitem__("name", "a\"/><x y=\"1"), "ROS frame name"),
        (lambda d: d["cameras"][0]["X"].__setitem__("child_frame", "b"), "child_frame"),
        (lambda d: d["covariance"].__setitem__("matrix", d["covariance"]["matrix"][:-1]), "covariance"),
        (lambda d: d["observations"]["rows"][0].__setitem__(1, 7), "camera index"),
        (lambda d: d["observations"]["rows"][2].__setitem__(0, 1.5), "station index"),
        (lambda d: d["samples"]["base_T_gripper"].pop(), "samples"),
        (lambda d: d.__setitem__("setup", "eye_on_hand"), "setup"),
        (lambda d: d["cameras"][0]["X"]["uncertainty"].__setitem__("bound_rotation_deg", float("inf")), "bound"),
    ]
    for edit, pattern in cases:
        d = copy.deepcopy(data)
        edit(d)
        with pytest.raises(InputFileError, match=pattern):
            check_rig_result(d, "r.yaml")
    p = tmp_path / "r.yaml"
    p.write_text(yaml.safe_dump({"handeye_rig_result": 1, "setup": "eye_in_hand", "n_stations": 3, "cameras": []}))
    with pytest.raises(InputFileError, match="cameras"):
        read_rig_result(p)


def test_rig_exports_quote_every_name():
    """Names that pass as ROS names still reach each language quoted (and XML-escaped)."""
    rng = seeded(13)
    rs = simulate.rig_stations(rng, 8, cameras=("cam/left_1", "cam/right_2"), **RIG_PNP)
    data = check_rig_result(rig_result_dict(calibrate_rig(rs.base_T_gripper, rs.cam_T_target,
                                                          parent_frame="robot/tool0")))
    ast.parse(rig_export_text(data, "launch"))
    root = ET.fromstring(rig_export_text(data, "urdf"))
    assert {j.find("child").get("link") for j in root.iter("joint")} == {"cam/left_1", "cam/right_2"}
    assert "--frame-id robot/tool0" in rig_export_text(data, "ros2-static")
    with pytest.raises(Exception, match="rig result exports"):
        rig_export_text(data, "xacro")


def test_bundled_rig_example_runs_as_documented(tmp_path, capsys):
    """docs/rigs.md's first command on examples/rig (right missed three stations)."""
    from pathlib import Path

    ex = Path(__file__).resolve().parents[1] / "examples" / "rig"
    code, out, err = run(capsys, "calibrate", "--robot", ex / "robot.csv", "--sensor", f"left={ex / 'left.csv'}",
                         "--sensor", f"right={ex / 'right.csv'}", "--setup", "eye-in-hand", "--parent-frame", "tool0",
                         "-o", tmp_path / "rig.yaml")
    assert code == 0, err
    truth = yaml.safe_load((ex / "truth.yaml").read_text())
    data = read_rig_result(tmp_path / "rig.yaml")
    assert [c["n_stations_seen"] for c in data["cameras"]] == [12, 9]
    rel = data["relative"][0]
    assert rel["name"] == "left_T_right"
    e = se3.pose_error(np.array(rel["matrix"]), np.array(truth["left_T_right"]))
    assert e[0] <= rel["uncertainty"]["bound_rotation_deg"] * 2 and e[1] <= rel["uncertainty"]["bound_translation_mm"] * 2
    for c in data["cameras"]:
        e = se3.pose_error(np.array(c["X"]["matrix"]), np.array(truth[f"gripper_T_{c['name']}"]))
        assert e[0] < 0.5 and e[1] < 5.0


def test_implausible_rig_exits_3_and_withholds_exports(tmp_path, capsys, monkeypatch):
    """One camera's file in millimetres read as metres: the rig is implausible (named camera),
    exit status 3, the result file written for diagnosis, the exports only with --force."""
    rng = seeded(17)
    write_rig(tmp_path, rng, miss=0.0)
    monkeypatch.chdir(tmp_path)
    lines = (tmp_path / "right.csv").read_text().splitlines()
    mm = [lines[0]] + [",".join([r.split(",")[0]] + [f"{1000 * float(v):.9g}" for v in r.split(",")[1:4]]
                                + r.split(",")[4:]) for r in lines[1:]]
    (tmp_path / "right_mm.csv").write_text("\n".join(mm) + "\n")
    argv = ["calibrate", "--robot", "robot.csv", "--sensor", "left=left.csv", "--sensor", "right=right_mm.csv",
            "--setup", "eye-in-hand", "-o", "rig.yaml", "--export", "rig.urdf", "-q"]
    code, _, err = run(capsys, *argv)
    assert code == 3 and "camera 'right'" in err and "NOT written" in err
    assert (tmp_path / "rig.yaml").exists() and not (tmp_path / "rig.urdf").exists()
    checks = {(b["camera"], b["check"]) for b in read_rig_result("rig.yaml")["diagnostics"]["implausible"]}
    assert ("right", "units") in checks
    code, _, err = run(capsys, "export", "rig.yaml", "-o", "x.urdf")
    assert code == 3 and not (tmp_path / "x.urdf").exists()
    code, _, err = run(capsys, *argv, "--force")
    assert code == 3 and (tmp_path / "rig.urdf").exists()
