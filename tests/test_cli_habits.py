"""Command-line habits (issue 12, item 8): what a user types out of habit works or is explained."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from handeye import cli, se3
from handeye.cli import main
from handeye.cli.methods import _plain_summary

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "eye_in_hand"
ENV = dict(os.environ, PYTHONPATH=str(ROOT / "src"))


def run(capsys, *argv):
    try:
        code = main([str(a) for a in argv])
    except SystemExit as e:      # argparse: --version, --help and usage errors
        code = e.code
    out, err = capsys.readouterr()
    return code, out, err


def test_version(capsys):
    import handeye

    code, out, err = run(capsys, "--version")
    assert code == 0 and out.strip() == f"handeye {handeye.__version__}"
    res = subprocess.run([sys.executable, "-m", "handeye", "--version"], capture_output=True, text=True, env=ENV)
    assert res.returncode == 0 and res.stdout.strip() == f"handeye {handeye.__version__}"


@pytest.mark.parametrize("setup", ["eye_in_hand", "eye-in-hand", "Eye_In_Hand"])
def test_setup_with_underscores_or_dashes(setup, tmp_path, capsys):
    out = tmp_path / "r.yaml"
    code, _, err = run(capsys, "calibrate", "--robot", EXAMPLE / "robot.csv", "--sensor", EXAMPLE / "sensor.csv",
                       "--setup", setup, "-o", out, "-q", "--no-refine")
    assert code == 0, err
    assert yaml.safe_load(out.read_text())["setup"] == "eye_in_hand"
    code, _, err = run(capsys, "doctor", "--robot", EXAMPLE / "robot.csv", "--sensor", EXAMPLE / "sensor.csv",
                       "--setup", setup.replace("in", "to").replace("In", "To"))
    assert code in (0, 1) and "invalid choice" not in err
    code, _, err = run(capsys, "calibrate", "--robot", EXAMPLE / "robot.csv", "--setup", "eye-on-hand")
    assert code == 2 and "eye-in-hand" in err and "eye-to-hand" in err


def test_negative_numbers_in_list_options_without_equals(tmp_path, capsys):
    """``--bounds -1.2,...``, ``--X -0.05,...`` and ``--distance`` parse like ``--opt=...``."""
    X = "-0.05,0.03,0.1,0,0,0,1"
    Z = "-0.6,0.1,-0.3,1,0,0,0"
    common = ["plan", "choose", "-k", "4", "--setup", "eye-in-hand", "--X", X, "--Z", Z, "--generate", "60",
              "--refine", "0"]
    out1, out2 = tmp_path / "a.csv", tmp_path / "b.csv"
    code, _, err = run(capsys, *common, "--bounds", "-2.5,2.5,-2.5,2.5,-2.5,2.5", "-o", out1)
    assert code == 0, err
    code, _, err = run(capsys, *common, "--bounds=-2.5,2.5,-2.5,2.5,-2.5,2.5", "-o", out2)
    assert code == 0, err
    assert out1.read_text() == out2.read_text()
    # the join is done only for options that take one value, and keeps '--' and values as they are
    parser = cli.build_parser()
    assert cli._join_negative_values(parser, ["plan", "choose", "--bounds", "-1,2", "--X", "-1e-3,0"]) == \
        ["plan", "choose", "--bounds=-1,2", "--X=-1e-3,0"]
    assert cli._join_negative_values(parser, ["calibrate", "--invert-robot", "-q"]) == ["calibrate", "--invert-robot", "-q"]


def test_unquoted_image_glob_is_explained(tmp_path, capsys):
    shots = tmp_path / "shots"
    shots.mkdir()
    names = [shots / f"img{k}.png" for k in range(4)]
    for n in names:
        n.write_bytes(b"")
    # what the shell passes for --images shots/*.png without quotes
    code, _, err = run(capsys, "calibrate", "--robot", EXAMPLE / "robot.csv", "--images", *names,
                       "--target", "chessboard:9x6:0.02", "--setup", "eye-in-hand")
    assert code == 2
    assert "unquoted glob" in err and "quote it" in err and f"--images '{shots}/*.png'" in err
    assert "4 file names" in err
    # an unrelated stray argument keeps argparse's own message
    code, _, err = run(capsys, "methods", "stray")
    assert code == 2 and "unrecognized arguments: stray" in err


def test_methods_descriptions_are_complete_plain_sentences(capsys):
    from handeye import solvers
    from handeye.solvers import robot_world

    code, out, _ = run(capsys, "methods")
    assert code == 0
    funcs = [solvers.get(n) for n in solvers.names()] + [robot_world.get_axzb(n) for n in robot_world.axzb_names()]
    names = solvers.names() + robot_world.axzb_names()
    # one entry per method: its name, then its description over one or more indented lines
    entries = re.split(r"\n  (?=\S)", "\n" + out.split("\n", 1)[1])
    text = {}
    for e in entries:
        e = e.strip()
        if not e or e.startswith("AX = ZB"):
            continue
        name, _, desc = e.partition(" ")
        text[name] = " ".join(desc.replace("AX = ZB (handeye.solve_axzb):", "").split())
    assert sorted(text) == sorted(names)
    for name, func in zip(names, funcs):
        d = text[name]
        assert d.endswith("."), (name, d)
        assert not re.search(r"`|:func:|:class:|:mod:|:meth:", d), (name, d)
        assert d.count("(") == d.count(")"), (name, d)
        assert d == _plain_summary(func.__doc__)
        # every sentence of the docstring's first paragraph survives (nothing cut at a line end)
        first = " ".join(re.split(r"\n\s*\n", func.__doc__.strip())[0].split())
        assert len(d) >= 0.6 * len(first), (name, d, first)


def test_plain_summary_drops_markup_keeps_sentences():
    doc = """Foo 1999, eq. (3) with ``x + y`` (see :func:`rotation`); then
    :class:`SolverError` on bad data (eq. (8), see :mod:`.translation`).  See :func:`solve`.

    Details that are not part of the summary.
    """
    assert _plain_summary(doc) == "Foo 1999, eq. (3) with x + y; then SolverError on bad data (eq. (8))."


def test_help_does_not_import_scipy_spatial():
    """``handeye --help`` must cost about as much as importing numpy: no solvers, no scipy.spatial."""
    code = ("import sys\n"
            "from handeye.cli import main\n"
            "try:\n    main(['--help'])\nexcept SystemExit as e:\n    assert e.code == 0\n"
            "heavy = sorted(m for m in sys.modules if m.startswith(('scipy', 'handeye.solvers', 'handeye.se3', 'cv2', 'yaml')))\n"
            "print('HEAVY', heavy)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=ENV)
    assert res.returncode == 0, res.stderr
    assert "HEAVY []" in res.stdout, res.stdout
    # the same through the module entry point, measured by the interpreter's import timer
    res = subprocess.run([sys.executable, "-X", "importtime", "-m", "handeye", "--help"], capture_output=True,
                         text=True, env=ENV)
    assert res.returncode == 0 and "calibrate" in res.stdout
    imported = {line.split("|")[-1].strip() for line in res.stderr.splitlines() if line.startswith("import time:")}
    assert "handeye.cli" in imported
    assert not any(m.startswith(("scipy", "handeye.solvers", "handeye.se3")) for m in imported)


def test_subcommand_help_still_lists_the_choices(capsys):
    code, out, _ = run(capsys, "calibrate", "--help")
    assert code == 0 and "zhuang_roth" in out and "eye-in-hand" in out
    code, out, _ = run(capsys, "export", "--help")
    assert code == 0 and "urdf" in out
    code, out, _ = run(capsys, "plan", "choose", "--help")
    assert code == 0 and "--bounds" in out


def test_lazy_package_keeps_its_public_surface():
    code = ("import sys, handeye\n"
            "assert 'scipy.spatial' not in sys.modules and 'handeye.calibration' not in sys.modules and 'handeye.solve' not in sys.modules\n"
            "import handeye.study, handeye.refinement\n"
            "assert callable(handeye.sensitivity) and handeye.sensitivity.__module__ == 'handeye.study.montecarlo'\n"
            "assert callable(handeye.refine) and handeye.refine.__module__ == 'handeye.refinement.solver'\n"
            "assert handeye.study.sensitivity is handeye.sensitivity\n"
            "assert handeye.calibrate.__module__ == 'handeye.calibration' and callable(handeye.solve_axzb)\n"
            "assert handeye.se3.inv is not None and handeye.io.read_poses is not None\n"
            "assert set(handeye.__all__) <= set(dir(handeye))\n"
            "assert not {'annotations', 'importlib', '_LAZY', 'calibration', 'cli'} & set(dir(handeye)), dir(handeye)\n"
            "assert len(dir(handeye)) <= 32, dir(handeye)\n"
            "assert handeye.reduced.fixed_directions is not None and handeye.stats.chi2 is not None\n"
            "from handeye import Calibration, HandEyeError, solvers\n"
            "assert 'zhuang_roth' in solvers.names()\n"
            "try:\n    handeye.nope\nexcept AttributeError:\n    pass\nelse:\n    raise SystemExit(1)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=ENV)
    assert res.returncode == 0, res.stderr


def test_example_still_calibrates_through_the_module_entry_point(tmp_path):
    out = tmp_path / "r.yaml"
    res = subprocess.run([sys.executable, "-m", "handeye", "calibrate", "--robot", str(EXAMPLE / "robot.csv"),
                          "--sensor", str(EXAMPLE / "sensor.csv"), "--setup", "eye_in_hand", "-o", str(out), "-q"],
                         capture_output=True, text=True, env=ENV)
    assert res.returncode == 0, res.stderr
    truth = np.array(yaml.safe_load((EXAMPLE / "truth.yaml").read_text())["gripper_T_cam"])
    r, t = se3.pose_error(np.array(yaml.safe_load(out.read_text())["X"]["matrix"]), truth)
    assert r < 0.2 and t < 2.0


def test_cli_is_thin():
    """cli/ parses, calls the library, prints: small modules and no array arithmetic."""
    cli_dir = ROOT / "src" / "handeye" / "cli"
    for path in cli_dir.glob("*.py"):
        text = path.read_text()
        assert text.count("\n") <= 300, (path.name, text.count("\n"))
        assert not re.search(r"^\s*(import numpy|from numpy)|\bnp\.", text, re.M), path.name
