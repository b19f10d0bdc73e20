"""Large inputs: a calibration from CSV pose files of 10^4 .. 10^6 stations through the CLI.

For each size: the robot and sensor CSV files are written (simulated look-at stations with pose
noise), then ``handeye calibrate --robot R --sensor S --setup eye-in-hand -o out.yaml`` runs in a
fresh process under ``/usr/bin/time -v``, which gives the wall and CPU time and the peak memory
(maximum resident set size), once per implementation of the refinement's per-station arithmetic
(``HANDEYE_KERNELS=numpy`` and ``=numba``, :mod:`handeye.refinement._kernels`), and the two results
are compared.  Reading one file alone is timed in the same way, and the sizes of the result file
and its per-station sidecar are recorded.  Writes the section ``large`` of docs/benchmarks.md.

    PYTHONPATH=src python benchmarks/bench_large.py [--sizes 10000,100000,1000000] [--kernels numpy,numba]
    PYTHONPATH=src python benchmarks/bench_large.py --profile 100000 [--kernels numba]

``--profile N`` instead profiles ``handeye.calibrate`` in-process on N stations (cProfile,
cumulative time of its stages) and writes the section ``large-profile``: where the time goes.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
from _report import machine, table, write_section  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TARGET_S, TARGET_MB = 60.0, 2048.0


def write_files(n: int, d: Path, seed: int = 0) -> np.ndarray:
    from handeye import se3, simulate

    rng = np.random.default_rng(seed)
    st = simulate.add_noise(rng, simulate.stations(rng, n), robot_rot=1e-4, sensor_rot=1e-3, sensor_trans=1e-3)
    for name, T in (("robot", st.base_T_gripper), ("sensor", st.cam_T_target)):
        a = np.column_stack([T[:, :3, 3], se3.quat_from_matrix(T[:, :3, :3])])
        np.savetxt(d / f"{name}.csv", a, delimiter=",", fmt="%.10g", header="x,y,z,qx,qy,qz,qw", comments="")
    return st.X


def timed(cmd: list, kernels: str | None = None) -> tuple[float, float, str, float]:
    """Wall seconds, peak RSS (MB), stdout and CPU seconds (user + system) of a command run under
    /usr/bin/time -v (with ``HANDEYE_KERNELS=kernels`` when given)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    if kernels:
        env["HANDEYE_KERNELS"] = kernels
    r = subprocess.run(["/usr/bin/time", "-v", *cmd], capture_output=True, text=True, env=env)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{r.stderr[-2000:]}")
    wall = re.search(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): (\S+)", r.stderr).group(1)
    parts = [float(p) for p in wall.split(":")]
    secs = sum(p * 60 ** k for k, p in enumerate(reversed(parts)))
    rss = float(re.search(r"Maximum resident set size \(kbytes\): (\d+)", r.stderr).group(1)) / 1024
    cpu = sum(float(re.search(rf"{k} time \(seconds\): (\S+)", r.stderr).group(1)) for k in ("User", "System"))
    return secs, rss, r.stdout, cpu


#: The stages of calibrate reported by --profile: (label, module file, function name).
STAGES = [("calibrate (total)", "calibration.py", "calibrate"),
          ("reading both CSV files", "poses.py", "read_poses"),
          ("pose validation (check_poses)", "se3/__init__.py", "check_poses"),
          ("motions (motions.build)", "motions.py", "build"),
          ("closed form + Lemma 2 checks (_solve_axxb)", "solve.py", "_solve_axxb"),
          ("observability (sigma_min_G)", "diagnostics.py", "sigma_min_G"),
          ("ML refinement and covariance (refine)", "refinement/solver.py", "refine"),
          ("  REML and Kenward-Roger sums (_column_sums, kenward_roger_sum)", "refinement/variance.py",
           "_column_sums|kenward_roger_sum"),
          ("  residual covariances and their factors (_factor_components, component_covariance, _factor)",
           "refinement/variance.py", "_factor_components|component_covariance|_factor"),
          ("  Gauss-Newton sums (_weighted_sums)", "refinement/variance.py", "_weighted_sums"),
          ("  residuals and Jacobians (_model, _residual_vectors)", "refinement/model.py", "_model|_residual_vectors")]


def profile(n: int, kernels: str) -> None:
    import cProfile
    import pstats
    import resource
    import warnings

    os.environ["HANDEYE_KERNELS"] = kernels
    from handeye import calibrate
    from handeye.io import read_poses

    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        write_files(n, d)
        pr = cProfile.Profile()
        pr.enable()
        t0 = time.perf_counter()
        G = read_poses(d / "robot.csv").poses
        C = read_poses(d / "sensor.csv").poses
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            calibrate(G, C)
        wall = time.perf_counter() - t0
        pr.disable()
    st = pstats.Stats(pr).stats
    rows = []
    for label, mod, names in STAGES:
        # cumulative time of the outermost calls only (the functions of a stage call each other)
        cum = sum(v[3] for (f, _, fn), v in st.items() if f.endswith(mod) and fn in names.split("|")
                  and not any(cf.endswith(mod) and cfn in names.split("|") for (cf, _, cfn) in v[4]))
        rows.append([label, round(cum, 2), f"{100 * cum / wall:.0f}%"])
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    md = f"""## Large inputs: where the time goes (benchmarks/bench_large.py --profile {n} --kernels {kernels})

{machine()}.  {n:,} stations read from CSV and calibrated with the defaults
(`HANDEYE_KERNELS={kernels}`), in one process under cProfile (which adds overhead; the shares are
what matter): {wall:.1f} s in all, peak memory {rss:.0f} MB.  Cumulative seconds per stage (nested
stages are indented and included in their parent):

{table(["stage", "s", "share"], rows)}

The refinement's per-station work is in the four stages indented under it (each is one numpy
function with a numba kernel behind it, `handeye.refinement._kernels`; with numba the first
kernel call, in the residuals and Jacobians, includes numba's import and the load of the cached
compiled kernels, about 0.5 s); the REML sums
(`_column_sums`: per station the 12 x 12 and 12 x p blocks `U`, `Y` and `Y H^-1 Y^T` of the
noise Jacobians' columns, some 5,000 multiply-adds) are the largest.  No per-component or
`(N, 12, 12)` array is formed: the memory of the refinement is a few `(N, 6, 12)` arrays.
"""
    write_section("large-profile", md)
    print(md)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", default="10000,100000,1000000")
    ap.add_argument("--kernels", default="numpy,numba",
                    help="HANDEYE_KERNELS values to run the calibration with, comma separated (default numpy,numba)")
    ap.add_argument("--profile", type=int, metavar="N", help="profile calibrate on N stations instead")
    args = ap.parse_args()
    kernels = [k.strip() for k in args.kernels.split(",") if k.strip()]
    if args.profile:
        profile(args.profile, kernels[-1])
        return
    sizes = [int(s) for s in args.sizes.split(",")]
    rows = []
    py = sys.executable
    from handeye import se3
    from handeye.io import read_result

    for n in sizes:
        with tempfile.TemporaryDirectory() as tmp:
            d = Path(tmp)
            t0 = time.perf_counter()
            X = write_files(n, d)
            t_gen = time.perf_counter() - t0
            mb_in = (d / "robot.csv").stat().st_size / 1e6
            t_read, rss_read, _, _ = timed([py, "-c", "import sys; from handeye.io import read_poses; "
                                                      f"read_poses(sys.argv[1])", str(d / "robot.csv")])
            first = None
            for k in kernels:
                out = d / f"out_{k}.yaml"
                cmd = [py, "-m", "handeye", "calibrate", "--robot", str(d / "robot.csv"), "--sensor",
                       str(d / "sensor.csv"), "--setup", "eye-in-hand", "-o", str(out), "-q"]
                t_cal, rss_cal, _, cpu_cal = timed(cmd, k)
                side = Path(str(out) + ".stations.npz")
                res = read_result(out)
                Xk = np.array(res["X"]["matrix"])
                cov = np.array(res["uncertainty"]["X"]["covariance"])
                e_rot, e_mm = se3.pose_error(Xk, X)
                if first is None:
                    first, diff = (Xk, cov), "-"
                else:
                    dX = float(np.max(np.abs(Xk - first[0])))
                    dC = float(np.max(np.abs(cov - first[1])) / np.max(np.abs(first[1])))
                    diff = f"X {dX:.1e}, cov {dC:.1e}"
                rows.append([n, k, round(mb_in, 1), round(t_read, 2), round(rss_read), round(t_cal, 1), round(cpu_cal, 1),
                             round(rss_cal), round(out.stat().st_size / 1e3, 1),
                             round(side.stat().st_size / 1e6, 1) if side.exists() else 0, float(e_rot), float(e_mm), diff])
                print(rows[-1], f"(files written in {t_gen:.1f} s)", flush=True)
    verdicts = []
    for k in kernels:
        mine = [r for r in rows if r[1] == k]
        big = mine[-1]
        v = (f"{big[0]:,} stations, `HANDEYE_KERNELS={k}`: {big[5]:.1f} s wall ({big[6]:.1f} s CPU) and {big[7]:.0f} MB "
             f"peak (target: under {TARGET_S:.0f} s and {TARGET_MB:.0f} MB): "
             + ("met" if big[5] < TARGET_S and big[7] < TARGET_MB else "NOT met"))
        if len(mine) >= 2:
            a, b = mine[-2], mine[-1]
            k_t = np.log(b[6] / a[6]) / np.log(b[0] / a[0])
            k_m = np.log(b[7] / a[7]) / np.log(b[0] / a[0])
            v += (f"; from {a[0]:,} to {b[0]:,} stations the CPU time grows as N^{k_t:.2f} and the peak memory as "
                  f"N^{k_m:.2f}")
        verdicts.append(v + ".")
    md = f"""## Large inputs (benchmarks/bench_large.py)

{machine()}.  Command per size: `handeye calibrate --robot robot.csv --sensor sensor.csv --setup eye-in-hand -o out.yaml -q`
in a fresh process under `/usr/bin/time -v` (wall time, CPU time = user + system, maximum resident
set size), once per implementation of the refinement's per-station arithmetic
(`HANDEYE_KERNELS=numpy` or `=numba`; the default, `auto`, takes numba from 10,000 stations when it
is installed, `pip install "handeye[fast]"`); "read" is `handeye.io.read_poses` of one file alone,
the same way; "vs first" compares the result with the first row of its size (largest difference
of X's matrix entries, relative difference of X's covariance).  Stations: simulated look-at views
with noise (robot 1e-4 rad, sensor 1e-3 rad / 1 mm), CSV `x,y,z,qx,qy,qz,qw` with 10 digits.
Default options (auto pairing, maximum-likelihood refinement and covariance).

{table(["stations", "kernels", "CSV MB (each)", "read s", "read MB", "calibrate s", "calibrate CPU s", "calibrate MB",
        "result kB", "sidecar MB", "X error deg", "X error mm", "vs first"], rows)}

{" ".join(verdicts)}

How the work scales: reading is one vectorized `numpy.loadtxt` pass per file after the header is
validated (the exact line-by-line parser runs only to name a bad line), linear in N with memory
about 5 x the file size; the validation of the poses is vectorized; every step of the calibration
does work linear in N (motions, closed form, per-station refinement).  The refinement's
per-station arithmetic (model and Jacobians, the factors of the residual covariances, the
Gauss-Newton and REML sums) runs in numpy's batched small-matrix products or, with numba, in
compiled station-by-station loops that form no `(N, 12, 12)` temporaries (the profile section
below says where the time goes); results with more than 10,000 stations keep their per-station
arrays in a binary sidecar `out.yaml.stations.npz` (stated in the file's `stations_file` section),
so the YAML stays a few kB.  Run: `PYTHONPATH=src python benchmarks/bench_large.py --sizes {args.sizes} --kernels {args.kernels}`.
"""
    write_section("large", md)
    print("\n".join(verdicts))


if __name__ == "__main__":
    main()
