"""Reading pose files: CSV, JSON and YAML, one pose per station, in station order.

CSV
    ``#`` starts a comment.  Either a header naming the columns ``x,y,z,qx,qy,qz,qw``
    (scalar-last quaternion; optional ``stamp`` and ``id`` columns are kept as metadata), or
    ``m00,m01,...,m33`` (row-major 4x4), or no header and 16 numbers per row (row-major 4x4).
JSON / YAML
    ``{"units": "m" | "mm", "poses": [...]}`` or a bare list; each pose is
    ``{"x":..,"y":..,"z":..,"qx":..,"qy":..,"qz":..,"qw":..}``, ``{"matrix": [[4x4]]}``, a 4x4
    nested list, or 16 numbers.

Translations are in metres unless the file (``units`` key) or the caller says millimetres.
Quaternions must have unit norm within :data:`QUAT_NORM_TOL` (they are then normalized, since
files store a limited number of digits); every other defect raises :class:`InputFileError`
naming the file and line (CSV) or pose index (JSON/YAML).
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import se3
from ..errors import InputFileError, PoseError

QUAT_NORM_TOL = 1e-3
UNITS = {"m": 1.0, "mm": 1e-3}
POSE_COLS = ("x", "y", "z", "qx", "qy", "qz", "qw")
MATRIX_COLS = tuple(f"m{i}{j}" for i in range(4) for j in range(4))


@dataclass
class PoseFile:
    """Poses read from a file, in metres, with where each came from."""

    path: str
    poses: np.ndarray                      # (N, 4, 4), metres
    units: str                             # units the file was written in
    lines: list = field(default_factory=list)   # CSV line number (or pose index) per pose
    stamps: np.ndarray | None = None
    ids: list | None = None


def _pose_from_quat(vals, where, path) -> np.ndarray:
    x, y, z, qx, qy, qz, qw = vals
    q = np.array([qx, qy, qz, qw], dtype=float)
    n = np.linalg.norm(q)
    if not np.isfinite(q).all() or abs(n - 1.0) > QUAT_NORM_TOL:
        raise InputFileError(path, f"quaternion (qx, qy, qz, qw) = {q.tolist()} has norm {n:.6g}, "
                                   f"not 1 (tolerance {QUAT_NORM_TOL}); is the order x, y, z, w?", where)
    return se3.make(se3.matrix_from_quat(q / n), [x, y, z])


def _number(tok: str, path, line, col) -> float:
    try:
        return float(tok)
    except ValueError:
        raise InputFileError(path, f"column {col!r}: {tok.strip()!r} is not a number", line) from None


def _read_csv(path: Path) -> tuple[list, list, list, list]:
    text = path.read_text()
    rows = []
    for lineno, raw in enumerate(text.splitlines(), 1):
        s = raw.split("#", 1)[0].strip()
        if s:
            rows.append((lineno, next(csv.reader([s], skipinitialspace=True))))
    if not rows:
        raise InputFileError(path, "no poses found (the file is empty or all comments)")
    first = [c.strip().lower() for c in rows[0][1]]

    def is_number(tok):
        try:
            float(tok)
            return True
        except ValueError:
            return False

    header = None if all(is_number(c) for c in first) else first
    body = rows[1:] if header else rows
    if header is not None:
        cols = set(header)
        if set(POSE_COLS) <= cols:
            kind, need = "quat", POSE_COLS
        elif set(MATRIX_COLS) <= cols:
            kind, need = "matrix", MATRIX_COLS
        else:
            raise InputFileError(path, f"header {','.join(header)} names neither x,y,z,qx,qy,qz,qw "
                                       "nor m00..m33 columns", rows[0][0])
        idx = [header.index(c) for c in need]
    else:
        kind, idx = "matrix", list(range(16))
        if len(first) != 16:
            raise InputFileError(path, f"a CSV without header must have 16 numbers per row (row-major 4x4), "
                                       f"found {len(first)}; add a header x,y,z,qx,qy,qz,qw for quaternion rows",
                                 rows[0][0])
    poses, lines, stamps, ids = [], [], [], []
    stamp_col = next((header.index(c) for c in ("stamp", "time", "timestamp") if header and c in header), None)
    id_col = next((header.index(c) for c in ("id", "station") if header and c in header), None)
    width = len(header) if header else 16
    for lineno, row in body:
        if len(row) != width:
            raise InputFileError(path, f"expected {width} columns, found {len(row)}", lineno)
        names = header or [f"column {k + 1}" for k in range(16)]
        vals = [_number(row[k], path, lineno, names[k]) for k in idx]
        if kind == "quat":
            poses.append(_pose_from_quat(vals, lineno, path))
        else:
            poses.append(np.array(vals, dtype=float).reshape(4, 4))
        lines.append(lineno)
        if stamp_col is not None:
            stamps.append(_number(row[stamp_col], path, lineno, header[stamp_col]))
        if id_col is not None:
            ids.append(row[id_col].strip())
    return poses, lines, stamps, ids


def load_structured(path: Path):
    """Parse a JSON (by extension) or YAML file; a parse error names the file (and the parser's
    line and column)."""
    text = path.read_text()
    try:
        if path.suffix.lower() == ".json":
            return json.loads(text)
        from ._yaml import load

        return load(text, path)
    except InputFileError:
        raise
    except Exception as e:  # the parsers' messages carry line numbers
        raise InputFileError(path, f"cannot parse: {e}") from None


def _read_structured(path: Path) -> tuple[list, list, str | None]:
    data = load_structured(path)
    units = None
    if isinstance(data, dict):
        units = data.get("units")
        if "poses" not in data:
            raise InputFileError(path, "expected a list of poses or a mapping with a 'poses' list")
        data = data["poses"]
    if not isinstance(data, list) or not data:
        raise InputFileError(path, "no poses found: 'poses' must be a non-empty list")
    poses = []
    for k, p in enumerate(data):
        where = f"pose {k}"
        try:
            if isinstance(p, dict) and set(POSE_COLS) <= set(p):
                poses.append(_pose_from_quat([float(p[c]) for c in POSE_COLS], None, f"{path} ({where})"))
                continue
            m = p["matrix"] if isinstance(p, dict) and "matrix" in p else p
            arr = np.asarray(m, dtype=float)
        except InputFileError:
            raise
        except (TypeError, ValueError, KeyError):
            raise InputFileError(path, f"{where}: expected keys x,y,z,qx,qy,qz,qw, a 'matrix', or a 4x4 list") from None
        if arr.size != 16:
            raise InputFileError(path, f"{where}: a matrix needs 16 numbers, found {arr.size}")
        poses.append(arr.reshape(4, 4))
    return poses, [f"pose {k}" for k in range(len(poses))], units


def read_poses(path, *, units: str | None = None, name: str = "poses", orthonormalize: bool = False) -> PoseFile:
    """Read a pose file (CSV, JSON or YAML by extension) into validated poses in metres.

    Parameters
    ----------
    path : str or Path
    units : {"m", "mm"} or None
        Units of the file's translations.  A ``units`` key in a JSON/YAML file is used when
        this is None, and must agree with it otherwise.
    name : str
        What the poses are (``"base_T_gripper"``), for error messages.
    orthonormalize : bool
        Opt-in repair of slightly non-orthonormal matrices.
    """
    path = Path(path)
    if not path.exists():
        raise InputFileError(path, "no such file")
    if path.is_dir():
        raise InputFileError(path, "is a directory, expected a pose file")
    suffix = path.suffix.lower()
    stamps, ids, file_units = [], [], None
    if suffix in (".json", ".yaml", ".yml"):
        poses, lines, file_units = _read_structured(path)
    elif suffix in (".csv", ".txt"):
        poses, lines, stamps, ids = _read_csv(path)
    else:
        raise InputFileError(path, f"unknown pose file type {suffix!r}; use .csv, .json, .yaml or .yml")
    if file_units is not None and file_units not in UNITS:
        raise InputFileError(path, f"units {file_units!r} not understood; use 'm' or 'mm'")
    if units is not None and units not in UNITS:
        raise InputFileError(path, f"units {units!r} not understood; use 'm' or 'mm'")
    if units is not None and file_units is not None and units != file_units:
        raise InputFileError(path, f"the file says units {file_units!r} but {units!r} was requested")
    u = file_units or units or "m"
    T = np.stack(poses)
    try:
        T = se3.check_poses(T, name, orthonormalize=orthonormalize)
    except PoseError as e:
        where = lines[e.index] if isinstance(e.index, int) else None
        if isinstance(where, int):
            raise InputFileError(path, f"{name}: {e.defect}", where) from None
        raise InputFileError(path, f"{name} {where or ''}: {e.defect}".replace(" :", ":")) from None
    T[:, :3, 3] *= UNITS[u]
    return PoseFile(str(path), T, u, lines, np.array(stamps) if stamps else None, ids or None)
