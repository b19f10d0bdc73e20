"""Even flags (issue 24, section 3, item 10): ``-q`` on every command that prints, ``-o -`` for the
document on stdout, shell completion generated from the parser, and a mistyped option answered
with one error line and a hint, not the usage."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from handeye.cli import COMMANDS, build_parser, main
from handeye.cli.completion import commands

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "eye_in_hand"
RIG = ROOT / "examples" / "rig"
EIH = ["--robot", str(EXAMPLE / "robot.csv"), "--sensor", str(EXAMPLE / "sensor.csv"), "--setup", "eye-in-hand"]


def run(capsys, *argv):
    try:
        code = main([str(a) for a in argv])
    except SystemExit as e:
        code = e.code
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    path = tmp_path_factory.mktemp("result") / "r.yaml"
    assert main(["calibrate", *EIH, "-o", str(path), "-q"]) == 0
    return path


# ----------------------------------------------------------------------------------- -q


def test_every_command_that_prints_takes_quiet():
    """-q / --quiet on every command line (``methods`` and ``completion`` print only what they are for)."""
    missing = [name for name, p in commands(build_parser()).items()
               if name not in ("methods", "completion", "plan") and "--quiet" not in p._option_string_actions]
    assert missing == []
    assert all("-q" in p._option_string_actions for name, p in commands(build_parser()).items()
               if "--quiet" in p._option_string_actions)


def test_quiet_doctor_report_export_plan(result, capsys, tmp_path):
    code, out, err = run(capsys, "doctor", *EIH, "-q")
    assert code == 0 and out == "doctor: the data agree with the conventions as given\n" and err == ""
    code, full, _ = run(capsys, "doctor", *EIH)
    assert code == 0 and len(full.splitlines()) > 1
    code, out, err = run(capsys, "report", result, "-o", tmp_path / "r.html", "-q")
    assert code == 0 and out == "" and err == "" and (tmp_path / "r.html").stat().st_size > 1000
    code, out, err = run(capsys, "export", result, "-o", tmp_path / "x.urdf", "-q")
    assert code == 0 and out == "" and (tmp_path / "x.urdf").is_file()
    code, out, err = run(capsys, "plan", "evaluate", "--robot", EXAMPLE / "robot.csv", "--setup", "eye-in-hand",
                         "--calibration", result, "-q", "-o", tmp_path / "ev.yaml")
    assert code == 0 and out == "" and yaml.safe_load((tmp_path / "ev.yaml").read_text())["handeye_plan_evaluation"] == 1
    code, out, _ = run(capsys, "plan", "evaluate", "--robot", EXAMPLE / "robot.csv", "--setup", "eye-in-hand",
                       "--calibration", result)
    assert code == 0 and out.strip()


# ------------------------------------------------------------------------------ -o -


def test_calibrate_json_on_stdout_alone(capsys, tmp_path):
    code, out, err = run(capsys, "calibrate", *EIH, "-o", "-", "--report", tmp_path / "r.html")
    assert code == 0
    data = json.loads(out)                       # stdout is the JSON document and nothing else
    assert data["handeye_result"] and data["X"]["name"] == "gripper_T_cam"
    assert "gripper_T_cam" in err and "written: " + str(tmp_path / "r.html") in err    # the summary on stderr
    assert not Path("-").exists()
    code, out, err = run(capsys, "calibrate", *EIH, "-o", "-", "-q")
    assert code == 0 and json.loads(out)["X"] == data["X"] and err == ""


def test_dash_output_of_the_other_commands(result, capsys, tmp_path):
    code, out, _ = run(capsys, "compare", result, result, "-o", "-")
    assert code == 0 and json.loads(out)["handeye_compare"] == 1
    code, out, _ = run(capsys, "validate", result, *EIH[:4], "-o", "-")
    assert json.loads(out)["handeye_validation"] == 1
    code, out, _ = run(capsys, "export", result, "-o", "-")
    assert code == 0 and json.loads(out)["X"]["name"] == "gripper_T_cam"
    code, out, _ = run(capsys, "export", result, "-o", "-", "--format", "urdf")
    assert code == 0 and out.startswith("<?xml")
    code, out, _ = run(capsys, "report", result, "-o", "-")
    assert code == 0 and out.startswith("<!DOCTYPE html>")
    code, out, _ = run(capsys, "resolve", result, "--method", "tsai_lenz", "-o", "-")
    assert code == 0 and json.loads(out)["method"].startswith("tsai_lenz")
    code, out, _ = run(capsys, "plan", "evaluate", "--robot", EXAMPLE / "robot.csv", "--setup", "eye-in-hand",
                       "--calibration", result, "-o", "-")
    assert code == 0 and isinstance(json.loads(out), dict)
    code, out, err = run(capsys, "plan", "choose", "-k", 6, "--candidates", EXAMPLE / "robot.csv", "--setup",
                         "eye-in-hand", "--calibration", result, "-o", "-", "--refine", 0)
    assert code == 0 and len([ln for ln in out.splitlines() if not ln.startswith("#")]) == 7 and "chose 6 poses" in err
    code, out, err = run(capsys, "plan", "choose", "-k", 6, "--candidates", EXAMPLE / "robot.csv", "--setup",
                         "eye-in-hand", "--calibration", result, "-o", "-", "--report", "-")
    assert code == 2 and out == "" and "both ask for stdout" in err
    code, out, _ = run(capsys, "sensitivity", *EIH, "--trials", 20, "--no-influence", "--no-progress", "-o", "-")
    assert code == 0 and "trials" in json.dumps(json.loads(out))


def test_dash_output_of_a_rig(capsys, tmp_path):
    code, out, err = run(capsys, "calibrate", "--robot", RIG / "robot.csv", "--sensor", f"left={RIG / 'left.csv'}",
                         "--sensor", f"right={RIG / 'right.csv'}", "--setup", "eye-in-hand", "-o", "-")
    assert code == 0, err
    data = json.loads(out)
    assert data["handeye_rig_result"] and "written" not in err
    (tmp_path / "rig.json").write_text(out)
    code, out, _ = run(capsys, "export", tmp_path / "rig.json", "-o", "-", "-f", "urdf")
    assert code == 0 and out.startswith("<?xml")


def test_a_failed_command_prints_no_document(capsys, tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y,z,qx,qy,qz,qw\n0,0,0,0,0,0,2\n")
    code, out, err = run(capsys, "calibrate", "--robot", bad, "--sensor", bad, "--setup", "eye-in-hand", "-o", "-")
    assert code == 1 and out == "" and "bad.csv" in err


# ------------------------------------------------------------------------- completion


def test_completion_scripts_cover_every_command_and_option(capsys):
    parser = build_parser()
    for shell in ("bash", "zsh", "fish"):
        code, out, err = run(capsys, "completion", shell)
        assert code == 0 and err == ""
        for name, sub in commands(parser).items():
            assert name.split()[-1] in out
            for opt in sub._option_string_actions:
                if opt.startswith("--"):
                    assert (opt if shell != "fish" else f"-l {opt[2:]}") in out, (shell, name, opt)
        assert "zhuang_roth" in out and "eye-to-hand" in out and "urdf" in out
    code, _, err = run(capsys, "completion", "tcsh")
    assert code == 2 and "invalid choice" in err


@pytest.mark.skipif(shutil.which("bash") is None, reason="bash is not installed")
def test_bash_completion_completes(capsys, tmp_path):
    code, script, _ = run(capsys, "completion", "bash")
    (tmp_path / "c.bash").write_text(script)
    probe = ("source {s}\n"
             "t() {{ COMP_WORDS=(\"$@\"); COMP_CWORD=$((${{#COMP_WORDS[@]}}-1)); COMPREPLY=(); _handeye; "
             "echo \"${{COMPREPLY[*]}}\"; }}\n"
             "t handeye cal\nt handeye calibrate --set\nt handeye calibrate --setup ''\nt handeye plan ''\n"
             "t handeye plan choose --crit\nt handeye export r.yaml --format ur\nt handeye completion ''\n"
             ).format(s=tmp_path / "c.bash")
    res = subprocess.run(["bash", "-c", probe], capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert res.stdout.splitlines() == ["calibrate", "--setup", "eye-in-hand eye-to-hand",
                                       "-h --help evaluate choose next", "--criterion", "urdf",
                                       "-h --help bash zsh fish"]


@pytest.mark.parametrize("shell", [s for s in ("zsh", "fish") if shutil.which(s)])
def test_other_shells_parse_their_script(shell, capsys, tmp_path):
    code, script, _ = run(capsys, "completion", shell)
    (tmp_path / "c").write_text(script)
    res = subprocess.run([shell, "-n", str(tmp_path / "c")], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr


# ---------------------------------------------------------------------- usage errors


@pytest.mark.parametrize("argv, error, hint", [
    (["calibrate", "--robt", "r.csv", "--setup", "eye-in-hand"], "handeye calibrate: error: unrecognized arguments: "
     "--robt r.csv", "handeye calibrate: did you mean --robot? see 'handeye calibrate --help'"),
    (["calibrat"], "handeye: error: argument COMMAND: invalid choice: 'calibrat'",
     "handeye: did you mean calibrate? see 'handeye --help'"),
    (["calibrate", "--setup", "eye-in-hnd"], "handeye calibrate: error: argument --setup: invalid choice",
     "handeye calibrate: did you mean eye-in-hand? see 'handeye calibrate --help'"),
    (["plan", "choose", "--setup", "eye-in-hand", "-k", "3", "-o", "x.csv", "--bonds", "1"],
     "handeye plan choose: error: unrecognized arguments: --bonds 1",
     "handeye plan choose: did you mean --bounds? see 'handeye plan choose --help'"),
    (["doctor", "--robot", "a"], "handeye doctor: error: the following arguments are required: --setup",
     "handeye doctor: see 'handeye doctor --help'"),
    (["touch", "r.yaml", "--zzzzzz"], "handeye touch: error: unrecognized arguments: --zzzzzz",
     "handeye touch: see 'handeye touch --help'"),
])
def test_a_usage_error_is_one_line_and_a_hint(argv, error, hint, capsys):
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    lines = err.splitlines()
    assert len(lines) == 2 and "usage:" not in err, err
    assert lines[0].startswith(error) and lines[1] == hint


def test_usage_error_through_the_entry_point():
    res = subprocess.run([sys.executable, "-m", "handeye", "export", "r.yaml", "-o", "x.urdf", "--whihc", "Z"],
                         capture_output=True, text=True, env={"PYTHONPATH": str(ROOT / "src"), "PATH": ""})
    assert res.returncode == 2 and res.stdout == ""
    assert res.stderr.splitlines() == ["handeye export: error: unrecognized arguments: --whihc Z",
                                       "handeye export: did you mean --which? see 'handeye export --help'"]


def test_the_completion_command_is_listed():
    assert "completion" in COMMANDS
