"""The import graph of src/handeye (docs/architecture.md): no cycles between modules, and no arrow
from reading/writing or time alignment back to solving and calibrating.

Read from the source with ``ast`` (imports inside functions count: a lazy import is still an
arrow), so the rules hold whatever is imported first at run time.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "handeye"


def _module(path: Path) -> str:
    rel = path.relative_to(SRC.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _graph() -> dict[str, set[str]]:
    modules = {_module(p): p for p in SRC.rglob("*.py")}
    graph = {m: set() for m in modules}
    for mod, path in modules.items():
        package = mod if path.name == "__init__.py" else mod.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(path.read_text())):
            targets = []
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")
                    base = base[: len(base) - (node.level - 1)]
                    root = ".".join(base + ([node.module] if node.module else []))
                else:
                    root = node.module or ""
                targets = [root] + [f"{root}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            for t in targets:
                if t in modules and t != mod:
                    graph[mod].add(t)
    return graph


def _unit(mod: str) -> str:
    """The unit of the rules: a top-level module or a subpackage of handeye (handeye.io, ...)."""
    parts = mod.split(".")
    return ".".join(parts[:2]) if len(parts) > 1 else mod


def _units() -> dict[str, set[str]]:
    out: dict[str, set[str]] = {}
    for mod, deps in _graph().items():
        u = _unit(mod)
        out.setdefault(u, set()).update(_unit(d) for d in deps if _unit(d) != u)
    return out


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one node (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycles_between_modules():
    graph = {m: {d for d in deps if not m.startswith(d + ".")} for m, deps in _graph().items()}
    assert _cycles(graph) == []


def test_no_import_cycles_between_packages():
    assert _cycles(_units()) == []


#: Who may not import whom: reading/writing and time alignment never solve or calibrate (io may
#: align streams in time: timesync is on the input side).
FORBIDDEN = [
    ("handeye.io", {"handeye.calibration", "handeye.solve", "handeye.refinement", "handeye.robust",
                    "handeye.study", "handeye.plan", "handeye.report", "handeye.cli", "handeye.validation"}),
    ("handeye.timesync", {"handeye.calibration", "handeye.cli"}),
    ("handeye.se3", {"handeye.motions", "handeye.solve", "handeye.calibration"}),
]


@pytest.mark.parametrize("unit, banned", FORBIDDEN, ids=[u for u, _ in FORBIDDEN])
def test_arrows_run_one_way(unit, banned):
    assert sorted(_units().get(unit, set()) & banned) == []


def test_the_library_does_not_import_the_command_line():
    offenders = sorted(m for m, deps in _graph().items()
                       if not m.startswith("handeye.cli") and m != "handeye.__main__"
                       and any(d.startswith("handeye.cli") for d in deps))
    assert offenders == []


#: The layers of docs/architecture.md, bottom to top; a unit may import only its own layer and
#: those below.  The atomic writer is a foundation (every layer's outputs go through it).
LAYERS = [
    ("foundations", {"handeye.errors", "handeye.se3", "handeye.noise", "handeye.stats", "handeye._progress",
                     "handeye.io.atomic"}),
    ("motions", {"handeye.motions", "handeye.allpairs"}),
    ("solvers", {"handeye.solvers"}),
    ("solving", {"handeye.solve", "handeye.diagnostics", "handeye.reduced"}),
    ("refinement", {"handeye.refinement"}),
    ("calibrating", {"handeye.calibration", "handeye.robust", "handeye.result", "handeye.rig"}),
    ("studies", {"handeye.study", "handeye.plan", "handeye.validation", "handeye.simulate", "handeye.doctor"}),
    ("inputs and outputs", {"handeye.io", "handeye.timesync", "handeye.vision", "handeye.report"}),
    ("command line", {"handeye.cli", "handeye.__main__", "handeye"}),
]
#: Upward imports still to be removed (issue 22): each entry must still exist (delete it when
#: fixed); a new one fails.
UPWARD_DEBTS = {
    ("handeye.calibration", "handeye.validation"),   # calibrate's deferred leave-one-out
    ("handeye.rig", "handeye.io.frames"),            # ROS frame-name check of the camera names
}
#: Modules over the 600-line rule still to be split (issue 22); a new one fails, a fixed one must
#: leave the list.
OVERSIZE_DEBTS = {"calibration.py", "diagnostics.py", "io/results.py", "rig.py", "simulate.py", "validation.py",
                  "vision/refine_reprojection.py", "vision/targets.py"}
MAX_LINES = 600


def _layer_unit(mod: str) -> str:
    return mod if mod == "handeye.io.atomic" else _unit(mod)


def _upward_imports() -> tuple[set, set]:
    """``(importer unit, imported module)`` pairs that run up the layers, and units in no layer."""
    level = {u: i for i, (_, units) in enumerate(LAYERS) for u in units}
    upward, unplaced = set(), set()
    for mod, deps in _graph().items():
        u = _layer_unit(mod)
        for d in deps:
            ud = _layer_unit(d)
            if d == "handeye" or ud == u:      # `from . import x` names the package itself
                continue
            unplaced |= {x for x in (u, ud) if x not in level}
            if u in level and ud in level and level[ud] > level[u]:
                upward.add((u, d))
    return upward, unplaced


def test_imports_run_down_the_layers():
    upward, unplaced = _upward_imports()
    assert not unplaced, f"modules in no layer of docs/architecture.md: {sorted(unplaced)}"
    covered = lambda e, debt: e[0] == debt[0] and (e[1] == debt[1] or e[1].startswith(debt[1] + "."))
    new = sorted(e for e in upward if not any(covered(e, d) for d in UPWARD_DEBTS))
    assert not new, f"imports up the layers: {new}"
    fixed = {d for d in UPWARD_DEBTS if not any(covered(e, d) for e in upward)}
    assert not fixed, f"fixed, remove from UPWARD_DEBTS: {sorted(fixed)}"


def test_the_layer_rule_sees_an_upward_import():
    upward, _ = _upward_imports()
    assert ("handeye.calibration", "handeye.validation") in upward       # the rule is live


def test_modules_keep_to_the_line_rule():
    sizes = {str(p.relative_to(SRC)): len(p.read_text().splitlines()) for p in SRC.rglob("*.py")}
    over = {name for name, n in sizes.items() if n > MAX_LINES}
    assert not over - OVERSIZE_DEBTS, {name: sizes[name] for name in sorted(over - OVERSIZE_DEBTS)}
    assert not OVERSIZE_DEBTS - over, f"now within {MAX_LINES} lines, remove from OVERSIZE_DEBTS: {sorted(OVERSIZE_DEBTS - over)}"


def test_only_se3_converts_rotations():
    """scipy's rotation stack is called from handeye.se3 alone (one converter per concept:
    quaternions, rotation vectors, roll-pitch-yaw, Euler sequences, random rotations)."""
    offenders = []
    for path in sorted(SRC.rglob("*.py")):
        if path.parent.name == "se3":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("scipy.spatial.transform"):
                offenders.append(str(path.relative_to(SRC)))
            if isinstance(node, ast.Import) and any(a.name.startswith("scipy.spatial.transform") for a in node.names):
                offenders.append(str(path.relative_to(SRC)))
    assert offenders == []
