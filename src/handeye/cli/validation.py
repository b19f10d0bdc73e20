"""``handeye validate``, ``handeye compare``, ``handeye touch``: is a calibration right?

Thin commands over :mod:`handeye.validation`: read the result file(s) and the new data, call
the library, print its summary, write its report (all or nothing).  Exit status 0 when the
check passes, 1 when it does not (like ``doctor``: a failed check) or the data are bad, 2 for
a wrong command line.
"""

from __future__ import annotations

import warnings

from ..errors import HandEyeError, UsageError


def _add_common_output(p) -> None:
    p.add_argument("--output", "-o", metavar="FILE", help="write the check's numbers to FILE (.yaml, .yml or .json; - for JSON on stdout)")
    p.add_argument("--level", type=float, default=0.05, metavar="ALPHA",
                   help="level of the verdict (default 0.05: a consistent calibration passes 95%% of the time)")
    p.add_argument("--quiet", "-q", action="store_true", help="print nothing but errors and the verdict")


def _add_given_noise(p) -> None:
    g = p.add_argument_group("pose noise (only when the calibration's noise was given and is not in the result)")
    g.add_argument("--robot-noise", nargs=2, type=float, metavar=("ROT_DEG", "TRANS_MM"),
                   help="robot pose noise (1-sigma)")
    g.add_argument("--sensor-noise", nargs="+", type=float, metavar="SIGMA",
                   help="sensor pose noise (1-sigma): ROT_DEG LATERAL_MM [DEPTH_MM]")


def _given_noise(args):
    if not (args.robot_noise or args.sensor_noise):
        return None
    from ._options import _estimation

    ns = type("A", (), {"noise": "auto", "robot_noise": args.robot_noise, "sensor_noise": args.sensor_noise,
                        "no_refine": False, "loss": "linear", "robust": False, "estimate_scale": False, "seed": 0})
    return _estimation(ns)["noise"]


def _level(args) -> float:
    import math

    if not (math.isfinite(args.level) and 0 < args.level < 1):
        raise UsageError(f"--level {args.level:g}: a level lies strictly between 0 and 1 (e.g. 0.05)")
    return args.level


def _load(path):
    from pathlib import Path

    from ..io import load_calibration

    if not Path(path).is_file():
        raise HandEyeError(f"{path}: no such result file (the YAML/JSON written by 'handeye calibrate -o')")
    return load_calibration(path)


def _write(args, data: dict, protect) -> None:
    if args.output:
        from ._outputs import _write_data

        _write_data(args.output, data, protect=protect)
        if not args.quiet and args.output != "-":
            print(f"written: {args.output}")


# ---------------------------------------------------------------------------------- validate


def _add_validate(p) -> None:
    from ._options import _add_inputs

    p.description = ("Predict new stations (robot and sensor poses recorded after the calibration, with the camera "
                     "where it was) from a result file, and test the prediction errors against the error bars the "
                     "calibration predicts for them (its covariance plus the estimated pose noise). Inputs as for "
                     "'calibrate': pose files, time-stamped streams (--sync), a bag (--bag), or images (--images).")
    p.add_argument("result", help="result file written by 'handeye calibrate -o' (it holds its stations)")
    _add_inputs(p, solve=False)
    for a in p._actions:                       # the setup comes from the result file
        if a.dest == "setup":
            a.required, a.default = False, None
            a.help = "the result's setup (optional; checked against the result file)"
    v = p.add_argument_group("image input (instead of --sensor; needs handeye[vision])")
    v.add_argument("--images", metavar="GLOB", help="images of the target, one per robot pose in natural file-name order")
    v.add_argument("--target", metavar="SPEC", help="calibration target, e.g. chessboard:9x6:0.0236")
    v.add_argument("--intrinsics", metavar="FILE|SPEC", help="camera intrinsics file or fx,fy,cx,cy[,k1,k2,p1,p2,k3]")
    p.add_argument("--target-moved", action="store_true",
                   help="the target was moved since the calibration: re-estimate its pose from the new stations and "
                        "test X alone")
    _add_given_noise(p)
    _add_common_output(p)
    p.set_defaults(func=_run_validate)


def _new_stations(args, cal):
    """(base_T_gripper, cam_T_target, station numbers, inputs, notes) of the new data."""
    setup = cal.setup
    if args.images:
        if args.sensor or args.bag or args.sync:
            raise UsageError("--images replaces --sensor: do not combine it with --sensor, --bag or --sync")
        if not args.robot or not args.target:
            raise UsageError("--images needs --robot FILE (one pose per image) and --target SPEC")
        from pathlib import Path

        from .. import se3
        from ..io.trajectories import read_stations
        from ..vision.intrinsics import load_intrinsics
        from ..vision.pipeline import image_paths, image_stations
        from ..vision.targets import parse_target

        if not args.intrinsics:
            raise UsageError("--images needs --intrinsics (the camera's intrinsics used for the calibration)")
        G = read_stations(args.robot, units=args.robot_units or args.units, name="base_T_gripper",
                          orthonormalize=args.orthonormalize)
        if args.invert_robot:
            G = se3.inv(G)
        paths = image_paths(args.images)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            st = image_stations(G, paths, parse_target(args.target), load_intrinsics(args.intrinsics), setup=setup,
                                X=cal.X, Z=cal.Z, min_stations=2 if args.target_moved else 1)
        notes = [f"image {k + 1} ({Path(r.name).name}) not used: {r.reason}"
                 for k, r in enumerate(st["results"]) if not r.accepted]
        return (st["base_T_gripper"], st["cam_T_target"], [k + 1 for k in st["used"]],
                {"robot": args.robot, "images": args.images}, notes)
    if args.target or args.intrinsics:
        raise UsageError("--target and --intrinsics go with --images")
    from ._inputs import _load_inputs

    args.setup = setup.replace("_", "-")
    loaded = _load_inputs(args)
    return loaded.base_T_gripper, loaded.cam_T_target, None, loaded.inputs, []


def _run_validate(args) -> int:
    from ..validation import validate

    level = _level(args)
    cal = _load(args.result)
    if args.setup is not None and args.setup.replace("-", "_") != cal.setup:
        raise HandEyeError(f"{args.result}: the result is for {cal.setup.replace('_', '-')}, not {args.setup}")
    G, C, numbers, inputs, notes = _new_stations(args, cal)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        v = validate(cal, G, C, noise=_given_noise(args), target_moved=args.target_moved, level=level)
    if numbers is not None:
        v.stations = numbers
    v.notes += notes
    data = {"handeye_validation": 1, "result": str(args.result), "inputs": {k: str(x) for k, x in inputs.items()},
            "units": {"rotation": "deg", "translation": "mm"}, **v.to_dict()}
    from ..io.stations import input_paths

    _write(args, data, [args.result, *input_paths(inputs)])
    if args.quiet:
        own = " (not an independent check: the calibration's own stations)" if v.own_stations else ""
        print(f"validation: {v.verdict}{own}")
    else:
        print(v.summary())
    return 0 if v.consistent else 1


# ---------------------------------------------------------------------------------- compare


def _add_compare(p) -> None:
    p.description = ("Did the camera move? Compare two calibrations of the same setup (an old one and a new one): "
                     "the difference of X (and Z) against both their uncertainties, in degrees and millimetres, "
                     "with the test statistic and p-value.")
    p.add_argument("old", help="the earlier result file")
    p.add_argument("new", help="the later result file")
    _add_common_output(p)
    p.set_defaults(func=_run_compare)


def _run_compare(args) -> int:
    from ..io import read_result
    from ..validation import compare

    level = _level(args)
    old, new = _load(args.old), _load(args.new)
    names = [read_result(f)["X"]["name"] for f in (args.old, args.new)]
    d = compare(old, new, level=level)
    data = {"handeye_compare": 1, "old": str(args.old), "new": str(args.new), **d.to_dict()}
    if names[0] != names[1]:
        data["note"] = f"the results name X differently ({names[0]} and {names[1]}): check they are one camera"
    _write(args, data, [args.old, args.new])
    if args.quiet:
        print("camera moved" if d.moved else "camera did not move detectably")
    else:
        print(d.summary())
        if "note" in data:
            print(f"note: {data['note']}")
    return 1 if d.moved else 0


# ---------------------------------------------------------------------------------- touch


def _add_touch(p) -> None:
    p.description = ("Touch test, the integrator's check at the robot: touch a point with the robot's tool tip "
                     "(its position in the base frame, or the flange pose and the TCP), measure the same point with "
                     "the camera (a depth camera's point, a target corner, or a pixel with its depth), and see how far "
                     "apart the calibration puts them, against the predicted uncertainty. Repeat the point options for "
                     "several points (paired in order).")
    p.add_argument("result", help="result file written by 'handeye calibrate -o'")
    p.add_argument("--robot-point", action="append", default=[], metavar="x,y,z",
                   help="a touched point in the base frame (the controller's tool-tip position)")
    p.add_argument("--touch-pose", action="append", default=[], metavar="x,y,z,qx,qy,qz,qw",
                   help="the flange pose base_T_flange at a touch (with --tcp, instead of --robot-point)")
    p.add_argument("--tcp", metavar="x,y,z", help="the tool tip in the flange frame")
    p.add_argument("--camera-point", action="append", default=[], metavar="x,y,z",
                   help="the point in the camera frame (depth camera, or a target corner)")
    p.add_argument("--pixel", action="append", default=[], metavar="u,v",
                   help="the point's pixel (with --depth and --intrinsics, instead of --camera-point)")
    p.add_argument("--depth", action="append", default=[], metavar="Z", help="the pixel's depth along the optical axis")
    p.add_argument("--intrinsics", metavar="FILE|SPEC", help="camera intrinsics for --pixel")
    p.add_argument("--robot", dest="robot_pose", action="append", default=[], metavar="x,y,z,qx,qy,qz,qw",
                   help="eye-in-hand: the robot pose base_T_gripper when the camera measured the point")
    p.add_argument("--camera-sigma", metavar="S or SX,SY,SZ",
                   help="the camera's measurement noise of the point (1-sigma, camera frame x,y,z), each with its "
                        "unit: 0.5mm,0.5mm,1.5mm (m, cm, mm, um)")
    p.add_argument("--robot-sigma", metavar="S or SX,SY,SZ",
                   help="the touch's own positioning noise (1-sigma, base frame), with its unit: 0.2mm")
    p.add_argument("--units", choices=["m", "mm"], default="m",
                   help="units of every point, depth and pose translation given here (default m); sigmas carry "
                        "their own unit")
    _add_given_noise(p)
    _add_common_output(p)
    p.set_defaults(func=_run_touch)


def _run_touch(args) -> int:
    from ._options import _floats, _pose_arg
    from ._units import _sigmas
    from ..validation import camera_point_from_pixel, touch

    level = _level(args)
    k = 1e-3 if args.units == "mm" else 1.0
    cal = _load(args.result)

    def numbers(text, flag, n):
        return [v * k for v in _floats(text, flag, n)]

    def points(vals, flag):
        return [numbers(v, flag, (3,)) for v in vals]

    def poses(vals, flag):
        out = []
        for v in vals:
            x = _floats(v, flag, (7,))
            out.append(_pose_arg(",".join(repr(a * k) if i < 3 else repr(a) for i, a in enumerate(x)), flag))
        return out

    if args.camera_point and args.pixel:
        raise UsageError("give --camera-point or --pixel (with --depth and --intrinsics), not both")
    if args.pixel:
        if not args.intrinsics or len(args.depth) != len(args.pixel):
            raise UsageError("--pixel needs --intrinsics and one --depth per --pixel")
        from ..vision.intrinsics import load_intrinsics

        px = [_floats(v, "--pixel", (2,)) for v in args.pixel]
        z = [numbers(v, "--depth", (1,))[0] for v in args.depth]
        pc = camera_point_from_pixel(px, z, load_intrinsics(args.intrinsics))
    elif args.camera_point:
        if args.depth or args.intrinsics:
            raise UsageError("--depth and --intrinsics go with --pixel")
        pc = points(args.camera_point, "--camera-point")
    else:
        raise UsageError("give the camera's measurement of the point: --camera-point x,y,z or --pixel u,v --depth Z")
    if args.robot_point and (args.touch_pose or args.tcp):
        raise UsageError("give --robot-point, or --touch-pose with --tcp, not both")
    robot_point = points(args.robot_point, "--robot-point") if args.robot_point else None
    touch_pose = poses(args.touch_pose, "--touch-pose") if args.touch_pose else None
    tcp = numbers(args.tcp, "--tcp", (3,)) if args.tcp else None
    if robot_point is None and (touch_pose is None or tcp is None):
        raise UsageError("give the touched point: --robot-point x,y,z (base frame), or --touch-pose and --tcp")
    G = poses(args.robot_pose, "--robot") if args.robot_pose else None

    cs, rs = (_sigmas(args.camera_sigma, "--camera-sigma", args.units),
              _sigmas(args.robot_sigma, "--robot-sigma", args.units))
    t = touch(cal, robot_point, pc, base_T_gripper=G, camera_point_cov=cs, robot_point_cov=rs, tcp=tcp,
              touch_pose=touch_pose, noise=_given_noise(args), level=level)
    sigmas = {f"{k}_sigma_mm": [1e3 * v for v in x] for k, x in (("camera", cs), ("robot", rs)) if x is not None}
    data = {"handeye_touch": 1, "result": str(args.result), **sigmas, **t.to_dict()}
    _write(args, data, [args.result, args.intrinsics])
    if args.quiet:
        print(f"touch test: {'consistent' if t.consistent else 'NOT consistent'}")
    else:
        print(t.summary())
    return 0 if t.consistent else 1
