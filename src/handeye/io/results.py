"""Result files (YAML or JSON): written atomically and never over an input; read back through
one schema (:func:`check_result`), so that every command given a result file (``report``,
``resolve``, ``export``, ``sensitivity --calibration``...) either gets a complete, well-typed,
finite result or one :class:`~handeye.errors.InputFileError` naming the file and the field.
"""

from __future__ import annotations

import dataclasses
import json
import math
from itertools import chain
from pathlib import Path

import numpy as np

from .. import se3
from ..errors import InputFileError, PoseError
from .atomic import Outputs, atomic_write, file_text  # noqa: F401  (atomic_write: public re-export)
from .poses import load_structured


def check_not_input(path, protect=()) -> None:
    """Raise if ``path`` is one of the input files in ``protect``."""
    Outputs(protect=protect).check_again(Path(path))


_NUMBERS = frozenset({int, float, bool, type(None)})


def text_values(obj):
    """``obj`` (a result dict) with :func:`file_text` applied to every string in it (keys too).

    Lists of numbers, and lists of such lists (the per-station arrays), are passed over by their
    element types (a C-level scan), so a million stations cost tens of milliseconds."""
    if isinstance(obj, str):
        return file_text(obj)
    if isinstance(obj, dict):
        return {text_values(k): text_values(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        kinds = set(map(type, obj))
        if kinds <= _NUMBERS or (kinds <= {list, tuple} and set(map(type, chain.from_iterable(obj))) <= _NUMBERS):
            return obj
        return [text_values(v) for v in obj]
    return obj


def dump(data: dict, path) -> str:
    """Serialize a result dict as JSON (``.json``) or YAML (anything else); strings as
    :func:`file_text` (a non-UTF-8 file name's bytes as ``\\xNN``)."""
    data = text_values(data)
    if Path(path).suffix.lower() == ".json":
        return json.dumps(data, indent=2) + "\n"
    from ._yaml import dump as yaml_dump

    header = ("# handeye calibration result. Transforms are parent_T_child (p_parent = T @ p_child);\n"
              "# translations in metres, angles in degrees, residual translations in millimetres;\n"
              "# quaternions are x, y, z, w (scalar last).\n")
    return header + yaml_dump(data, sort_keys=False, default_flow_style=None, width=120)


def result_dict(result, *, inputs: dict | None = None, extra: dict | None = None) -> dict:
    """``result.to_dict()`` with the input file names and extra sections (``frame_names``,
    ``timesync``, ``doctor``...) added.

    With ``frame_names`` (role -> real frame, e.g. ``{"gripper": "tool0", "cam": "camera_optical"}``,
    from a bag's TF frames or ``--parent-frame`` / ``--child-frame``) the X and Z blocks name
    the real frames (``name: tool0_T_camera_optical``); ``roles`` keeps the role names.
    """
    data = result.to_dict()
    if inputs:
        data["inputs"] = {k: str(v) for k, v in inputs.items()}
    data = text_values({**data, **(extra or {})})      # a non-UTF-8 file name as \xNN (file_text)
    names = data.get("frame_names") or {}
    if names:
        from ..errors import OptionError
        from .frames import check_frame_name

        for role, frame in names.items():
            check_frame_name(frame, f"frame_names.{role}")
        real = {}
        for role in ("base", "gripper", "cam", "target"):     # four frames, four names
            frame = names.get(role, role)
            if frame in real:
                raise OptionError(f"frame names: the {real[frame]} and the {role} frames are both named {frame!r}: "
                                  f"X or Z would be exported from {frame} to itself or around a loop (an invalid URDF, "
                                  "a TF tree with a cycle); give each frame its own name")
            real[frame] = role
        for key in ("X", "Z"):
            sec = data[key]
            p, c = sec["parent_frame"], sec["child_frame"]
            rp, rc = names.get(p, p), names.get(c, c)
            data[key] = {"name": f"{rp}_T_{rc}", "parent_frame": rp, "child_frame": rc, "roles": f"{p}_T_{c}",
                         **{k: v for k, v in sec.items() if k not in ("name", "parent_frame", "child_frame")}}
    return data


def write_result(result, path, *, inputs: dict | None = None, extra: dict | None = None) -> None:
    """Write a :class:`~handeye.Calibration` to ``path`` (.yaml/.yml/.json), atomically.

    ``inputs`` maps roles (``"robot"``, ``"sensor"``) to the files read; they are recorded in
    the result and protected from being overwritten.  ``extra`` adds top-level sections (e.g.
    ``{"frame_names": {"gripper": "tool0", ...}, "timesync": {...}}``).
    """
    check_not_input(path, (inputs or {}).values())
    suffix = Path(path).suffix.lower()
    if suffix not in (".yaml", ".yml", ".json"):
        raise InputFileError(path, f"unknown result file type {suffix!r}; use .yaml, .yml or .json")
    data, side = split_stations(result_dict(result, inputs=inputs, extra=extra), path)
    with Outputs(protect=(inputs or {}).values()) as out:
        out.add(path, dump(data, path))
        if side is not None:
            out.add(*side)


# ---- the schema of a result file ------------------------------------------------------------------

#: The largest magnitude of any number in a result file (metres, degrees, millimetres...).
MAX_NUMBER = 1e12
#: The result-file versions this handeye reads (``handeye_result: 1``); a file of any other
#: version is refused rather than read by guesswork.
RESULT_VERSIONS = (1,)
#: A covariance's asymmetry, and its most negative eigenvalue, relative to its largest entry,
#: that rounding in a written file can explain.
COV_TOL = 1e-9
#: Standard deviations written beside a covariance must match its diagonal to this relative
#: tolerance (both are written from one matrix, so only an edit can make them disagree).
STD_RTOL = 1e-6


class _Bad(Exception):
    def __init__(self, field: str, message: str):
        self.field, self.message = field, message
        super().__init__(f"{field}: {message}")


def _kind(v) -> str:
    return "null" if v is None else {"str": "a string", "bool": "a boolean", "int": "an integer", "float": "a number",
                                     "list": "a list", "dict": "a mapping"}.get(type(v).__name__, type(v).__name__)


def _num(v, f: str, *, lo: float | None = None) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise _Bad(f, f"expected a number, got {_kind(v)}")
    try:
        x = float(v)
    except OverflowError:
        raise _Bad(f, "number too large") from None
    if not math.isfinite(x):
        raise _Bad(f, f"{x} is not a finite number")
    if abs(x) > MAX_NUMBER:
        raise _Bad(f, f"{x:g} is implausibly large (a result file holds no number beyond {MAX_NUMBER:g})")
    if lo is not None and x < lo:
        raise _Bad(f, f"{x:g} is below {lo:g}")
    return x


def _int(v, f: str, *, lo: int = 0) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise _Bad(f, f"expected an integer, got {_kind(v)}")
    if v < lo or v > 10**12:
        raise _Bad(f, f"{v} is out of range")
    return v


def _str(v, f: str, *, max_len: int = 100_000) -> str:
    if not isinstance(v, str):
        raise _Bad(f, f"expected a string, got {_kind(v)}")
    if len(v) > max_len:
        raise _Bad(f, f"string of {len(v)} characters (at most {max_len})")
    return v


def _map(v, f: str) -> dict:
    if not isinstance(v, dict):
        raise _Bad(f, f"expected a mapping, got {_kind(v)}")
    return v


def _need(d: dict, key: str, f: str):
    if key not in d:
        raise _Bad(f"{f}.{key}" if f else key, "missing")
    return d[key]


def _nums(v, f: str, n: int | None = None, *, lo: float | None = None) -> list:
    if not isinstance(v, list):
        raise _Bad(f, f"expected a list of numbers, got {_kind(v)}")
    if n is not None and len(v) != n:
        raise _Bad(f, f"expected {n} numbers, got {len(v)}")
    if all(type(x) in (int, float) for x in v):        # fast path (bool is not int here)
        try:
            a = np.array(v, dtype=float)
            if np.isfinite(a).all() and (np.abs(a) <= MAX_NUMBER).all() and (lo is None or (a >= lo).all()):
                return v
        except OverflowError:
            pass
    return [_num(x, f"{f}[{k}]", lo=lo) for k, x in enumerate(v)]


def _matrix(v, f: str, rows: int, cols: int) -> np.ndarray:
    if not isinstance(v, list) or len(v) != rows:
        raise _Bad(f, f"expected {rows} rows of {cols} numbers")
    return np.array([_nums(r, f"{f}[{k}]", cols) for k, r in enumerate(v)])


def _version(data: dict, key: str, known: tuple) -> int:
    """The file's schema version ``data[key]``, one of ``known``."""
    v = _int(data[key], key, lo=1)
    if v not in known:
        raise _Bad(key, f"version {v} is not known (this handeye reads version {', '.join(map(str, known))}); "
                        "a file from a newer handeye needs that version to read it")
    return v


def _covariance(v, f: str, p: int, *, claimed: bool = True) -> np.ndarray:
    """A ``p x p`` covariance: finite, symmetric and positive semi-definite (to :data:`COV_TOL`);
    with ``claimed`` (an uncertainty stated with it) not all zero: a zero covariance claims that
    the value is exact."""
    c = _matrix(v, f, p, p)
    big = float(np.abs(c).max())
    if claimed and big == 0.0:
        raise _Bad(f, "all zero: an uncertainty of exactly zero is not a covariance any fit produces")
    tol = COV_TOL * max(big, 1e-300)
    if np.abs(c - c.T).max() > tol:
        i, j = np.unravel_index(int(np.argmax(np.abs(c - c.T))), c.shape)
        raise _Bad(f, f"not symmetric (entry [{i}][{j}] is {c[i, j]:.6g} but [{j}][{i}] is {c[j, i]:.6g})")
    lam = np.linalg.eigvalsh(0.5 * (c + c.T))
    if lam[0] < -tol:
        raise _Bad(f, f"not positive semi-definite (eigenvalue {lam[0]:.6g}): no variance is negative")
    return c


def _frame(v, f: str) -> str:
    from .frames import frame_name_problem

    why = frame_name_problem(v)
    if why:
        raise _Bad(f, f"{v!r} is not a valid ROS frame name ({why})" if isinstance(v, str) else why)
    return v


def _pose(data: dict, key: str) -> dict:
    from ..errors import PoseError
    from ..result import describe_pose

    sec = _map(_need(data, key, ""), key)
    M = _matrix(_need(sec, "matrix", key), f"{key}.matrix", 4, 4)
    try:
        M = se3.check_poses(M, key)
    except PoseError as e:
        raise _Bad(f"{key}.matrix", e.defect) from None
    parent = _frame(_need(sec, "parent_frame", key), f"{key}.parent_frame")
    child = _frame(_need(sec, "child_frame", key), f"{key}.child_frame")
    if parent == child:
        raise _Bad(f"{key}.child_frame", f"{child!r} is also the parent frame: a transform from a frame to itself "
                                         "(its export would be an invalid URDF joint, a loop in TF)")
    if "name" in sec:
        _str(sec["name"], f"{key}.name", max_len=600)
    for k in ("roles",):
        if k in sec:
            _str(sec[k], f"{key}.{k}", max_len=600)
    # the matrix is the transform: the derived fields are recomputed from it, never trusted
    return {**sec, "name": sec.get("name", f"{parent}_T_{child}"), **describe_pose(M)}


def _residual_block(res: dict, key: str, n: int | None) -> dict:
    f = f"residuals.{key}"
    blk = _map(_need(res, key, "residuals"), f)
    out = dict(blk)
    out["per_station"] = _nums(_need(blk, "per_station", f), f"{f}.per_station", n, lo=0.0)
    if not out["per_station"]:
        raise _Bad(f"{f}.per_station", "empty")
    for k in ("rms", "max"):
        out[k] = _num(_need(blk, k, f), f"{f}.{k}", lo=0.0)
    return out


def _diagnostics(v) -> dict:
    from ..diagnostics import MotionDiagnostics

    d = _map(v, "diagnostics")
    for fl in dataclasses.fields(MotionDiagnostics):
        f = f"diagnostics.{fl.name}"
        required = fl.default is dataclasses.MISSING and fl.default_factory is dataclasses.MISSING
        if fl.name not in d:
            if required:
                raise _Bad(f, "missing")
            continue
        val, typ = d[fl.name], str(fl.type).replace(" ", "")
        if typ == "int":
            _int(val, f)
        elif typ == "float":
            _num(val, f)
        elif typ in ("float|None", "Optional[float]"):
            if val is not None:
                _num(val, f)
        elif typ == "list":
            if not isinstance(val, list):
                raise _Bad(f, f"expected a list, got {_kind(val)}")
            if fl.name == "warnings":
                for k, w in enumerate(val):
                    _str(w, f"{f}[{k}]")
            elif fl.name == "dominant_axis":
                _nums(val, f, 3)
        elif typ == "bool" and not isinstance(val, bool):
            raise _Bad(f, f"expected a boolean, got {_kind(val)}")
    return d


def _samples(v, n: int | None) -> dict:
    smp = _map(v, "samples")
    units = smp.get("units", "m")
    if units != "m":
        raise _Bad("samples.units", f"{units!r}; expected 'm'")
    rows = {}
    for k in ("base_T_gripper", "cam_T_target"):
        f = f"samples.{k}"
        r = _need(smp, k, "samples")
        if not isinstance(r, list) or not r:
            raise _Bad(f, f"expected a non-empty list of rows x, y, z, qx, qy, qz, qw, got {_kind(r)}")
        if n is not None and len(r) != n:
            raise _Bad(f, f"{len(r)} rows for n_stations = {n}")
        a = None
        if all(isinstance(row, list) and len(row) == 7 and
               all(type(x) in (int, float) for x in row) for row in r):
            try:
                a = np.array(r, dtype=float)
            except OverflowError:
                a = None
        if a is None or not (np.abs(a) <= MAX_NUMBER).all():       # find and name the bad entry
            for i, row in enumerate(r):
                if not isinstance(row, list) or len(row) != 7:
                    raise _Bad(f"{f}[{i}]", "expected a row of 7 numbers x, y, z, qx, qy, qz, qw")
                _nums(row, f"{f}[{i}]", 7)
            raise _Bad(f, "not rows of 7 finite numbers")  # pragma: no cover - found above
        try:            # the one quaternion check (se3.check_quat, se3.QUAT_NORM_TOL)
            se3.check_quat(a[:, 3:], f)
        except PoseError as e:
            raise _Bad(f"{f}[{e.index}]", e.defect) from None
        rows[k] = a
    if len(rows["base_T_gripper"]) != len(rows["cam_T_target"]):
        raise _Bad("samples", f"{len(rows['base_T_gripper'])} robot rows but {len(rows['cam_T_target'])} sensor rows")
    return smp


def _uncertainty(v) -> dict:
    u = _map(v, "uncertainty")
    for key in ("X", "Z"):
        if key not in u:
            continue
        f = f"uncertainty.{key}"
        b = _map(u[key], f)
        c = _covariance(_need(b, "covariance", f), f"{f}.covariance", 6)
        sd = np.sqrt(np.clip(np.diag(c), 0.0, None))
        for k, want in (("std_rotation_deg", np.degrees(sd[:3])), ("std_translation_mm", 1000.0 * sd[3:])):
            got = np.array(_nums(_need(b, k, f), f"{f}.{k}", 3, lo=0.0), dtype=float)
            if np.abs(got - want).max() > STD_RTOL * max(float(np.abs(want).max()), 1e-300):
                i = int(np.argmax(np.abs(got - want)))
                raise _Bad(f"{f}.{k}", f"[{i}] = {got[i]:.6g} disagrees with the covariance's diagonal "
                                       f"({want[i]:.6g}): one of them was edited")
        _matrix(_need(b, "interval_rotation_deg", f), f"{f}.interval_rotation_deg", 3, 2)
        _matrix(_need(b, "interval_translation_m", f), f"{f}.interval_translation_m", 3, 2)
        _num(_need(b, "bound_rotation_deg", f), f"{f}.bound_rotation_deg", lo=0.0)
        _num(_need(b, "bound_translation_mm", f), f"{f}.bound_translation_mm", lo=0.0)
        lvl = _num(b.get("level", 0.95), f"{f}.level")
        if not 0 < lvl < 1:
            raise _Bad(f"{f}.level", f"{lvl} is not in (0, 1)")
        for k in ("covariance_order", "covariance_convention"):
            if k in b:
                _str(b[k], f"{f}.{k}", max_len=1000)
    if u.get("noise_model") is not None:
        nm = _map(u["noise_model"], "uncertainty.noise_model")
        if nm.get("sigmas") is not None:
            for k, v in _map(nm["sigmas"], "uncertainty.noise_model.sigmas").items():
                _num(v, f"uncertainty.noise_model.sigmas.{k}", lo=0.0)
        for k in ("robot_cov", "sensor_cov"):        # a given noise: zero for a noise-free side
            if nm.get(k) is not None:
                _covariance(nm[k], f"uncertainty.noise_model.{k}", 6, claimed=False)
        dofs = {"dof": nm.get("dof")}
        if nm.get("dof_effective") is not None:
            dofs.update({f"dof_effective.{k}": v for k, v in _map(nm["dof_effective"],
                                                                  "uncertainty.noise_model.dof_effective").items()})
        for k, v in dofs.items():           # degrees of freedom: non-negative, infinite allowed
            if v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or v != v or v < 0:
                raise _Bad(f"uncertainty.noise_model.{k}", f"expected a non-negative number of degrees of freedom, "
                                                           f"got {v!r}")
        if nm.get("pose_noise") is not None:
            # the pose noise in handeye.noise's dict schema (files from before it lack the key)
            from ..errors import HandEyeError
            from ..noise import Noise

            try:
                Noise.from_dict(_map(nm["pose_noise"], "uncertainty.noise_model.pose_noise"))
            except HandEyeError as e:
                raise _Bad("uncertainty.noise_model.pose_noise", str(e)) from None
    if "noise_level" in u:
        _str(u["noise_level"], "uncertainty.noise_level", max_len=1000)
    return u


def _outliers(v, n: int | None) -> dict:
    o = _map(v, "outliers")
    if "inliers" in o:
        inl = o["inliers"]
        if not isinstance(inl, list) or not all(isinstance(b, bool) for b in inl):
            raise _Bad("outliers.inliers", "expected a list of true/false")
        if n is not None and len(inl) != n:
            raise _Bad("outliers.inliers", f"{len(inl)} entries for n_stations = {n}")
    if "n_rejected" in o:
        _int(o["n_rejected"], "outliers.n_rejected")
    st = o.get("stations", [])
    if not isinstance(st, list):
        raise _Bad("outliers.stations", f"expected a list, got {_kind(st)}")
    for k, r in enumerate(st):
        f = f"outliers.stations[{k}]"
        r = _map(r, f)
        _int(_need(r, "station", f), f"{f}.station")
        for key in ("kind", "reason"):
            if key in r:
                _str(r[key], f"{f}.{key}", max_len=10_000)
    return o


def _cross_validation(v, n: int | None) -> dict:
    """The leave-one-out section (:func:`handeye.validation.cross_validate`): per-station lists of
    one length, finite non-negative errors and bounds, p-values in [0, 1], a test block."""
    cv = _map(v, "cross_validation")
    if "skipped" in cv:
        _str(cv["skipped"], "cross_validation.skipped", max_len=1000)
        return cv
    f = "cross_validation"
    m = _int(_need(cv, "n_stations", f), f"{f}.n_stations", lo=1)
    if n is not None and m > n:
        raise _Bad(f"{f}.n_stations", f"{m} for n_stations = {n}")
    st = _need(cv, "stations", f)
    if not isinstance(st, list) or len(st) != m:
        raise _Bad(f"{f}.stations", f"expected {m} station numbers")
    for k, s in enumerate(st):
        _int(s, f"{f}.stations[{k}]", lo=1)
    for key in ("rotation_deg", "translation_mm"):
        b = _map(_need(cv, key, f), f"{f}.{key}")
        _nums(_need(b, "per_station", f"{f}.{key}"), f"{f}.{key}.per_station", m, lo=0.0)
        for k in ("rms", "max"):
            _num(_need(b, k, f"{f}.{key}"), f"{f}.{key}.{k}", lo=0.0)
    pb = _map(_need(cv, "predicted_bound_95", f), f"{f}.predicted_bound_95")
    for key in ("rotation_deg", "translation_mm"):
        _nums(_need(pb, key, f"{f}.predicted_bound_95"), f"{f}.predicted_bound_95.{key}", m, lo=0.0)
    p = _nums(_need(cv, "p_station", f), f"{f}.p_station", m, lo=0.0)
    if any(x > 1 for x in p):
        raise _Bad(f"{f}.p_station", "p-values must lie in [0, 1]")
    for key in ("mahalanobis_squared", "calibration_share_of_predicted_translation_variance"):
        if key in cv:
            _nums(cv[key], f"{f}.{key}", m, lo=0.0)
    for key in ("what", "definition", "station_numbering"):
        if key in cv:
            _str(cv[key], f"{f}.{key}", max_len=10_000)
    notes = cv.get("notes", [])
    if not isinstance(notes, list):
        raise _Bad(f"{f}.notes", f"expected a list of strings, got {_kind(notes)}")
    for k, x in enumerate(notes):
        _str(x, f"{f}.notes[{k}]", max_len=10_000)
    t = _map(_need(cv, "test", f), f"{f}.test")
    if "description" in t:
        _str(t["description"], f"{f}.test.description", max_len=10_000)
    for key in ("dof", "dof_noise"):
        if t.get(key) is not None:
            _num(t[key], f"{f}.test.{key}", lo=0.0)
    _num(_need(t, "statistic", f"{f}.test"), f"{f}.test.statistic", lo=0.0)
    pv = _num(_need(t, "p_value", f"{f}.test"), f"{f}.test.p_value", lo=0.0)
    lv = _num(_need(t, "level", f"{f}.test"), f"{f}.test.level", lo=0.0)
    if pv > 1 or not 0 < lv < 1:
        raise _Bad(f"{f}.test", "p_value must lie in [0, 1] and level in (0, 1)")
    if not isinstance(_need(cv, "consistent", f), bool):
        raise _Bad(f"{f}.consistent", "expected true or false")
    _str(_need(cv, "verdict", f), f"{f}.verdict", max_len=1000)
    return cv


def _method(v) -> str:
    from .. import solvers
    from ..reduced import METHOD as REDUCED

    m = _str(v, "method", max_len=200)
    base = m.split(" + ")[0].strip()
    known = (*solvers.names(), REDUCED)          # a registered solver, or the 4-DOF closed form (dof=4)
    if base not in known:
        raise _Bad("method", f"unknown method {m!r}; known methods: {', '.join(known)}")
    return m


def check_result(data, path="<result>") -> dict:
    """Validate a result dict against the one result-file schema; returns it normalized.

    Required: ``handeye_result``, ``setup`` (``eye_in_hand`` / ``eye_to_hand``), ``method`` (a
    registered solver, optionally ``"<name> + ..."``), ``n_stations``, ``n_motions``, ``X`` and
    ``Z`` (a finite rigid 4x4 ``matrix``, ROS frame names), ``residuals`` (finite per-station
    rotation and translation residuals, one per station), ``diagnostics``; optional, checked
    when present: ``warnings`` (strings), ``samples``, ``frame_names``, ``inputs``,
    ``uncertainty``, ``outliers``, ``camera_frame`` and the mapping sections ``timesync``,
    ``doctor``, ``sensitivity``, ``plan``, ``conventions``.  Derived fields of X and Z
    (translation, quaternion, axis-angle) are recomputed from the matrix.

    Raises :class:`~handeye.errors.InputFileError` naming ``path`` and the field.
    """
    try:
        return _check_result(data)
    except _Bad as e:
        raise InputFileError(path, f"result file field {e.field}: {e.message}") from None


def _given(v) -> None:
    """``given`` (``calibrate(dof=4)``, :mod:`handeye.reduced`): what the user gave, not estimated."""
    g = _map(v, "given")
    if _int(_need(g, "dof", "given"), "given.dof", lo=1) != 4:
        raise _Bad("given.dof", f"{g['dof']!r}; expected 4")
    _num(_need(g, "camera_z_m", "given"), "given.camera_z_m")
    if _str(_need(g, "frame", "given"), "given.frame", max_len=100) not in ("gripper", "base"):
        raise _Bad("given.frame", f"{g['frame']!r}; expected 'gripper' or 'base'")
    _str(_need(g, "what", "given"), "given.what", max_len=10_000)
    for key in ("axis_X", "axis_Z"):
        norm = float(np.linalg.norm(_nums(_need(g, key, "given"), f"given.{key}", 3)))
        if abs(norm - 1.0) > 1e-6:
            raise _Bad(f"given.{key}", f"norm {norm:.6g}; the robot's rotation axis is a unit vector")
    if "off_axis_rms_deg" in g:
        _num(g["off_axis_rms_deg"], "given.off_axis_rms_deg", lo=0.0)
    if "camera_yaw_deg" in g:
        if abs(_num(g["camera_yaw_deg"], "given.camera_yaw_deg")) > 360.0:
            raise _Bad("given.camera_yaw_deg", f"{g['camera_yaw_deg']!r}; expected an angle in -360..360 degrees")
        _str(_need(g, "what_yaw", "given"), "given.what_yaw", max_len=10_000)


def _check_result(data) -> dict:
    if not isinstance(data, dict) or "handeye_result" not in data:
        raise _Bad("handeye_result", "missing: not a handeye result file")
    out = dict(data)
    _version(data, "handeye_result", RESULT_VERSIONS)
    setup = _str(_need(data, "setup", ""), "setup")
    if setup not in ("eye_in_hand", "eye_to_hand"):
        raise _Bad("setup", f"{setup!r}; expected 'eye_in_hand' or 'eye_to_hand'")
    out["method"] = _method(_need(data, "method", ""))
    if "pairing" in data:
        from ..motions import PAIRINGS

        if _str(data["pairing"], "pairing", max_len=100) not in PAIRINGS:
            raise _Bad("pairing", f"unknown pairing {data['pairing']!r}; known: {', '.join(PAIRINGS)}")
    n = _int(_need(data, "n_stations", ""), "n_stations", lo=1)
    _int(_need(data, "n_motions", ""), "n_motions")
    out["X"], out["Z"] = _pose(data, "X"), _pose(data, "Z")
    res = _map(_need(data, "residuals", ""), "residuals")
    out["residuals"] = {**res, "rotation_deg": _residual_block(res, "rotation_deg", n),
                        "translation_mm": _residual_block(res, "translation_mm", n)}
    if "definition" in res:
        _str(res["definition"], "residuals.definition", max_len=10_000)
    _diagnostics(_need(data, "diagnostics", ""))
    w = data.get("warnings", [])
    if not isinstance(w, list):
        raise _Bad("warnings", f"expected a list of strings, got {_kind(w)}")
    for k, s in enumerate(w):
        _str(s, f"warnings[{k}]")
    out["warnings"] = list(w)
    if "refined" in data and not isinstance(data["refined"], bool):
        raise _Bad("refined", f"expected true or false, got {_kind(data['refined'])}")
    if "samples" in data:
        _samples(data["samples"], n)
    names = data.get("frame_names")
    if names is not None:
        for role, frame in _map(names, "frame_names").items():
            _frame(frame, f"frame_names.{role}")
    if data.get("inputs") is not None:
        for k, v in _map(data["inputs"], "inputs").items():
            _str(v, f"inputs.{k}", max_len=10_000)
            if k in ("robot_units", "sensor_units") and not set(v.split(",")) <= {"m", "mm"}:
                # how a pose file was read (handeye.io.stations.read_as): the units it was read in
                raise _Bad(f"inputs.{k}", f"{v!r:.40}; expected 'm' or 'mm'")
    if "uncertainty" in data:
        _uncertainty(data["uncertainty"])
    if "outliers" in data:
        _outliers(data["outliers"], n)
    if "sensor_scale" in data:
        sc = _map(data["sensor_scale"], "sensor_scale")
        if not _num(_need(sc, "value", "sensor_scale"), "sensor_scale.value") > 0:
            raise _Bad("sensor_scale.value", f"{sc['value']!r}; a scale of the sensor's translations is positive")
        if sc.get("std") is not None:
            _num(sc["std"], "sensor_scale.std", lo=0.0)
    if "given" in data:
        _given(data["given"])
    if "camera_frame" in data:
        cf = _map(data["camera_frame"], "camera_frame")
        out["camera_frame"] = _pose({"camera_frame": cf}, "camera_frame")
        if cf["child_frame"] != out["X"]["child_frame"]:
            raise _Bad("camera_frame.child_frame", f"{cf['child_frame']!r} is not X's child frame "
                                                   f"{out['X']['child_frame']!r}")
        if cf["parent_frame"] in (out["X"]["parent_frame"], out["Z"]["parent_frame"], out["Z"]["child_frame"]):
            raise _Bad("camera_frame.parent_frame", f"{cf['parent_frame']!r} is already a frame of X or Z: X would be "
                                                    "exported from a frame to itself or to a second parent")
        if "source" in cf:
            _str(cf["source"], "camera_frame.source", max_len=10_000)
    if data.get("cross_validation") is not None:
        _cross_validation(data["cross_validation"], n)
    for key in ("timesync", "doctor", "sensitivity", "plan", "conventions"):
        if key in data:
            _map(data[key], key)
    for key in ("transform", "quaternion_order"):
        if key in data.get("conventions", {}):
            _str(data["conventions"][key], f"conventions.{key}", max_len=10_000)
    return out


def read_result(path) -> dict:
    """Read a result file written by :func:`write_result` (YAML or JSON) back into a dict,
    validated by :func:`check_result`."""
    path = Path(path)
    if not path.is_file():
        raise InputFileError(path, "no such result file")
    data = load_structured(path)
    if isinstance(data, dict) and "handeye_rig_result" in data and "handeye_result" not in data:
        raise InputFileError(path, "a camera-rig result (several cameras, handeye.calibrate_rig): read it with "
                                   "handeye.io.rig.read_rig_result; 'handeye export' exports all its cameras")
    if not isinstance(data, dict) or "handeye_result" not in data:
        raise InputFileError(path, "not a handeye result file (no 'handeye_result' key)")
    return check_result(join_stations(data, path), path)


# ---- large results: the per-station arrays in a binary sidecar ---------------------------------

#: Results with more stations than this keep their per-station arrays (samples, residuals,
#: inlier flags) in a sidecar ``<result>.stations.npz`` instead of inline: a 1,000,000-station
#: YAML would otherwise hold 16 million numbers (300 MB) and take minutes to write and read.
STATIONS_INLINE_MAX = 10_000
_SIDE_KEYS = ("base_T_gripper", "cam_T_target", "residual_rot_deg", "residual_trans_mm", "inliers")


def split_stations(data: dict, path) -> tuple[dict, tuple | None]:
    """``(data, None)``, or for more than :data:`STATIONS_INLINE_MAX` stations the result without
    its per-station arrays (a ``stations_file`` section says where they are, and the residual
    blocks keep their rms and max) and ``(sidecar_path, npz_bytes)`` to write beside it."""
    import io

    n = data.get("n_stations", 0)
    if not isinstance(n, int) or n <= STATIONS_INLINE_MAX:
        return data, None
    arrays = {}
    out = dict(data)
    res = {k: dict(v) if isinstance(v, dict) else v for k, v in data["residuals"].items()}
    arrays["residual_rot_deg"] = np.asarray(res["rotation_deg"].pop("per_station"), dtype=float)
    arrays["residual_trans_mm"] = np.asarray(res["translation_mm"].pop("per_station"), dtype=float)
    out["residuals"] = res
    if "samples" in data:
        smp = dict(data["samples"])
        for k in ("base_T_gripper", "cam_T_target"):
            arrays[k] = np.asarray(smp.pop(k), dtype=float)
        out["samples"] = smp
    if "outliers" in data:
        o = dict(data["outliers"])
        arrays["inliers"] = np.asarray(o.pop("inliers"), dtype=bool)
        out["outliers"] = o
    cv = data.get("cross_validation")
    if isinstance(cv, dict) and "skipped" not in cv:
        # per-station leave-one-out lists of that many stations are not kept; the verdict is
        out["cross_validation"] = {"skipped": f"per-station leave-one-out lists are not kept for more than "
                                              f"{STATIONS_INLINE_MAX} stations; verdict: {cv.get('verdict')}"}
    side = Path(str(path) + ".stations.npz")
    out["stations_file"] = {
        "path": side.name, "n_stations": n, "arrays": sorted(arrays),
        "note": (f"{n} stations (more than {STATIONS_INLINE_MAX}): the per-station arrays (samples as rows "
                 "x, y, z, qx, qy, qz, qw in metres; residuals in deg and mm; inlier flags) are in this numpy "
                 ".npz file beside the result, read back by handeye.io.read_result")}
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return out, (str(side), buf.getvalue())


#: The sidecar's arrays: shape (given the number of stations n) and dtype.
_SIDE_SHAPES = {"base_T_gripper": ((7,), "<f8"), "cam_T_target": ((7,), "<f8"), "residual_rot_deg": ((), "<f8"),
                "residual_trans_mm": ((), "<f8"), "inliers": ((), "|b1")}
#: A sidecar may expand to at most this many times its size on disk (handeye writes it uncompressed;
#: np.savez_compressed of real residuals and poses gains less than 2x), and to any size up to
#: SIDECAR_FREE_BYTES: beyond both it is a compression bomb.
SIDECAR_MAX_RATIO = 50
SIDECAR_FREE_BYTES = 64 << 20


def _read_sidecar(side: Path, n: int) -> dict:
    """The per-station arrays of a sidecar of a result with ``n`` stations.

    Before anything is decompressed, every member's declared size (the zip directory) and the
    shape and dtype in its ``.npy`` header are checked against what ``n`` stations need, so a
    damaged or hostile sidecar (a compression bomb, an array of another length) is refused
    without expanding it."""
    import zipfile

    from numpy.lib import format as npy

    def bad(msg):
        return InputFileError(side, f"the result's per-station sidecar: {msg}")

    try:
        disk = side.stat().st_size
        with zipfile.ZipFile(side) as zf:
            infos = [i for i in zf.infolist() if i.filename.endswith(".npy") and i.filename[:-4] in _SIDE_KEYS]
            total = sum(i.file_size for i in infos)
            if total > max(SIDECAR_FREE_BYTES, SIDECAR_MAX_RATIO * disk):
                raise bad(f"its members declare {total / 1e6:.1f} MB uncompressed from {disk / 1e6:.1f} MB on disk "
                          f"(more than {SIDECAR_MAX_RATIO}x: a compression bomb, or not written by handeye); refused "
                          "before decompressing")
            arrays = {}
            for info in infos:
                key = info.filename[:-4]
                tail, dtype = _SIDE_SHAPES[key]
                want = (n, *tail)
                with zf.open(info) as f:
                    version = npy.read_magic(f)
                    if version not in ((1, 0), (2, 0)):
                        raise bad(f"member {info.filename!r}: .npy version {version} not supported")
                    read = npy.read_array_header_1_0 if version == (1, 0) else npy.read_array_header_2_0
                    shape, fortran, dt = read(f, max_header_size=10_000)
                    if shape != want or dt != np.dtype(dtype) or fortran:
                        raise bad(f"member {info.filename!r} holds an array of shape {shape} and dtype {dt}; "
                                  f"{n} stations need shape {want} and dtype {np.dtype(dtype)}")
                    need = f.tell() + int(np.prod(want)) * dt.itemsize
                    if info.file_size != need:
                        raise bad(f"member {info.filename!r} declares {info.file_size} bytes; its header says {need}")
                    a = np.frombuffer(f.read(need - f.tell()), dtype=dt)
                if a.size != int(np.prod(want)):
                    raise bad(f"member {info.filename!r} is truncated")
                arrays[key] = a.reshape(want)
    except InputFileError:
        raise
    except Exception as e:  # noqa: BLE001 - numpy/zipfile raise many types for a damaged file
        raise InputFileError(side, f"cannot read the result's per-station sidecar: {e}") from None
    return arrays


def join_stations(data: dict, path) -> dict:
    """The inverse of :func:`split_stations`: a result read with its sidecar's arrays put back."""
    sf = data.get("stations_file")
    if sf is None:
        return data
    if not isinstance(sf, dict) or not isinstance(sf.get("path"), str) or "/" in sf["path"] or "\\" in sf["path"]:
        raise InputFileError(path, "result file field stations_file: expected {path: NAME.stations.npz} beside the result")
    side = Path(path).parent / sf["path"]
    n = data.get("n_stations")
    if not isinstance(n, int) or isinstance(n, bool) or n < 1 or sf.get("n_stations") != n:
        raise InputFileError(path, f"result file field stations_file.n_stations: {sf.get('n_stations')!r} is not the "
                                   f"result's n_stations {n!r}")
    arrays = _read_sidecar(side, n)
    for k, a in arrays.items():
        if a.dtype.kind not in "fb" or (a.dtype.kind == "f" and not np.isfinite(a).all()):
            raise InputFileError(side, f"array {k!r} holds non-finite or non-numeric values")
    out = dict(data)
    res = {k: dict(v) if isinstance(v, dict) else v for k, v in data.get("residuals", {}).items()}
    for key, arr in (("rotation_deg", "residual_rot_deg"), ("translation_mm", "residual_trans_mm")):
        if arr in arrays and isinstance(res.get(key), dict):
            res[key]["per_station"] = arrays[arr].tolist()
    out["residuals"] = res
    if "base_T_gripper" in arrays and isinstance(data.get("samples"), dict):
        out["samples"] = {**data["samples"], **{k: arrays[k].tolist() for k in ("base_T_gripper", "cam_T_target")}}
    if "inliers" in arrays and isinstance(data.get("outliers"), dict):
        out["outliers"] = {**data["outliers"], "inliers": arrays["inliers"].tolist()}
    return out


def load_calibration(path):
    """Reload a result file as a :class:`~handeye.Calibration`, with its samples when stored.

    The samples (``samples:`` section: per station ``x, y, z, qx, qy, qz, qw`` in metres) let
    the calibration be re-solved (``handeye.calibrate(cal.base_T_gripper, cal.cam_T_target,
    method=...)``) or extended with more stations.
    """
    from ..diagnostics import MotionDiagnostics
    from ..result import Calibration

    data = read_result(path)
    X, Z = (np.array(data[k]["matrix"], dtype=float) for k in ("X", "Z"))
    res = data["residuals"]
    names = {f.name for f in dataclasses.fields(MotionDiagnostics)}
    diag = MotionDiagnostics(**{k: v for k, v in data["diagnostics"].items() if k in names})
    G = C = None
    if "samples" in data:
        G, C = (_from_rows(data["samples"][k]) for k in ("base_T_gripper", "cam_T_target"))
    return Calibration(
        X=X, Z=Z, setup=data["setup"], method=data["method"].split(" + ")[0].strip(),
        pairing=data.get("pairing", "auto"), n_stations=data["n_stations"], n_motions=data["n_motions"],
        residual_rot_deg=np.array(res["rotation_deg"]["per_station"], dtype=float),
        residual_trans_mm=np.array(res["translation_mm"]["per_station"], dtype=float),
        diagnostics=diag, warnings=list(data["warnings"]), base_T_gripper=G, cam_T_target=C,
        given=data.get("given"), **_quality(data, path))


def _quality(data: dict, path) -> dict:
    """The refinement's uncertainty, noise model, scale, inliers and cross-validation of a
    checked result (what :mod:`handeye.validation` needs), as Calibration keywords."""
    out = {"refined": bool(data.get("refined", "uncertainty" in data))}
    u = data.get("uncertainty")
    if u:
        for key, name in (("X", "covariance"), ("Z", "covariance_Z")):
            if key in u:
                c = np.array(u[key]["covariance"], dtype=float)      # checked by check_result
                out[name] = 0.5 * (c + c.T)
        out["noise"] = u.get("noise_model")
        out["noise_estimated"] = str(u.get("noise_level", "")).startswith("estimated")
    if "sensor_scale" in data:
        out["scale"] = float(data["sensor_scale"]["value"])
        sd = data["sensor_scale"].get("std")
        out["scale_std"] = None if sd is None else float(sd)
    o = data.get("outliers")
    if o and "inliers" in o:
        out["inliers"] = np.array(o["inliers"], dtype=bool)
        out["rejected"] = list(o.get("stations", []))
    if data.get("cross_validation") is not None:
        out["cross_validation"] = data["cross_validation"]
    return out


def _from_rows(rows):
    """Validated sample rows (``check_result``) -> (N, 4, 4)."""
    return se3.poses_from_quat_rows(rows, "samples")        # the one quaternion-row parser


def read_X_Z(path, *, setup: str | None = None) -> tuple:
    """The hand-eye transform X and the target placement Z (4x4, metres) of a calibration file.

    ``path`` is a result file written by ``handeye calibrate`` (X and Z), or an easy_handeye /
    MoveIt calibration YAML (X alone: Z is returned as None).  With ``setup`` (``"eye_in_hand"``
    or ``"eye_to_hand"``) a calibration for the other setup is refused.  Both transforms are
    checked as poses (:func:`handeye.se3.check_poses`).
    """
    from .easy_handeye import is_easy_handeye, read_easy_handeye

    p = Path(path)
    if p.is_file() and p.suffix.lower() in (".yaml", ".yml") and is_easy_handeye(load_structured(p)):
        cal = read_easy_handeye(p)
        if setup is not None and cal.setup != setup:
            raise InputFileError(path, f"the easy_handeye calibration is for {cal.setup!r} (eye_on_hand: "
                                       f"{str(cal.setup == 'eye_in_hand').lower()}), not {setup!r}")
        return cal.X, None
    data = read_result(path)
    if setup is not None and data["setup"] != setup:
        raise InputFileError(path, f"the result is for setup {data['setup']!r}, not {setup!r}")
    try:
        return tuple(se3.check_poses(np.array(data[k]["matrix"], float), k) for k in ("X", "Z"))
    except (KeyError, TypeError, ValueError) as e:
        raise InputFileError(path, f"X and Z need a 4x4 'matrix' ({type(e).__name__}: {e})") from None
