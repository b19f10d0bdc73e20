"""Time-stamped pose streams: TUM trajectories, stamped pose files, ViSP pose-vector YAML.

A :class:`Trajectory` is a stream of poses with stamps in seconds, in metres, sorted by time;
it is what :mod:`handeye.timesync` aligns.  Station files without stamps stay with
:func:`handeye.io.read_poses`.

TUM (``.tum``, or ``.txt`` with 8 columns)
    ``timestamp tx ty tz qx qy qz qw`` separated by spaces, ``#`` comments (Sturm et al. 2012,
    the TUM RGB-D benchmark format); quaternions scalar-last.
Stamped pose files (``.csv``, ``.json``, ``.yaml``)
    The formats of :mod:`handeye.io.poses` with a ``stamp`` (or ``time``/``timestamp``) column.
ViSP pose-vector YAML
    ``data:`` holding either rows ``[tx, ty, tz, tux, tuy, tuz]`` (one pose each) or the six
    one-element rows ``vpPoseVector::saveYAML`` writes for a single pose.  ``theta-u`` is the
    rotation vector (axis times angle, radians).  Optional ``stamps:`` list; otherwise the
    poses are stations in file order (stamps 0, 1, 2, ...).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from .. import se3
from ..errors import HandEyeError, InputFileError, PoseError
from .poses import QUAT_NORM_TOL, UNITS, read_poses


@dataclass
class Trajectory:
    """Poses ``(N, 4, 4)`` in metres with increasing stamps ``(N,)`` in seconds."""

    stamps: np.ndarray
    poses: np.ndarray
    source: str
    name: str = "poses"
    lines: list = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.stamps)

    @property
    def span(self) -> tuple[float, float]:
        return float(self.stamps[0]), float(self.stamps[-1])


def interpolate(stamps, poses, t, *, name: str = "poses") -> np.ndarray:
    """Poses at times ``t``: SLERP for rotation, linear for translation.

    Raises
    ------
    HandEyeError
        If any ``t`` lies outside ``[stamps[0], stamps[-1]]`` (no extrapolation).
    """
    s, T = np.asarray(stamps, dtype=float), np.asarray(poses, dtype=float)
    if s.ndim != 1 or T.shape != (len(s), 4, 4) or len(s) < 2 or (np.diff(s) <= 0).any():
        raise HandEyeError(f"{name}: interpolation needs at least 2 poses (N, 4, 4) with strictly increasing stamps")
    t = np.asarray(t, dtype=float)
    eps = 1e-9 * max(1.0, abs(s[-1]))
    if t.size and (t.min() < s[0] - eps or t.max() > s[-1] + eps):
        raise HandEyeError(f"{name}: cannot interpolate at t = {t.min():.6f}..{t.max():.6f} s outside the "
                           f"stream's time range {s[0]:.6f}..{s[-1]:.6f} s")
    tc = np.clip(t, s[0], s[-1])
    R = Slerp(s, Rotation.from_matrix(T[:, :3, :3]))(tc.ravel()).as_matrix().reshape(t.shape + (3, 3))
    p = np.stack([np.interp(tc, s, T[:, k, 3]) for k in range(3)], -1)
    return se3.make(R, p)


def _finish(stamps, poses, path, name, lines, units="m") -> Trajectory:
    """Validate, sort by time, reject duplicate stamps, scale to metres."""
    stamps = np.asarray(stamps, dtype=float)
    T = np.asarray(poses, dtype=float)
    if len(stamps) == 0:
        raise InputFileError(path, f"{name}: no poses found")
    if not np.isfinite(stamps).all():
        k = int(np.argmax(~np.isfinite(stamps)))
        raise InputFileError(path, f"{name}: stamp {stamps[k]} is not finite", lines[k] if lines else None)
    try:
        T = se3.check_poses(T, name)
    except PoseError as e:
        where = lines[e.index] if isinstance(e.index, int) and lines else None
        raise InputFileError(path, f"{name}: {e.defect}", where if isinstance(where, int) else None) from None
    order = np.argsort(stamps, kind="stable")
    stamps, T = stamps[order], T[order]
    lines = [lines[k] for k in order] if lines else []
    dup = np.flatnonzero(np.diff(stamps) <= 0)
    if dup.size:
        k = int(dup[0]) + 1
        raise InputFileError(path, f"{name}: stamp {stamps[k]!r} occurs twice; stamps must be unique",
                             lines[k] if lines and isinstance(lines[k], int) else None)
    T[:, :3, 3] *= UNITS[units]
    return Trajectory(stamps, T, str(path), name, lines)


def _check_units(path, units) -> str:
    u = units or "m"
    if u not in UNITS:
        raise InputFileError(path, f"units {u!r} not understood; use 'm' or 'mm'")
    return u


def read_tum(path, *, units: str | None = None, name: str = "poses") -> Trajectory:
    """Read a TUM trajectory ``t x y z qx qy qz qw`` (seconds, metres unless ``units="mm"``)."""
    path = Path(path)
    if not path.is_file():
        raise InputFileError(path, "no such file")
    u = _check_units(path, units)
    rows, lines = [], []
    for lineno, raw in enumerate(path.read_text().splitlines(), 1):
        s = raw.split("#", 1)[0].replace(",", " ").split()
        if not s:
            continue
        if len(s) != 8:
            raise InputFileError(path, f"a TUM line has 8 numbers (t x y z qx qy qz qw), found {len(s)}", lineno)
        try:
            rows.append([float(v) for v in s])
        except ValueError:
            bad = next(v for v in s if not _is_float(v))
            raise InputFileError(path, f"{bad!r} is not a number", lineno) from None
        lines.append(lineno)
    if not rows:
        raise InputFileError(path, "no poses found (the file is empty or all comments)")
    a = np.array(rows)
    q = a[:, 4:8]
    n = np.linalg.norm(q, axis=1)
    bad = np.abs(n - 1.0) > QUAT_NORM_TOL
    if bad.any():
        k = int(np.argmax(bad))
        raise InputFileError(path, f"quaternion (qx, qy, qz, qw) = {q[k].tolist()} has norm {n[k]:.6g}, not 1; "
                                   "TUM lines are t x y z qx qy qz qw", lines[k])
    T = se3.make(se3.matrix_from_quat(q / n[:, None]), a[:, 1:4])
    return _finish(a[:, 0], T, path, name, lines, u)


def _is_float(v) -> bool:
    try:
        float(v)
        return True
    except ValueError:
        return False


def read_visp(path, *, units: str | None = None, name: str = "poses") -> Trajectory:
    """Read ViSP pose-vector YAML (``data:`` rows ``[tx, ty, tz, tux, tuy, tuz]``, theta-u in radians)."""
    path = Path(path)
    if not path.is_file():
        raise InputFileError(path, "no such file")
    u = _check_units(path, units)
    from ._yaml import load

    doc = load(path.read_text(), path)
    if not isinstance(doc, dict) or "data" not in doc:
        raise InputFileError(path, "a ViSP pose-vector file needs a 'data:' key")
    try:
        data = np.asarray(doc["data"], dtype=float)
    except (TypeError, ValueError):
        raise InputFileError(path, "'data' must be rows of 6 numbers [tx, ty, tz, tux, tuy, tuz]") from None
    if data.ndim == 2 and data.shape == (6, 1):      # vpPoseVector::saveYAML: one pose as a column
        data = data.T
    if data.ndim == 1 and data.size == 6:
        data = data[None]
    if data.ndim != 2 or data.shape[1] != 6:
        raise InputFileError(path, f"'data' must be rows of 6 numbers [tx, ty, tz, tux, tuy, tuz], got shape {data.shape}")
    if not np.isfinite(data).all():
        k = int(np.argmax(~np.isfinite(data).all(axis=1)))
        raise InputFileError(path, f"data row {k} contains NaN or infinity")
    T = se3.make(Rotation.from_rotvec(data[:, 3:]).as_matrix(), data[:, :3])
    stamps = doc.get("stamps", np.arange(len(data), dtype=float))
    if len(stamps) != len(data):
        raise InputFileError(path, f"'stamps' has {len(stamps)} entries for {len(data)} data rows")
    return _finish(stamps, T, path, name, [f"data row {k}" for k in range(len(data))], u)


def _looks_like_visp(path: Path) -> bool:
    if path.suffix.lower() not in (".yaml", ".yml"):
        return False
    head = path.read_text()[:4000]
    return any(line.startswith("data:") for line in head.splitlines()) and "poses:" not in head


def _looks_like_tum(path: Path) -> bool:
    if path.suffix.lower() == ".tum":
        return True
    if path.suffix.lower() != ".txt":
        return False
    for raw in path.read_text().splitlines():
        s = raw.split("#", 1)[0].split()
        if s:
            return len(s) == 8 and all(_is_float(v) for v in s)
    return False


def read_trajectory(path, *, units: str | None = None, name: str = "poses", format: str | None = None) -> Trajectory:
    """Read a time-stamped pose stream, the format chosen by ``format`` or by the file.

    ``format`` is ``"tum"``, ``"visp"`` or ``"poses"`` (a :func:`read_poses` file with a
    ``stamp`` column); None picks by extension and content.
    """
    path = Path(path)
    if not path.is_file():
        raise InputFileError(path, "no such file" if not path.exists() else "is not a file")
    if format is None:
        format = "tum" if _looks_like_tum(path) else "visp" if _looks_like_visp(path) else "poses"
    if format == "tum":
        return read_tum(path, units=units, name=name)
    if format == "visp":
        return read_visp(path, units=units, name=name)
    if format != "poses":
        raise InputFileError(path, f"unknown trajectory format {format!r}; use 'tum', 'visp' or 'poses'")
    pf = read_poses(path, units=units, name=name)
    if pf.stamps is None:
        raise InputFileError(path, f"{name}: no 'stamp' column; time alignment needs stamped poses "
                                   "(or give stations, one row per station, without --sync)")
    T = pf.poses.copy()
    T[:, :3, 3] /= UNITS[pf.units]      # _finish scales again
    return _finish(pf.stamps, T, path, name, pf.lines, pf.units)


def write_tum(path, traj: Trajectory) -> None:
    """Write a trajectory as TUM text (seconds, metres, quaternion x y z w)."""
    from .results import atomic_write

    q = se3.quat_from_matrix(traj.poses[:, :3, :3])
    t = traj.poses[:, :3, 3]
    rows = np.column_stack([traj.stamps, t, q])
    body = "\n".join(" ".join(repr(float(v)) for v in r) for r in rows)
    atomic_write(path, f"# {traj.name}: timestamp[s] tx ty tz[m] qx qy qz qw\n{body}\n")


def read_stations(path, *, units: str | None = None, name: str = "poses", orthonormalize: bool = False) -> np.ndarray:
    """Station poses ``(N, 4, 4)`` in metres from any supported file, in file order.

    TUM and ViSP pose-vector files are accepted as station lists too (TUM rows in stamp
    order); everything else goes to :func:`handeye.io.read_poses`.
    """
    path = Path(path)
    if path.is_file() and (_looks_like_tum(path) or _looks_like_visp(path)):
        return read_trajectory(path, units=units, name=name).poses
    return read_poses(path, units=units, name=name, orthonormalize=orthonormalize).poses
