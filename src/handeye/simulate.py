"""Synthetic stations with known ground truth, for tests, benchmarks, examples and planning.

Stations are "look-at" poses: the camera sits at 0.3-0.7 m from a planar target, inside a cone
about the target's normal on the side of its printed face, looking at the target's centre with a
random roll - what a person teaching a robot would record.

Target frame (OpenCV's, the one convention of handeye; ``docs/conventions.md``): the target's
points lie in its ``z = 0`` plane and its z axis points *into* the board, away from a camera that
sees its front.  A camera that sees the front therefore sits on the target's ``-z`` side, and a
visible target has ``cam_T_target[2, 3] > 0`` (in front of the camera) and
``cam_T_target[2, 2] > 0`` (its z axis points away from the camera): :func:`sees_front`.  Robot noise is applied in the gripper frame (right of
``base_T_gripper``), sensor noise in the camera frame (left of ``cam_T_target``), where PnP's
errors live (depth along the camera z-axis).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from . import se3
from .motions import normalize_setup


@dataclass
class Stations:
    """Absolute poses of N stations with the truth that generated them (metres)."""

    base_T_gripper: np.ndarray
    cam_T_target: np.ndarray
    X: np.ndarray
    Z: np.ndarray
    setup: str


def look_at(cam_pos: np.ndarray, target_point: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """``world_T_cam`` ``(N, 4, 4)`` with the camera z-axis pointing from ``cam_pos`` at
    ``target_point`` and a roll (radians) about that axis."""
    z = target_point - cam_pos
    z /= np.linalg.norm(z, axis=-1, keepdims=True)
    helper = np.where(np.abs(z[..., 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x, axis=-1, keepdims=True)
    y = np.cross(z, x)
    R = np.stack([x, y, z], axis=-1) @ se3.rot(np.broadcast_to([0.0, 0.0, 1.0], roll.shape + (3,)), roll)
    return se3.make(R, cam_pos)


def front_positions(rng: np.random.Generator, n: int, *, cone_deg: float = 45.0, distance=(0.3, 0.7)) -> np.ndarray:
    """``n`` camera positions ``(n, 3)`` in the target frame in front of the board: directions
    uniform in solid angle inside a cone of ``cone_deg`` about the target's ``-z`` axis (the
    side of its printed face; the z axis points into the board) and distances uniform in
    ``distance`` (m)."""
    c = rng.uniform(np.cos(np.radians(cone_deg)), 1.0, n)
    phi = rng.uniform(0, 2 * np.pi, n)
    s = np.sqrt(1 - c**2)
    return np.stack([s * np.cos(phi), s * np.sin(phi), -c], -1) * rng.uniform(distance[0], distance[1], n)[:, None]


def sees_front(cam_T_target: np.ndarray, *, max_angle_deg: float = 90.0) -> np.ndarray:
    """Which cameras ``(...,)`` see the front of a planar target at ``cam_T_target`` ``(..., 4, 4)``.

    True when the target origin is in front of the camera (``cam_T_target[2, 3] > 0``) and the
    camera lies on the printed side of the board (the target's ``-z`` side, OpenCV's convention)
    with the board normal within ``max_angle_deg`` of the line of sight.  The camera centre in
    the target frame is ``-R^T t``; it is on the front side when ``z_target . t > 0`` (the board's
    z axis, in camera coordinates, points away from the camera).  For a camera that looks at the
    origin this is ``cam_T_target[2, 2] > 0``.
    """
    T = np.asarray(cam_T_target, dtype=float)
    t = T[..., :3, 3]
    n = T[..., :3, 2]
    cos = np.einsum("...i,...i->...", n, t) / np.maximum(np.linalg.norm(t, axis=-1), 1e-300)
    return (t[..., 2] > 0) & (cos > np.cos(np.radians(max_angle_deg)))


def random_transform(rng: np.random.Generator, angle_deg=(10.0, 50.0), translation_m=(0.05, 0.5)) -> np.ndarray:
    """A transform with rotation angle uniform in ``angle_deg`` about a random axis and each
    translation component uniform in ``+-translation_m`` (magnitude range)."""
    axis = rng.normal(size=3)
    angle = np.radians(rng.uniform(*angle_deg))
    t = rng.uniform(*translation_m, size=3) * rng.choice([-1.0, 1.0], size=3)
    return se3.make(se3.rot(axis, angle), t)


def stations(
    rng: np.random.Generator,
    n: int,
    *,
    setup: str = "eye_in_hand",
    X: np.ndarray | None = None,
    Z: np.ndarray | None = None,
    distance=(0.3, 0.7),
    cone_deg: float = 45.0,
) -> Stations:
    """``n`` noise-free look-at stations for a setup, with X and Z random unless given.

    The camera sees the front of the target (:func:`front_positions`, :func:`sees_front`):
    every ``cam_T_target`` has ``[2, 3] > 0`` and ``[2, 2] > 0``.

    Eye-in-hand: the target is fixed (``Z = base_T_target``) and the camera on the gripper moves
    around it.  Eye-to-hand: the camera is fixed (``X = base_T_cam``) and the gripper presents
    the target (``Z = gripper_T_target``) inside the camera's view cone.
    """
    setup = normalize_setup(setup)
    if X is None:
        X = random_transform(rng, (10.0, 50.0), (0.02, 0.15)) if setup == "eye_in_hand" else \
            se3.make(se3.rot(rng.normal(size=3), rng.uniform(0, np.pi)), rng.uniform(-1.0, 1.0, 3))
    if Z is None:
        Z = se3.make(Rotation.random(random_state=rng).as_matrix(), rng.uniform(-0.8, 0.8, 3)) \
            if setup == "eye_in_hand" else random_transform(rng, (0.0, 40.0), (0.0, 0.1))
    # camera positions on the printed side of the board (target -z, OpenCV's convention)
    d = front_positions(rng, n, cone_deg=cone_deg, distance=distance)
    roll = rng.uniform(-np.pi, np.pi, n)
    centre = rng.normal(scale=0.02, size=(n, 3)) * [1, 1, 0]
    if setup == "eye_in_hand":
        target_T_cam = look_at(d, centre, roll)
        cam_T_target = se3.inv(target_T_cam)
        base_T_gripper = Z @ target_T_cam @ se3.inv(X)
    else:
        # target positions in front of the fixed camera, target facing the camera
        cam_T_target = se3.inv(look_at(d, centre, roll))
        base_T_gripper = X @ cam_T_target @ se3.inv(Z)
    return Stations(base_T_gripper, cam_T_target, X, Z, setup)


def add_noise(
    rng: np.random.Generator,
    st: Stations,
    *,
    robot_rot: float = 0.0,
    robot_trans: float = 0.0,
    sensor_rot: float = 0.0,
    sensor_trans=0.0,
) -> Stations:
    """Gaussian pose noise: rotations in radians, translations in metres.

    ``sensor_trans`` may be a 3-vector of per-axis sigmas in the camera frame, e.g.
    ``(s, s, 5 s)`` for PnP-like depth error five times the lateral error.
    """
    G = se3.perturb(rng, st.base_T_gripper, robot_rot, robot_trans)
    C = st.cam_T_target
    sig = np.broadcast_to(np.asarray(sensor_trans, dtype=float), (3,))
    C = se3.perturb(rng, C, sensor_rot, 0.0, side="left")
    # translation noise in the camera frame (the parent frame of cam_T_target)
    C[..., :3, 3] += rng.normal(size=C.shape[:-2] + (3,)) * sig
    return Stations(G, C, st.X, st.Z, st.setup)


@dataclass
class Streams:
    """Continuous robot and sensor streams with the truth (metres, seconds).

    ``t_robot = t_sensor + offset``: a sensor stamp ``s`` was taken at robot time ``s + offset``.
    """

    robot_stamps: np.ndarray
    base_T_gripper: np.ndarray
    sensor_stamps: np.ndarray
    cam_T_target: np.ndarray
    X: np.ndarray
    Z: np.ndarray
    setup: str
    offset: float


def _smoothstep(u: np.ndarray) -> np.ndarray:
    """Minimum-jerk profile ``10u^3 - 15u^4 + 6u^5`` on [0, 1]."""
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10 - 15 * u + 6 * u**2)


def streams(
    rng: np.random.Generator,
    n_stations: int = 12,
    *,
    setup: str = "eye_in_hand",
    robot_rate: float = 100.0,
    sensor_rate: float = 30.0,
    offset: float = 0.037,
    dwell: float = 1.0,
    move: float = 1.5,
    robot_rot: float = 0.0,
    robot_trans: float = 0.0,
    sensor_rot: float = 0.0,
    sensor_trans=0.0,
) -> Streams:
    """A robot that visits look-at stations (:func:`stations`), stopping ``dwell`` s at each and
    moving between them in ``move`` s with a minimum-jerk SLERP profile; the robot is sampled at
    ``robot_rate`` Hz on its clock, the sensor at ``sensor_rate`` Hz on a clock shifted by
    ``offset``; noise as in :func:`add_noise`, independently per sample.
    """
    st = stations(rng, n_stations, setup=setup)
    G0 = st.base_T_gripper
    period = dwell + move
    T_end = n_stations * period - move
    tr = np.arange(0.0, T_end, 1.0 / robot_rate)
    ts = np.arange(offset + 0.5 / sensor_rate, T_end, 1.0 / sensor_rate) - offset

    def pose_at(t):
        k = np.clip((t // period).astype(int), 0, n_stations - 1)
        u = _smoothstep((t - k * period - dwell) / move)
        k1 = np.minimum(k + 1, n_stations - 1)
        rel = se3.log_so3(np.swapaxes(G0[k, :3, :3], -1, -2) @ G0[k1, :3, :3])
        R = G0[k, :3, :3] @ se3.exp_so3(rel * u[:, None])
        p = G0[k, :3, 3] + u[:, None] * (G0[k1, :3, 3] - G0[k, :3, 3])
        return se3.make(R, p)

    G = pose_at(tr)
    Gs = pose_at(ts + offset)
    if st.setup == "eye_in_hand":
        C = se3.inv(st.X) @ se3.inv(Gs) @ st.Z
    else:
        C = se3.inv(st.X) @ Gs @ st.Z
    noisy = add_noise(rng, Stations(G, C, st.X, st.Z, st.setup), robot_rot=robot_rot, robot_trans=robot_trans,
                      sensor_rot=sensor_rot, sensor_trans=sensor_trans)
    return Streams(tr, noisy.base_T_gripper, ts, noisy.cam_T_target, st.X, st.Z, st.setup, offset)
