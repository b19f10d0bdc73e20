"""``handeye COMMAND --help`` imports nothing heavy (issue 24, section 3, item 8): no numpy, no
SciPy, no solver, no reader; the solver registry lists its bundled methods without importing
them and imports a method's module on first use."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from handeye import solvers
from handeye.cli import COMMANDS

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
HEAVY = ("numpy", "scipy", "yaml", "cv2", "numba", "handeye.se3", "handeye.io.", "handeye.solvers.")
COMMAND_LINES = [[c] for c in COMMANDS] + [["plan", a] for a in ("evaluate", "choose", "next")]


def _help_imports(argv: list) -> tuple[str, list]:
    code = ("import sys\nfrom handeye.cli import main\n"
            f"try:\n    main({argv!r} + ['--help'])\nexcept SystemExit as e:\n    assert e.code == 0, e.code\n"
            f"heavy = sorted(m for m in sys.modules if m.startswith({HEAVY!r}) and m != 'handeye.solvers._registry')\n"
            "print('HEAVY', heavy)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=ENV)
    assert res.returncode == 0, res.stderr
    return res.stdout, res.stdout.rsplit("HEAVY", 1)[1].strip()


@pytest.mark.parametrize("argv", COMMAND_LINES, ids=" ".join)
def test_subcommand_help_imports_nothing_heavy(argv):
    out, heavy = _help_imports(argv)
    assert heavy == "[]", (argv, heavy)
    assert "usage: handeye" in out


def test_calibrate_help_through_the_interpreter_import_timer():
    res = subprocess.run([sys.executable, "-X", "importtime", "-m", "handeye", "calibrate", "--help"],
                         capture_output=True, text=True, env=ENV)
    assert res.returncode == 0 and "zhuang_roth" in res.stdout and "urdf" in res.stdout
    imported = {line.split("|")[-1].strip() for line in res.stderr.splitlines() if line.startswith("import time:")}
    assert "handeye.cli._options" in imported
    assert not [m for m in imported if m.startswith(("numpy", "scipy"))]


def test_registry_index_matches_what_the_modules_register():
    """The index of bundled solvers (name -> module) is exactly what their modules register."""
    for kind, index in (("axxb", solvers.BUILTIN_AXXB), ("axzb", solvers.BUILTIN_AXZB)):
        reg = solvers.REGISTRIES[kind]
        reg.load()
        assert set(index) <= set(reg._solvers)
        assert solvers.names(kind) == sorted(reg._solvers)
        for name, module in index.items():
            assert solvers.get(name, kind=kind).__module__ == f"handeye.solvers.{module}"


def test_registry_imports_a_method_on_first_use():
    code = ("import sys\nfrom handeye import solvers\n"
            "assert 'zhuang_roth' in solvers.names() and 'li' in solvers.names('axzb')\n"
            "assert 'numpy' not in sys.modules and 'handeye.solvers.andreff' not in sys.modules\n"
            "f = solvers.get('andreff')\n"
            "assert f.__module__ == 'handeye.solvers.andreff' and 'handeye.solvers.tsai_lenz' not in sys.modules\n"
            "assert solvers.zhuang_roth.__name__ == 'handeye.solvers.zhuang_roth'\n"
            "from handeye.io import FORMATS, read_poses\n"
            "from handeye.io.exports import FORMATS as F2\n"
            "assert FORMATS is F2 and 'urdf' in FORMATS and callable(read_poses)\n"
            "import handeye.io\nassert handeye.io.results.dump is not None\n"
            "try:\n    handeye.io.nope\nexcept AttributeError:\n    pass\nelse:\n    raise SystemExit(1)\n"
            "try:\n    solvers.get('nope')\nexcept ValueError as e:\n    assert 'zhuang_roth' in str(e)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=ENV)
    assert res.returncode == 0, res.stderr
