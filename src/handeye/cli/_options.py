"""Argument parsing shared by the commands: option groups, argparse types, and their
translation into library keywords (degrees and millimetres to radians and metres)."""

from __future__ import annotations

import argparse

from ..errors import HandEyeError, UsageError
from . import EXIT_IMPLAUSIBLE


SETUPS = ("eye-in-hand", "eye-to-hand")


def _setup_arg(text: str) -> str:
    """``--setup`` value: ``eye_in_hand`` and ``eye-in-hand`` (any case) are the same setup."""
    return str(text).strip().lower().replace("_", "-")


def _method_names() -> list:
    from .. import solvers

    return solvers.names()


def _seed(text: str) -> int:
    """argparse type of ``--seed``: a non-negative integer (numpy's seeds)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"{v} is negative; a seed is a non-negative integer")
    return v


def _floats(text, what: str, n=(1, 3)) -> list:
    """Comma-separated finite numbers (:func:`handeye.io.frames.parse_numbers`); a wrong count, a
    non-number, NaN or infinity is a data error (exit 1) naming the option and the value."""
    from ..io.frames import parse_numbers

    return parse_numbers(text, what, n)


def _pose_arg(text, what: str):
    """A pose ``x,y,z,qx,qy,qz,qw`` (metres) from the command line (:func:`handeye.io.frames.parse_pose7`)."""
    from ..io.frames import parse_pose7

    return parse_pose7(text, what)


def _add_inputs(p, *, solve: bool = True, rig: bool = False) -> None:
    """Input options shared by ``calibrate`` and ``doctor``; ``rig``: ``--sensor`` repeatable as
    ``NAME=FILE`` (a camera rig, ``handeye calibrate`` only: :mod:`handeye.cli.rig`)."""
    g = p.add_argument_group("inputs (station files, time-stamped streams, or a ROS bag)")
    g.add_argument("--robot", metavar="FILE",
                   help="robot poses base_T_gripper (CSV x,y,z,qx,qy,qz,qw or 16-column 4x4; JSON; YAML; TUM "
                        "t x y z qx qy qz qw; ViSP pose-vector YAML); with --sync, time-stamped")
    if rig:
        g.add_argument("--sensor", metavar="FILE|NAME=FILE", action="append",
                       help="sensor poses cam_T_target, same formats; for a rig of cameras repeat it as NAME=FILE "
                            "(or CAMERA:TARGET=FILE), one per camera (docs/rigs.md)")
    else:
        g.add_argument("--sensor", metavar="FILE", help="sensor poses cam_T_target, same formats")
    g.add_argument("--bag", metavar="BAG", help="ROS 1 .bag file or ROS 2 bag directory (implies --sync)")
    g.add_argument("--robot-frames", metavar="PARENT:CHILD", help="TF frames of base_T_gripper in the bag, e.g. base_link:tool0")
    g.add_argument("--sensor-frames", metavar="PARENT:CHILD", help="TF frames of cam_T_target in the bag, e.g. camera_optical:target")
    g.add_argument("--robot-topic", metavar="TOPIC", help="pose topic (PoseStamped, TransformStamped, Odometry) for the robot")
    g.add_argument("--sensor-topic", metavar="TOPIC", help="pose topic for the sensor")
    p.add_argument("--setup", required=True, type=_setup_arg, choices=SETUPS,
                   help="eye-in-hand: X = gripper_T_cam; eye-to-hand: X = base_T_cam (eye_in_hand also accepted)")
    p.add_argument("--units", choices=["m", "mm"], default=None,
                   help="units of the files' translations (default: the file's 'units' key, else m)")
    p.add_argument("--robot-units", choices=["m", "mm"], default=None, help="units of the robot file only")
    p.add_argument("--sensor-units", choices=["m", "mm"], default=None, help="units of the sensor file only")
    p.add_argument("--invert-robot", action="store_true", help="the robot poses are gripper_T_base: invert them")
    p.add_argument("--invert-sensor", action="store_true", help="the sensor poses are target_T_cam: invert them")
    p.add_argument("--orthonormalize", action="store_true",
                   help="repair slightly non-orthonormal rotations in the inputs instead of rejecting them")
    t = p.add_argument_group("time alignment of continuous streams")
    t.add_argument("--sync", action="store_true", help="the files are time-stamped streams: estimate the clock offset, "
                                                       "interpolate, and select stations")
    t.add_argument("--stations", choices=["settled", "keyframes", "all"], default="settled",
                   help="station selection from streams (default settled: where the robot stood still)")
    t.add_argument("--max-offset", type=float, default=1.0, metavar="S", help="largest clock offset searched (s, default 1)")
    t.add_argument("--offset", type=float, default=None, metavar="S",
                   help="known clock offset t_robot = t_sensor + S instead of estimating it")
    t.add_argument("--refine-offset", action="store_true", help="refine the clock offset jointly with X")
    if solve:
        p.add_argument("--method", default="zhuang_roth", choices=_method_names(), help="AX = XB solver (default zhuang_roth)")


def _add_estimation(p) -> None:
    g = p.add_argument_group("estimation (default: closed form, then maximum-likelihood refinement and covariance)")
    g.add_argument("--no-refine", action="store_true", help="the closed form alone: no refinement, no uncertainty")
    g.add_argument("--robust", action="store_true",
                   help="reject outlier stations (RANSAC over stations, then refinement on the inliers)")
    g.add_argument("--seed", type=_seed, default=0, help="random seed of the robust mode (default 0)")
    g.add_argument("--noise", choices=["auto", "diagonal", "isotropic"], default="auto",
                   help="noise model estimated from the residuals when no noise is given (default auto)")
    g.add_argument("--robot-noise", nargs=2, type=float, metavar=("ROT_DEG", "TRANS_MM"),
                   help="known robot pose noise (1-sigma)")
    g.add_argument("--sensor-noise", nargs="+", type=float, metavar="SIGMA",
                   help="known sensor pose noise (1-sigma): ROT_DEG LATERAL_MM [DEPTH_MM]")
    g.add_argument("--loss", choices=["linear", "huber", "cauchy"], default="linear", help="refinement loss")
    g.add_argument("--estimate-scale", action="store_true",
                   help="the sensor translations are known only up to scale (SfM, visual odometry): estimate it")
    g.add_argument("--dof", type=int, choices=[6, 4], default=None,
                   help="4: a robot that turns the tool about one axis only (SCARA, 4-axis palletizer): estimate "
                        "everything its data determine and take X's position along the axis from --camera-z "
                        "(docs/reduced.md); default 6")
    g.add_argument("--camera-z", type=float, default=None, metavar="METRES",
                   help="with --dof 4: the z coordinate of X's translation in X's parent frame (the camera's height "
                        "above the flange, eye-in-hand, or above the base, eye-to-hand), from CAD or a touch "
                        "measurement; always metres")
    g.add_argument("--camera-yaw", type=float, default=None, metavar="DEG",
                   help="with --dof 4, when the tool only turns about the axis without moving around it: the yaw of "
                        "X's rotation in X's parent frame (R = Rz(yaw) Ry(pitch) Rx(roll), ROS rpy), degrees, from CAD")


def _refuse_motion_options(args) -> None:
    """With --dof 4: a six-axis --method / --pairing, which the 4-DOF closed form cannot honour, is
    refused rather than ignored (:func:`handeye.reduced.check_motion_options`)."""
    from .. import reduced
    from ..errors import OptionError

    try:
        reduced.check_motion_options(getattr(args, "method", None) or reduced.METHOD,
                                     getattr(args, "pairing", None) or "auto")
    except OptionError as e:
        raise UsageError(str(e).replace("dof=4", "--dof 4")) from None


def _estimation(args) -> dict:
    """calibrate() keywords from the estimation options (degrees and mm converted to rad and m)."""
    noise = args.noise
    if args.robot_noise or args.sensor_noise:
        if not (args.robot_noise and args.sensor_noise):
            raise UsageError("give both --robot-noise and --sensor-noise (use 0 for a noise-free side)")
        if len(args.sensor_noise) not in (2, 3):
            raise HandEyeError(f"--sensor-noise takes ROT_DEG LATERAL_MM [DEPTH_MM], got {len(args.sensor_noise)} numbers")
        if min(args.robot_noise + args.sensor_noise) < 0:
            raise HandEyeError("noise sigmas must not be negative")
        import math

        lat = args.sensor_noise[1] * 1e-3
        depth = (args.sensor_noise[2] if len(args.sensor_noise) == 3 else args.sensor_noise[1]) * 1e-3
        from ..noise import Noise

        noise = Noise(robot_rot=math.radians(args.robot_noise[0]), robot_trans=args.robot_noise[1] * 1e-3,
                      sensor_rot=math.radians(args.sensor_noise[0]), sensor_trans=(lat, lat, depth))
    if args.camera_z is not None and args.dof != 4:
        raise UsageError("--camera-z goes with --dof 4 (a 6-axis robot's data determine X completely)")
    if getattr(args, "camera_yaw", None) is not None and args.dof != 4:
        raise UsageError("--camera-yaw goes with --dof 4 and --camera-z (a 6-axis robot's data determine X completely)")
    if args.dof == 4 and args.camera_z is None:
        raise UsageError("--dof 4 needs --camera-z METRES: the z coordinate of X's translation in X's parent frame, "
                         "which no data of a robot turning about one axis determine (docs/reduced.md)")
    reduced = {"dof": 4, "camera_z": args.camera_z} if args.dof == 4 else {}
    if args.dof == 4:
        _refuse_motion_options(args)
    if args.dof == 4 and getattr(args, "camera_yaw", None) is not None:
        import math

        if not math.isfinite(args.camera_yaw) or abs(args.camera_yaw) > 360.0:
            raise UsageError(f"--camera-yaw takes degrees in -360..360, got {args.camera_yaw}")
        reduced["camera_yaw"] = math.radians(args.camera_yaw)
    return dict(refine=not args.no_refine, noise=noise, loss=args.loss, robust=args.robust,
                estimate_scale=args.estimate_scale, seed=args.seed, **reduced)


def _add_camera_frame(g) -> None:
    g.add_argument("--camera-frame", metavar="NAME",
                   help="export X to this camera frame instead of the measured one (e.g. camera_link when the "
                        "driver publishes camera_link -> camera_optical): X is composed with the fixed transform, "
                        "so the export publishes tool0 -> camera_link and the TF tree keeps one parent per frame; "
                        "the measured frame itself exports X as it is; a frame already in the chain (tool0) is "
                        "refused")
    g.add_argument("--camera-transform", metavar="x,y,z,qx,qy,qz,qw",
                   help="the fixed camera_frame_T_<measured frame> (metres, quaternion scalar last); default: "
                        "looked up in the bag's /tf_static")


def _add_outputs(p) -> None:
    from ..io import FORMATS

    p.add_argument("--report", metavar="FILE", help="write a self-contained HTML report")
    p.add_argument("--export", action="append", default=[], metavar="[FORMAT:]FILE",
                   help=f"export X (repeatable); FORMAT one of {', '.join(FORMATS)}, else from the file name "
                        "(.urdf, .xacro, .launch.py, .sh, .txt, .json, .yaml)")
    p.add_argument("--force", action="store_true",
                   help=f"write the exports even when the result is implausible (the exit status is still "
                        f"{EXIT_IMPLAUSIBLE})")


def _add_quiet(p, what: str = "print nothing but errors") -> None:
    p.add_argument("--quiet", "-q", action="store_true", help=what)


#: The noise a study assumes when neither the command line nor a --calibration gives one.
DEFAULT_NOISE_ARGS = {"robot_rot": "0.02", "robot_trans": "0.1", "sensor_rot": "0.1", "sensor_trans": "0.3,0.3,1.5"}


def _add_noise_args(p) -> None:
    g = p.add_argument_group("noise model (one sigma, or three per-axis sigmas x,y,z; default: the noise a "
                             "--calibration estimated, else the defaults below)")
    g.add_argument("--robot-rot", default=None, metavar="DEG", help="robot rotation sigma, deg, gripper frame (default 0.02)")
    g.add_argument("--robot-trans", default=None, metavar="MM", help="robot translation sigma, mm, base axes (default 0.1)")
    g.add_argument("--sensor-rot", default=None, metavar="DEG", help="sensor rotation sigma, deg, camera frame (default 0.1)")
    g.add_argument("--sensor-trans", default=None, metavar="MM",
                   help="sensor translation sigma, mm, camera frame (default 0.3,0.3,1.5: depth 5x lateral)")


def _noise(args):
    """The noise of the noise flags (the defaults for those not given)."""
    from ..noise import Noise

    def sig(key, flag):
        text = getattr(args, key, None)
        v = _floats(DEFAULT_NOISE_ARGS[key] if text is None else text, flag)
        return v[0] if len(v) == 1 else v

    return Noise.from_units(robot_rot_deg=sig("robot_rot", "--robot-rot"),
                            robot_trans_mm=sig("robot_trans", "--robot-trans"),
                            sensor_rot_deg=sig("sensor_rot", "--sensor-rot"),
                            sensor_trans_mm=sig("sensor_trans", "--sensor-trans")).check_sampling("the noise model")


def _add_reduced_study_args(p, dof: bool = True, yaw: bool = False) -> None:
    """--dof / --camera-z (/ --camera-yaw) of the study commands (sensitivity, plan evaluate, plan next)."""
    if dof:
        p.add_argument("--dof", type=int, default=6, choices=[6, 4],
                       help="4: a robot that turns the tool about one axis only (SCARA, palletizer): the 4-DOF solver, "
                            "X's z given (docs/reduced.md); default 6")
    p.add_argument("--camera-z", type=float, default=None, metavar="METRES",
                   help="with --dof 4: the given z of X's translation in X's parent frame (default: the assumed X's); "
                        "needed when X is estimated from --sensor")
    if yaw:
        p.add_argument("--camera-yaw", type=float, default=None, metavar="DEG",
                       help="with --dof 4, stations where the tool turns in place: the given yaw of X's rotation "
                            "(ROS rpy), degrees")


def _reduced_study(args) -> dict:
    """The library's dof / camera_z keywords of a study command; refuses options that do not apply."""
    if args.camera_z is not None and args.dof != 4:
        raise UsageError("--camera-z goes with --dof 4 (a 6-axis robot's data determine X completely)")
    if getattr(args, "camera_yaw", None) is not None and args.dof != 4:
        raise UsageError("--camera-yaw goes with --dof 4 (a 6-axis robot's data determine X completely)")
    if args.dof != 4:
        return {}
    _refuse_motion_options(args)
    out = {"dof": 4, "camera_z": args.camera_z}
    if getattr(args, "camera_yaw", None) is not None:
        import math

        if not math.isfinite(args.camera_yaw) or abs(args.camera_yaw) > 360.0:
            raise UsageError(f"--camera-yaw takes degrees in -360..360, got {args.camera_yaw}")
        out["camera_yaw"] = math.radians(args.camera_yaw)
    return out


def _add_geometry_args(p, robot_help: str) -> None:
    p.add_argument("--robot", required=True, metavar="FILE", help=robot_help)
    p.add_argument("--sensor", metavar="FILE", help="recorded sensor poses cam_T_target (to estimate X and Z)")
    p.add_argument("--setup", required=True, type=_setup_arg, choices=SETUPS,
                   help="eye-in-hand: X = gripper_T_cam; eye-to-hand: X = base_T_cam (eye_in_hand also accepted)")
    p.add_argument("--units", choices=["m", "mm"], default=None, help="units of the pose files' translations")
    p.add_argument("--calibration", metavar="FILE", help="assumed X and Z from a 'handeye calibrate' result file")
    p.add_argument("--X", dest="X", metavar="x,y,z,qx,qy,qz,qw", help="assumed X (metres, quaternion scalar last)")
    p.add_argument("--Z", dest="Z", metavar="x,y,z,qx,qy,qz,qw", help="assumed Z, the target placement (metres)")
    p.add_argument("--method", default="zhuang_roth", choices=_method_names(), help="AX = XB solver (default zhuang_roth)")
    p.add_argument("--pairing", default="auto", choices=["auto", "all", "consecutive", "reference", "strided"],
                   help="how stations are paired into motions (default auto)")
    _add_noise_args(p)
