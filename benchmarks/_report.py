"""Shared by the benchmark scripts: each writes its own section of docs/benchmarks.md.

A section lives between ``<!-- BEGIN name -->`` and ``<!-- END name -->``; re-running a script
replaces only its own section, so scripts can be run separately and in any order.
"""

from __future__ import annotations

import os
import platform
import time
from pathlib import Path

DOC = Path(__file__).resolve().parents[1] / "docs" / "benchmarks.md"
HEADER = """# Benchmarks

Every number here was produced by the script named in its section, on the machine and date it
states.  Times are quoted as ratios against OpenCV measured in the same process and run, because
absolute times on a shared machine are noisy.  Re-run a section with the command it names.
"""


def code_version() -> str:
    """The commit the numbers come from (``+ local changes`` when the tree differs from it), so
    that a section left from older code is seen as such: a table re-run on newer code is not
    expected to reproduce it, however fixed its seeds."""
    import subprocess

    root = DOC.parents[1]
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True,
                             timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "src", "benchmarks"], cwd=root,
                               capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "commit unknown"
    return f"commit {rev}{' + local changes' if dirty else ''}" if rev else "commit unknown"


def machine() -> str:
    import numpy, scipy
    try:
        import cv2
        cv = cv2.__version__
    except ImportError:
        cv = "not installed"
    blas = os.environ.get("OPENBLAS_CORETYPE")
    return (f"{time.strftime('%Y-%m-%d')}, {code_version()}, {platform.machine()}, {os.cpu_count()} CPUs, Python "
            f"{platform.python_version()}, numpy {numpy.__version__}, scipy {scipy.__version__}, OpenCV {cv}"
            + (f", OPENBLAS_CORETYPE={blas}" if blas else ""))


def write_section(name: str, markdown: str) -> None:
    """Replace (or append) the section ``name`` of docs/benchmarks.md, atomically."""
    DOC.parent.mkdir(parents=True, exist_ok=True)
    text = DOC.read_text() if DOC.exists() else HEADER
    begin, end = f"<!-- BEGIN {name} -->", f"<!-- END {name} -->"
    block = f"{begin}\n{markdown.strip()}\n{end}"
    if begin in text and end in text:
        head, rest = text.split(begin, 1)
        text = head + block + rest.split(end, 1)[1]
    else:
        text = text.rstrip() + "\n\n" + block + "\n"
    tmp = DOC.with_suffix(".md.tmp")
    tmp.write_text(text)
    tmp.replace(DOC)


def table(header: list[str], rows: list[list]) -> str:
    """A Markdown table; floats get 4 significant digits."""
    def fmt(v):
        if isinstance(v, float):
            return f"{v:.4g}"
        return str(v)
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(fmt(v) for v in r) + " |" for r in rows]
    return "\n".join(out)
