"""``handeye calibrate --images``: calibration from images of a target."""

from __future__ import annotations

import warnings

from ..errors import UsageError
from ._flags import cli_words
from ._outputs import _camera_frame, _frame_names, _implausible_exit, _write_outputs


def _run_calibrate_images(args) -> int:
    from ..io import result_dict
    from ..io.trajectories import read_stations

    if args.sensor or args.bag or args.sync:
        raise UsageError("--images replaces --sensor: do not combine it with --sensor, --bag or --sync")
    if not args.robot:
        raise UsageError("--images needs --robot FILE: one robot pose per image")
    if not args.target:
        raise UsageError("--images needs --target SPEC, e.g. --target chessboard:9x6:0.0236")
    pose_level = [flag for flag, on in (("--no-refine", args.no_refine), ("--robust", args.robust),
                                        ("--sensor-noise", args.sensor_noise),
                                        ("--estimate-scale", args.estimate_scale), ("--loss", args.loss != "linear"),
                                        ("--noise", args.noise != "auto"),
                                        ("--dof", args.dof is not None), ("--camera-z", args.camera_z is not None),
                                        ("--camera-yaw", args.camera_yaw is not None)) if on]
    if pose_level:
        raise UsageError(f"{', '.join(pose_level)} apply to pose inputs, not to --images: images are refined on "
                         "their pixels (pixel noise and robot pose error estimated from the fit; give a known "
                         "robot error with --robot-noise) and bad images are rejected by the image quality checks")
    from ..vision.pipeline import calibrate_images

    robot_noise = "estimate"
    if args.robot_noise:
        import math

        rot_deg, trans_mm = args.robot_noise
        if not (math.isfinite(rot_deg) and math.isfinite(trans_mm)) or rot_deg < 0 or trans_mm < 0:
            raise UsageError(f"--robot-noise {rot_deg:g} {trans_mm:g}: sigmas must be finite and not negative")
        if (rot_deg == 0) != (trans_mm == 0):
            raise UsageError("--robot-noise with --images: give both sigmas > 0, or both 0 (robot poses exact)")
        from ..noise import Noise

        robot_noise = Noise(robot_rot=math.radians(rot_deg), robot_trans=trans_mm * 1e-3)

    robot = read_stations(args.robot, units=args.robot_units or args.units, name="base_T_gripper",
                          orthonormalize=args.orthonormalize)
    if args.invert_robot:
        from .. import se3

        robot = se3.inv(robot)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = calibrate_images(robot, args.images, args.target, args.intrinsics,
                                  setup=args.setup.replace("-", "_"), method=args.method, pairing=args.pairing,
                                  refine_intrinsics=args.refine_intrinsics, robot_noise=robot_noise,
                                  overlays=args.overlays)
    inputs = {"robot": args.robot, "images": args.images,
              "intrinsics": args.intrinsics or "calibrated from the images"}
    data = result_dict(result, inputs=inputs, extra=_frame_names(args, {}, args.setup.replace("-", "_")))
    data, tree = _camera_frame(args, data)
    thumbs = ()
    if args.report:
        from ..vision.pipeline import overlay_thumbnails

        thumbs = overlay_thumbnails(result)
    written = _write_outputs(data, args, tree, protect=[args.robot], thumbnails=thumbs)
    if not args.quiet:
        print(cli_words(result.summary()))
        if args.overlays:
            print(f"overlays written to {args.overlays}")
        for p in written:
            print(f"written: {p}")
    return _implausible_exit(data, args)
