"""``handeye calibrate`` from pose files, time-stamped streams or a bag."""

from __future__ import annotations

import sys
import warnings

from ..errors import UsageError
from ._flags import cli_words
from ._inputs import _load_inputs
from ._options import _add_camera_frame, _add_estimation, _add_inputs, _add_outputs, _estimation
from ._outputs import _camera_frame, _frame_names, _implausible_exit, _write_outputs
from .images import _run_calibrate_images


def _add_calibrate(p) -> None:
    p.description = ("Hand-eye calibration from per-station robot poses (base_T_gripper) and sensor "
                     "poses (cam_T_target), one row per station in the same order; from time-stamped "
                     "streams (--sync, --bag) that are aligned in time first; or from images of a "
                     "calibration target (--images, --target).")
    _add_inputs(p, rig=True)
    p.add_argument("--pairing", default="auto", choices=["auto", "all", "consecutive", "reference", "strided"],
                   help="how stations are paired into motions (default auto: all pairs up to 100 stations)")
    _add_estimation(p)
    v = p.add_argument_group("image input (instead of --sensor; needs handeye[vision])")
    v.add_argument("--images", metavar="GLOB", action="append",
                   help="images of a target, one per robot pose in natural file-name order (image-9 before "
                        "image-10; the order used is printed), e.g. 'shots/*.png'; for a rig of cameras repeat it "
                        "as NAME=GLOB, one per camera (docs/rigs.md)")
    v.add_argument("--target", metavar="SPEC", help="calibration target, e.g. chessboard:9x6:0.0236 "
                   "(inner corners, square m), charuco:8x6:0.03:0.022[:DICT], acircles:4x11:0.02, "
                   "apriltag:36h11[:ID]:SIZE (no ID: the tag in view), aprilgrid:6x6:0.04:0.012")
    v.add_argument("--intrinsics", metavar="FILE|SPEC", action="append",
                   help="OpenCV YAML/JSON or ROS camera_info file, or fx,fy,cx,cy[,k1,k2,p1,p2,k3]; default: "
                        "calibrate them from the images; for a rig NAME=FILE per camera")
    v.add_argument("--refine-intrinsics", action="store_true", help="refine the intrinsics jointly with X and Z")
    v.add_argument("--overlays", metavar="DIR", help="write per-image overlays of detected and reprojected points")
    p.add_argument("--output", "-o", metavar="FILE", help="write the result to FILE (.yaml, .yml or .json; - for JSON on stdout)")
    _add_outputs(p)
    f = p.add_argument_group("frame names of X (written in the result and every export)")
    f.add_argument("--parent-frame", metavar="NAME", help="X's parent frame, e.g. tool0 (eye-in-hand) or base_link "
                   "(eye-to-hand); from a bag: the --robot-frames frame")
    f.add_argument("--child-frame", metavar="NAME", help="X's child frame: the frame the sensor poses are measured "
                   "in, e.g. camera_optical; from a bag: the --sensor-frames parent")
    _add_camera_frame(f)
    p.add_argument("--quiet", "-q", action="store_true", help="print nothing but errors")
    p.set_defaults(func=_run_calibrate)


#: Inputs with at least this many stations print the long steps on a terminal (stderr).
STAGE_NOTE_STATIONS = 100_000


def _stage_note(n: int, quiet: bool):
    """A printer of the long steps for large inputs on a terminal; silent otherwise."""
    from .. import _progress

    return _progress.note("handeye", progress=False if quiet else None, large=n >= STAGE_NOTE_STATIONS, timed=True)


def _run_calibrate(args) -> int:
    from ..calibration import calibrate
    from ..io import result_dict
    from ..io.stations import input_paths, read_as_text

    from .rig import _rig_inputs, _run_calibrate_rig

    rig = _rig_inputs(args)     # a camera rig (--sensor/--images NAME=...), else args.sensor/images/intrinsics: one value
    if rig:
        return _run_calibrate_rig(args, rig)
    if args.images:
        return _run_calibrate_images(args)
    if args.target or args.intrinsics or args.overlays or args.refine_intrinsics:
        raise UsageError("--target, --intrinsics, --refine-intrinsics and --overlays go with --images")
    loaded = _load_inputs(args)
    G, C, inputs, extra = loaded.base_T_gripper, loaded.cam_T_target, loaded.inputs, loaded.extra
    options = _estimation(args)
    note = _stage_note(len(G), args.quiet)
    note(f"calibrating {len(G):,} stations (closed form, then {'refinement' if options['refine'] else 'no refinement'})")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # warnings are part of the result and printed below
        result = calibrate(G, C, setup=args.setup.replace("-", "_"), method=args.method, pairing=args.pairing,
                           **options)
    note("writing the outputs")
    extra = _frame_names(args, extra, args.setup.replace("-", "_"))
    data = result_dict(result, inputs=inputs, extra=extra)
    data, tree = _camera_frame(args, data)
    written = _write_outputs(data, args, tree, protect=input_paths(inputs))
    if not args.quiet:
        for role in ("robot", "sensor"):
            said = read_as_text(inputs, role)
            if said:
                print(said)
        if "timesync" in extra:
            ts = extra["timesync"]
            print(f"time alignment: t_robot = t_sensor + {ts['offset_s']:.6f} s (std {ts['offset_std_s'] * 1e3:.3f} ms), "
                  f"{ts['n_stations']} {ts['station_selection']} stations")
        print(cli_words(result.summary()))
        for p in written:
            print(f"written: {p}")
    return _implausible_exit(data, args)
