"""Synthetic stations with known ground truth, for tests, benchmarks, examples and planning.

Stations are "look-at" poses: the camera sits at 0.3-0.7 m from a planar target, inside a cone
about the target's normal, looking at the target's centre with a random roll - what a person
teaching a robot would record.  Robot noise is applied in the gripper frame (right of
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
    # directions inside a cone about +z, uniform in solid angle
    cos_min = np.cos(np.radians(cone_deg))
    c = rng.uniform(cos_min, 1.0, n)
    phi = rng.uniform(0, 2 * np.pi, n)
    s = np.sqrt(1 - c**2)
    d = np.stack([s * np.cos(phi), s * np.sin(phi), c], -1) * rng.uniform(*distance, n)[:, None]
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


def planar_stations(
    rng: np.random.Generator,
    n: int,
    *,
    tilt_deg: float = 0.0,
    height=(0.35, 0.5),
    reach: float = 0.15,
) -> Stations:
    """``n`` noise-free eye-in-hand stations of a SCARA-like robot: the gripper points down and
    turns about the base z axis only (plus a tilt about a random horizontal axis, uniform in
    ``+-tilt_deg``, for nearly planar sets), above a target lying on the table.

    With ``tilt_deg=0`` every motion rotates about base z: Zhuang & Roth 1991, Lemma 2 fails, and
    the rotation of X about that axis and its translation along it are not determined.
    """
    X = se3.make(se3.rot(rng.normal(size=3), np.radians(rng.uniform(5.0, 20.0))),
                 rng.uniform(-0.06, 0.06, 3))
    down = se3.rot(np.array([1.0, 0.0, 0.0]), np.pi)                 # z pointing down
    Z = se3.make(down @ se3.rot(np.array([0.0, 0.0, 1.0]), rng.uniform(-np.pi, np.pi)),
                 np.array([0.5, 0.0, 0.0]) + rng.uniform(-0.02, 0.02, 3) * [1, 1, 0])
    phi = rng.uniform(-np.pi, np.pi, n)
    ax = rng.normal(size=(n, 3)) * [1, 1, 0]
    tilt = np.radians(rng.uniform(-tilt_deg, tilt_deg, n))
    R = se3.rot(np.broadcast_to([0.0, 0.0, 1.0], (n, 3)), phi) @ se3.rot(ax, tilt) @ down
    p = Z[:3, 3] + np.column_stack([rng.uniform(-reach, reach, (n, 2)), rng.uniform(*height, n)])
    G = se3.make(R, p)
    C = se3.inv(G @ X) @ Z
    return Stations(G, C, X, Z, "eye_in_hand")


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
