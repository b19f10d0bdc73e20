"""Rig result files (:func:`handeye.calibrate_rig`) and their exports: one block per camera.

A rig result file is YAML or JSON with the key ``handeye_rig_result`` (a single-camera result has
``handeye_result``; the two schemas are separate, so a single-camera file reads exactly as
before and a rig file is never mistaken for one camera)::

    handeye_rig_result: 1
    setup: eye_in_hand
    cameras:   - {name, X: {name: gripper_T_<name>, parent_frame, child_frame, matrix, ...,
                   uncertainty}, n_stations_seen, residuals}
    targets:   - {name, Z: {...}}
    relative:  - {name: <a>_T_<b>, parent_frame: a, child_frame: b, matrix, ..., uncertainty}
    covariance: {order: [...], matrix: (6K + 6T) x (6K + 6T)}
    observations: {layout, rows: [[station, camera, target, x, y, z, qx, qy, qz, qw], ...]}
    samples: {layout, base_T_gripper: [[x, y, z, qx, qy, qz, qw], ...]}

Every number is checked where it is read (finite, bounded, sizes consistent, indices in range),
every name must be a ROS frame name, and the exports quote names for their language (shell,
Python, XML) as :mod:`handeye.io.exports` does.
"""

from __future__ import annotations

import shlex
from pathlib import Path

import numpy as np

from .. import se3
from ..errors import HandEyeError, InputFileError
from .atomic import Outputs
from .exports import (_launch_file, _launch_node, _matrix_rows, _static_args, _text, _urdf_joint, _xml,
                      _xml_head, format_from_path)
from .poses import load_structured
from .results import (_Bad, _covariance, _frame, _int, _map, _matrix, _need, _num, _nums, _pose, _str, _uncertainty,
                      _version, check_not_input, dump, text_values)

#: Export formats of a rig result (every camera's X in one file).
RIG_FORMATS = ("yaml", "json", "ros2-static", "launch", "urdf", "matrix")
#: The rig result-file versions this handeye reads (``handeye_rig_result: 1``).
RIG_RESULT_VERSIONS = (1,)
#: Most cameras and targets a rig file may hold.
MAX_NAMES = 1000
OBS_LAYOUT = "station, camera, target (0-based indices), x, y, z (m), qx, qy, qz, qw"
POSE_LAYOUT = "x, y, z, qx, qy, qz, qw (translation in metres, quaternion scalar last)"


def _rows7(T: np.ndarray) -> list:
    return se3.pose_rows(T).tolist()


def _pose_block(name, parent, child, T, cov, dof) -> dict:
    from ..result import describe_pose, uncertainty

    dof = tuple(None if d is None or not np.isfinite(d) else float(d) for d in dof)
    return {"name": name, "parent_frame": parent, "child_frame": child, **describe_pose(T),
            "uncertainty": uncertainty(T, cov, 0.95, dof)}


def rig_result_dict(result, *, inputs: dict | None = None) -> dict:
    """Plain data of a :class:`handeye.rig.RigCalibration` (the rig result file's schema)."""
    obs = result.observations
    cams, tgts = [], []
    for k, c in enumerate(result.cameras):
        p, ch = result.frames(c)
        m = obs.camera == k
        cams.append({"name": c, "X": _pose_block(f"{p}_T_{ch}", p, ch, result.X[c], result.covariance_of(c),
                                                  result.dof[c]),
                     "n_stations_seen": int(len(result.stations_of(c))),
                     "residuals": {"rotation_deg_rms": float(np.sqrt(np.mean(result.residual_rot_deg[m] ** 2))),
                                   "translation_mm_rms": float(np.sqrt(np.mean(result.residual_trans_mm[m] ** 2)))}})
    for t in result.targets:
        p, ch = result.frames(t)
        tgts.append({"name": t, "Z": _pose_block(f"{p}_T_{ch}", p, ch, result.Z[t], result.covariance_of(t),
                                                 result.dof[t])})
    rel = []
    for names in (result.cameras, result.targets):
        for b in names[1:]:
            T, cov, dof = result.relative(names[0], b)
            rel.append(_pose_block(f"{names[0]}_T_{b}", names[0], b, T, cov, dof))
    noise = {k: v for k, v in (result.noise or {}).items()}
    data = {
        "handeye_rig_result": 1,
        "conventions": {
            "transform": "parent_T_child maps child-frame coordinates into the parent frame: p_parent = T @ p_child",
            "units": {"translation": "m", "angles": "deg", "residual_translation": "mm"},
            "quaternion_order": "x, y, z, w (scalar last)",
            "covariance_convention": "[dtheta (rad), dt (m)], R_true = Exp(dtheta) @ R_est, t_true = t_est + dt, "
                                     "in the parent frame",
        },
        "setup": result.setup,
        "n_stations": int(result.n_stations),
        "n_observations": int(len(obs.station)),
        "cameras": cams, "targets": tgts, "relative": rel,
        "covariance": {"order": [f"X[{c}]" for c in result.cameras] + [f"Z[{t}]" for t in result.targets],
                       "matrix": np.asarray(result.covariance, float).tolist()},
        "noise": noise,
        "refinement": {"converged": bool(result.converged), "iterations": int(result.n_iterations)},
        "warnings": list(result.warnings),
        "diagnostics": {"implausible": [dict(b) for b in getattr(result, "implausible", [])],
                        "scale_check": [_plain(c) for c in getattr(result, "scale_check", [])]},
        "observations": {"layout": OBS_LAYOUT, "rows": np.concatenate(
            [np.stack([obs.station, obs.camera, obs.target], 1).astype(float), _rows7(obs.cam_T_target)],
            1).tolist() if len(obs.station) else []},
        "samples": {"layout": POSE_LAYOUT, "base_T_gripper": _rows7(result.base_T_gripper)},
    }
    if getattr(result, "rejected", None) is not None:
        data["robust"] = {"n_rejected": len(result.rejected),
                          "rejected": [{"camera": r["camera"], "target": r["target"], "station": int(r["station"]),
                                        "kind": r["kind"], "reason": r["reason"], "source": str(r["source"])}
                                       for r in result.rejected]}
    if getattr(result, "scale", None):
        data["scales"] = [{"camera": c, "target": t, "scale": float(v), "std": float(result.scale_std[(c, t)]),
                           "meaning": "this camera's translations of this target times scale are metric"}
                          for (c, t), v in result.scale.items()]
    for row in data["observations"]["rows"]:
        row[:3] = [int(v) for v in row[:3]]
    if inputs:
        data["inputs"] = {str(k): str(v) for k, v in inputs.items()}
    return text_values(data)            # a non-UTF-8 file name as \xNN (results.file_text)


def _plain(d: dict) -> dict:
    """A scale check's dict with plain numbers (None for what is not determined)."""
    return {k: (None if v is None else v if isinstance(v, (str, bool)) else
                int(v) if isinstance(v, (int, np.integer)) else float(v)) for k, v in d.items()}


def _names(data, key, block) -> list:
    items = _need(data, key, "")
    if not isinstance(items, list) or not 0 < len(items) <= MAX_NAMES:
        raise _Bad(key, f"expected a list of 1 to {MAX_NAMES} entries")
    out = []
    for k, it in enumerate(items):
        f = f"{key}[{k}]"
        it = _map(it, f)
        name = _frame(_need(it, "name", f), f"{f}.name")
        sec = _pose({block: _map(_need(it, block, f), f"{f}.{block}")}, block)
        if sec["child_frame"] != name:
            raise _Bad(f"{f}.{block}.child_frame", f"{sec['child_frame']!r} is not the {key[:-1]}'s name {name!r}")
        if "uncertainty" in sec:
            _uncertainty({block: sec["uncertainty"]})
        out.append({**it, block: sec})
    names = [it["name"] for it in out]
    if len(set(names)) != len(names):
        raise _Bad(key, f"names repeated: {names}")
    return out


def check_rig_result(data, path="<rig result>") -> dict:
    """Validate a rig result dict (module docstring); returns it normalized (derived fields of
    every transform recomputed from its matrix).  Raises :class:`InputFileError` naming ``path``
    and the field."""
    try:
        return _check(data)
    except _Bad as e:
        raise InputFileError(path, f"rig result file field {e.field}: {e.message}") from None


def _check(data) -> dict:
    if not isinstance(data, dict) or "handeye_rig_result" not in data:
        raise _Bad("handeye_rig_result", "missing: not a handeye rig result file")
    _version(data, "handeye_rig_result", RIG_RESULT_VERSIONS)
    setup = _str(_need(data, "setup", ""), "setup", max_len=100)
    if setup not in ("eye_in_hand", "eye_to_hand"):
        raise _Bad("setup", f"{setup!r}; expected 'eye_in_hand' or 'eye_to_hand'")
    n = _int(_need(data, "n_stations", ""), "n_stations", lo=1)
    out = dict(data)
    out["cameras"] = _names(data, "cameras", "X")
    out["targets"] = _names(data, "targets", "Z")
    K, T = len(out["cameras"]), len(out["targets"])
    if set(c["name"] for c in out["cameras"]) & set(t["name"] for t in out["targets"]):
        raise _Bad("targets", "a target has a camera's name")
    rel = data.get("relative", [])
    if not isinstance(rel, list) or len(rel) > 2 * MAX_NAMES:
        raise _Bad("relative", "expected a list")
    out["relative"] = [_pose({"relative": _map(r, f"relative[{k}]")}, "relative") for k, r in enumerate(rel)]
    for k, r in enumerate(out["relative"]):
        if "uncertainty" in r:
            _uncertainty({"X": r["uncertainty"]})
    if "covariance" in data:
        cv = _map(data["covariance"], "covariance")
        p = 6 * (K + T)
        _covariance(_need(cv, "matrix", "covariance"), "covariance.matrix", p)
    if "observations" in data:
        rows = _need(_map(data["observations"], "observations"), "rows", "observations")
        if not isinstance(rows, list) or len(rows) > 10_000_000:
            raise _Bad("observations.rows", "expected a list of rows")
        a = _matrix(rows, "observations.rows", len(rows), 10) if rows else np.zeros((0, 10))
        idx = a[:, :3]
        for j, (what, hi) in enumerate((("station", n), ("camera", K), ("target", T))):
            bad = (idx[:, j] != np.round(idx[:, j])) | (idx[:, j] < 0) | (idx[:, j] >= hi)
            if bad.any():
                raise _Bad(f"observations.rows[{int(np.argmax(bad))}]", f"{what} index {idx[bad][0, j]:g} is not "
                                                                         f"an integer in [0, {hi})")
        try:
            se3.poses_from_quat_rows(a[:, 3:], "observations")
        except HandEyeError as e:
            raise _Bad("observations.rows", str(e)) from None
    if "samples" in data:
        s = _map(data["samples"], "samples")
        rows = _need(s, "base_T_gripper", "samples")
        a = _matrix(rows, "samples.base_T_gripper", n, 7)
        try:
            se3.poses_from_quat_rows(a, "samples.base_T_gripper")
        except HandEyeError as e:
            raise _Bad("samples.base_T_gripper", str(e)) from None
    w = data.get("warnings", [])
    if not isinstance(w, list):
        raise _Bad("warnings", "expected a list of strings")
    for k, s in enumerate(w):
        _str(s, f"warnings[{k}]")
    if "diagnostics" in data:
        imp = _map(data["diagnostics"], "diagnostics").get("implausible", [])
        if not isinstance(imp, list):
            raise _Bad("diagnostics.implausible", "expected a list")
        for k, b in enumerate(imp):
            for key, v in _map(b, f"diagnostics.implausible[{k}]").items():
                _str(v, f"diagnostics.implausible[{k}].{key}", max_len=10_000)
        checks = _map(data["diagnostics"], "diagnostics").get("scale_check", [])
        if not isinstance(checks, list) or len(checks) > MAX_NAMES * MAX_NAMES:
            raise _Bad("diagnostics.scale_check", "expected a list")
        for k, c in enumerate(checks):
            f = f"diagnostics.scale_check[{k}]"
            c = _map(c, f)
            for key in ("scale", "std"):
                if c.get(key) is not None:
                    _num(c[key], f"{f}.{key}", lo=0.0)
            if not isinstance(c.get("consistent", True), bool):
                raise _Bad(f"{f}.consistent", "expected true or false")
    if "robust" in data:
        rb = _map(data["robust"], "robust")
        rej = _need(rb, "rejected", "robust")
        if not isinstance(rej, list) or len(rej) > 10_000_000:
            raise _Bad("robust.rejected", "expected a list")
        for k, r in enumerate(rej):
            f = f"robust.rejected[{k}]"
            r = _map(r, f)
            _int(_need(r, "station", f), f"{f}.station", lo=0)
            if r["station"] >= n:
                raise _Bad(f"{f}.station", f"{r['station']} is not a station index in [0, {n})")
            for key in ("camera", "target", "kind", "reason", "source"):
                _str(_need(r, key, f), f"{f}.{key}", max_len=10_000)
    if "scales" in data:
        sc = data["scales"]
        if not isinstance(sc, list) or len(sc) > MAX_NAMES * MAX_NAMES:
            raise _Bad("scales", "expected a list of {camera, target, scale, std}")
        cams, tgts = {c["name"] for c in out["cameras"]}, {t["name"] for t in out["targets"]}
        for k, c in enumerate(sc):
            f = f"scales[{k}]"
            c = _map(c, f)
            if _str(_need(c, "camera", f), f"{f}.camera", max_len=1000) not in cams:
                raise _Bad(f"{f}.camera", f"{c['camera']!r} is not a camera of the file")
            if _str(_need(c, "target", f), f"{f}.target", max_len=1000) not in tgts:
                raise _Bad(f"{f}.target", f"{c['target']!r} is not a target of the file")
            if not _num(_need(c, "scale", f), f"{f}.scale", lo=0.0) > 0:
                raise _Bad(f"{f}.scale", "must be positive")
            _num(_need(c, "std", f), f"{f}.std", lo=0.0)
    for key in ("noise", "conventions", "refinement", "inputs"):
        if key in data:
            _map(data[key], key)
    return out


def is_rig_result(data) -> bool:
    return isinstance(data, dict) and "handeye_rig_result" in data


def read_rig_result(path) -> dict:
    """Read and check a rig result file (YAML or JSON)."""
    path = Path(path)
    if not path.is_file():
        raise InputFileError(path, "no such result file")
    data = load_structured(path)
    if not is_rig_result(data):
        raise InputFileError(path, "not a handeye rig result file (no 'handeye_rig_result' key); a single-camera "
                                   "result is read with handeye.io.read_result")
    return check_rig_result(data, path)


def rig_export_text(data: dict, fmt: str) -> str:
    """Every camera's X of a checked rig result in one export (:data:`RIG_FORMATS`)."""
    if fmt in ("yaml", "json"):
        return dump(data, f"x.{fmt}")
    if fmt not in RIG_FORMATS:
        raise HandEyeError(f"a rig result exports to {', '.join(RIG_FORMATS)}, not {fmt!r} (for one camera's X in "
                           "another format, export it from the rig file's camera block)")
    cams = []
    for c in data["cameras"]:
        X = c["X"]
        p, ch = _frame(X["parent_frame"], "parent_frame"), _frame(X["child_frame"], "child_frame")
        cams.append((p, ch, se3.check_poses(np.array(X["matrix"], dtype=float), "X")))
    setup = str(data.get("setup", "")).replace("_", "-")
    head = [f"handeye rig calibration result ({setup}): {len(cams)} camera(s)",
            "direction: parent_T_child maps child coordinates into parent: p_parent = T @ p_child",
            "units: translation metres, angles radians"] + [f"camera {ch}: {p} -> {ch}" for p, ch, _ in cams]

    def header(prefix, quat):
        return "".join(f"{prefix}{_text(s)}\n" for s in head + [f"quaternion_order: {quat}"])

    if fmt == "ros2-static":
        body = "".join("ros2 run tf2_ros static_transform_publisher " + shlex.join(_static_args(T, p, ch)) + " &\n"
                       for p, ch, T in cams)
        return "#!/bin/sh\n" + header("# ", "x, y, z, w (scalar last): --qx --qy --qz --qw") + body + "wait\n"
    if fmt == "launch":
        return _launch_file(header("# ", "x, y, z, w (scalar last): --qx --qy --qz --qw"),
                            [_launch_node(T, p, ch) for p, ch, T in cams])
    if fmt == "urdf":
        quat = "none (URDF rpy: fixed-axis roll, pitch, yaw in radians, R = Rz(yaw) Ry(pitch) Rx(roll))"
        links = list(dict.fromkeys([p for p, _, _ in cams] + [ch for _, ch, _ in cams]))
        out = [_xml_head(header("  ", quat)) + "<robot name=\"handeye_rig_calibration\">\n"]
        out += [f"  <link name=\"{_xml(v)}\"/>\n" for v in links]
        out += [_urdf_joint(T, p, ch) for p, ch, T in cams]
        return "".join(out) + "</robot>\n"
    body = "".join(f"# {_text(p)}_T_{_text(ch)}\n" + _matrix_rows(T) + "\n" for p, ch, T in cams)
    return header("# ", "none (4x4 homogeneous matrices, row-major, one per camera)") + body


def write_rig_result(result, path, *, exports=(), inputs: dict | None = None, data: dict | None = None) -> dict:
    """Write a rig result (and ``exports``: ``(fmt or None, path)`` pairs) together, atomically:
    all or none.  ``data``: the result's :func:`rig_result_dict`, when already made.  Returns the
    data written."""
    protect = list((inputs or {}).values())
    data = rig_result_dict(result, inputs=inputs) if data is None else data
    check_rig_result(data, "the rig result")
    with Outputs(protect=protect) as out:
        if path is not None:
            check_not_input(path, protect)
            if Path(path).suffix.lower() not in (".yaml", ".yml", ".json"):
                raise InputFileError(path, "unknown result file type; use .yaml, .yml or .json")
            out.add(path, dump(data, path))
        for fmt, p in exports:
            fmt = fmt or format_from_path(p)
            out.add(p, rig_export_text(check_rig_result(data), fmt), executable=fmt == "ros2-static")
    return data


def load_rig_stations(robot, sensors, *, robot_units=None, sensor_units=None, invert_robot: bool = False,
                      invert_sensor: bool = False, orthonormalize: bool = False):
    """The robot poses and the observations of pose files, one per camera (and target).

    ``sensors`` is a list of ``(camera, target, path)``.  A sensor file without a station column
    has one row per robot station, in the robot file's order; a sensor file that leaves
    stations out names each row's station in an ``id`` (or ``station``) column, matched against
    the robot file's ``id`` column.  Errors name the file and line.

    Returns ``(base_T_gripper, observations, inputs)``: ``observations`` holds the fields of
    :class:`handeye.rig.Observations` (``Observations(**observations)``; io builds no
    calibration objects), ``inputs`` the files read by role.
    """
    from .poses import read_poses

    rp = read_poses(robot, units=robot_units, name="base_T_gripper", orthonormalize=orthonormalize)
    G = se3.inv(rp.poses) if invert_robot else rp.poses
    n = len(G)
    index = None
    if rp.ids:
        index = {}
        for k, i in enumerate(rp.ids):
            if i in index:
                raise InputFileError(robot, f"station id {_text(i)!r} repeats line {rp.lines[index[i]]}", rp.lines[k])
            index[i] = k
    cams, tgts, st, ca, ta, Cs, src = [], [], [], [], [], [], []
    for cam, tgt, path in sensors:
        pf = read_poses(path, units=sensor_units, name=f"cam_T_target of camera {cam}", orthonormalize=orthonormalize)
        C = se3.inv(pf.poses) if invert_sensor else pf.poses
        if pf.ids is None:
            if len(C) != n:
                raise InputFileError(path, f"{len(C)} poses for the {n} stations of {robot}: a camera that missed "
                                           "stations names each row's station in an 'id' column (docs/rigs.md)")
            rows = np.arange(n)
        else:
            if index is None:
                raise InputFileError(path, f"the rows name their stations ('id' column) but {robot} has no 'id' column "
                                           "to match them with")
            rows = np.empty(len(C), dtype=np.intp)
            for k, i in enumerate(pf.ids):
                if i not in index:
                    raise InputFileError(path, f"station {_text(i)!r} is not a station of {robot}", pf.lines[k])
                rows[k] = index[i]
            dup = np.flatnonzero(np.bincount(rows, minlength=n) > 1)
            if len(dup):
                k = int(np.flatnonzero(rows == dup[0])[1])
                raise InputFileError(path, f"station {_text(pf.ids[k])!r} appears twice", pf.lines[k])
        cams += [cam] if cam not in cams else []
        tgts += [tgt] if tgt not in tgts else []
        st.append(rows)
        ca.append(np.full(len(rows), cams.index(cam)))
        ta.append(np.full(len(rows), tgts.index(tgt)))
        Cs.append(C)
        src += [f"{path} line {ln}" if isinstance(ln, int) else f"{path} {ln}" for ln in pf.lines]
    obs = dict(station=np.concatenate(st), camera=np.concatenate(ca), target=np.concatenate(ta),
               cam_T_target=np.concatenate(Cs), cameras=tuple(cams), targets=tuple(tgts), sources=tuple(src))
    inputs = {"robot": str(robot), **{f"sensor {c}" + (f":{t}" if t != "target" else ""): str(p)
                                      for c, t, p in sensors}}
    return G, obs, inputs
