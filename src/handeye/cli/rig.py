"""``handeye calibrate --sensor NAME=FILE --sensor NAME=FILE ...`` (or ``--images NAME=GLOB ...``):
a rig of cameras (docs/rigs.md)."""

from __future__ import annotations

import warnings
from pathlib import Path

from ..errors import UsageError
from ._flags import cli_words


def _named(values, flag: str, what: str) -> list:
    """``NAME=VALUE`` (``CAMERA:TARGET=VALUE`` for ``--sensor``) -> ``[(camera, target, value)]``."""
    out = []
    for v in values:
        name, sep, value = v.partition("=")
        if not sep or not name or not value:
            raise UsageError(f"{flag} {v}: a rig takes every {what} as NAME={what.upper().replace(' ', '_')} "
                             f"(e.g. {flag} left=... {flag} right=...)")
        cam, _, tgt = name.partition(":")
        if tgt and flag != "--sensor":
            raise UsageError(f"{flag} {v}: CAMERA:TARGET names are for --sensor files (images see one target)")
        out.append((cam, tgt or "target", value))
    pairs = [(c, t) for c, t, _ in out]
    dup = next((p for p in pairs if pairs.count(p) > 1), None)
    if dup:
        raise UsageError(f"{flag}: camera {dup[0]!r}{'' if dup[1] == 'target' else f' (target {dup[1]!r})'} is given "
                         "twice")
    return out


def _is_rig(values) -> bool:
    """More than one value, or one ``NAME=...`` that is not itself an existing file or glob match."""
    import glob

    if len(values) > 1:
        return True
    return bool(values) and "=" in values[0] and not Path(values[0]).exists() and not glob.glob(values[0])


def _rig_inputs(args) -> dict | None:
    """``{"sensors": [(camera, target, file)]}`` or ``{"images": [...], "intrinsics": {...}}`` when
    the ``--sensor`` / ``--images`` values describe a rig, else None; then ``args.sensor``,
    ``args.images`` and ``args.intrinsics`` become the one value (or None) that the
    single-camera path expects."""
    sensors, images, intr = list(args.sensor or []), list(args.images or []), list(args.intrinsics or [])
    if not (_is_rig(sensors) or _is_rig(images)):
        if len(intr) > 1:
            raise UsageError("--intrinsics is given more than once; for a rig of cameras give --images NAME=GLOB "
                             "and --intrinsics NAME=FILE per camera")
        args.sensor, args.images = (sensors or [None])[0], (images or [None])[0]
        args.intrinsics = (intr or [None])[0]
        return None
    if sensors and images:
        raise UsageError("a rig takes its cameras as --sensor NAME=FILE or as --images NAME=GLOB, not both")
    if sensors:
        if intr:
            raise UsageError("--intrinsics goes with --images")
        return {"sensors": _named(sensors, "--sensor", "file")}
    cams = [c for c, _, _ in _named(images, "--images", "glob")]
    shared = [v for v in intr if not _is_rig([v])]
    if len(shared) > 1 or (shared and len(shared) != len(intr)):
        raise UsageError("--intrinsics: give one FILE|SPEC for every camera, or NAME=FILE|SPEC per camera")
    per = {c: v for c, _, v in _named([v for v in intr if v not in shared], "--intrinsics", "file")}
    unknown = sorted(set(per) - set(cams))
    if unknown:
        raise UsageError(f"--intrinsics {unknown[0]}=...: no --images {unknown[0]}=... names that camera")
    return {"images": _named(images, "--images", "glob"),
            "intrinsics": {c: per.get(c, shared[0] if shared else None) for c in cams}}


#: Flags of 'handeye calibrate' that a rig does not take (what they do has no rig form yet).
_NOT_FOR_RIGS = (("--bag", "bag"), ("--sync", "sync"), ("--no-refine", "no_refine"),
                 ("--dof", "dof"), ("--camera-z", "camera_z"), ("--camera-yaw", "camera_yaw"),
                 ("--report", "report"), ("--camera-frame", "camera_frame"), ("--child-frame", "child_frame"),
                 ("--overlays", "overlays"), ("--refine-intrinsics", "refine_intrinsics"),
                 ("--refine-offset", "refine_offset"), ("--offset", "offset"))


def _run_calibrate_rig(args, rig: dict) -> int:
    from ..io.rig import load_rig_stations, write_rig_result
    from ..io.stations import parse_exports
    from ..rig import Observations, calibrate_rig
    from ._options import _estimation

    stray = [flag for flag, attr in _NOT_FOR_RIGS if getattr(args, attr, None) not in (None, False, [])]
    stray += [flag for flag, attr, default in (("--loss", "loss", "linear"), ("--pairing", "pairing", "auto"),
                                               ("--method", "method", "zhuang_roth"))
              if getattr(args, attr, default) != default]
    if "sensors" in rig and args.target:
        stray.append("--target")
    if stray:
        raise UsageError(f"{', '.join(stray)} do not apply to a rig of cameras (--sensor/--images NAME=...); "
                         "see docs/rigs.md")
    if not args.robot:
        raise UsageError("a rig needs --robot FILE (the robot poses of the stations)")
    noise = _estimation(args)["noise"]
    setup = args.setup.replace("-", "_")
    reports = {}
    if "sensors" in rig:
        G, fields, inputs = load_rig_stations(args.robot, rig["sensors"], robot_units=args.robot_units or args.units,
                                              sensor_units=args.sensor_units or args.units,
                                              invert_robot=args.invert_robot, invert_sensor=args.invert_sensor,
                                              orthonormalize=args.orthonormalize)
    else:
        from .. import se3
        from ..io.trajectories import read_stations
        from ..vision.rig import rig_image_observations

        if not args.target:
            raise UsageError("--images needs --target SPEC, e.g. --target chessboard:9x6:0.0236")
        if args.invert_sensor or args.sensor_units:
            raise UsageError("--invert-sensor and --sensor-units apply to sensor pose files, not to --images")
        G = read_stations(args.robot, units=args.robot_units or args.units, name="base_T_gripper",
                          orthonormalize=args.orthonormalize)
        G = se3.inv(G) if args.invert_robot else G
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fields, reports = rig_image_observations(G, {c: g for c, _, g in rig["images"]}, args.target,
                                                     rig["intrinsics"], setup=setup)
        inputs = {"robot": args.robot, **{f"images {c}": g for c, _, g in rig["images"]}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")     # warnings are part of the result and printed below
        result = calibrate_rig(G, Observations(**fields), setup=setup, noise=noise, parent_frame=args.parent_frame,
                               estimate_scale=bool(getattr(args, "estimate_scale", False)),
                               robust=bool(getattr(args, "robust", False)), seed=getattr(args, "seed", 0) or 0)
    from ..io.rig import rig_result_dict
    from ._outputs import _gate_exports, _implausible_exit, _json, _to_stdout

    data = rig_result_dict(result, inputs=inputs)
    exports = parse_exports(_gate_exports(data, args))      # withheld for an implausible rig unless --force
    write_rig_result(result, None if args.output == "-" else args.output, exports=exports, inputs=inputs, data=data)
    if args.output == "-":
        _to_stdout(_json(data))
    if not args.quiet:
        for cam, rep in reports.items():
            used = len(rep["used"])
            print(f"camera {cam}: {used} of {len(rep['results'])} images used" + "".join(
                f"\n  station {k + 1}: {r.reason}" for k, r in enumerate(rep["results"]) if not r.accepted))
        print(cli_words(result.summary()))
        for p in [args.output] * (bool(args.output) and args.output != "-") + [p for _, p in exports]:
            print(f"written: {p}")
    return _implausible_exit(data, args)


def _refuse(message: str, code: int) -> int:
    import sys

    print(f"handeye: {message}", file=sys.stderr)
    return code


def _export_rig(args) -> int | None:
    """``handeye export RIG_RESULT -o FILE``: every camera's X in one file; returns the exit
    status, or None for a single-camera result (the caller exports it)."""
    from ..io.atomic import atomic_write
    from ..io.exports import format_from_path
    from ..io.poses import load_structured
    from ..io.rig import check_rig_result, is_rig_result, rig_export_text

    path = Path(args.result)
    if not path.is_file() or path.suffix.lower() not in (".yaml", ".yml", ".json"):
        return None
    data = load_structured(path)
    if not is_rig_result(data):
        return None
    stray = [f for f, on in (("--which Z", args.which != "X"), ("--parent-frame", args.parent_frame),
                             ("--child-frame", args.child_frame), ("--camera-frame", args.camera_frame),
                             ("--bag", args.bag)) if on]
    if stray:
        raise UsageError(f"{', '.join(stray)} do not apply to a rig result: it exports every camera's X under the "
                         "frame names it holds")
    fmt = args.format or ("json" if args.output == "-" else format_from_path(args.output))
    from ._outputs import _implausible, _to_stdout

    if _implausible(data) and not args.force:
        from . import EXIT_IMPLAUSIBLE

        bad = "; ".join(str(b.get("reason")) for b in _implausible(data))
        return _refuse(f"{args.result} holds an implausible rig result ({bad}); not exported (exit status "
                       f"{EXIT_IMPLAUSIBLE}); pass --force to export it anyway", EXIT_IMPLAUSIBLE)
    text = rig_export_text(check_rig_result(data, path), fmt)
    if args.output == "-":
        return _to_stdout(text) or 0
    atomic_write(args.output, text, protect=[args.result], executable=fmt == "ros2-static")
    if not args.quiet:
        print(f"written: {args.output} ({fmt}, every camera's X)")
    return 0
