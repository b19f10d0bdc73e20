"""``handeye resolve``: re-solve a saved result with another method or more stations."""

from __future__ import annotations

import warnings

from ..errors import UsageError
from ._flags import cli_words
from ._options import _add_estimation, _add_outputs, _estimation, _method_names
from ._outputs import _implausible_exit, _write_outputs


def _add_resolve(s) -> None:
    s.add_argument("result", help="result file holding its samples")
    s.add_argument("--method", choices=_method_names(), help="solver (default: the result's)")
    s.add_argument("--pairing", choices=["auto", "all", "consecutive", "reference", "strided"])
    s.add_argument("--add-robot", metavar="FILE", help="more stations: robot poses base_T_gripper")
    s.add_argument("--add-sensor", metavar="FILE", help="more stations: sensor poses cam_T_target")
    s.add_argument("--units", choices=["m", "mm"], default=None, help="units of the added files")
    _add_estimation(s)
    s.add_argument("--output", "-o", metavar="FILE", help="write the new result (.yaml/.json; - for JSON on stdout)")
    _add_outputs(s)
    s.add_argument("--quiet", "-q", action="store_true")
    s.set_defaults(func=_run_resolve)


def _run_resolve(args) -> int:
    from ..calibration import resolve
    from ..io import load_calibration, read_poses, read_result, result_dict

    cal = load_calibration(args.result)
    old = read_result(args.result)
    if bool(args.add_robot) != bool(args.add_sensor):
        raise UsageError("give both --add-robot and --add-sensor (one pose per added station in each)")
    inputs = {**(old.get("inputs") or {}), "resolved_from": args.result}
    G = C = None
    if args.add_robot:
        G = read_poses(args.add_robot, units=args.units, name="base_T_gripper").poses
        C = read_poses(args.add_sensor, units=args.units, name="cam_T_target").poses
        inputs["added_robot"], inputs["added_sensor"] = args.add_robot, args.add_sensor
    if args.dof is None and args.camera_z is None and cal.given:
        # a 4-axis result keeps its given value unless the command gives another
        args.dof, args.camera_z = int(cal.given["dof"]), float(cal.given["camera_z_m"])
    elif args.dof is None and args.camera_z is not None and cal.given:
        args.dof = int(cal.given["dof"])
    if args.dof == 4 and args.camera_yaw is None and cal.given and "camera_yaw_deg" in cal.given:
        args.camera_yaw = float(cal.given["camera_yaw_deg"])      # and its given yaw
    options = _estimation(args)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = resolve(cal, G, C, method=args.method, pairing=args.pairing, source=args.result,
                         added=f"{args.add_robot} / {args.add_sensor}", **options)
    data = result_dict(result, inputs=inputs, extra={k: old[k] for k in ("frame_names", "timesync") if k in old})
    if "camera_frame" in old:
        data["camera_frame"] = old["camera_frame"]
    written = _write_outputs(data, args, protect=[args.result, args.add_robot, args.add_sensor], source=args.result)
    if not args.quiet:
        print(cli_words(result.summary()))
        for p in written:
            print(f"written: {p}")
    return _implausible_exit(data, args)
