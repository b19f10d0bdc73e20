"""The declared dependency bounds and the CI pass at them cannot drift apart (issue 24).

``.ci/lower-bounds.txt`` pins every dependency that pyproject.toml declares (runtime and every
extra) at exactly its declared lower bound; ``.ci/run`` installs the test extra with those pins and
runs the suite there.  Every declared requirement must carry a ``>=`` lower bound, and a bound
declared in two extras must be the same bound.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
tomllib = pytest.importorskip("tomllib")          # Python 3.11+; CI runs 3.11


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _declared() -> dict[str, str]:
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    reqs = list(meta["dependencies"]) + [r for extra in meta["optional-dependencies"].values() for r in extra]
    bounds: dict[str, str] = {}
    for r in reqs:
        m = re.fullmatch(r"\s*([A-Za-z0-9_.\-]+)\s*>=\s*([0-9][0-9A-Za-z.]*)\s*", r)
        assert m, f"{r!r}: every dependency is declared as 'name>=lower bound' and nothing else"
        name, low = _norm(m[1]), m[2]
        assert bounds.setdefault(name, low) == low, f"{name}: two lower bounds, {bounds[name]} and {low}"
    return bounds


def _pinned() -> dict[str, str]:
    pins: dict[str, str] = {}
    for line in (ROOT / ".ci" / "lower-bounds.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        m = re.fullmatch(r"([A-Za-z0-9_.\-]+)==([0-9][0-9A-Za-z.]*)", line)
        assert m, f"{line!r}: the lower-bounds file holds 'name==version' lines only"
        assert _norm(m[1]) not in pins, f"{m[1]} pinned twice"
        pins[_norm(m[1])] = m[2]
    return pins


def test_lower_bounds_file_pins_exactly_the_declared_bounds():
    declared, pinned = _declared(), _pinned()
    assert set(declared) == set(pinned), (f"declared, not pinned: {sorted(set(declared) - set(pinned))}; "
                                          f"pinned, not declared: {sorted(set(pinned) - set(declared))}")
    wrong = {n: (declared[n], pinned[n]) for n in declared if declared[n] != pinned[n]}
    assert not wrong, f"pyproject bound != pinned version: {wrong}"


def test_ci_runs_the_readme_command_and_the_lower_bound_pass():
    run = (ROOT / ".ci" / "run").read_text()
    readme = (ROOT / "README.md").read_text()
    command = 'pip install ".[test]" && python -m pytest -q tests'
    assert command in readme
    assert 'pip install ".[test]"' in run and "python -m pytest -q tests" in run
    assert 'pip install -c .ci/lower-bounds.txt ".[test]"' in run
    assert "env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE" in run
