"""Hostile and unusual inputs to the readers (issue 24): a compression bomb in a result's
sidecar, pose files of controllers (delimiters, decimal commas, two rotation layouts), ViSP
series paired by station number and ViSP units, and how a file was read echoed in the result."""

from __future__ import annotations

import io
import zipfile

import numpy as np
import pytest

from conftest import seeded
from handeye import calibrate, se3, simulate
from handeye.cli import main
from handeye.errors import InputFileError
from handeye.io import read_result, write_result
from handeye.io import results


def _stations(n=12, seed=31):
    rng = seeded(seed)
    return simulate.add_noise(rng, simulate.stations(rng, n), robot_rot=1e-4, sensor_rot=1e-3, sensor_trans=1e-3)


# ---- the result's per-station sidecar ---------------------------------------------------------

@pytest.fixture
def sidecar_result(tmp_path, monkeypatch):
    monkeypatch.setattr(results, "STATIONS_INLINE_MAX", 6)
    st = _stations()
    out = tmp_path / "out.yaml"
    write_result(calibrate(st.base_T_gripper, st.cam_T_target, refine=False), out)
    return out, tmp_path / "out.yaml.stations.npz"


def _rewrite(side, members: dict, compression=zipfile.ZIP_STORED):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=compression) as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    side.write_bytes(buf.getvalue())


def _npy(a) -> bytes:
    buf = io.BytesIO()
    np.save(buf, a)
    return buf.getvalue()


def _members(side) -> dict:
    with zipfile.ZipFile(side) as zf:
        return {i.filename: zf.read(i) for i in zf.infolist()}


def test_sidecar_reads_back_and_compressed_sidecars_are_accepted(sidecar_result):
    out, side = sidecar_result
    before = read_result(out)
    _rewrite(side, _members(side), zipfile.ZIP_DEFLATED)
    after = read_result(out)
    assert after["residuals"]["rotation_deg"]["per_station"] == before["residuals"]["rotation_deg"]["per_station"]
    assert len(after["samples"]["base_T_gripper"]) == 12


def test_sidecar_compression_bomb_is_refused_before_it_expands(sidecar_result, monkeypatch):
    out, side = sidecar_result
    members = _members(side)
    # a residual array of 200 MB of zeros: 200 kB deflated
    big = np.zeros(25_000_000)
    members["residual_rot_deg.npy"] = _npy(big)
    _rewrite(side, members, zipfile.ZIP_DEFLATED)
    assert side.stat().st_size < 1_000_000
    import tracemalloc

    tracemalloc.start()
    try:
        with pytest.raises(InputFileError, match=r"stations\.npz: .*compression bomb"):
            read_result(out)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 20e6          # refused from the zip directory, nothing decompressed


def test_sidecar_array_of_another_length_is_refused_naming_the_member(sidecar_result):
    out, side = sidecar_result
    members = _members(side)
    members["residual_trans_mm.npy"] = _npy(np.zeros(13))
    _rewrite(side, members)
    with pytest.raises(InputFileError, match=r"residual_trans_mm\.npy.*shape \(13,\).*12 stations need shape \(12,\)"):
        read_result(out)
    members["residual_trans_mm.npy"] = _npy(np.zeros(12, dtype=np.int64))
    _rewrite(side, members)
    with pytest.raises(InputFileError, match=r"residual_trans_mm\.npy.*dtype int64"):
        read_result(out)


def test_sidecar_station_count_must_match_the_result(sidecar_result):
    out, _ = sidecar_result
    text = out.read_text()
    assert "  n_stations: 12\n" in text
    out.write_text(text.replace("  n_stations: 12\n", "  n_stations: 1000000000\n", 1))
    with pytest.raises(InputFileError, match=r"stations_file\.n_stations: 1000000000 is not the result's n_stations 12"):
        read_result(out)


def test_cli_refuses_a_bomb_with_exit_1_and_one_line(sidecar_result, capsys):
    out, side = sidecar_result
    members = _members(side)
    members["base_T_gripper.npy"] = _npy(np.zeros((4_000_000, 7)))
    _rewrite(side, members, zipfile.ZIP_DEFLATED)
    report = out.parent / "report.html"
    assert main(["report", str(out), "-o", str(report)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "compression bomb" in err[0] and "stations.npz" in err[0]
    assert not report.exists()


# ---- controller files: delimiters, decimal commas --------------------------------------------

def _kuka_export(path, G, *, delim=";", decimal=","):
    """A KUKA KR C4 style export: comment lines, a station number, X..C in mm and degrees, the
    status and turn integers S and T, ';'-separated with decimal commas."""
    from scipy.spatial.transform import Rotation

    abc = Rotation.from_matrix(G[:, :3, :3]).as_euler("ZYX", degrees=True)
    rows = ["# KRC4 export, TOOL_DATA[1], BASE_DATA[0]", "# recorded 24.12.2026 21:14",
            delim.join(["Nr", "X", "Y", "Z", "A", "B", "C", "S", "T"])]
    for k, (t, e) in enumerate(zip(G[:, :3, 3] * 1000.0, abc)):
        vals = [f"{v:.6f}".replace(".", decimal) for v in (*t, *e)]
        rows.append(delim.join([str(k + 1), *vals, "2", "10"]))
    path.write_text("\r\n".join(rows) + "\r\n")


def _quat_csv(path, T, delim=",", decimal="."):
    a = np.column_stack([T[:, :3, 3], se3.quat_from_matrix(T[:, :3, :3])])
    lines = [delim.join(["x", "y", "z", "qx", "qy", "qz", "qw"])]
    lines += [delim.join(f"{v:.12f}".replace(".", decimal) for v in r) for r in a]
    path.write_text("\n".join(lines) + "\n")


def test_semicolon_controller_export_with_decimal_commas_is_read(tmp_path):
    from handeye.io import read_poses

    st = _stations()
    _kuka_export(tmp_path / "robot.csv", st.base_T_gripper)
    pf = read_poses(tmp_path / "robot.csv")
    r, t = se3.pose_error(pf.poses, st.base_T_gripper)
    assert r.max() < 1e-5 and t.max() < 1e-5        # 6 decimals of mm and degrees
    assert pf.format == "kuka" and pf.units == "mm"
    assert pf.how["delimiter"] == "semicolon" and pf.how["decimal"] == "comma"
    assert list(pf.lines[:2]) == [4, 5]


@pytest.mark.parametrize("delim, decimal, name", [("\t", ",", "tab"), ("\t", ".", "tab"), (" ", ",", "whitespace"),
                                                  ("  ", ".", "whitespace"), (";", ".", "semicolon"),
                                                  (", ", ".", "comma")])
def test_delimiters_and_decimal_marks(tmp_path, delim, decimal, name):
    from handeye.io import read_poses

    st = _stations(6)
    p = tmp_path / "sensor.csv"
    _quat_csv(p, st.cam_T_target, delim, decimal)
    pf = read_poses(p)
    assert np.abs(pf.poses - st.cam_T_target).max() < 1e-9
    assert pf.how["delimiter"] == name and pf.how["decimal"] == ("comma" if decimal == "," else "point")


def test_headerless_matrix_rows_with_semicolons_and_decimal_commas(tmp_path):
    from handeye.io import read_poses

    st = _stations(5)
    rows = [";".join(f"{v:.15f}".replace(".", ",") for v in T.ravel()) for T in st.base_T_gripper]
    (tmp_path / "m.csv").write_text("\n".join(rows) + "\n")
    assert np.abs(read_poses(tmp_path / "m.csv").poses - st.base_T_gripper).max() < 1e-12


def test_bad_values_in_a_semicolon_file_are_named_as_written(tmp_path):
    from handeye.io import read_poses

    st = _stations(6)
    p = tmp_path / "robot.csv"
    _kuka_export(p, st.base_T_gripper)
    lines = p.read_bytes().decode().split("\r\n")
    fields = lines[5].split(";")
    fields[2] = "12,5x"
    lines[5] = ";".join(fields)
    p.write_bytes("\r\n".join(lines).encode())
    with pytest.raises(InputFileError, match=r"robot\.csv:6: column 'y': '12,5x' is not a number"):
        read_poses(p)
    fields[2] = "1.212,5"
    lines[5] = ";".join(fields)
    p.write_bytes("\r\n".join(lines).encode())
    with pytest.raises(InputFileError, match=r"robot\.csv:6: column 'y': '1.212,5' has both a decimal comma and a point"):
        read_poses(p)
    lines[5] = ";".join(fields[:-1])
    p.write_bytes("\r\n".join(lines).encode())
    with pytest.raises(InputFileError, match=r"robot\.csv:6: expected 9 columns \(semicolon-separated"):
        read_poses(p)


def test_decimal_commas_in_a_comma_separated_file_are_not_guessed(tmp_path):
    from handeye.io import read_poses

    p = tmp_path / "r.csv"
    p.write_text("x,y,z,qx,qy,qz,qw\n0,1,0,2,0,3,0,0,0,1\n")
    with pytest.raises(InputFileError, match=r"r\.csv:2: expected 7 columns, found 10"):
        read_poses(p)


def test_calibrate_from_a_semicolon_export_matches_the_comma_file(tmp_path, capsys):
    st = _stations(12)
    _kuka_export(tmp_path / "kuka.csv", st.base_T_gripper)
    _quat_csv(tmp_path / "robot.csv", st.base_T_gripper)
    _quat_csv(tmp_path / "sensor.csv", st.cam_T_target, "\t", ",")
    out = {}
    for robot in ("kuka.csv", "robot.csv"):
        o = tmp_path / f"{robot}.yaml"
        assert main(["calibrate", "--robot", str(tmp_path / robot), "--sensor", str(tmp_path / "sensor.csv"),
                     "--setup", "eye-in-hand", "--no-refine", "-o", str(o)]) == 0
        out[robot] = (read_result(o), capsys.readouterr().out)
    X1, X2 = (np.array(out[k][0]["X"]["matrix"]) for k in ("kuka.csv", "robot.csv"))
    r, t = se3.pose_error(X1, X2)
    assert r < 1e-4 and t < 1e-3
    summary = out["kuka.csv"][1]
    assert (f"robot file {tmp_path / 'kuka.csv'}: layout kuka (x,y,z,a,b,c); Euler ZYX (intrinsic, moving axes), "
            "degrees: R = Rz(a) Ry(b) Rx(c); translations in mm (layout); semicolon-separated, decimal comma") in summary
    assert "sensor file" in summary and "tab-separated, decimal comma" in summary


# ---- a header with two rotation layouts ------------------------------------------------------

@pytest.mark.parametrize("header, named", [
    ("x,y,z,qx,qy,qz,qw,roll_deg,pitch_deg,yaw_deg", r"xyzw \(qx,qy,qz,qw\) and rpy_deg \(roll_deg,pitch_deg,yaw_deg\)"),
    ("x,y,z,qx,qy,qz,qw,roll,pitch,yaw", r"xyzw \(qx,qy,qz,qw\) and roll, pitch, yaw \(roll,pitch,yaw\)"),
    ("X;Y;Z;A;B;C;Rx;Ry;Rz", r"ur \(rx,ry,rz\) and kuka \(a,b,c\)"),
    ("x,y,z,q1,q2,q3,q4,qx,qy,qz,qw", r"xyzw \(qx,qy,qz,qw\) and abb \(q1,q2,q3,q4\)"),
])
def test_a_header_with_two_rotation_layouts_is_refused(tmp_path, header, named):
    from handeye.io import read_poses

    n = len(header.replace(";", ",").split(","))
    sep = ";" if ";" in header else ","
    p = tmp_path / "r.csv"
    p.write_text(header + "\n" + sep.join(["0"] * (n - 1) + ["1"]) + "\n")
    with pytest.raises(InputFileError, match=rf"r\.csv:1: header names 2 rotation layouts: {named}; keep the columns of one"):
        read_poses(p)


def test_pose_keys_with_two_rotation_layouts_are_refused(tmp_path):
    from handeye.io import read_poses

    p = tmp_path / "r.json"
    p.write_text('{"poses": [{"x": 0, "y": 0, "z": 0, "qx": 0, "qy": 0, "qz": 0, "qw": 1, "rx": 0, "ry": 0, "rz": 0}]}')
    with pytest.raises(InputFileError, match=r"header names 2 rotation layouts: xyzw \(qx,qy,qz,qw\) and ur \(rx,ry,rz\)"):
        read_poses(p)


def test_cli_refuses_two_rotation_layouts_with_one_line_and_no_output(tmp_path, capsys):
    st = _stations(8)
    a = np.column_stack([st.base_T_gripper[:, :3, 3], se3.quat_from_matrix(st.base_T_gripper[:, :3, :3]),
                         np.zeros((8, 3))])
    np.savetxt(tmp_path / "robot.csv", a, delimiter=",", header="x,y,z,qx,qy,qz,qw,rx,ry,rz", comments="")
    _quat_csv(tmp_path / "sensor.csv", st.cam_T_target)
    out = tmp_path / "out.yaml"
    assert main(["calibrate", "--robot", str(tmp_path / "robot.csv"), "--sensor", str(tmp_path / "sensor.csv"),
                 "--setup", "eye-in-hand", "-o", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "robot.csv:1: header names 2 rotation layouts" in err[0]
    assert not out.exists()


# ---- how a file was read, in the result's inputs ----------------------------------------------

def test_result_inputs_say_how_each_file_was_read_and_read_back(tmp_path):
    st = _stations(10)
    (tmp_path / "robot.csv").write_text("# euler: ZYX deg\n" + "x,y,z,e1,e2,e3\n" + "\n".join(
        ",".join(repr(float(v)) for v in (*T[:3, 3] * 1000, *np.degrees(
            __import__("scipy.spatial.transform", fromlist=["Rotation"]).Rotation.from_matrix(T[:3, :3]).as_euler(
                "ZYX")))) for T in st.base_T_gripper) + "\n")
    _quat_csv(tmp_path / "sensor.csv", st.cam_T_target)
    out = tmp_path / "out.json"
    assert main(["calibrate", "--robot", str(tmp_path / "robot.csv"), "--sensor", str(tmp_path / "sensor.csv"),
                 "--setup", "eye-in-hand", "--no-refine", "--robot-units", "mm", "-o", str(out), "-q"]) == 0
    inputs = read_result(out)["inputs"]
    assert inputs["robot_layout"] == "euler (x,y,z,e1,e2,e3)"
    assert inputs["robot_rotation"] == "Euler ZYX (intrinsic, moving axes), degrees: R = Rz(e1) Ry(e2) Rx(e3)"
    assert (inputs["robot_units"], inputs["robot_units_from"]) == ("mm", "given")
    assert (inputs["sensor_units"], inputs["sensor_units_from"]) == ("m", "default")
    assert inputs["sensor_rotation"] == "quaternion qx, qy, qz, qw (scalar last)"
    assert inputs["robot"] == str(tmp_path / "robot.csv")
    # a tampered unit is refused by the result reader
    import json

    data = json.loads(out.read_text())
    data["inputs"]["robot_units"] = "km"
    out.write_text(json.dumps(data))
    with pytest.raises(InputFileError, match=r"inputs\.robot_units: 'km'; expected 'm' or 'mm'"):
        read_result(out)


def test_extrinsic_euler_conventions_are_written_with_their_product():
    from handeye.io.poses import POSE_FORMATS, rotation_text

    fmt = {f.name: f for f in POSE_FORMATS}
    assert rotation_text(fmt["fanuc"]) == "Euler xyz (extrinsic, fixed axes), degrees: R = Rz(r) Ry(p) Rx(w)"
    assert rotation_text(fmt["abb"]) == "quaternion q1, q2, q3, q4 (scalar first)"


# ---- ViSP: units, series paired by station number ---------------------------------------------

def _visp(path, T, units=None):
    r = np.concatenate([T[:3, 3] * (1000.0 if units == "mm" else 1.0), se3.log_so3(T[:3, :3])])
    path.write_text((f"units: {units}\n" if units else "") + "rows: 6\ncols: 1\ndata:\n" +
                    "".join(f"  - [{float(v)!r}]\n" for v in r))


def test_read_visp_honours_the_files_units(tmp_path):
    from handeye.io import read_visp

    T = _stations(3).base_T_gripper[1]
    _visp(tmp_path / "mm.yaml", T, "mm")
    v = read_visp(tmp_path / "mm.yaml")
    assert np.abs(v.poses[0] - T).max() < 1e-12 and v.how["units"] == "mm"
    with pytest.raises(InputFileError, match=r"mm\.yaml: the file says units 'mm' but 'm' was requested"):
        read_visp(tmp_path / "mm.yaml", units="m")
    (tmp_path / "km.yaml").write_text((tmp_path / "mm.yaml").read_text().replace("units: mm", "units: km"))
    with pytest.raises(InputFileError, match=r"km\.yaml: units: 'km' not understood; use 'm' or 'mm'"):
        read_visp(tmp_path / "km.yaml")


def _series(d, kind, T, numbers, units=None):
    d.mkdir(exist_ok=True)
    for n, pose in zip(numbers, T):
        _visp(d / f"pose_{kind}_{n}.yaml", pose, units)


def test_visp_series_are_paired_by_station_number(tmp_path):
    from handeye.io import load_stations

    st = _stations(9)
    numbers = [1, 2, 3, 5, 8, 9, 10, 11, 40]
    _series(tmp_path / "r", "rPe", st.base_T_gripper, numbers, "mm")
    # the sensor files written in another order, and zero-padded: pairing is by number
    perm = seeded(5).permutation(9)
    _series(tmp_path / "c", "cPo", st.cam_T_target[perm], [f"{numbers[k]:03d}" for k in perm])
    loaded = load_stations(tmp_path / "r", tmp_path / "c")
    assert np.abs(loaded.base_T_gripper - st.base_T_gripper).max() < 1e-12
    assert np.abs(loaded.cam_T_target - st.cam_T_target).max() < 1e-12
    assert loaded.inputs["robot_units"] == "mm" and "station number" in loaded.inputs["sensor_pairing"]


def test_visp_series_with_unmatched_numbers_are_refused_naming_the_file(tmp_path, capsys):
    from handeye.io import load_stations

    st = _stations(8)
    _series(tmp_path / "r", "rPe", st.base_T_gripper, range(1, 9))
    _series(tmp_path / "c", "cPo", st.cam_T_target, range(2, 10))    # the same count, shifted by one
    with pytest.raises(InputFileError, match=r"pose_rPe_1\.yaml: station 1 has no file in .*c \(its station numbers: "
                                             r"2, 3, 4, 5, 6, 7, 8, 9\)"):
        load_stations(tmp_path / "r", tmp_path / "c")
    out = tmp_path / "out.yaml"
    assert main(["calibrate", "--robot", str(tmp_path / "r"), "--sensor", str(tmp_path / "c"), "--setup",
                 "eye-in-hand", "-o", str(out)]) == 1
    assert "pose_rPe_1.yaml: station 1 has no file" in capsys.readouterr().err and not out.exists()
    (tmp_path / "r" / "pose_rPe_1.yaml").rename(tmp_path / "r" / "pose_rPe_9.yaml")
    load_stations(tmp_path / "r", tmp_path / "c")       # now they match
    _visp(tmp_path / "c" / "pose_cPo_x.yaml", st.cam_T_target[0])
    with pytest.raises(InputFileError, match=r"kinds|no station number"):
        load_stations(tmp_path / "r", tmp_path / "c")


def test_visp_series_with_a_repeated_number_is_refused(tmp_path):
    from handeye.io import load_stations

    st = _stations(6)
    _series(tmp_path / "r", "rPe", st.base_T_gripper, range(6))
    _series(tmp_path / "c", "cPo", st.cam_T_target, [0, 1, 2, 3, 4, "04"])
    with pytest.raises(InputFileError, match=r"files pose_cPo_0?4\.yaml, pose_cPo_0?4\.yaml carry the same station number"):
        load_stations(tmp_path / "r", tmp_path / "c")


# ---- structured pose files: the one-pass table and the exact checks agree ------------------------

def test_json_poses_in_one_pass_and_a_bad_value_still_named(tmp_path):
    import json

    from handeye.io import read_poses

    st = _stations(8)
    keys = ("X", "y", "z", "qx", "qy", "qz", "qw", "stamp")
    a = np.column_stack([st.base_T_gripper[:, :3, 3], se3.quat_from_matrix(st.base_T_gripper[:, :3, :3]),
                         np.arange(8.0)])
    poses = [dict(zip(keys, map(float, r))) for r in a]
    p = tmp_path / "r.json"
    p.write_text(json.dumps({"poses": poses}))
    pf = read_poses(p)
    assert np.abs(pf.poses - st.base_T_gripper).max() < 1e-12 and pf.stamps.tolist() == list(range(8))
    # the same numbers in YAML, one written as YAML 1.1 reads as a string (1e-05): the exact path
    y = tmp_path / "r.yaml"
    poses[2]["z"] = 1e-05
    y.write_text("poses:\n" + "".join("  - {" + ", ".join(f"{k}: {v!r}" for k, v in q.items()) + "}\n" for q in poses))
    assert np.abs(read_poses(y).poses[2, 2, 3] - 1e-05) < 1e-18
    qx = poses[5]["qx"]
    for bad, msg in ((repr(qx), None), (True, r"pose 5, key 'qx': True is not a number"),
                     (float("nan"), r"pose 5, key 'qx': nan is not a finite number")):
        poses[5]["qx"] = bad
        p.write_text(json.dumps({"poses": poses}))
        if msg is None:                 # a number written as a string is read, as it always was
            assert read_poses(p).poses[5, 0, 0] == pytest.approx(st.base_T_gripper[5, 0, 0], abs=1e-12)
            continue
        with pytest.raises(InputFileError, match=msg):
            read_poses(p)


# ---- bounded memory on large inputs --------------------------------------------------------------

def test_a_large_csv_is_read_without_copies_of_its_text(tmp_path):
    """The reader holds the file's bytes once and the poses twice (the parsed stack and its checked
    copy): no str copy of the text, no UCS-4 buffer for the parser (the old peak was 5.7 x the file)."""
    import os
    import tracemalloc

    from handeye.io import read_poses

    st = _stations(40_000)
    p = tmp_path / "robot.csv"
    _quat_csv(p, st.base_T_gripper)
    read_poses(p)                   # imports and caches outside the measurement
    tracemalloc.start()
    try:
        pf = read_poses(p)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert np.abs(pf.poses - st.base_T_gripper).max() < 1e-11
    assert peak < os.path.getsize(p) + 2.2 * pf.poses.nbytes + 2e6, peak


def test_released_motion_stacks_are_the_copied_ones_and_formed_again(monkeypatch):
    from handeye import motions, solve

    st = _stations(3000)
    m = motions.build(st.base_T_gripper, st.cam_T_target, setup="eye_in_hand", pairing="strided")
    A0, B0 = m.A.copy(), m.B.copy()
    copy = m.scaled(0.25)
    moved = m.scaled(0.25, release=True)
    assert np.array_equal(copy.A, moved.A) and np.array_equal(copy.B, moved.B)
    assert "A" not in m._formed                      # handed over, not copied
    assert np.array_equal(m.A, A0) and np.array_equal(m.B, B0)     # formed again, the same values
    # calibrate gives the same result whether the stacks are handed over or copied
    out = []
    for limit in (0, 10**12):
        monkeypatch.setattr(solve, "RELEASE_MOTIONS", limit)
        r = calibrate(st.base_T_gripper[:400], st.cam_T_target[:400], refine=False)
        out.append((r.X, r.Z, r.residual_rot_deg))
    assert all(np.array_equal(a, b) for a, b in zip(*out))


def test_an_unknown_header_says_how_its_fields_were_separated(tmp_path):
    from handeye.io import read_poses

    p = tmp_path / "r.csv"
    p.write_text("X Y Z A B\n1 2 3 4 5\n")
    with pytest.raises(InputFileError, match=r"r\.csv:1: header X Y Z A B \(read as whitespace-separated fields\) "
                                             "names no known pose layout"):
        read_poses(p)


def test_streams_and_station_lists_say_how_they_were_read(tmp_path):
    from handeye.io import read_stations, read_trajectory, write_tum
    from handeye.io.stations import read_as, read_as_text
    from handeye.io.trajectories import Trajectory

    st = _stations(6)
    write_tum(tmp_path / "r.tum", Trajectory(np.arange(6.0), st.base_T_gripper, "r"))
    traj = read_trajectory(tmp_path / "r.tum", units="m")
    assert traj.how == {"layout": "tum (t,x,y,z,qx,qy,qz,qw)", "rotation": "quaternion qx, qy, qz, qw (scalar last)",
                        "units": "m", "units_from": "given"}
    T, how = read_stations(tmp_path / "r.tum", return_how=True)
    assert np.abs(T - st.base_T_gripper).max() < 1e-12 and how["units_from"] == "default"
    line = read_as_text({"robot": "r.tum", **read_as("robot", how)}, "robot")
    assert line == ("robot file r.tum: layout tum (t,x,y,z,qx,qy,qz,qw); quaternion qx, qy, qz, qw (scalar last); "
                    "translations in m (default)")
