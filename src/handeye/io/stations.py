"""Inputs to a calibration: station poses from files, time-stamped streams or a ROS bag, and
every output file of a result written together (nothing is written if any of them fails).

These are what ``handeye calibrate`` and ``handeye doctor`` do with their input and output
options, callable from Python.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import se3
from ..errors import HandEyeError, UsageError

NAMES = {"robot": "base_T_gripper", "sensor": "cam_T_target"}


@dataclass
class LoadedStations:
    """Station poses (metres) ready for :func:`handeye.calibrate`, with their provenance.

    ``inputs`` names the files, bag and streams read, and how each pose file was read
    (``robot_layout``, ``robot_rotation``, ``robot_units``, ... :func:`read_as`); ``extra`` holds
    result sections produced while loading (``frame_names`` from a bag, ``timesync`` from time
    alignment).
    """

    base_T_gripper: np.ndarray
    cam_T_target: np.ndarray
    inputs: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)


#: How a pose file was read, as ``inputs`` keys ``<role>_<key>`` (all strings; see
#: :func:`handeye.io.poses.describe`).
READ_AS_KEYS = ("layout", "rotation", "units", "units_from", "delimiter", "decimal", "series", "pairing")


def read_as(role: str, how: dict) -> dict:
    """``inputs`` entries ``<role>_layout``, ``<role>_rotation``, ``<role>_units``, ... of a file
    read as ``how`` says."""
    return {f"{role}_{k}": str(how[k]) for k in READ_AS_KEYS if how.get(k) is not None}


def input_paths(inputs: dict) -> list:
    """The files and streams named in ``inputs``, without the entries of :func:`read_as`: what an
    output must not be written over."""
    said = {f"{r}_{k}" for r in ("robot", "sensor") for k in READ_AS_KEYS}
    return [v for k, v in inputs.items() if k not in said]


def read_as_text(inputs: dict, role: str) -> str | None:
    """One line saying how ``role``'s file was read, from a result's ``inputs`` (None if not said)."""
    g = {k: inputs.get(f"{role}_{k}") for k in READ_AS_KEYS}
    if g["layout"] is None:
        return None
    parts = [f"layout {g['layout']}", g["rotation"]]
    if g["units"]:
        parts.append(f"translations in {g['units']}" + (f" ({g['units_from']})" if g["units_from"] else ""))
    if g["delimiter"]:
        parts.append(f"{g['delimiter']}-separated, decimal {g['decimal']}")
    for k in ("series", "pairing"):
        if g[k]:
            parts.append(g[k])
    return f"{role} file {inputs.get(role)}: " + "; ".join(p for p in parts if p)


def _stream_spec(frames, topic, role):
    from .bags import parse_frames

    if frames and topic:
        raise UsageError(f"give {role}_frames= or {role}_topic=, not both")
    return parse_frames(frames) if frames else topic


def load_stations(
    robot=None,
    sensor=None,
    *,
    bag=None,
    robot_frames: str | None = None,
    sensor_frames: str | None = None,
    robot_topic: str | None = None,
    sensor_topic: str | None = None,
    robot_units: str | None = None,
    sensor_units: str | None = None,
    invert_robot: bool = False,
    invert_sensor: bool = False,
    orthonormalize: bool = False,
    sync: bool = False,
    setup: str = "eye_in_hand",
    max_offset: float = 1.0,
    offset: float | None = None,
    stations: str = "settled",
    refine_offset: bool = False,
    solve_X=None,
) -> LoadedStations:
    """Read robot (``base_T_gripper``) and sensor (``cam_T_target``) poses per station.

    Either station files (one pose per station, same order), or time-stamped streams (files with
    ``sync=True``, or a ROS bag's TF frames / pose topics) that are aligned in time and reduced
    to stations by :func:`handeye.timesync.synchronize`.  ``invert_*`` invert a side whose file
    holds the inverse transform; nothing is changed unless asked.

    ``refine_offset`` refines the clock offset jointly with X, which needs the solving step
    ``solve_X(base_T_gripper, cam_T_target, setup) -> X`` (e.g.
    :func:`handeye.calibration.closed_form_X`): reading does not calibrate.
    """
    from .bags import read_bag
    from .trajectories import is_series, pair_series, read_series, read_stations, read_trajectory

    if not (sync or bag is not None):
        stray = [k for k, on in (("offset", offset is not None), ("refine_offset", refine_offset),
                                 ("stations", stations != "settled"), ("max_offset", max_offset != 1.0),
                                 ("solve_X", solve_X is not None)) if on]
        if stray:
            raise UsageError(f"{', '.join(stray)} apply to time-stamped streams (sync=True, or a bag); "
                             "station files are read one pose per station")
    inputs, extra = {}, {}
    units = {"robot": robot_units, "sensor": sensor_units}
    files = {"robot": robot, "sensor": sensor}
    specs = {"robot": _stream_spec(robot_frames, robot_topic, "robot"),
             "sensor": _stream_spec(sensor_frames, sensor_topic, "sensor")}
    sync = sync or bag is not None
    for role in ("robot", "sensor"):
        if files[role] and specs[role]:
            raise UsageError(f"give {role}=FILE or a bag stream ({role}_frames=/{role}_topic=), not both")
        if not files[role] and not (bag and specs[role]):
            raise UsageError(f"no {role} poses: give {role}=FILE" +
                               (f", or {role}_frames=PARENT:CHILD / {role}_topic=TOPIC with bag=" if bag else
                                " (or bag= with robot_frames=/sensor_frames=)"))
        if specs[role] and not bag:
            raise UsageError(f"{role}_frames=/{role}_topic= read from a bag: give bag=")
    streams = {}
    bag_streams = {r: specs[r] for r in ("robot", "sensor") if specs[r] and not files[r]}
    if bag_streams:
        streams.update(read_bag(bag, {NAMES[r]: s for r, s in bag_streams.items()}))
        streams = {r: streams[NAMES[r]] for r in bag_streams}
        inputs["bag"] = str(bag)
        fn = {}
        for r, s in bag_streams.items():
            if not isinstance(s, str):
                a, b = ("base", "gripper") if r == "robot" else ("cam", "target")
                fn[a], fn[b] = s
            inputs[f"{r}_stream"] = ":".join(s) if not isinstance(s, str) else s
        if fn:
            extra["frame_names"] = fn
    for role in ("robot", "sensor"):
        if files[role]:
            inputs[role] = str(files[role])
            if sync:
                streams[role] = read_trajectory(files[role], units=units[role], name=NAMES[role])
                inputs.update(read_as(role, streams[role].how))
    if sync:
        from ..timesync import synchronize

        for role, flag in (("robot", invert_robot), ("sensor", invert_sensor)):
            if flag:
                streams[role].poses = se3.inv(streams[role].poses)
        if orthonormalize:
            for role in streams:
                streams[role].poses = se3.check_poses(streams[role].poses, NAMES[role], orthonormalize=True)
        sy = synchronize(streams["robot"], streams["sensor"], setup=setup, max_offset=max_offset, offset=offset,
                         stations=stations, refine_with_X=refine_offset, solve_X=solve_X if refine_offset else None)
        extra["timesync"] = sy.to_dict()
        return LoadedStations(sy.base_T_gripper, sy.cam_T_target, inputs, extra)
    if is_series(files["robot"]) and is_series(files["sensor"]):
        # two one-file-per-station series: paired by the station numbers in the file names
        sr, ss = (read_series(files[r], units=units[r], name=NAMES[r]) for r in ("robot", "sensor"))
        ir, isn = pair_series(sr, ss, files["robot"], files["sensor"])
        G, C = sr.poses[ir], ss.poses[isn]
        for role, s in (("robot", sr), ("sensor", ss)):
            inputs.update(read_as(role, {**s.how, "pairing": "paired with the other series by station number"}))
        if orthonormalize:
            G = se3.check_poses(G, NAMES["robot"], orthonormalize=True)
            C = se3.check_poses(C, NAMES["sensor"], orthonormalize=True)
        return LoadedStations(se3.inv(G) if invert_robot else G, se3.inv(C) if invert_sensor else C, inputs, extra)
    G, how = read_stations(files["robot"], units=units["robot"], name=NAMES["robot"], orthonormalize=orthonormalize,
                           return_how=True)
    inputs.update(read_as("robot", how))
    C, how = read_stations(files["sensor"], units=units["sensor"], name=NAMES["sensor"], orthonormalize=orthonormalize,
                           return_how=True)
    inputs.update(read_as("sensor", how))
    if len(G) != len(C):
        raise HandEyeError(f"{files['robot']} has {len(G)} poses but {files['sensor']} has "
                           f"{len(C)}: one robot and one sensor pose per station are needed "
                           "(for continuous streams with stamps, pass sync=True)")
    return LoadedStations(se3.inv(G) if invert_robot else G, se3.inv(C) if invert_sensor else C, inputs, extra)


def parse_exports(specs) -> list:
    """``[FORMAT:]FILE`` export specs -> ``[(format, path)]``; an unknown FORMAT is an error."""
    from .exports import FORMATS, format_from_path

    out = []
    for spec in specs:
        fmt, sep, path = spec.partition(":")
        if sep and fmt in FORMATS:
            out.append((fmt, path))
        elif sep and len(fmt) > 1 and re.fullmatch(r"[A-Za-z0-9_-]+", fmt):
            raise HandEyeError(f"export {spec}: unknown format {fmt!r}; use one of {', '.join(FORMATS)} "
                               "(or give just a file name whose extension says the format)")
        else:
            out.append((format_from_path(spec), spec))
    return out


def write_outputs(data: dict, *, output=None, report=None, report_html=None, exports=(), protect=(), source=None,
                  tf_tree=None, plots=()) -> list:
    """Write a result dict's file (YAML/JSON), HTML report, exports and plots, all or nothing.

    Every path is checked and every output rendered before the first write; then all files are
    written to temporary files and renamed only when all of them were written
    (:class:`handeye.io.atomic.Outputs`), so an error leaves nothing behind, and names the
    user's path.  Nothing is written over a path in ``protect``; a replaced file keeps its mode;
    the ``.sh`` export is executable.

    ``report`` is the HTML report's path and ``report_html`` its page
    (:func:`handeye.report.render_report`; io writes files, it does not render them).
    ``source`` names where ``data`` came from in error messages.  ``tf_tree``
    (:func:`handeye.io.frames.read_tf_tree` of the bag) enables the TF check: a warning
    (:class:`~handeye.errors.FrameWarning`) when an exported child frame already has another
    parent in the bag.  ``plots``: extra ``(path, bytes)`` outputs committed with the rest.
    Returns the paths written.
    """
    import warnings

    from ..errors import FrameWarning
    from .atomic import Outputs
    from .exports import export_text
    from .results import dump, split_stations

    out = Outputs(protect=protect)
    targets = ([("result", output)] if output else []) + ([("report", report)] if report else []) + \
        [(fmt, path) for fmt, path in parse_exports(exports)]
    for _, p in targets:
        out.check(p)
    jobs = []
    for kind, p in targets:
        if kind == "result":
            if Path(p).suffix.lower() not in (".yaml", ".yml", ".json"):
                raise HandEyeError(f"{p}: unknown result file type {Path(p).suffix!r}; use .yaml, .yml or .json")
            small, side = split_stations(data, p)     # large results: per-station arrays beside it
            jobs.append((p, dump(small, p), False))
            if side is not None:
                out.check(side[0])
                jobs.append((side[0], side[1], False))
        elif kind == "report":
            if not isinstance(report_html, str):
                raise UsageError(f"{p}: write_outputs(report=...) needs report_html=handeye.report.render_report(data) "
                                 "(io writes the page; it does not render it)")
            jobs.append((p, report_html, False))
        else:
            text = export_text(data, kind, source=source)
            jobs.append((p, text, kind == "ros2-static"))
            if tf_tree is not None and kind in ("ros2-static", "launch", "urdf", "xacro"):
                for w in tf_conflicts(data, tf_tree):
                    warnings.warn(w, FrameWarning, stacklevel=2)
    for p, content in plots:
        jobs.append((p, content, False))
    for p, content, executable in jobs:
        out.add(p, content, executable=executable)
    return out.commit()


def tf_conflicts(data: dict, tf_tree, which: str = "X") -> list:
    """Messages for each exported frame of ``which`` that already has another parent in the bag."""
    from .exports import _pick

    T, p, c, _ = _pick(data, which, None, None, "the result")
    msgs = []
    for parent in tf_tree.parents(c):
        if parent != p.lstrip("/"):
            hint = (f"; export to the camera's base frame instead (camera_frame={parent!r} if {parent} is the "
                    f"camera's own frame)" if which == "X" and "camera_frame" not in data else "")
            msgs.append(f"{c!r} already has the parent {parent!r} in {tf_tree.source}"
                        f"{' (/tf_static)' if (parent, c.lstrip('/')) in tf_tree.static else ' (/tf)'}: publishing "
                        f"{p} -> {c} as well gives it two parents, which TF does not allow{hint}")
    return msgs
