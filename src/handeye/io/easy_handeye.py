"""easy_handeye / MoveIt calibration YAML: import and export.

easy_handeye (ROS 1, also read by MoveIt's hand-eye calibration tooling) stores one calibration as::

    eye_on_hand: true
    robot_base_frame: base_link
    robot_effector_frame: tool0
    tracking_base_frame: camera_link
    tracking_marker_frame: aruco_marker
    transformation: {x: 0.01, y: 0.02, z: 0.1, qx: 0.0, qy: 0.0, qz: 0.0, qw: 1.0}

``transformation`` is the camera (``tracking_base_frame``) pose in the robot frame: with
``eye_on_hand: true`` it is ``robot_effector_frame_T_tracking_base_frame`` (handeye's
``X = gripper_T_cam``), with ``false`` ``robot_base_frame_T_tracking_base_frame`` (``X =
base_T_cam``).  Metres, quaternion x, y, z, w.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import se3
from ..errors import InputFileError, PoseError

KEYS = ("eye_on_hand", "robot_base_frame", "robot_effector_frame", "tracking_base_frame",
        "tracking_marker_frame", "transformation")
_T_KEYS = ("x", "y", "z", "qx", "qy", "qz", "qw")


@dataclass
class EasyHandeyeCalibration:
    """An easy_handeye calibration: ``X`` (4x4, metres), the setup, and the four frame names
    under handeye's roles (``base``, ``gripper``, ``cam``, ``target``)."""

    X: np.ndarray
    setup: str
    frames: dict

    @property
    def parent_frame(self) -> str:
        return self.frames["gripper" if self.setup == "eye_in_hand" else "base"]

    @property
    def child_frame(self) -> str:
        return self.frames["cam"]


def is_easy_handeye(data) -> bool:
    return isinstance(data, dict) and "transformation" in data and "eye_on_hand" in data


def read_easy_handeye(path) -> EasyHandeyeCalibration:
    """Read an easy_handeye calibration YAML; every field is checked and a bad one named."""
    from .poses import _value, load_structured

    path = Path(path)
    if not path.is_file():
        raise InputFileError(path, "no such file")
    data = load_structured(path)
    if not isinstance(data, dict):
        raise InputFileError(path, "not an easy_handeye calibration (expected a mapping with eye_on_hand and "
                                   "transformation)")
    missing = [k for k in KEYS if k not in data]
    if missing:
        raise InputFileError(path, f"not an easy_handeye calibration: missing {', '.join(missing)}")
    if not isinstance(data["eye_on_hand"], bool):
        raise InputFileError(path, f"eye_on_hand {data['eye_on_hand']!r} must be true or false")
    frames = {}
    for role, key in (("base", "robot_base_frame"), ("gripper", "robot_effector_frame"),
                      ("cam", "tracking_base_frame"), ("target", "tracking_marker_frame")):
        v = data[key]
        if not isinstance(v, str) or not v.strip():
            raise InputFileError(path, f"{key} {v!r} must be a frame name")
        frames[role] = v.strip().lstrip("/")
    tr = data["transformation"]
    if not isinstance(tr, dict):
        raise InputFileError(path, "transformation must be a mapping {x, y, z, qx, qy, qz, qw}")
    miss = [k for k in _T_KEYS if k not in tr]
    if miss:
        raise InputFileError(path, f"transformation: missing {', '.join(miss)} (expected x, y, z, qx, qy, qz, qw)")
    row = [_value(tr[k], path, "transformation", k) for k in _T_KEYS]
    try:
        X = se3.check_poses(se3.poses_from_quat_rows([row], "transformation"), "transformation")[0]
    except PoseError as e:
        raise InputFileError(path, f"transformation: {e.defect}") from None
    return EasyHandeyeCalibration(X, "eye_in_hand" if data["eye_on_hand"] else "eye_to_hand", frames)


def easy_handeye_text(X, setup: str, frames: dict, header: str = "") -> str:
    """The easy_handeye YAML of ``X`` for ``setup``; ``frames`` maps the roles to frame names."""
    from ._yaml import dump as yaml_dump

    T = se3.check_poses(np.asarray(X, float), "X")
    q = se3.quat_from_matrix(T[:3, :3])
    doc = {"eye_on_hand": setup == "eye_in_hand",
           "robot_base_frame": str(frames["base"]), "robot_effector_frame": str(frames["gripper"]),
           "tracking_base_frame": str(frames["cam"]), "tracking_marker_frame": str(frames["target"]),
           "transformation": dict(zip(_T_KEYS, (float(v) for v in (*T[:3, 3], *q))))}
    return header + yaml_dump(doc, sort_keys=False, default_flow_style=False)
