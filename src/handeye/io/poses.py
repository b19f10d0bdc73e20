"""Reading pose files: CSV, JSON and YAML, one pose per station, in station order.

CSV
    ``#`` starts a comment; a UTF-8 byte-order mark is accepted.  A header names the columns
    (any order, case-insensitive; see :data:`POSE_FORMATS`), or there is no header and every
    row holds 16 numbers (row-major 4x4).  Optional ``stamp`` (``time``/``timestamp``) and
    ``id`` (``station``) columns are kept as metadata.  Large files are parsed in one
    vectorized pass (``numpy.loadtxt``) after the header has been validated; only when that pass
    finds a problem is the file parsed again line by line, to name the line and column.
JSON / YAML
    ``{"units": "m" | "mm", "poses": [...]}`` or a bare list; each pose is a mapping with the
    keys of one of :data:`POSE_FORMATS` (e.g. ``{"x":..,"y":..,"z":..,"qx":..,"qy":..,"qz":..,
    "qw":..}``), ``{"matrix": [[4x4]]}``, a 4x4 nested list, or 16 numbers.

Pose formats (the header's column names choose one; :data:`POSE_FORMATS` has the details)
    ``x,y,z,qx,qy,qz,qw``    quaternion, columns named, so ``x,y,z,qw,qx,qy,qz`` works too
    ``m00..m33``             row-major 4x4
    ``x,y,z,q1,q2,q3,q4``    ABB RAPID: millimetres, ``q1 = w`` (scalar first)
    ``x,y,z,rx,ry,rz``       Universal Robots: metres, rotation vector (axis times angle, rad)
    ``X,Y,Z,A,B,C``          KUKA: millimetres, degrees, ``R = Rz(A) Ry(B) Rx(C)``
    ``X,Y,Z,W,P,R``          Fanuc: millimetres, degrees, fixed XYZ, ``R = Rz(R) Ry(P) Rx(W)``
    ``x,y,z,roll_deg,pitch_deg,yaw_deg`` (or ``_rad``)  ROS RPY, ``R = Rz(yaw) Ry(pitch) Rx(roll)``
    ``x,y,z,e1,e2,e3``       Euler angles in the order and unit a comment line states, e.g.
                             ``# euler: ZYX deg`` (scipy's notation: upper case = intrinsic,
                             moving axes; lower case = extrinsic, fixed axes), or ``euler=``.

Translations are in metres unless the caller, the file (``units`` key, or a ``# units: mm``
comment line in a CSV) or the format (ABB, KUKA, Fanuc: millimetres) says otherwise; the caller
wins.  Every number is checked where it is read: a non-number, NaN, infinity, a quaternion away
from unit norm, an implausible translation or angle raises :class:`InputFileError` naming the file
and line (CSV) or pose index (JSON/YAML) and the column.  A header whose quaternion order cannot
be told (``q0..q3``, or 7 columns without a header) is refused with both orders named.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import _progress, se3
from ..errors import InputFileError, PoseError
from ..se3 import QUAT_NORM_TOL  # noqa: F401  (re-exported: the readers' quaternion tolerance)
from ._text import (  # noqa: F401  (file_state, read_bytes, read_text, finite_number, _number: re-exported)
    DELIMITERS,
    _delimiter,
    _fast_rows,
    _field,
    _is_number,
    _number,
    _scan_head,
    _slow_rows,
    _split,
    file_state,
    finite_number,
    read_bytes,
    read_text,
)

UNITS = {"m": 1.0, "mm": 1e-3}
POSE_COLS = ("x", "y", "z", "qx", "qy", "qz", "qw")
MATRIX_COLS = tuple(f"m{i}{j}" for i in range(4) for j in range(4))
STAMP_COLS = ("stamp", "time", "timestamp")
ID_COLS = ("id", "station")
#: Largest plausible angle in a file, in the file's unit (beyond it a number is corrupted).
MAX_ANGLE = {"deg": 1e5, "rad": 1e3}
#: Files larger than this (bytes) report progress on a terminal while they are parsed.
PROGRESS_BYTES = 20_000_000


@dataclass(frozen=True)
class PoseFormat:
    """A row layout: the column names and how the rotation is written."""

    name: str
    cols: tuple            # lower-case column names, in the order the converter takes them
    rotation: str          # "quat_xyzw", "quat_wxyz", "matrix", "rotvec", "euler"
    euler: str | None = None
    unit: str = "rad"      # angle unit
    units: str | None = None     # default translation units of the format
    doc: str = ""


#: The row layouts a header can name, in the order they are tried.
POSE_FORMATS = (
    PoseFormat("xyzw", POSE_COLS, "quat_xyzw", doc="x, y, z and a quaternion qx, qy, qz, qw (columns named: any order)"),
    PoseFormat("matrix", MATRIX_COLS, "matrix", doc="row-major 4x4 m00..m33"),
    PoseFormat("abb", ("x", "y", "z", "q1", "q2", "q3", "q4"), "quat_wxyz", units="mm",
               doc="ABB RAPID robtarget: x, y, z in mm, quaternion q1..q4 with q1 = w (scalar first)"),
    PoseFormat("ur", ("x", "y", "z", "rx", "ry", "rz"), "rotvec", units="m",
               doc="Universal Robots: x, y, z in m, rotation vector rx, ry, rz (axis times angle, rad)"),
    PoseFormat("kuka", ("x", "y", "z", "a", "b", "c"), "euler", euler="ZYX", unit="deg", units="mm",
               doc="KUKA: X, Y, Z in mm, A, B, C in degrees, R = Rz(A) Ry(B) Rx(C)"),
    PoseFormat("fanuc", ("x", "y", "z", "w", "p", "r"), "euler", euler="xyz", unit="deg", units="mm",
               doc="Fanuc: X, Y, Z in mm, W, P, R in degrees about fixed X, Y, Z: R = Rz(R) Ry(P) Rx(W)"),
    PoseFormat("rpy_deg", ("x", "y", "z", "roll_deg", "pitch_deg", "yaw_deg"), "euler", euler="xyz", unit="deg",
               doc="ROS roll, pitch, yaw in degrees about fixed X, Y, Z: R = Rz(yaw) Ry(pitch) Rx(roll)"),
    PoseFormat("rpy_rad", ("x", "y", "z", "roll_rad", "pitch_rad", "yaw_rad"), "euler", euler="xyz",
               doc="ROS roll, pitch, yaw in radians about fixed X, Y, Z: R = Rz(yaw) Ry(pitch) Rx(roll)"),
    PoseFormat("euler", ("x", "y", "z", "e1", "e2", "e3"), "euler",
               doc="Euler angles e1, e2, e3 in the sequence and unit of a '# euler: SEQ UNIT' line"),
)
_FORMATS = {f.name: f for f in POSE_FORMATS}
_KNOWN = ("x,y,z,qx,qy,qz,qw; m00..m33; ABB x,y,z,q1,q2,q3,q4; UR x,y,z,rx,ry,rz; KUKA X,Y,Z,A,B,C; "
          "Fanuc X,Y,Z,W,P,R; x,y,z,roll_deg,pitch_deg,yaw_deg; x,y,z,e1,e2,e3 (docs/io.md)")
_AMBIGUOUS_QUAT = re.compile(r"^(q|quat|quaternion|rot|r|o|orientation)[_.]?([0-3]|[a-d])$")
_BOTH_ORDERS = ("x,y,z,qx,qy,qz,qw (scalar last: x, y, z, w) or x,y,z,qw,qx,qy,qz (scalar first: w, x, y, z)")


@dataclass
class PoseFile:
    """Poses read from a file, in metres, with where each came from."""

    path: str
    poses: np.ndarray                      # (N, 4, 4), metres
    units: str                             # units the file was written in
    lines: list = field(default_factory=list)   # CSV line number (or "pose k") per pose
    stamps: np.ndarray | None = None
    ids: list | None = None
    format: str = "xyzw"                   # the row layout (a POSE_FORMATS name)
    how: dict = field(default_factory=dict)  # how the file was read: :func:`describe`


def rotation_text(fmt: PoseFormat) -> str:
    """How a layout's rotation columns are read, e.g. ``"Euler ZYX (intrinsic, moving axes),
    degrees: R = Rz(a) Ry(b) Rx(c)"``."""
    rot = [c for c in fmt.cols if c not in ("x", "y", "z")]
    if fmt.rotation in ("quat_xyzw", "quat_wxyz"):
        order = "scalar last" if fmt.rotation == "quat_xyzw" else "scalar first"
        return f"quaternion {', '.join(rot)} ({order})"
    if fmt.rotation == "matrix":
        return "4x4 matrix, row-major"
    if fmt.rotation == "rotvec":
        return f"rotation vector {', '.join(rot)} (axis times angle), radians"
    seq, unit = fmt.euler, {"deg": "degrees", "rad": "radians"}[fmt.unit]
    factors = [f"R{a.lower()}({c})" for a, c in zip(seq, rot)]
    kind = "intrinsic, moving axes" if seq.isupper() else "extrinsic, fixed axes"
    return f"Euler {seq} ({kind}), {unit}: R = {' '.join(factors if seq.isupper() else factors[::-1])}"


def describe(fmt: PoseFormat, units: str, units_from: str, **extra) -> dict:
    """How a pose file was read, as strings (a result's ``inputs``, the command line's summary):
    ``layout`` (name and columns), ``rotation`` (:func:`rotation_text`), ``units`` and where they
    came from (``given``, ``file``, ``layout`` or ``default``), and ``extra`` (CSV: delimiter,
    decimal mark)."""
    return {"layout": f"{fmt.name} ({','.join(fmt.cols)})" if fmt.name != "matrix" else "matrix (m00..m33)",
            "rotation": rotation_text(fmt), "units": units, "units_from": units_from, **extra}


def _value(v, path, where: str, key) -> float:
    """A number from a parsed JSON/YAML document (:func:`finite_number`)."""
    return finite_number(v, path, f"{where}, {key}:")


def parse_euler(spec: str, where) -> tuple[str, str]:
    """``"ZYX deg"`` -> ``("ZYX", "deg")``: a scipy Euler sequence and ``deg``/``rad``."""
    parts = str(spec).replace(",", " ").split()
    if len(parts) != 2 or not re.fullmatch(r"[xyz]{3}|[XYZ]{3}", parts[0]) or parts[1].lower() not in (
            "deg", "rad", "degrees", "radians"):
        raise InputFileError(where, f"euler {spec!r}: expected a sequence and a unit, e.g. 'ZYX deg' (upper case: "
                                    "intrinsic, moving axes; lower case: extrinsic, fixed axes) or 'xyz rad'")
    seq = parts[0]
    if seq[0] == seq[1] or seq[1] == seq[2]:
        raise InputFileError(where, f"euler {spec!r}: consecutive axes must differ")
    return seq, parts[1].lower()[:3]


def _rotation_layouts(cols: list) -> list:
    """The rotation layouts whose columns all appear in ``cols``: ``[(name, columns)]``, one per
    distinct set of rotation columns (also roll/pitch/yaw without a unit, and four quaternion
    columns of unknown order, which are refused on their own)."""
    have, found = set(cols), []
    for f in POSE_FORMATS:
        rot = tuple(c for c in f.cols if c not in ("x", "y", "z"))
        if set(rot) <= have and all(set(rot) != set(r) for _, r in found):
            found.append((f.name, rot))
    if {"roll", "pitch", "yaw"} <= have:
        found.append(("roll, pitch, yaw", ("roll", "pitch", "yaw")))
    quat = tuple(c for c in cols if _AMBIGUOUS_QUAT.match(c))
    if len(quat) == 4:
        found.append(("quaternion of unknown order", quat))
    return found


def _choose_format(cols: list, path, line, euler, shown: str | None = None) -> PoseFormat:
    """The pose format a header (lower-case names) or a pose mapping's keys select (``shown``: the
    header as the messages quote it)."""
    have = set(cols)
    layouts = _rotation_layouts(cols)
    if len(layouts) > 1 and {"x", "y", "z"} <= have:
        named = " and ".join(f"{name} ({','.join(c)})" for name, c in layouts)
        raise InputFileError(path, f"header names {len(layouts)} rotation layouts: {named}; keep the columns of one "
                                   "(or rename the others) so that the rotation is read one way", line)
    for f in POSE_FORMATS:
        if set(f.cols) <= have:
            if f.name == "euler":
                if euler is None:
                    raise InputFileError(path, "columns e1, e2, e3 need their Euler sequence and unit: add a line "
                                               "'# euler: ZYX deg' before the header (or pass euler='ZYX deg')", line)
                seq, unit = parse_euler(euler, path)
                return PoseFormat("euler", f.cols, "euler", euler=seq, unit=unit, doc=f"Euler {seq} {unit}")
            return f
    if {"x", "y", "z"} <= have:
        quat = [c for c in cols if _AMBIGUOUS_QUAT.match(c)]
        if len(quat) == 4:
            raise InputFileError(path, f"quaternion columns {','.join(quat)} do not say the order: name them "
                                       f"{_BOTH_ORDERS}", line)
        if {"roll", "pitch", "yaw"} <= have:
            raise InputFileError(path, "roll, pitch, yaw need their unit: name the columns roll_deg,pitch_deg,yaw_deg "
                                       "or roll_rad,pitch_rad,yaw_rad (R = Rz(yaw) Ry(pitch) Rx(roll))", line)
    raise InputFileError(path, f"header {shown or ','.join(cols)} names no known pose layout: {_KNOWN}", line)


def _read_csv(path: Path, euler=None) -> tuple:
    data = read_bytes(path)
    note = _progress.note(f"reading {path.name}", large=len(data) >= PROGRESS_BYTES, overwrite=True)
    note("parsing")
    head_line, head, head_start, body_start, found = _scan_head(data)
    if head is None:
        raise InputFileError(path, "no poses found (the file is empty or all comments)")
    delim = _delimiter(head)
    first = [c.lower() for c in _split(head, delim)]
    numeric = [_is_number(_field(c, delim != ",")) for c in first]
    if any(numeric) and not all(numeric):
        bad = next(c for c, ok in zip(first, numeric) if not ok)
        raise InputFileError(path, f"the first row holds numbers, so it is data, not a header, but {bad!r} is not "
                                   "a number", head_line)
    header = None if all(numeric) else first
    if header is not None:
        if len(set(header)) != len(header):
            dup = next(c for c in header if header.count(c) > 1)
            raise InputFileError(path, f"header names column {dup!r} twice", head_line)
        shown = None if delim == "," else f"{head} (read as {DELIMITERS[delim]}-separated fields)"
        fmt = _choose_format(header, path, head_line, euler or found.get("euler"), shown)
        names = header
        body_line = head_line + 1
        width = len(header)
    else:
        if len(first) != 16:
            hint = (f"the quaternion order cannot be told without a header: add one, {_BOTH_ORDERS}" if len(first) == 7
                    else "add a header naming the columns, e.g. x,y,z,qx,qy,qz,qw (see the pose formats in docs/io.md)")
            raise InputFileError(path, f"a CSV without header must have 16 numbers per row (row-major 4x4), found "
                                       f"{len(first)}; {hint}", head_line)
        fmt, names, width = _FORMATS["matrix"], [f"column {k + 1}" for k in range(16)], 16
        body_start, body_line = head_start, head_line
    # a decimal comma: a comma inside the fields of the first data row (never with comma-separated fields)
    _, row, _, _, _ = _scan_head(data, body_start)
    decimal_comma = delim != "," and row is not None and "," in row
    usecols = [names.index(c) for c in fmt.cols] if header is not None else list(range(16))
    stamp_col = next((header.index(c) for c in STAMP_COLS if header and c in header), None)
    id_col = next((header.index(c) for c in ID_COLS if header and c in header), None)
    if stamp_col is not None:
        usecols.append(stamp_col)
    fast = _fast_rows(data, body_start, body_line, width, delim, decimal_comma) if id_col is None and row else None
    if fast is not None:
        table, lines = fast[0][:, usecols], fast[1]
        ids = []
    else:
        table, lines, ids = _slow_rows(data, body_start, body_line, width, usecols, names, path, id_col, delim,
                                       decimal_comma)
    del data, fast
    if len(table) == 0:
        raise InputFileError(path, "the header is not followed by any pose row", head_line)
    note(f"{len(table)} rows parsed")
    names_used = [names[c] for c in usecols]
    stamps = table[:, -1].copy() if stamp_col is not None else None
    T = _rows_to_poses(table[:, :len(fmt.cols)], fmt, names_used, path, lines)
    note("done")
    how = {"delimiter": DELIMITERS[delim], "decimal": "comma" if decimal_comma else "point"}
    return T, lines, stamps, ids, fmt, found.get("units"), how


def _rows_to_poses(a: np.ndarray, fmt: PoseFormat, names: list, path, lines) -> np.ndarray:
    """Poses ``(N, 4, 4)`` (file units) from a finite table in the columns of ``fmt``."""
    def fail(k, msg):
        where = lines[k] if isinstance(lines[k], int) else None
        prefix = "" if where is not None else f"{lines[k]}: "
        raise InputFileError(path, prefix + msg, where)

    bad = ~np.isfinite(a)
    if bad.any():                       # the structured readers check each value; this is a backstop
        k, c = (int(v) for v in np.argwhere(bad)[0])
        fail(k, f"column {names[c]!r}: {a[k, c]} is not a finite number")
    if fmt.rotation == "matrix":
        return a.reshape(-1, 4, 4).copy()
    t = a[:, :3]
    if fmt.rotation in ("quat_xyzw", "quat_wxyz"):
        try:
            return se3.poses_from_quat_rows(a, scalar_first=fmt.rotation == "quat_wxyz")
        except PoseError as e:
            q = ",".join(names[3:7])
            hint = ""
            if "norm" in e.defect and fmt.name == "xyzw":
                hint = f"; the columns are {q}: check that the values are in that order"
            fail(e.index, f"{e.defect}{hint}")
    ang = a[:, 3:6]
    limit = MAX_ANGLE[fmt.unit]
    big = np.abs(ang) > limit
    if big.any():
        k, c = (int(v) for v in np.argwhere(big)[0])
        fail(k, f"column {names[3 + c]!r}: angle {ang[k, c]:g} {fmt.unit} is implausibly large (beyond {limit:g})")
    if fmt.rotation == "rotvec":
        R = se3.exp_so3(ang)
    else:
        R = se3.matrix_from_euler(fmt.euler, ang, degrees=fmt.unit == "deg")
    return se3.make(R, t)


def load_structured(path: Path):
    """Parse a JSON (by extension) or YAML file; a parse error (or a key given twice in one
    mapping) names the file (and the parser's line and column)."""
    text = read_text(path)
    try:
        if path.suffix.lower() == ".json":
            from ._json import loads

            return loads(text)
        from ._yaml import load

        return load(text, path)
    except InputFileError:
        raise
    except RecursionError:
        raise InputFileError(path, "cannot parse: nested too deeply") from None
    except Exception as e:  # the parsers' messages carry line numbers
        raise InputFileError(path, f"cannot parse: {e}") from None


def _numbers(m, path, where: str) -> list:
    """16 numbers of a 4x4 nested list or flat list, each checked."""
    flat = []
    if not isinstance(m, list):
        raise InputFileError(path, f"{where}: expected a mapping of pose keys, a 'matrix', or a 4x4 list, got {m!r:.60}")
    for i, row in enumerate(m):
        if isinstance(row, list):
            for j, v in enumerate(row):
                flat.append(_value(v, path, where, f"element [{i}][{j}]"))
        else:
            flat.append(_value(row, path, where, f"element {i}"))
        if len(flat) > 16:
            break
    if len(flat) != 16 or (isinstance(m[0], list) and (len(m) != 4 or any(len(r) != 4 for r in m if isinstance(r, list)))):
        raise InputFileError(path, f"{where}: a matrix needs 16 numbers (4x4 row-major), found {len(flat)}")
    return flat


def _fast_mappings(data: list, fmt: PoseFormat):
    """``(table, stamps, ids)`` of pose mappings that all have pose 0's keys and plain numbers
    (int or float, finite) under the layout's keys, in one pass without a check per value; None
    when any pose needs the exact per-value checks of :func:`_read_structured` (to name it)."""
    import itertools
    import operator

    first = data[0]
    low = {str(k).lower(): k for k in first}
    if len(low) != len(first):
        return None
    keys = first.keys()
    if not all(type(p) is dict and p.keys() == keys for p in data):
        return None
    st = next((c for c in STAMP_COLS if c in low), None)
    want = [low[c] for c in fmt.cols] + ([low[st]] if st else [])
    rows = list(map(operator.itemgetter(*want), data))
    if not set(map(type, itertools.chain.from_iterable(rows))) <= {int, float}:
        return None                     # bool, strings (YAML 1.1 reads 1e-05 as one), lists, None...
    try:
        a = np.array(rows, dtype=float)
    except OverflowError:
        return None
    del rows
    if not np.isfinite(a).all():
        return None
    ids = [str(p[low["id"]]) for p in data] if "id" in low else []
    return a[:, :len(fmt.cols)], (a[:, -1].copy() if st else None), ids


def _read_structured(path: Path, euler=None) -> tuple:
    data = load_structured(path)
    units = None
    if isinstance(data, dict):
        units = data.get("units")
        if "poses" not in data:
            if "transformation" in data and "eye_on_hand" in data:
                raise InputFileError(path, "this is an easy_handeye calibration (one transform), not a list of "
                                           "poses; read it with handeye.io.read_export(path, 'easy_handeye')")
            raise InputFileError(path, "expected a list of poses or a mapping with a 'poses' list")
        euler = euler or data.get("euler")
        data = data["poses"]
    if not isinstance(data, list) or not data:
        raise InputFileError(path, "no poses found: 'poses' must be a non-empty list")
    first = data[0]
    fmt = None
    if isinstance(first, dict) and "matrix" not in first:
        keys = [str(k).lower() for k in first]
        fmt = _choose_format(keys, f"{path} (pose 0)", None, euler)
    fast = _fast_mappings(data, fmt) if fmt is not None else None
    if fast is not None:
        a, stamps, ids = fast
        lines = [f"pose {k}" for k in range(len(a))]
        return _rows_to_poses(a, fmt, list(fmt.cols), path, lines), lines, units, stamps, ids, fmt
    rows, stamps, ids = [], [], []
    for k, p in enumerate(data):
        where = f"pose {k}"
        if fmt is not None:
            if not isinstance(p, dict):
                raise InputFileError(path, f"{where}: expected a mapping with keys {','.join(fmt.cols)} like pose 0, "
                                           f"got {p!r:.60}")
            low = {str(key).lower(): v for key, v in p.items()}
            missing = [c for c in fmt.cols if c not in low]
            if missing:
                raise InputFileError(path, f"{where}: missing key(s) {','.join(missing)} (pose 0 has "
                                           f"{','.join(fmt.cols)})")
            rows.append([_value(low[c], path, where, f"key {c!r}") for c in fmt.cols])
            st = next((c for c in STAMP_COLS if c in low), None)
            if st is not None:
                stamps.append(_value(low[st], path, where, f"key {st!r}"))
            if "id" in low:
                ids.append(str(low["id"]))
        else:
            m = p["matrix"] if isinstance(p, dict) and "matrix" in p else p
            rows.append(_numbers(m, path, where))
    if stamps and len(stamps) != len(rows):
        raise InputFileError(path, f"{len(stamps)} of {len(rows)} poses have a stamp: give every pose one, or none")
    lines = [f"pose {k}" for k in range(len(rows))]
    a = np.array(rows, dtype=float)
    fmt = fmt or _FORMATS["matrix"]
    T = _rows_to_poses(a, fmt, list(fmt.cols), path, lines)
    return T, lines, units, np.array(stamps) if stamps else None, ids, fmt


def _check_units(path, units, what="units") -> str | None:
    if units is None:
        return None
    if not isinstance(units, str) or units not in UNITS:
        raise InputFileError(path, f"{what} {units!r} not understood; use 'm' or 'mm'")
    return units


def read_poses(path, *, units: str | None = None, name: str = "poses", orthonormalize: bool = False,
               euler: str | None = None) -> PoseFile:
    """Read a pose file (CSV, JSON or YAML by extension) into validated poses in metres.

    Parameters
    ----------
    path : str or Path
    units : {"m", "mm"} or None
        Units of the file's translations.  A ``units`` key in a JSON/YAML file (``# units:``
        line in a CSV) is used when this is None, and must agree with it otherwise; then the
        format's own units (ABB, KUKA, Fanuc: mm); then metres.
    name : str
        What the poses are (``"base_T_gripper"``), for error messages.
    orthonormalize : bool
        Opt-in repair of slightly non-orthonormal matrices.
    euler : str, optional
        Euler sequence and unit of ``e1, e2, e3`` columns, e.g. ``"ZYX deg"``.

    Raises
    ------
    InputFileError
        Naming the file, the line (CSV) or pose index (JSON/YAML), and the column.
    """
    path = Path(path)
    state = file_state(path)
    if state != "file":
        raise InputFileError(str(path)[:200], {"missing": "no such file", "dir": "is a directory, expected a pose file",
                                               "other": "is not a regular file"}.get(state, state))
    suffix = path.suffix.lower()
    stamps, ids, file_units, how = None, [], None, {}
    if suffix in (".json", ".yaml", ".yml"):
        T, lines, file_units, stamps, ids, fmt = _read_structured(path, euler)
    elif suffix in (".csv", ".txt"):
        T, lines, stamps, ids, fmt, file_units, how = _read_csv(path, euler)
    else:
        raise InputFileError(path, f"unknown pose file type {suffix!r}; use .csv, .json, .yaml or .yml")
    file_units = _check_units(path, file_units, "the file's units")
    units = _check_units(path, units)
    if units is not None and file_units is not None and units != file_units:
        raise InputFileError(path, f"the file says units {file_units!r} but {units!r} was requested")
    u = units or file_units or fmt.units or "m"
    units_from = "given" if units else "file" if file_units else "layout" if fmt.units else "default"
    T[:, :3, 3] *= UNITS[u]
    try:
        T = se3.check_poses(T, name, orthonormalize=orthonormalize)
    except PoseError as e:
        where = lines[e.index] if isinstance(e.index, int) else None
        if isinstance(where, int):
            raise InputFileError(path, f"{name}: {e.defect}", where) from None
        raise InputFileError(path, f"{name} {where or ''}: {e.defect}".replace(" :", ":")) from None
    if stamps is not None:
        bad = np.abs(stamps) > MAX_STAMP
        if bad.any():
            k = int(np.argmax(bad))
            where = lines[k] if isinstance(lines[k], int) else None
            raise InputFileError(path, f"stamp {stamps[k]:g} is not in seconds (beyond {MAX_STAMP:g} s; "
                                       "nanoseconds?)", where)
    return PoseFile(str(path), T, u, lines, stamps, ids or None, fmt.name, describe(fmt, u, units_from, **how))


#: Largest plausible stamp in seconds (about 3000 years after 1970; ns stamps are beyond it).
MAX_STAMP = 1e11
