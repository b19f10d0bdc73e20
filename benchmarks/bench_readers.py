"""Pose readers on large files: the time and peak memory of reading one robot file of N stations
(issue 24), per format, each in a fresh process under ``/usr/bin/time -v``.

Formats: CSV ``x,y,z,qx,qy,qz,qw`` (comma, 10 digits), the same as a European controller writes it
(``;``-separated, decimal commas), TUM (``t x y z qx qy qz qw``), JSON and YAML pose lists
(``{"poses": [{"x": .., ...}]}``).  The reader is :func:`handeye.io.read_stations` (what
``handeye calibrate`` calls).  ``--src DIR`` times another source tree (e.g. an older commit
exported with ``git archive``) as well, for a before/after table.  Writes the section
``readers`` of docs/benchmarks.md (not with ``--quick``).

    PYTHONPATH=src python benchmarks/bench_readers.py [--sizes 100000,1000000] [--formats csv,tum,json]
    PYTHONPATH=src python benchmarks/bench_readers.py --src /tmp/base/src --sizes 1000000
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import machine, table, write_section  # noqa: E402
from bench_large import ROOT, timed  # noqa: E402

FORMATS = ("csv", "csv-eu", "tum", "json", "yaml")
SUFFIX = {"csv": ".csv", "csv-eu": ".csv", "tum": ".tum", "json": ".json", "yaml": ".yaml"}
KEYS = ("x", "y", "z", "qx", "qy", "qz", "qw")


def rows(n: int, seed: int = 0) -> np.ndarray:
    """``(n, 7)`` rows ``x, y, z, qx, qy, qz, qw`` of simulated robot stations."""
    sys.path.insert(0, str(ROOT / "src"))
    from handeye import se3, simulate

    T = simulate.stations(np.random.default_rng(seed), n).base_T_gripper
    return np.column_stack([T[:, :3, 3], se3.quat_from_matrix(T[:, :3, :3])])


def write(fmt: str, a: np.ndarray, path: Path) -> None:
    if fmt == "csv":
        np.savetxt(path, a, delimiter=",", fmt="%.10g", header=",".join(KEYS), comments="")
    elif fmt == "csv-eu":
        with open(path, "w") as f:
            f.write(";".join(KEYS) + "\n")
            for r in a:
                f.write(";".join(f"{v:.10g}" for v in r).replace(".", ",") + "\n")
    elif fmt == "tum":
        np.savetxt(path, np.column_stack([np.arange(len(a)) * 0.01, a]), fmt="%.10g", header=" ".join(("t", *KEYS)))
    elif fmt == "json":
        with open(path, "w") as f:
            f.write('{"units": "m", "poses": [\n')
            f.write(",\n".join(json.dumps(dict(zip(KEYS, map(float, r)))) for r in a))
            f.write("]}\n")
    else:
        with open(path, "w") as f:
            f.write("units: m\nposes:\n")
            for r in a:
                f.write("  - {" + ", ".join(f"{k}: {float(v)!r}" for k, v in zip(KEYS, r)) + "}\n")


def read_cost(path: Path, src: Path) -> tuple[float, float, float]:
    """Wall seconds, CPU seconds and peak MB of ``read_stations(path)`` with ``src`` on the path."""
    code = f"import sys; sys.path.insert(0, {str(src)!r}); from handeye.io import read_stations; read_stations({str(path)!r})"
    wall, rss, _, cpu = timed([sys.executable, "-c", code])
    return wall, cpu, rss


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", default="100000,1000000", help="stations per file, comma-separated")
    ap.add_argument("--formats", default=",".join(FORMATS), help=f"comma-separated, of {', '.join(FORMATS)}")
    ap.add_argument("--src", type=Path, help="another source tree to time as well (before/after)")
    ap.add_argument("--quick", action="store_true", help="10,000 stations, nothing written")
    args = ap.parse_args()
    sizes = [10_000] if args.quick else [int(s) for s in args.sizes.split(",")]
    formats = [f for f in args.formats.split(",") if f]
    if set(formats) - set(FORMATS):
        ap.error(f"unknown format(s) {', '.join(sorted(set(formats) - set(FORMATS)))}")
    trees = [("this tree", ROOT / "src")] + ([(f"--src {args.src}", args.src)] if args.src else [])
    out = []
    with tempfile.TemporaryDirectory() as d:
        for n in sizes:
            a = rows(n)
            for fmt in formats:
                path = Path(d) / f"robot_{fmt}{SUFFIX[fmt]}"
                write(fmt, a, path)
                mb = path.stat().st_size / 1e6
                for label, src in trees:
                    try:
                        wall, cpu, rss = read_cost(path, src)
                    except RuntimeError:        # refused (an older tree that cannot read the format)
                        wall = cpu = rss = "refused"
                    out.append([n, fmt, round(mb, 1), label, wall, cpu, rss])
                    print(n, fmt, f"{mb:.1f} MB", label, wall, cpu, rss, flush=True)
                path.unlink()
    if args.quick:
        return
    md = (f"## Pose readers on large files (benchmarks/bench_readers.py)\n\n{machine()}.  One robot file of N "
          "simulated stations read by `handeye.io.read_stations` in a fresh process under `/usr/bin/time -v` "
          "(wall time, CPU time = user + system, maximum resident set size, which includes the interpreter, "
          "numpy and scipy: about 60 MB).  `csv-eu` is the CSV as a European controller writes it: "
          "`;`-separated with decimal commas.\n\n"
          + table(["stations", "format", "file MB", "code", "wall s", "CPU s", "peak MB"], out)
          + f"\n\nRun: `PYTHONPATH=src python benchmarks/bench_readers.py --sizes {','.join(map(str, sizes))} "
          f"--formats {','.join(formats)}`.\n")
    write_section("readers", md)


if __name__ == "__main__":
    main()
