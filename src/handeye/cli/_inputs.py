"""Reading the commands' inputs: station files or bags, assumed X and Z."""

from __future__ import annotations

import math
import warnings

from ..errors import HandEyeError, UsageError
from ._options import _pose_arg


def _load_inputs(args):
    """The library's :func:`handeye.io.load_stations` with the command line's options."""
    from ..io import load_stations

    if not (args.sync or args.bag):
        stray = [flag for flag, on in (("--offset", args.offset is not None), ("--refine-offset", args.refine_offset),
                                       ("--stations", args.stations != "settled"),
                                       ("--max-offset", args.max_offset != 1.0)) if on]
        if stray:
            raise UsageError(f"{', '.join(stray)} apply to time-stamped streams: add --sync (or read a --bag)")

    return load_stations(
        robot=args.robot, sensor=args.sensor, bag=args.bag, robot_frames=args.robot_frames,
        sensor_frames=args.sensor_frames, robot_topic=args.robot_topic, sensor_topic=args.sensor_topic,
        robot_units=args.robot_units or args.units, sensor_units=args.sensor_units or args.units,
        invert_robot=args.invert_robot, invert_sensor=args.invert_sensor, orthonormalize=args.orthonormalize,
        sync=args.sync, setup=args.setup.replace("-", "_"), max_offset=args.max_offset, offset=args.offset,
        stations=args.stations, refine_offset=args.refine_offset, solve_X=_closed_form_X(args) if args.refine_offset else None)


def _closed_form_X(args):
    """The solving step for refining a clock offset with X (--refine-offset): the closed form of --method."""
    from functools import partial

    from ..calibration import closed_form_X

    return partial(closed_form_X, method=getattr(args, "method", None) or "zhuang_roth")


def _read_calibration(path, setup):
    """X and Z from a ``--calibration`` file (:func:`handeye.io.results.read_X_Z`)."""
    from ..io.results import read_X_Z

    return read_X_Z(path, setup=setup.replace("-", "_"))


def _geometry(args):
    """Robot poses, optional recorded sensor poses, and X and Z: assumed (--calibration, --X,
    --Z) or estimated from the recorded data (:func:`handeye.calibration.estimate_X_Z`)."""
    from ..calibration import estimate_X_Z
    from ..io import read_poses

    robot = read_poses(args.robot, units=args.units, name="base_T_gripper").poses
    sensor = read_poses(args.sensor, units=args.units, name="cam_T_target").poses if args.sensor else None
    X = Z = None
    if args.calibration:
        X, Z = _read_calibration(args.calibration, args.setup)
    if args.X:
        X = _pose_arg(args.X, "--X")
    if args.Z:
        Z = _pose_arg(args.Z, "--Z")
    if (X is None or Z is None) and sensor is None:
        raise UsageError("give --sensor (recorded data), or --calibration FILE, or both --X and --Z "
                           "(the assumed hand-eye transform and target placement)")
    if sensor is not None and (X is None or Z is None) and len(sensor) != len(robot):
        raise HandEyeError(f"{args.robot} has {len(robot)} poses but {args.sensor} has {len(sensor)}")
    dof, camera_z = getattr(args, "dof", None) or 6, getattr(args, "camera_z", None)
    if dof == 4 and X is None and camera_z is None:
        raise UsageError("--dof 4 with X estimated from --sensor needs --camera-z METRES: the z coordinate of X's "
                         "translation in X's parent frame, which a 4-axis robot's data do not determine")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        X, Z = estimate_X_Z(robot, sensor, X=X, Z=Z, setup=args.setup.replace("-", "_"),
                            method="zhuang_roth" if dof == 4 else args.method,
                            pairing="auto" if dof == 4 else args.pairing, dof=dof, camera_z=camera_z,
                            camera_yaw=None if getattr(args, "camera_yaw", None) is None else
                            math.radians(args.camera_yaw))
    return robot, sensor, X, Z
