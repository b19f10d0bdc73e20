"""Synthetic stations with known ground truth, for tests, benchmarks, examples and planning.

Stations are "look-at" poses: the camera sits at 0.3-0.7 m from a planar target, inside a cone
about the target's normal on the side of its printed face, looking at the target's centre with a
random roll - what a person teaching a robot would record.

Target frame (OpenCV's, the one convention of handeye; ``docs/conventions.md``): the target's
points lie in its ``z = 0`` plane and its z axis points *into* the board, away from a camera that
sees its front.  A camera that sees the front therefore sits on the target's ``-z`` side, and a
visible target has ``cam_T_target[2, 3] > 0`` (in front of the camera) and
``cam_T_target[2, 2] > 0`` (its z axis points away from the camera): :func:`sees_front`.

Noise follows the one noise model, :mod:`handeye.noise` (robot noise in the gripper frame, right
of ``base_T_gripper``; sensor noise in the camera frame, left of ``cam_T_target``, where PnP's
errors live: depth along the camera z-axis).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import se3
from .errors import HandEyeError
from .motions import normalize_setup, robot_poses
from .noise import Noise, as_noise, perturb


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
        Z = se3.make(se3.random_rotation(rng), rng.uniform(-0.8, 0.8, 3)) \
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


def planar_stations(
    rng: np.random.Generator,
    n: int,
    *,
    tilt_deg: float = 0.0,
    height=(0.35, 0.5),
    reach: float = 0.15,
    X: np.ndarray | None = None,
    Z: np.ndarray | None = None,
) -> Stations:
    """``n`` noise-free eye-in-hand stations of a SCARA-like robot: the gripper points down and
    turns about the base z axis only (plus a tilt about a random horizontal axis, uniform in
    ``+-tilt_deg``, for nearly planar sets), above a target lying on the table.

    With ``tilt_deg=0`` every motion rotates about base z: Zhuang & Roth 1991, Lemma 2 fails, and
    the rotation of X about that axis and its translation along it are not determined.
    ``X`` and ``Z`` (drawn when not given) let several calls share one camera and target.
    """
    if X is None:
        X = se3.make(se3.rot(rng.normal(size=3), np.radians(rng.uniform(5.0, 20.0))),
                     rng.uniform(-0.06, 0.06, 3))
    down = se3.rot(np.array([1.0, 0.0, 0.0]), np.pi)                 # z pointing down
    if Z is None:
        Z = se3.make(down @ se3.rot(np.array([0.0, 0.0, 1.0]), rng.uniform(-np.pi, np.pi)),
                     np.array([0.5, 0.0, 0.0]) + rng.uniform(-0.02, 0.02, 3) * [1, 1, 0])
    X, Z = np.asarray(X, float), np.asarray(Z, float)
    phi = rng.uniform(-np.pi, np.pi, n)
    ax = rng.normal(size=(n, 3)) * [1, 1, 0]
    tilt = np.radians(rng.uniform(-tilt_deg, tilt_deg, n))
    R = se3.rot(np.broadcast_to([0.0, 0.0, 1.0], (n, 3)), phi) @ se3.rot(ax, tilt) @ down
    p = Z[:3, 3] + np.column_stack([rng.uniform(-reach, reach, (n, 2)), rng.uniform(*height, n)])
    G = se3.make(R, p)
    C = se3.inv(G @ X) @ Z
    return Stations(G, C, X, Z, "eye_in_hand")


def weak_stations(rng: np.random.Generator, n: int, *, max_angle_deg: float = 5.0, offset_m: float = 0.05) -> Stations:
    """``n`` noise-free eye-in-hand stations with weak motions: views within ``max_angle_deg`` of
    one look-at view (rotations about random axes), the camera moved by up to ``offset_m`` - small
    rotations, so that noise is strongly amplified (Tsai & Lenz 1989's first guideline violated)."""
    ref = stations(rng, 1)
    target_T_cam0 = se3.inv(ref.cam_T_target[0])
    ax = rng.normal(size=(n, 3))
    ang = np.radians(max_angle_deg) * np.cbrt(rng.uniform(0.0, 1.0, n))
    dT = se3.make(se3.rot(ax, ang), rng.uniform(-offset_m, offset_m, (n, 3)))
    C = se3.inv(target_T_cam0 @ dT)
    G = ref.Z @ se3.inv(C) @ se3.inv(ref.X)
    return Stations(G, C, ref.X, ref.Z, "eye_in_hand")


def add_noise(
    rng: np.random.Generator,
    st: Stations,
    noise=None,
    *,
    robot_rot=None,
    robot_trans=None,
    sensor_rot=None,
    sensor_trans=None,
) -> Stations:
    """The stations with Gaussian pose noise drawn from the noise model (:mod:`handeye.noise`).

    ``noise`` is a :class:`handeye.noise.Noise` (or a dict of its fields); or give its sigmas as
    keywords - rotations in radians, translations in metres, each one sigma or three per-axis
    sigmas in the component's frame, e.g. ``sensor_trans=(s, s, 5 s)`` for PnP-like depth error
    five times the lateral error (camera frame).  Components not given are zero.  The normals
    are drawn in :meth:`~handeye.noise.Noise.draw`'s ``"blocks"`` layout, so a seed gives the
    same stations as in earlier releases.
    """
    sig = dict(robot_rot=robot_rot, robot_trans=robot_trans, sensor_rot=sensor_rot, sensor_trans=sensor_trans)
    if noise is not None:
        if any(v is not None for v in sig.values()):
            raise HandEyeError("add_noise: give a noise model or its sigmas as keywords, not both")
        model = as_noise(noise, what="add_noise's noise")
    else:
        model = Noise(**{k: 0.0 if v is None else v for k, v in sig.items()})
    G, C = model.sample(rng, st.base_T_gripper, st.cam_T_target, layout="blocks")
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


# ----------------------------------------------------------------------------- a realistic robot
#
# A robot's reported pose is its controller's forward kinematics with the *nominal* kinematic
# parameters; the pose it really reached is the forward kinematics with its *true* parameters
# (joint zero offsets, link lengths and twists a little off, as on every uncalibrated arm).  The
# difference depends on the joint configuration, so no constant X or Z can absorb it: this is the
# pose-dependent robot error that dominates real cobot recordings (1-5 mm).


@dataclass
class Arm:
    """A serial arm of revolute joints in standard Denavit-Hartenberg parameters (metres, radians).

    Joint i contributes ``Rot_z(q_i + offset_i) Trans_z(d_i) Trans_x(a_i) Rot_x(alpha_i)``
    (Denavit & Hartenberg 1955; Spong, Hutchinson & Vidyasagar, *Robot Modeling and Control*,
    eq. (3.10)); :meth:`fk` returns ``base_T_flange`` (the gripper frame here).  A prismatic
    joint (``prismatic[i]``) contributes ``Rot_z(offset_i) Trans_z(d_i + q_i) ...`` instead.
    """

    a: np.ndarray
    d: np.ndarray
    alpha: np.ndarray
    offset: np.ndarray
    prismatic: np.ndarray | None = None

    @classmethod
    def scara(cls) -> "Arm":
        """A SCARA (RRPR): two 0.35 m links turning about vertical axes 0.6 m above the table, the
        quill sliding down (joint 3, metres) and the tool turning about it (joint 4); the flange's
        z axis points down (Spong et al., Example 3.3's frame assignment)."""
        return cls(a=np.array([0.35, 0.35, 0.0, 0.0]), d=np.array([0.6, 0.0, 0.0, 0.05]),
                   alpha=np.array([0.0, np.pi, 0.0, 0.0]), offset=np.zeros(4),
                   prismatic=np.array([False, False, True, False]))

    def scara_ik(self, base_T_flange: np.ndarray, *, elbow=1.0) -> np.ndarray:
        """Closed-form inverse kinematics ``(N, 4)`` of a SCARA of :meth:`scara`'s structure for
        tool-down poses ``(N, 4, 4)`` (``R = Rot_z(psi) Rot_x(180 deg)``); ``elbow`` +-1 per pose
        picks the elbow.  Poses out of reach raise."""
        T = np.asarray(base_T_flange, float)
        a1, a2 = self.a[0], self.a[1]
        x, y, z = T[:, 0, 3], T[:, 1, 3], T[:, 2, 3]
        c2 = (x**2 + y**2 - a1**2 - a2**2) / (2.0 * a1 * a2)
        if np.any(np.abs(c2) > 1.0):
            raise HandEyeError(f"scara_ik: {int(np.sum(np.abs(c2) > 1))} poses are out of the SCARA's reach")
        s2 = np.broadcast_to(np.sign(elbow), c2.shape) * np.sqrt(1.0 - c2**2)
        th1 = np.arctan2(y, x) - np.arctan2(a2 * s2, a1 + a2 * c2)
        th2 = np.arctan2(s2, c2)
        psi = np.arctan2(T[:, 1, 0], T[:, 0, 0])
        th4 = th1 + th2 - self.offset[2] - psi
        q3 = self.d[0] + self.d[1] - self.d[2] - self.d[3] - z
        q = np.stack([th1 - self.offset[0], th2 - self.offset[1], q3, th4 - self.offset[3]], -1)
        return np.angle(np.exp(1j * q)) * [1, 1, 0, 1] + q * [0, 0, 1, 0]

    @classmethod
    def ur10e(cls) -> "Arm":
        """Nominal DH parameters of a Universal Robots UR10e (reach 1.3 m), as published by UR."""
        return cls(a=np.array([0.0, -0.6127, -0.57155, 0.0, 0.0, 0.0]),
                   d=np.array([0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655]),
                   alpha=np.array([np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0]),
                   offset=np.zeros(6))

    def perturbed(self, rng: np.random.Generator, *, joint_offset_deg: float = 0.05, length_mm: float = 0.7,
                  twist_deg: float = 0.03) -> "Arm":
        """The arm with Gaussian errors on every joint offset, link length (a and d) and twist."""
        k = len(self.a)
        return Arm(a=self.a + rng.normal(scale=length_mm / 1000.0, size=k),
                   d=self.d + rng.normal(scale=length_mm / 1000.0, size=k),
                   alpha=self.alpha + rng.normal(scale=np.radians(twist_deg), size=k),
                   offset=self.offset + rng.normal(scale=np.radians(joint_offset_deg), size=k),
                   prismatic=self.prismatic)

    def _links(self, q: np.ndarray) -> np.ndarray:
        """Per-joint transforms ``(..., k, 4, 4)`` for joint values ``q`` ``(..., k)``."""
        q = np.asarray(q, float)
        pr = np.zeros(len(self.a), bool) if self.prismatic is None else np.asarray(self.prismatic, bool)
        th = np.where(pr, 0.0, q) + self.offset
        ct, st = np.cos(th), np.sin(th)
        ca, sa = np.broadcast_to(np.cos(self.alpha), th.shape), np.broadcast_to(np.sin(self.alpha), th.shape)
        a, d = np.broadcast_to(self.a, th.shape), self.d + np.where(pr, q, 0.0)
        T = np.zeros(th.shape + (4, 4))
        T[..., 0, 0], T[..., 0, 1], T[..., 0, 2], T[..., 0, 3] = ct, -st * ca, st * sa, a * ct
        T[..., 1, 0], T[..., 1, 1], T[..., 1, 2], T[..., 1, 3] = st, ct * ca, -ct * sa, a * st
        T[..., 2, 1], T[..., 2, 2], T[..., 2, 3] = sa, ca, d
        T[..., 3, 3] = 1.0
        return T

    def frames(self, q: np.ndarray) -> np.ndarray:
        """``base_T_link_k`` for k = 0..K ``(..., K + 1, 4, 4)`` (k = 0: the base itself)."""
        L = self._links(q)
        out = np.empty(L.shape[:-3] + (len(self.a) + 1, 4, 4))
        out[..., 0, :, :] = np.eye(4)
        for k in range(len(self.a)):            # K joints, vectorized over configurations
            out[..., k + 1, :, :] = out[..., k, :, :] @ L[..., k, :, :]
        return out

    def fk(self, q: np.ndarray) -> np.ndarray:
        """``base_T_flange`` ``(..., 4, 4)`` of joint angles ``q`` ``(..., 6)`` (radians)."""
        return self.frames(q)[..., -1, :, :]

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Geometric Jacobian ``(..., 6, 6)``: ``[omega; v]`` of the flange in the base frame per
        unit joint rate (Spong et al. eq. (4.63))."""
        F = self.frames(q)
        z, o = F[..., :-1, :3, 2], F[..., :-1, :3, 3]
        p = F[..., -1:, :3, 3]
        cols = np.concatenate([z, np.cross(z, p - o)], -1)
        if self.prismatic is not None:          # a prismatic joint moves the flange along its z
            pr = np.asarray(self.prismatic, bool)[:, None]
            cols = np.where(pr, np.concatenate([np.zeros_like(z), z], -1), cols)
        return np.swapaxes(cols, -1, -2)

    def ik(self, rng: np.random.Generator, base_T_flange: np.ndarray, *, starts: int = 3,
           iterations: int = 40, tol: float = 1e-10) -> tuple[np.ndarray, np.ndarray]:
        """Numerical inverse kinematics by damped least squares (Wampler 1986; Buss 2004 eq. (11))
        from ``starts`` random configurations per pose, vectorized over poses and starts.

        Returns joint angles ``(N, 6)`` and a mask ``(N,)`` of the poses reached (position within
        1e-7 m and rotation within 1e-7 rad); unreached rows hold the best attempt.
        """

        if self.prismatic is not None and np.any(self.prismatic):
            raise HandEyeError("Arm.ik: numerical inverse kinematics is for revolute 6-axis arms; a SCARA has "
                               "scara_ik")
        T = np.asarray(base_T_flange, float)
        n = len(T)
        Td = np.repeat(T, starts, axis=0)
        q = rng.uniform(-np.pi, np.pi, size=(n * starts, 6))
        err = np.full(n * starts, np.inf)
        active = np.arange(n * starts)          # configurations still iterating
        lam2 = 1e-4
        for _ in range(iterations + 1):
            F = self.frames(q[active])
            Fe = F[:, -1]
            e = np.concatenate([se3.log_so3(Td[active, :3, :3] @ np.swapaxes(Fe[:, :3, :3], -1, -2)),
                                Td[active, :3, 3] - Fe[:, :3, 3]], -1)
            err[active] = np.sum(e**2, -1)
            done = err[active] < tol**2
            active, e, F = active[~done], e[~done], F[~done]
            if len(active) == 0 or _ == iterations:
                break
            z, o = F[:, :-1, :3, 2], F[:, :-1, :3, 3]
            J = np.swapaxes(np.concatenate([z, np.cross(z, F[:, -1:, :3, 3] - o)], -1), -1, -2)
            JJt = J @ np.swapaxes(J, -1, -2) + lam2 * np.eye(6)
            dq = (np.swapaxes(J, -1, -2) @ np.linalg.solve(JJt, e[..., None]))[..., 0]
            # limit the step so that far-off starts do not jump around
            step = np.linalg.norm(dq, axis=-1, keepdims=True)
            q[active] = q[active] + dq * np.minimum(1.0, 0.5 / np.maximum(step, 1e-300))
        F = self.fk(q)
        err_r = se3.rotation_angle(Td[:, :3, :3] @ np.swapaxes(F[:, :3, :3], -1, -2)).reshape(n, starts)
        err_t = np.linalg.norm(Td[:, :3, 3] - F[:, :3, 3], axis=-1).reshape(n, starts)
        best = np.argmin(err_r + err_t, axis=1)
        q = np.angle(np.exp(1j * q.reshape(n, starts, 6)[np.arange(n), best]))
        ok = (err_r[np.arange(n), best] < 1e-7) & (err_t[np.arange(n), best] < 1e-7)
        return q, ok


@dataclass
class ArmStations(Stations):
    """Stations recorded by an arm with kinematic error.

    ``base_T_gripper`` is what the robot *reports* (nominal forward kinematics of ``joints``),
    ``base_T_gripper_true`` where it really was (true forward kinematics); ``cam_T_target`` is
    exact for the true poses (times ``target_scale`` in translation).  ``X`` and ``Z`` are the
    truth.
    """

    base_T_gripper_true: np.ndarray = None
    joints: np.ndarray = None
    arm: Arm = None
    arm_true: Arm = None
    target_scale: float = 1.0


def arm_stations(
    rng: np.random.Generator,
    n: int,
    *,
    setup: str = "eye_in_hand",
    arm: Arm | None = None,
    joint_offset_deg: float = 0.05,
    length_mm: float = 0.7,
    twist_deg: float = 0.03,
    arm_true: Arm | None = None,
    X: np.ndarray | None = None,
    Z: np.ndarray | None = None,
    distance=(0.3, 0.6),
    cone_deg: float = 40.0,
    target_scale: float = 1.0,
) -> ArmStations:
    """``n`` look-at stations recorded by an arm whose reported poses carry kinematic error.

    The camera views are the look-at views of :func:`stations`; the arm (nominal ``arm``, by
    default a UR10e, and true ``arm_true``, by default ``arm`` with Gaussian joint-offset,
    link-length and twist errors of the given sigmas) reaches each view exactly, found by
    inverse kinematics on the *true* arm, and reports the nominal forward kinematics of the same
    joint angles.  With the default errors the reported gripper poses are off by 0.8-4 mm
    (5-95 % of stations, median 2 mm) and 0.05-0.2 deg, differently at every pose: after the
    best X and Z the station residuals are about 2 mm and 0.08 deg rms.  Views the arm cannot reach are redrawn.

    Eye-in-hand: the target lies on the table in front of the robot (``Z = base_T_target``),
    seen from above.  Eye-to-hand: the camera hangs above the workspace looking down
    (``X = base_T_cam``) and the gripper presents the target (``Z = gripper_T_target``).

    ``target_scale``: the sensor's translations are ``target_scale`` times the true ones, as when
    the target's square size is given wrong (a board printed at 98 % gives 1 / 0.98).
    Zero errors (``joint_offset_deg = length_mm = twist_deg = 0``) give exact stations.
    """
    setup = normalize_setup(setup)
    arm = Arm.ur10e() if arm is None else arm
    if arm_true is None:
        arm_true = arm.perturbed(rng, joint_offset_deg=joint_offset_deg, length_mm=length_mm, twist_deg=twist_deg)
    if setup == "eye_in_hand":
        if X is None:
            X = random_transform(rng, (10.0, 50.0), (0.02, 0.12))
    else:
        if X is None:
            # above the workspace, optical axis about 30 deg from straight down
            down = se3.rot([1.0, 0.0, 0.0], np.pi) @ se3.rot(rng.normal(size=3), np.radians(30.0))
            X = se3.make(down, [rng.uniform(0.5, 0.8), rng.uniform(-0.3, 0.3), rng.uniform(1.0, 1.2)])
        if Z is None:
            Z = random_transform(rng, (0.0, 40.0), (0.0, 0.08))
            Z[:3, 3] += [0.0, 0.0, 0.05]
    G_parts, C_parts, q_parts = [], [], []
    have, attempts = 0, 0
    while have < n:
        attempts += 1
        if attempts > 50:
            raise HandEyeError("arm_stations: the arm cannot reach the requested views; "
                               "shrink the distance or the cone")
        m = 2 * (n - have) + 4
        if setup == "eye_in_hand":
            # views of a target in an arbitrary frame, then the target placed on the table so that
            # the views come from above (independent of the target's axis convention)
            st = stations(rng, m, setup=setup, X=X, Z=np.eye(4), distance=distance, cone_deg=cone_deg)
            target_T_cam = se3.inv(st.cam_T_target)
            if Z is None:
                u = np.mean(target_T_cam[:, :3, 3], 0)
                u /= np.linalg.norm(u)
                k = np.cross(u, [0.0, 0.0, 1.0])
                ang = np.arctan2(np.linalg.norm(k), u[2])
                R_up = se3.rot(k, ang) if np.linalg.norm(k) > 1e-12 else np.eye(3)
                R_Z = se3.rot([0.0, 0.0, 1.0], rng.uniform(-np.pi, np.pi)) @ R_up
                Z = se3.make(R_Z, [rng.uniform(0.5, 0.7), rng.uniform(-0.3, 0.3), rng.uniform(-0.1, 0.05)])
            G = Z @ target_T_cam @ se3.inv(X)
            C = st.cam_T_target
        else:
            st = stations(rng, m, setup=setup, X=X, Z=Z, distance=distance, cone_deg=cone_deg)
            G, C = st.base_T_gripper, st.cam_T_target
        q, ok = arm_true.ik(rng, G)
        G_parts.append(G[ok])
        C_parts.append(C[ok])
        q_parts.append(q[ok])
        have += int(ok.sum())
    q = np.concatenate(q_parts)[:n]
    C = np.concatenate(C_parts)[:n]
    G_true = arm_true.fk(q)
    # the exact sensor pose of the true robot pose (removes the IK's 1e-7 residual)
    C = se3.inv(X) @ robot_poses(G_true, setup, inverse=True) @ Z
    C[:, :3, 3] *= target_scale
    return ArmStations(base_T_gripper=arm.fk(q), cam_T_target=C, X=X, Z=Z, setup=setup,
                       base_T_gripper_true=G_true, joints=q, arm=arm, arm_true=arm_true,
                       target_scale=float(target_scale))


def add_pnp_noise(
    rng: np.random.Generator,
    st: Stations,
    *,
    sensor_rot: float,
    sensor_trans: float,
    axis_ratio: float = 3.0,
    depth_ratio: float = 5.0,
    robot_rot: float = 0.0,
    robot_trans: float = 0.0,
) -> Stations:
    """PnP-like sensor noise, in the camera frame: tilts (about x, y) with sigma ``sensor_rot``
    and rotation about the optical axis ``axis_ratio`` times smaller; lateral translation
    ``sensor_trans`` and depth ``depth_ratio`` times larger (radians, metres).  Optional
    isotropic robot noise as in :func:`add_noise`.  Other fields of ``st`` are kept.
    """
    import dataclasses

    base = add_noise(rng, st, robot_rot=robot_rot, robot_trans=robot_trans)
    C = perturb(rng, st.cam_T_target, [sensor_rot, sensor_rot, sensor_rot / axis_ratio],
                [sensor_trans, sensor_trans, sensor_trans * depth_ratio], side="left")
    return dataclasses.replace(st, base_T_gripper=base.base_T_gripper, cam_T_target=C)


@dataclass
class RigStations:
    """Stations of a camera rig (:mod:`handeye.rig`): one robot, several cameras and targets.

    ``cam_T_target[(camera, target)]`` is ``(N, 4, 4)`` with NaN rows where that camera does not
    see that target; ``base_T_gripper`` is what the robot reports, ``base_T_gripper_true`` where
    it was (equal without kinematic error).
    """

    base_T_gripper: np.ndarray
    cam_T_target: dict
    X: dict
    Z: dict
    setup: str
    base_T_gripper_true: np.ndarray = None


def rig_stations(rng: np.random.Generator, n: int, *, setup: str = "eye_in_hand", cameras=("cam0", "cam1"),
                 targets=("target",), kinematic_error: bool = True, fov_deg: float = 70.0, miss: float = 0.0,
                 sensor_rot: float = 0.0, sensor_trans: float = 0.0, robot_rot: float = 0.0,
                 robot_trans: float = 0.0, camera_scale=None, target_scale=None) -> RigStations:
    """``n`` stations of a rig of ``cameras`` seeing ``targets``, recorded by an arm.

    The stations are :func:`arm_stations` views of the first camera and target (with the arm's
    kinematic error unless ``kinematic_error=False``); every other camera sits 6-15 cm beside the
    first on the same wrist (eye-in-hand) or in the cell (eye-to-hand), looking at a point
    0.35-0.55 m along the first camera's optical axis (a stereo-like rig); other targets lie 12-20 cm from the first in its plane (eye-in-hand: boards on
    the table; eye-to-hand: markers on the gripper).  A camera sees a target when its front
    faces the camera (:func:`sees_front`) within ``fov_deg / 2`` of the optical axis, and then
    misses it with probability ``miss`` (the first camera never misses the first target).
    PnP-like sensor noise (:func:`add_pnp_noise`'s: optical-axis rotation 3x smaller, depth 5x
    larger) and white robot noise are optional (radians, metres).

    ``camera_scale`` (``{camera: factor}``) and ``target_scale`` (``{target: factor}``, or one
    factor for every target) multiply the sensor translations of that camera / of every camera
    seeing that target, as :func:`arm_stations`' ``target_scale`` does for one camera (a camera's
    focal length or its own target-size setting off; a board printed at 98 % gives 1 / 0.98).
    """
    cams, tgts = tuple(cameras), tuple(targets)
    cam_scale = {c: 1.0 for c in cams} | dict(camera_scale or {})
    if isinstance(target_scale, dict):
        tgt_scale = {t: 1.0 for t in tgts} | target_scale
    else:
        tgt_scale = {t: 1.0 if target_scale is None else float(target_scale) for t in tgts}
    if set(cam_scale) - set(cams) or set(tgt_scale) - set(tgts):
        raise HandEyeError("rig_stations: camera_scale / target_scale name cameras and targets of the rig")
    st = arm_stations(rng, n, setup=setup, **({} if kinematic_error else
                                              dict(joint_offset_deg=0.0, length_mm=0.0, twist_deg=0.0)))
    X = {cams[0]: st.X}
    for c in cams[1:]:
        # 6-15 cm beside the first camera, looking at a point 0.35-0.55 m along its optical axis
        a, b = rng.uniform(0, 2 * np.pi), rng.uniform(0.06, 0.15)
        aim = np.array([[0.0, 0.0, rng.uniform(0.35, 0.55)]]) + rng.normal(scale=0.03, size=(1, 3))
        X[c] = st.X @ look_at(np.array([[b * np.cos(a), b * np.sin(a), 0.0]]), aim, rng.uniform(-0.4, 0.4, 1))[0]
    Z = {tgts[0]: st.Z}
    for t in tgts[1:]:
        a, d = rng.uniform(0, 2 * np.pi), rng.uniform(0.12, 0.2)
        Z[t] = st.Z @ se3.make(se3.rot([0.0, 0.0, 1.0], rng.uniform(-np.pi, np.pi)),
                               [d * np.cos(a), d * np.sin(a), 0.0])
    P_inv = robot_poses(st.base_T_gripper_true, st.setup, inverse=True)
    G = st.base_T_gripper
    if robot_rot or robot_trans:
        G = perturb(rng, G, robot_rot, robot_trans, side="right")
    out = {}
    for c in cams:
        for t in tgts:
            C = se3.inv(X[c]) @ P_inv @ Z[t]
            los = C[:, :3, 3] / np.linalg.norm(C[:, :3, 3], axis=-1, keepdims=True)
            seen = sees_front(C, max_angle_deg=70.0) & (los[:, 2] > np.cos(np.radians(fov_deg / 2)))
            seen &= rng.uniform(size=n) >= miss
            if c == cams[0] and t == tgts[0]:
                seen[:] = True
            if sensor_rot or sensor_trans:
                C = perturb(rng, C, [sensor_rot, sensor_rot, sensor_rot / 3.0],
                            [sensor_trans, sensor_trans, 5.0 * sensor_trans], side="left")
            C[:, :3, 3] *= cam_scale[c] * tgt_scale[t]
            C[~seen] = np.nan
            out[(c, t)] = C
    return RigStations(G, out, X, Z, st.setup, st.base_T_gripper_true)


def scara_stations(
    rng: np.random.Generator,
    n: int,
    *,
    arm: Arm | None = None,
    joint_offset_deg: float = 0.05,
    length_mm: float = 0.7,
    twist_deg: float = 0.03,
    arm_true: Arm | None = None,
    X: np.ndarray | None = None,
    Z: np.ndarray | None = None,
) -> ArmStations:
    """``n`` eye-in-hand stations of :func:`planar_stations` (tilt 0) recorded by a SCARA whose
    reported poses carry kinematic error.

    The SCARA (nominal ``arm``, default :meth:`Arm.scara`) reaches each planned pose (tool down,
    turned about base z) by its closed-form inverse kinematics (either elbow, drawn at random) and
    reports the nominal forward kinematics - exactly a 4-axis pose; where it really is comes from
    the true arm (``arm_true``, default ``arm`` with Gaussian joint-offset, link-length and twist
    errors of the given sigmas, as :func:`arm_stations`): its joint axes are off parallel by the
    twist errors, so the true poses tilt a little (the data are then not exactly 4-DOF, as on a
    real SCARA).  ``cam_T_target`` is exact for the true poses.
    """
    arm = Arm.scara() if arm is None else arm
    if arm_true is None:
        arm_true = arm.perturbed(rng, joint_offset_deg=joint_offset_deg, length_mm=length_mm, twist_deg=twist_deg)
    st = planar_stations(rng, n, X=X, Z=Z)
    q = arm.scara_ik(st.base_T_gripper, elbow=np.where(rng.uniform(size=n) < 0.5, 1.0, -1.0))
    G_true = arm_true.fk(q)
    C = se3.inv(st.X) @ se3.inv(G_true) @ st.Z
    return ArmStations(base_T_gripper=arm.fk(q), cam_T_target=C, X=st.X, Z=st.Z, setup="eye_in_hand",
                       base_T_gripper_true=G_true, joints=q, arm=arm, arm_true=arm_true)


def arm_planar_stations(
    rng: np.random.Generator,
    n: int,
    *,
    tilt_deg: float = 30.0,
    arm: Arm | None = None,
    joint_offset_deg: float = 0.05,
    length_mm: float = 0.7,
    twist_deg: float = 0.03,
    arm_true: Arm | None = None,
    X: np.ndarray | None = None,
    Z: np.ndarray | None = None,
) -> ArmStations:
    """``n`` eye-in-hand stations of :func:`planar_stations` with the tool tilted by up to
    ``tilt_deg`` (a 6-axis robot's version of a SCARA's stations), recorded by a 6-axis arm
    (default a UR10e) with kinematic error, as :func:`arm_stations` records its views: inverse
    kinematics on the true arm, the nominal forward kinematics reported.  Poses the arm cannot
    reach are redrawn.  ``X``, ``Z`` (drawn when not given) let several calls share them."""
    arm = Arm.ur10e() if arm is None else arm
    if arm_true is None:
        arm_true = arm.perturbed(rng, joint_offset_deg=joint_offset_deg, length_mm=length_mm, twist_deg=twist_deg)
    if X is None or Z is None:
        first = planar_stations(rng, 1, tilt_deg=tilt_deg, X=X, Z=Z)
        X, Z = first.X, first.Z
    G_parts, q_parts, have = [], [], 0
    for _ in range(50):
        st = planar_stations(rng, 2 * (n - have) + 4, tilt_deg=tilt_deg, X=X, Z=Z)
        q, ok = arm_true.ik(rng, st.base_T_gripper)
        q_parts.append(q[ok])
        have += int(ok.sum())
        if have >= n:
            break
    else:
        raise HandEyeError("arm_planar_stations: the arm cannot reach the requested poses")
    q = np.concatenate(q_parts)[:n]
    G_true = arm_true.fk(q)
    C = se3.inv(X) @ se3.inv(G_true) @ Z
    return ArmStations(base_T_gripper=arm.fk(q), cam_T_target=C, X=X, Z=Z, setup="eye_in_hand",
                       base_T_gripper_true=G_true, joints=q, arm=arm, arm_true=arm_true)
