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

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import se3
from ..errors import InputFileError, PoseError
from ..se3 import interpolate  # noqa: F401  (re-exported: handeye.io.interpolate)
from .poses import MAX_ANGLE, MAX_STAMP, UNITS, _number, _value, file_state, read_bytes, read_poses, read_text


@dataclass
class Trajectory:
    """Poses ``(N, 4, 4)`` in metres with increasing stamps ``(N,)`` in seconds."""

    stamps: np.ndarray
    poses: np.ndarray
    source: str
    name: str = "poses"
    lines: list = field(default_factory=list)
    how: dict = field(default_factory=dict)     # how the file was read (handeye.io.poses.describe)

    def __len__(self) -> int:
        return len(self.stamps)

    @property
    def span(self) -> tuple[float, float]:
        return float(self.stamps[0]), float(self.stamps[-1])


def _finish(stamps, poses, path, name, lines, units="m", how=None) -> Trajectory:
    """Validate, sort by time, reject duplicate stamps, scale to metres."""
    stamps = np.asarray(stamps, dtype=float)
    T = np.asarray(poses, dtype=float)
    if len(stamps) == 0:
        raise InputFileError(path, f"{name}: no poses found")

    def line(k):
        return lines[k] if lines and isinstance(lines[k], int) else None

    def label(k):
        return "" if not lines or isinstance(lines[k], int) else f"{lines[k]}: "

    bad = ~np.isfinite(stamps) | (np.abs(stamps) > MAX_STAMP)
    if bad.any():
        k = int(np.argmax(bad))
        why = "is not finite" if not np.isfinite(stamps[k]) else f"is not in seconds (beyond {MAX_STAMP:g} s; nanoseconds?)"
        raise InputFileError(path, f"{label(k)}{name}: stamp {stamps[k]} {why}", line(k))
    if units != "m":
        T = T.copy()
        T[:, :3, 3] *= UNITS[units]
    try:
        T = se3.check_poses(T, name)            # a checked copy
    except PoseError as e:
        k = e.index if isinstance(e.index, int) else None
        raise InputFileError(path, f"{label(k) if k is not None else ''}{name}: {e.defect}",
                             line(k) if k is not None else None) from None
    if not (np.diff(stamps) > 0).all():          # sorted already (the common case): no reordered copies
        order = np.argsort(stamps, kind="stable")
        stamps, T = stamps[order], T[order]
        lines = [lines[k] for k in order] if lines else []
    dup = np.flatnonzero(np.diff(stamps) <= 0)
    if dup.size:
        k = int(dup[0]) + 1
        raise InputFileError(path, f"{name}: stamp {stamps[k]!r} occurs twice; stamps must be unique",
                             lines[k] if lines and isinstance(lines[k], int) else None)
    return Trajectory(stamps, T, str(path), name, lines, dict(how or {}))


def _how(layout: str, rotation: str, u: str, given) -> dict:
    """How a stream file was read (the keys of :func:`handeye.io.poses.describe`)."""
    return {"layout": layout, "rotation": rotation, "units": u, "units_from": "given" if given else "default"}


def _check_units(path, units) -> str:
    u = units or "m"
    if not isinstance(u, str) or u not in UNITS:
        raise InputFileError(path, f"units {u!r} not understood; use 'm' or 'mm'")
    return u


TUM_COLS = ("t", "x", "y", "z", "qx", "qy", "qz", "qw")


def _tum_table(data: bytes, path):
    """Rows of 8 finite numbers and their line numbers: one vectorized pass over the file's bytes
    (:func:`handeye.io._text._fast_rows`) when the fields are separated by whitespace, else (or to
    name a bad line) the exact line parser."""
    from ._text import _fast_rows, _scan_head

    first, _, start, _, _ = _scan_head(data)
    if first is None:
        raise InputFileError(path, "no poses found (the file is empty or all comments)")
    if b"," not in data[start:]:
        fast = _fast_rows(data, start, first, 8, None, False)
        if fast is not None:
            return fast
    rows, lines = [], []
    for lineno, raw in enumerate(data[start:].decode("utf-8").splitlines(), first):
        s = raw.split("#", 1)[0].replace(",", " ").split()
        if not s:
            continue
        if len(s) != 8:
            raise InputFileError(path, f"a TUM line has 8 numbers (t x y z qx qy qz qw), found {len(s)}", lineno)
        rows.append([_number(v, path, lineno, c) for v, c in zip(s, TUM_COLS)])
        lines.append(lineno)
    return np.array(rows, dtype=float).reshape(-1, 8), lines


def read_tum(path, *, units: str | None = None, name: str = "poses") -> Trajectory:
    """Read a TUM trajectory ``t x y z qx qy qz qw`` (seconds, metres unless ``units="mm"``)."""
    path = Path(path)
    if file_state(path) != "file":
        raise InputFileError(str(path)[:200], "no such file")
    u = _check_units(path, units)
    a, lines = _tum_table(read_bytes(path), path)
    try:
        T = se3.poses_from_quat_rows(a[:, 1:], name)
    except PoseError as e:
        raise InputFileError(path, f"{e.defect}; TUM lines are t x y z qx qy qz qw", lines[e.index]) from None
    return _finish(a[:, 0], T, path, name, lines, u, _how("tum (t,x,y,z,qx,qy,qz,qw)", "quaternion qx, qy, qz, qw "
                                                          "(scalar last)", u, units))


def _is_float(v) -> bool:
    try:
        float(v)
        return True
    except ValueError:
        return False


def _visp_rows(data, path) -> np.ndarray:
    """ViSP ``data:`` as rows of 6 checked numbers (a 6x1 column is one pose)."""
    if not isinstance(data, list) or not data:
        raise InputFileError(path, "'data' must be rows of 6 numbers [tx, ty, tz, tux, tuy, tuz]")
    if all(isinstance(r, list) and len(r) == 1 for r in data) and len(data) == 6:
        data = [[r[0] for r in data]]          # vpPoseVector::saveYAML: one pose as a column
    elif not isinstance(data[0], list):
        data = [data]
    rows = []
    for k, r in enumerate(data):
        if not isinstance(r, list) or len(r) != 6:
            raise InputFileError(path, f"data row {k}: 'data' must be rows of 6 numbers [tx, ty, tz, tux, tuy, tuz], got {r!r:.60}")
        rows.append([_value(v, path, f"data row {k}", c) for v, c in zip(r, ("tx", "ty", "tz", "tux", "tuy", "tuz"))])
    a = np.array(rows, dtype=float)
    # the norm of the clipped vector: no overflow, and above the limit exactly when the norm is
    n = np.linalg.norm(np.clip(a[:, 3:], -2 * MAX_ANGLE["rad"], 2 * MAX_ANGLE["rad"]), axis=1)
    if (n > MAX_ANGLE["rad"]).any():
        k = int(np.argmax(n > MAX_ANGLE["rad"]))
        raise InputFileError(path, f"data row {k}: theta-u angle {n[k]:g} rad is implausibly large")
    return a


def read_visp(path, *, units: str | None = None, name: str = "poses") -> Trajectory:
    """Read ViSP pose-vector YAML (``data:`` rows ``[tx, ty, tz, tux, tuy, tuz]``, theta-u in radians).

    Translations are in metres unless the file says ``units: mm`` (or ``m``) or the caller gives
    ``units``; a file and a caller that disagree, or units other than ``m`` and ``mm``, are refused.
    """
    path = Path(path)
    if file_state(path) != "file":
        raise InputFileError(str(path)[:200], "no such file")
    given = _check_units(path, units) if units is not None else None
    from ._yaml import load

    doc = load(read_text(path), path)
    if not isinstance(doc, dict) or "data" not in doc:
        raise InputFileError(path, "a ViSP pose-vector file needs a 'data:' key")
    file_units = doc.get("units")
    if file_units is not None and (not isinstance(file_units, str) or file_units not in UNITS):
        raise InputFileError(path, f"units: {file_units!r:.40} not understood; use 'm' or 'mm'")
    if given is not None and file_units is not None and given != file_units:
        raise InputFileError(path, f"the file says units {file_units!r} but {given!r} was requested")
    u = given or file_units or "m"
    data = _visp_rows(doc["data"], path)
    T = se3.make(se3.exp_so3(data[:, 3:]), data[:, :3])
    stamps = doc.get("stamps")
    if stamps is None:
        stamps = np.arange(len(data), dtype=float)
    else:
        if not isinstance(stamps, list):
            raise InputFileError(path, f"'stamps' must be a list of numbers (seconds), one per data row, got {stamps!r:.40}")
        if len(stamps) != len(data):
            raise InputFileError(path, f"'stamps' has {len(stamps)} entries for {len(data)} data rows")
        stamps = [_value(v, path, f"stamps[{k}]", "stamp") for k, v in enumerate(stamps)]
    how = {"layout": "visp pose vector (tx,ty,tz,tux,tuy,tuz)", "rotation": "theta-u (axis times angle), radians",
           "units": u, "units_from": "given" if given else "file" if file_units else "default"}
    return _finish(stamps, T, path, name, [f"data row {k}" for k in range(len(data))], u, how)


def _natural_key(p: Path):
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", p.name)]


def visp_series_files(spec) -> list:
    """The files of ViSP's one-file-per-station pose vectors (``pose_fPe_1.yaml``, ...), given as a
    directory or a glob, sorted by their number (``pose_10`` after ``pose_9``)."""
    import glob

    spec = str(spec)
    p = Path(spec)
    if p.is_dir():
        files = sorted([f for f in p.iterdir() if f.suffix.lower() in (".yaml", ".yml") and f.is_file()],
                       key=_natural_key)
        prefixes = sorted({re.sub(r"\d+", "#", f.stem) for f in files})
        if len(prefixes) > 1:
            raise InputFileError(p, f"the directory holds pose files of several kinds ({', '.join(prefixes)}); "
                                    f"give a glob such as '{p / (prefixes[0].replace('#', '*') + '.yaml')}'")
    else:
        files = sorted((Path(f) for f in glob.glob(spec) if Path(f).is_file()), key=_natural_key)
    if not files:
        raise InputFileError(spec, "no ViSP pose files match (a directory or a glob such as 'data/pose_fPe_*.yaml')")
    nums = [re.findall(r"\d+", f.stem) for f in files]
    if all(nums):
        last = [int(n[-1]) for n in nums]
        dup = [f.name for f, n in zip(files, last) if last.count(n) > 1]
        if dup:
            raise InputFileError(spec, f"files {', '.join(dup[:4])} carry the same station number")
    return files


@dataclass
class Series:
    """Station poses of a one-file-per-station ViSP series, in the order of the files' numbers."""

    files: list                 # Path per station
    numbers: list | None        # the station number in each file name (None: not every name has one)
    poses: np.ndarray           # (N, 4, 4), metres
    how: dict = field(default_factory=dict)


def _station_number(f: Path) -> int | None:
    nums = re.findall(r"\d+", f.stem)
    return int(nums[-1]) if nums else None


def read_series(spec, *, units: str | None = None, name: str = "poses") -> Series:
    """A :class:`Series` of ViSP pose-vector files, one pose per file (see :func:`visp_series_files`)."""
    files = visp_series_files(spec)
    poses, units_read, how = [], [], {}
    for f in files:
        traj = read_visp(f, units=units, name=name)
        if len(traj) != 1:
            raise InputFileError(f, f"holds {len(traj)} poses; a one-file-per-station series needs one per file")
        poses.append(traj.poses[0])
        units_read.append(traj.how["units"])
        how = traj.how
    numbers = [_station_number(f) for f in files]
    how = {**how, "units": ",".join(sorted(set(units_read))), "series": f"{len(files)} files, in the order of the "
           "station numbers in their names"}
    return Series(files, numbers if all(n is not None for n in numbers) else None, np.stack(poses), how)


def pair_series(robot: Series, sensor: Series, robot_spec, sensor_spec) -> tuple[np.ndarray, np.ndarray]:
    """The station indices ``(i_robot, i_sensor)`` that pair two series by the station number in
    their file names (``pose_rPe_3.yaml`` with ``pose_cPo_3.yaml``), in the robot series' order.

    Raises :class:`InputFileError` naming a file without a number, or a file whose number the
    other series does not have (duplicates are refused by :func:`visp_series_files`)."""
    for s in (robot, sensor):
        if s.numbers is None:
            f = next(f for f in s.files if _station_number(f) is None)
            raise InputFileError(f, "carries no station number in its name: two ViSP series are paired by the "
                                    "station number in their file names (pose_rPe_3.yaml with pose_cPo_3.yaml)")
    at = {n: k for k, n in enumerate(sensor.numbers)}
    for s, other, spec in ((robot, sensor, sensor_spec), (sensor, robot, robot_spec)):
        have = set(other.numbers)
        for f, n in zip(s.files, s.numbers):
            if n not in have:
                raise InputFileError(f, f"station {n} has no file in {str(spec)[:200]} (its station numbers: "
                                        f"{_numbers_text(other.numbers)}); every station needs a robot and a sensor "
                                        "file with the same number")
    i_robot = np.arange(len(robot.numbers))
    return i_robot, np.array([at[n] for n in robot.numbers])


def _numbers_text(nums) -> str:
    s = sorted(nums)
    return ", ".join(map(str, s)) if len(s) <= 8 else f"{', '.join(map(str, s[:4]))}, ..., {s[-1]}"


def read_visp_series(spec, *, units: str | None = None, name: str = "poses") -> np.ndarray:
    """Station poses ``(N, 4, 4)`` from ViSP pose-vector files, one per station (see
    :func:`visp_series_files`), in the order of their numbers."""
    return read_series(spec, units=units, name=name).poses


def is_series(path) -> bool:
    """A directory or a glob pattern that is not itself a file."""
    state = file_state(path)
    return state == "dir" or (state == "missing" and any(ch in str(path) for ch in "*?["))


def _head(path: Path, n: int) -> str:
    """The first ``n`` bytes of a file as text, to tell its format (the file is read and checked
    in full by its reader)."""
    try:
        with open(path, "rb") as f:
            data = f.read(n)
    except OSError as e:
        raise InputFileError(path, f"cannot read: {e.strerror or e}") from None
    return data.decode("utf-8", errors="replace").lstrip("\ufeff")


def _looks_like_visp(path: Path) -> bool:
    if path.suffix.lower() not in (".yaml", ".yml"):
        return False
    head = _head(path, 4000)
    return any(line.startswith("data:") for line in head.splitlines()) and "poses:" not in head


def _looks_like_tum(path: Path) -> bool:
    if path.suffix.lower() == ".tum":
        return True
    if path.suffix.lower() != ".txt":
        return False
    from ._text import _scan_head

    _, first, _, _, _ = _scan_head(_head(path, 100_000))
    s = (first or "").split()
    return len(s) == 8 and all(_is_float(v) for v in s)


def read_trajectory(path, *, units: str | None = None, name: str = "poses", format: str | None = None) -> Trajectory:
    """Read a time-stamped pose stream, the format chosen by ``format`` or by the file.

    ``format`` is ``"tum"``, ``"visp"`` or ``"poses"`` (a :func:`read_poses` file with a
    ``stamp`` column); None picks by extension and content.
    """
    path = Path(path)
    state = file_state(path)
    if state != "file":
        raise InputFileError(str(path)[:200], "no such file" if state == "missing" else "is not a file"
                             if state in ("dir", "other") else state)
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
                                   "(or give stations, one row per station, without sync=True)")
    return _finish(pf.stamps, pf.poses, path, name, pf.lines, "m", pf.how)


def write_tum(path, traj: Trajectory) -> None:
    """Write a trajectory as TUM text (seconds, metres, quaternion x y z w)."""
    from .atomic import atomic_write

    rows = np.column_stack([traj.stamps, se3.pose_rows(traj.poses)])
    body = "\n".join(" ".join(repr(float(v)) for v in r) for r in rows)
    atomic_write(path, f"# {traj.name}: timestamp[s] tx ty tz[m] qx qy qz qw\n{body}\n")


def read_stations(path, *, units: str | None = None, name: str = "poses", orthonormalize: bool = False,
                  return_how: bool = False):
    """Station poses ``(N, 4, 4)`` in metres from any supported file, in file order.

    TUM and ViSP pose-vector files are accepted as station lists too (TUM rows in stamp
    order); everything else goes to :func:`handeye.io.read_poses`.  With ``return_how``, also
    how the file was read (:func:`handeye.io.poses.describe`: layout, rotation convention, units).
    """
    if is_series(path):
        s = read_series(path, units=units, name=name)
        return (s.poses, s.how) if return_how else s.poses
    path = Path(path)
    if file_state(path) == "file" and (_looks_like_tum(path) or _looks_like_visp(path)):
        traj = read_trajectory(path, units=units, name=name)
        return (traj.poses, traj.how) if return_how else traj.poses
    pf = read_poses(path, units=units, name=name, orthonormalize=orthonormalize)
    return (pf.poses, pf.how) if return_how else pf.poses
