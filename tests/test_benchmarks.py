"""Every benchmark script answers ``--help`` with its usage and does nothing else (issue 24).

A benchmark rewrites sections of docs/ (benchmarks.md, sensitivity.md, img/*.png) when it runs;
``--help`` used to run some of them.  Each script is run with ``--help`` in a subprocess: it must
exit 0, print an argparse usage line, and leave every file under docs/ byte for byte as it was.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# a script runs as __main__; a helper module of the benchmarks (no __main__ block) is not one
SCRIPTS = sorted(p for p in (ROOT / "benchmarks").glob("*.py") if 'if __name__ == "__main__":' in p.read_text())


def _docs_state() -> dict:
    return {p.relative_to(ROOT).as_posix(): (p.stat().st_mtime_ns, hashlib.sha256(p.read_bytes()).hexdigest())
            for p in sorted((ROOT / "docs").rglob("*")) if p.is_file()}


def test_every_benchmark_script_is_covered():
    assert len(SCRIPTS) >= 15, [p.name for p in SCRIPTS]
    for p in SCRIPTS:
        assert "argparse" in p.read_text(), f"{p.name} parses no arguments"


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_help_prints_usage_and_touches_nothing(script, tmp_path):
    before = _docs_state()
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"), MPLBACKEND="Agg")
    r = subprocess.run([sys.executable, str(script), "--help"], cwd=tmp_path, env=env, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.lstrip().startswith("usage: "), r.stdout[:500]
    assert "--help" in r.stdout
    assert _docs_state() == before, f"{script.name} --help changed docs/"
    assert not any(tmp_path.iterdir()), f"{script.name} --help wrote {sorted(p.name for p in tmp_path.iterdir())}"
