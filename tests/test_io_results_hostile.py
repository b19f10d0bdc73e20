"""Issue 11, class 3 (result-file side and main()): one schema where result files are read;
no traceback from any command; Ctrl-C, a closed pipe and internal errors handled by main()."""

from __future__ import annotations

import copy
import json
import math
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import seeded

import handeye
from handeye import calibrate, simulate
from handeye.cli import main
from handeye.errors import HandEyeError, InputFileError, OptionError
from handeye.io import check_result, load_calibration, read_result, write_result

SRC = str(Path(__file__).resolve().parents[1] / "src")


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    rng = seeded(41)
    st = simulate.add_noise(rng, simulate.stations(rng, 9), robot_rot=1e-4, sensor_rot=1e-3, sensor_trans=1e-3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cal = calibrate(st.base_T_gripper, st.cam_T_target)
    path = tmp_path_factory.mktemp("good") / "r.yaml"
    write_result(cal, path)
    return yaml.safe_load(path.read_text())


def _set(d, dotted, value):
    keys = dotted.split(".")
    for k in keys[:-1]:
        d = d[int(k)] if isinstance(d, list) else d[k]
    last = keys[-1]
    if value is DELETE:
        del d[last]
    elif isinstance(d, list):
        d[int(last)] = value
    else:
        d[last] = value


DELETE = object()
NAN = float("nan")

#: (field to change, new value, the field the error must name)
BAD = [
    ("residuals", DELETE, "residuals"),
    ("residuals", [1, 2], "residuals"),
    ("residuals.rotation_deg.per_station", [1, 2], "residuals.rotation_deg.per_station"),
    ("residuals.translation_mm.per_station.0", "x", "residuals.translation_mm.per_station[0]"),
    ("residuals.rotation_deg.rms", NAN, "residuals.rotation_deg.rms"),
    ("setup", 7, "setup"),
    ("setup", "eye_on_foot", "setup"),
    ("warnings", [1, 2], "warnings[0]"),
    ("warnings", "careful", "warnings"),
    ("samples", [1, 2], "samples"),
    ("samples.base_T_gripper", [1, 2], "samples.base_T_gripper"),
    ("samples.cam_T_target.0", [0, 0, 0, 0, 0, 0, 2], "samples.cam_T_target[0]"),
    ("samples.cam_T_target.1.2", NAN, "samples.cam_T_target[1][2]"),
    ("samples.base_T_gripper.0.0", "1", "samples.base_T_gripper[0][0]"),
    ("diagnostics", 5, "diagnostics"),
    ("diagnostics.axis_spread_deg", "wide", "diagnostics.axis_spread_deg"),
    ("diagnostics.n_motions", DELETE, "diagnostics.n_motions"),
    ("method", "evil", "method"),
    ("method", 3, "method"),
    ("pairing", "evil", "pairing"),
    ("n_stations", "9", "n_stations"),
    ("n_stations", -1, "n_stations"),
    ("n_stations", 10**400, "n_stations"),
    ("X", DELETE, "X"),
    ("X.matrix", [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "X.matrix"),
    ("X.matrix.0.3", NAN, "X.matrix[0][3]"),
    ("X.matrix.1.3", float("inf"), "X.matrix[1][3]"),
    ("Z.matrix.0.0", 2.0, "Z.matrix"),
    ("X.parent_frame", 5, "X.parent_frame"),
    ("frame_names", 5, "frame_names"),
    ("frame_names", {"cam": "camera optical"}, "frame_names.cam"),
    ("uncertainty", 5, "uncertainty"),
    ("uncertainty.X.std_rotation_deg", [1, 2], "uncertainty.X.std_rotation_deg"),
    ("uncertainty.X.bound_translation_mm", NAN, "uncertainty.X.bound_translation_mm"),
    ("timesync", [1], "timesync"),
    ("inputs", {"robot": 5}, "inputs.robot"),
    ("outliers", {"stations": [{"station": "a"}]}, "outliers.stations[0].station"),
    ("handeye_result", "yes", "handeye_result"),
]


def _write(tmp_path, data, suffix):
    path = tmp_path / f"bad{suffix}"
    if suffix == ".json":
        path.write_text(json.dumps(data))          # allow_nan: JSON files may hold NaN
    else:
        path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("field,value,named", BAD, ids=[f"{b[0]}={b[1]!r}"[:60] for b in BAD])
@pytest.mark.parametrize("suffix", [".yaml", ".json"])
def test_bad_field_is_one_clear_error(tmp_path, good, field, value, named, suffix):
    data = copy.deepcopy(good)
    _set(data, field, value)
    path = _write(tmp_path, data, suffix)
    with pytest.raises(InputFileError) as e:
        read_result(path)
    msg = str(e.value)
    assert msg.startswith(str(path)) and named in msg, msg
    with pytest.raises(InputFileError):
        load_calibration(path)


@pytest.mark.parametrize("field,value,named", BAD[::3] + [BAD[17], BAD[25]], ids=lambda v: str(v)[:30])
@pytest.mark.parametrize("command", ["report", "resolve", "export", "sensitivity"])
def test_every_command_refuses_it_in_one_line(tmp_path, good, capsys, field, value, named, command):
    data = copy.deepcopy(good)
    _set(data, field, value)
    path = _write(tmp_path, data, ".yaml")
    out = tmp_path / "out"
    argv = {"report": ["report", str(path), "-o", f"{out}.html"],
            "resolve": ["resolve", str(path), "-o", f"{out}.yaml", "--export", f"{out}.sh"],
            "export": ["export", str(path), "-o", f"{out}.urdf"],
            "sensitivity": ["sensitivity", "--robot", str(tmp_path / "none.csv"), "--calibration", str(path),
                            "--setup", "eye-in-hand", "--trials", "10"]}[command]
    if command == "sensitivity":
        rows = np.array(good["samples"]["base_T_gripper"])
        np.savetxt(tmp_path / "none.csv", rows, delimiter=",", header="x,y,z,qx,qy,qz,qw", comments="")
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert err.startswith("handeye: error: ") and err.count("\n") == 1 and "Traceback" not in err
    assert str(path) in err and named in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["bad.yaml"] + (["none.csv"] if command == "sensitivity" else []))


def test_good_file_round_trips_and_is_normalized(tmp_path, good):
    data = copy.deepcopy(good)
    data["X"]["translation_m"] = [9.0, 9.0, 9.0]    # a derived field that disagrees with the matrix
    path = _write(tmp_path, data, ".yaml")
    back = read_result(path)
    assert np.allclose(back["X"]["translation_m"], np.array(good["X"]["matrix"])[:3, 3])
    cal = load_calibration(path)
    assert cal.base_T_gripper.shape == (good["n_stations"], 4, 4)
    assert check_result(good)["method"] == good["method"]


def test_image_result_method_reloads():
    d = {"method": "zhuang_roth + reprojection refinement"}
    from handeye.io.results import _method

    assert _method(d["method"]) == d["method"]


# ---- main() ---------------------------------------------------------------------------------------

def test_unknown_method_is_an_option_error():
    rng = seeded(42)
    st = simulate.stations(rng, 6)
    with pytest.raises(OptionError, match="unknown .* method 'evil'"):
        calibrate(st.base_T_gripper, st.cam_T_target, method="evil")
    with pytest.raises(OptionError):
        handeye.solve_axxb(np.eye(4)[None].repeat(3, 0), np.eye(4)[None].repeat(3, 0), method="evil")
    with pytest.raises(OptionError, match="'foo'"):
        calibrate(st.base_T_gripper, st.cam_T_target, noise={"foo": 1})
    assert issubclass(OptionError, HandEyeError) and issubclass(OptionError, ValueError)


def _boom(exc):
    def run(args):
        raise exc
    return run


def test_main_handles_interrupt_pipe_and_bugs(monkeypatch, capsys):
    import handeye.cli.methods as cli   # the module of the methods command

    def patched(exc):
        return _boom(exc)

    monkeypatch.setattr(cli, "_run_methods", patched(KeyboardInterrupt()))
    assert main(["methods"]) == 130
    err = capsys.readouterr().err
    assert err == "handeye: interrupted\n"
    monkeypatch.setattr(cli, "_run_methods", patched(ZeroDivisionError("float division by zero")))
    assert main(["methods"]) == 70
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "internal error" in err and "ZeroDivisionError" in err and "--debug" in err
    assert "Traceback" not in err
    assert main(["--debug", "methods"]) == 70
    err = capsys.readouterr().err
    assert "Traceback (most recent call last)" in err and "ZeroDivisionError" in err
    assert main(["methods", "--debug"]) == 70             # --debug anywhere on the line
    assert "Traceback" in capsys.readouterr().err
    monkeypatch.setattr(cli, "_run_methods", patched(HandEyeError("bad data")))
    assert main(["methods"]) == 1
    assert capsys.readouterr().err == "handeye: error: bad data\n"


def test_wrong_command_line_exits_2(capsys):
    with pytest.raises(SystemExit) as e:
        main(["calibrate", "--no-such-option"])
    assert e.value.code == 2


def test_closed_pipe_is_silent(tmp_path):
    """``handeye methods | head -1``: exit 141, nothing on stderr (no BrokenPipeError trace)."""
    code = (f"import sys; sys.path.insert(0, {SRC!r}); from handeye.cli import main; "
            "import handeye.cli as c; sys.exit(main(['methods']))")
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.readline()
    p.stdout.close()                    # the reader goes away, like head
    err = p.stderr.read().decode()
    p.wait(timeout=60)
    assert err == "" and p.returncode in (0, 141)


def test_ctrl_c_in_a_real_process_exits_130(tmp_path):
    import signal
    import time

    code = (f"import sys; sys.path.insert(0, {SRC!r}); import handeye.cli.methods as c, time\n"
            "def slow(args):\n    print('ready', flush=True); time.sleep(60)\n"
            "c._run_methods = slow\nfrom handeye.cli import main\nsys.exit(main(['methods']))\n")
    # SIGINT as a terminal delivers it (a background job inherits it ignored: then Python never
    # raises KeyboardInterrupt, and the child would sleep through the signal)
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    assert p.stdout.readline().strip() == b"ready"
    time.sleep(0.1)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130 and err.decode() == "handeye: interrupted\n"


def test_nan_in_x_never_exported(tmp_path, good, capsys):
    data = copy.deepcopy(good)
    data["X"]["matrix"][0][3] = NAN
    path = tmp_path / "r.json"
    path.write_text(json.dumps(data))
    for fmt in ("x.urdf", "x.sh", "x.launch.py", "x.txt", "x.opencv.yml"):
        assert main(["export", str(path), "-o", str(tmp_path / fmt)]) == 1
        assert "X.matrix[0][3]" in capsys.readouterr().err
    assert [p.name for p in tmp_path.iterdir()] == ["r.json"]
    assert math.isnan(data["X"]["matrix"][0][3])
