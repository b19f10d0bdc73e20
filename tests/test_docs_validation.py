"""The commands of docs/validation.md run as written (issue 24, section 3, item 2), and the
touch test's sigmas carry their unit.

Every ``handeye ...`` line of the page's code blocks is run on the bundled example
(``examples/eye_in_hand``), in a directory holding the files it names; the two that need a
recording the repository does not hold (a bag, images) are listed in :data:`NEEDS_RECORDING`, and
the test fails when a command is neither run nor listed there.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from handeye.cli import main

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "validation.md"
EXAMPLE = ROOT / "examples" / "eye_in_hand"
#: Commands of the page that read a recording the repository does not hold.
NEEDS_RECORDING = ("--bag check.bag", "--images 'check/*.png'")


def _commands() -> list[str]:
    blocks = re.findall(r"^```[^\n]*\n(.*?)^```", DOC.read_text(), re.S | re.M)
    out = []
    for block in blocks:
        for cmd in block.replace("\\\n", " ").splitlines():
            if cmd.strip().startswith("handeye "):
                out.append(" ".join(cmd.split()))
    return out


def _rows(path: Path, keep) -> str:
    lines = path.read_text().splitlines()
    head = [ln for ln in lines if ln.startswith("#") or ln.startswith("x,")]
    data = [ln for ln in lines if ln not in head]
    return "\n".join(head + [data[k] for k in keep]) + "\n"


def _calibrate(tmp: Path, name: str, keep) -> None:
    for what in ("robot", "sensor"):
        (tmp / f"{name}_{what}.csv").write_text(_rows(EXAMPLE / f"{what}.csv", keep))
    assert main(["calibrate", "--robot", str(tmp / f"{name}_robot.csv"), "--sensor", str(tmp / f"{name}_sensor.csv"),
                 "--setup", "eye-in-hand", "-o", str(tmp / f"{name}.yaml"), "-q"]) == 0


@pytest.fixture(scope="module")
def workdirs(tmp_path_factory):
    """``touch``: result.yaml from all 15 stations; ``validate``: from the first 10, the other 5 as
    new_robot.csv / new_camera.csv; ``compare``: monday.yaml (stations 1-8) and friday.yaml (9-15)."""
    full = tmp_path_factory.mktemp("touch")
    _calibrate(full, "result", range(15))
    part = tmp_path_factory.mktemp("validate")
    _calibrate(part, "result", range(10))
    (part / "new_robot.csv").write_text(_rows(EXAMPLE / "robot.csv", range(10, 15)))
    (part / "new_camera.csv").write_text(_rows(EXAMPLE / "sensor.csv", range(10, 15)))
    _calibrate(part, "monday", range(8))
    _calibrate(part, "friday", range(8, 15))
    return {"touch": full, "validate": part, "compare": part}


def test_the_page_has_the_commands_this_test_knows():
    cmds = _commands()
    kinds = [c.split()[1] for c in cmds]
    assert kinds.count("touch") == 2 and kinds.count("validate") == 4 and kinds.count("compare") == 1, cmds
    assert all(any(n in c for c in cmds) for n in NEEDS_RECORDING)


@pytest.mark.parametrize("cmd", [c for c in _commands() if not any(n in c for n in NEEDS_RECORDING)])
def test_every_command_of_the_page_runs_as_written(cmd, workdirs, capsys, monkeypatch):
    argv = shlex.split(cmd)[1:]
    monkeypatch.chdir(workdirs[argv[0]])
    code = main(argv)
    out, err = capsys.readouterr()
    assert code == 0, (cmd, out, err)          # each example is a passing check on the example's data
    assert "error" not in err and "warning" not in err, err


def test_the_printed_touch_output_is_what_the_first_command_prints(workdirs, capsys, monkeypatch):
    text = DOC.read_text()
    printed = re.search(r"The first prints\n\n```\n(.*?)```", text, re.S).group(1)
    monkeypatch.chdir(workdirs["touch"])
    assert main(shlex.split([c for c in _commands() if " touch " in f" {c} "][0])[1:]) == 0
    out = capsys.readouterr().out
    assert printed.splitlines()[0] == out.splitlines()[0]


# ------------------------------------------------------------------------------ sigma units

TOUCH = ["touch", "result.yaml", "--robot-point", "0.7,0.06,0.19", "--camera-point", "0.0331,0.0596,0.4858",
         "--robot", "0.7728,-0.2944,0.4984,0.6605,0.6673,0.2354,-0.2511"]   # the page's point, 170 mm off in z


def _touch(capsys, *extra):
    code = main(TOUCH + list(extra) + ["-o", "t.yaml"])
    out, err = capsys.readouterr()
    import yaml

    return code, out, err, yaml.safe_load(Path("t.yaml").read_text()) if code in (0, 1) else None


def test_a_170_mm_miss_fails_with_sigmas_in_mm(workdirs, capsys, monkeypatch):
    monkeypatch.chdir(workdirs["touch"])
    code, out, err, data = _touch(capsys, "--camera-sigma", "0.5mm,0.5mm,1.5mm")
    assert code == 1 and "NOT consistent" in out and err == ""
    assert data["camera_sigma_mm"] == pytest.approx([0.5, 0.5, 1.5])
    bound = data["points"][0]["bound_95_mm"]
    assert 1.0 < bound < 20.0 and data["points"][0]["distance_mm"] > 150.0
    for spelled in ("0.05cm,0.05cm,0.15cm", "500um,500um,1500um", "0.0005m,0.0005m,0.0015m", "0.5 mm,0.5mm,1.5mm"):
        code2, _, err2, data2 = _touch(capsys, "--camera-sigma", spelled)
        assert code2 == 1 and err2 == "" and data2["points"][0]["bound_95_mm"] == pytest.approx(bound)
    # --units mm changes the points' unit, not the sigmas'
    mm = [",".join(f"{1e3 * float(v):g}" if i < 3 else v for i, v in enumerate(a.split(","))) if a[0].isdigit()
          else a for a in TOUCH]
    code3, _, err3 = main(mm + ["--camera-sigma", "0.5mm,0.5mm,1.5mm", "--units", "mm", "-o", "t.yaml"]), *capsys.readouterr()
    import yaml

    assert code3 == 1 and err3 == "" and yaml.safe_load(Path("t.yaml").read_text())["points"][0]["bound_95_mm"] == pytest.approx(bound)
    code4, _, _, data4 = _touch(capsys, "--camera-sigma", "0.5mm,0.5mm,1.5mm", "--robot-sigma", "2mm")
    assert data4["robot_sigma_mm"] == pytest.approx([2.0]) and data4["points"][0]["bound_95_mm"] > bound


def test_a_bare_sigma_is_read_in_units_with_a_warning_that_says_how(workdirs, capsys, monkeypatch):
    monkeypatch.chdir(workdirs["touch"])
    code, out, err, _ = _touch(capsys, "--camera-sigma", "0.5,0.5,1.5", "--units", "m")
    assert code == 0                            # the old meaning: 0.5 m, so the miss passes...
    assert "warning: --camera-sigma 0.5,0.5,1.5 has no unit" in err     # ...and the warning says so
    assert "500, 500, 1500 mm" in err and "0.5mm" not in err and "500mm,500mm,1500mm" in err
    assert err.count("\n") == 1
    code, out, err, _ = _touch(capsys, "--camera-sigma", "0.5mm,0.5,1.5mm")
    assert code == 2 and "--camera-sigma 0.5mm,0.5,1.5mm: give every value its unit" in err
    code, out, err, _ = _touch(capsys, "--camera-sigma", "0.5parsec")
    assert code == 1 and "--camera-sigma" in err and "not a number" in err
    code, out, err, _ = _touch(capsys, "--robot-sigma", "-1mm")
    assert code == 1 and "--robot-sigma: sigmas must not be negative" in err
