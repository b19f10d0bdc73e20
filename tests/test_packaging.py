"""The declared dependency bounds and the CI pass at them cannot drift apart (issue 24).

``.ci/lower-bounds.txt`` pins every dependency that pyproject.toml declares (runtime and every
extra) at exactly its declared lower bound; ``.ci/run`` installs the test extra with those pins and
runs the suite there.  Every declared requirement must carry a ``>=`` lower bound, and every extra
states the bound the test extra tests.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
tomllib = pytest.importorskip("tomllib")          # Python 3.11+; CI runs 3.11


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _groups() -> dict[str, dict[str, str]]:
    """``{group: {name: lower bound}}`` for the runtime dependencies ("") and every extra."""
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    groups = {"": meta["dependencies"], **meta["optional-dependencies"]}
    out: dict[str, dict[str, str]] = {}
    for group, reqs in groups.items():
        out[group] = {}
        for r in reqs:
            m = re.fullmatch(r"\s*([A-Za-z0-9_.\-]+)\s*>=\s*([0-9][0-9.]*)\s*", r)
            assert m, f"{r!r}: every dependency is declared as 'name>=lower bound' and nothing else"
            out[group][_norm(m[1])] = m[2]
    return out


def _v(version: str) -> tuple:
    return tuple(int(p) for p in version.split("."))


def _declared() -> dict[str, str]:
    """What ``pip install -c .ci/lower-bounds.txt ".[test]"`` must get: for each package of the
    runtime and the test extra, the higher of its bounds there (the test extra may need more than
    the library, e.g. numpy 2 for OpenCV 5).  Every other extra states the same bound."""
    groups = _groups()
    bounds: dict[str, str] = {}
    for name, low in [*groups[""].items(), *groups["test"].items()]:
        if name not in bounds or _v(low) > _v(bounds[name]):
            bounds[name] = low
    for group, reqs in groups.items():
        for name, low in reqs.items():
            assert name in bounds, f"extra {group!r}: {name} is not in the test extra, so CI never tests it"
            if group not in ("", "test"):
                assert low == bounds[name], f"extra {group!r}: {name}>={low}, but the test extra's bound is {bounds[name]}"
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
