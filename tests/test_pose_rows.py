"""The one pose-row layout (se3.pose_rows) and the one roll-pitch-yaw converter: canonical
quaternions (w >= 0) in every file written (docs/conventions.md)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from conftest import seeded
import handeye
from handeye import se3, simulate


def test_pose_rows_are_canonical_and_round_trip():
    rng = seeded(21)
    T = se3.random_poses(rng, 500, translation_scale=0.4)
    T[:7, :3, :3] = se3.rot(np.eye(3)[[0, 1, 2, 0, 1, 2, 0]], np.full(7, np.pi))     # half-turns: w = 0
    rows = se3.pose_rows(T)
    assert rows.shape == (500, 7) and (rows[:, 6] >= 0).all()
    np.testing.assert_allclose(rows[:, :3], T[:, :3, 3])
    np.testing.assert_allclose(np.abs(rows[7:, 3:]), np.abs(Rotation.from_matrix(T[7:, :3, :3]).as_quat()), atol=1e-12)
    np.testing.assert_allclose(se3.poses_from_quat_rows(rows), T, atol=1e-12)
    assert se3.pose_rows(T.reshape(5, 100, 4, 4)).shape == (5, 100, 7)


def test_rpy_is_ros_fixed_axes_and_inverts():
    rng = seeded(22)
    R = se3.random_poses(rng, 200)[:, :3, :3]
    rpy = se3.rpy_from_matrix(R)
    r, p, y = rpy.T
    Rz, Ry, Rx = se3.rot(np.eye(3)[2], y), se3.rot(np.eye(3)[1], p), se3.rot(np.eye(3)[0], r)
    np.testing.assert_allclose(Rz @ Ry @ Rx, R, atol=1e-12)
    np.testing.assert_allclose(se3.matrix_from_rpy(rpy), R, atol=1e-12)
    assert se3.rpy_from_matrix(R[0]).shape == (3,)
    np.testing.assert_allclose(se3.matrix_from_euler("xyz", np.degrees(rpy), degrees=True), R, atol=1e-12)


def test_result_files_hold_canonical_quaternions():
    rng = seeded(23)
    st = simulate.add_noise(rng, simulate.stations(rng, 12), robot_rot=1e-3, robot_trans=1e-3,
                            sensor_rot=1e-3, sensor_trans=1e-3)
    d = handeye.calibrate(st.base_T_gripper, st.cam_T_target).to_dict()
    for key in ("base_T_gripper", "cam_T_target"):
        q = np.asarray(d["samples"][key])[:, 3:]
        assert (q[:, 3] >= 0).all(), key
    for key in ("X", "Z"):
        assert d[key]["quaternion_xyzw"][3] >= 0
