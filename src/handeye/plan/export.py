"""Writing planned robot poses (CSV, atomically)."""

from __future__ import annotations

import numpy as np

from .. import se3


def robot_poses_csv(base_T_gripper) -> str:
    """CSV text ``x,y,z,qx,qy,qz,qw`` of robot poses, with a header comment naming the frame,
    units and quaternion order (readable by :func:`handeye.io.read_poses`)."""
    G = se3.check_poses(base_T_gripper, "base_T_gripper")
    lines = ["# handeye plan: robot poses base_T_gripper (pose of the gripper frame in the robot base frame), "
             "one station per row, in the order to visit",
             "# translation x, y, z in metres; quaternion qx, qy, qz, qw (scalar last, unit norm)",
             "x,y,z,qx,qy,qz,qw"]
    lines += [",".join(f"{v:.9f}" for v in row) for row in se3.pose_rows(G)]
    return "\n".join(lines) + "\n"


def write_robot_poses(path, base_T_gripper, *, protect=()) -> None:
    """Write :func:`robot_poses_csv` to ``path`` atomically (:func:`handeye.io.atomic_write`)."""
    from ..io.atomic import atomic_write

    atomic_write(path, robot_poses_csv(base_T_gripper), protect=protect)
