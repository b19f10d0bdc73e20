"""An independent simulator of hand-eye recordings, for judging handeye's statistics.

Written apart from ``handeye.simulate`` on purpose (docs/benchmarks.md, "independent simulator"):
it uses numpy and scipy only (no handeye code), its own rotation helpers, its own arm and its own
camera placement, so that a statistic checked with it is not checked against the code's own
assumptions.  The only thing taken from handeye is the *documented* meaning of the noise frames
(``handeye.noise``'s module docstring), which a user's data follow too:

* robot rotation noise ``R_G <- R_G Exp(e)`` (gripper frame), robot translation ``t_G <- t_G + n``
  (base frame); sensor rotation ``R_C <- Exp(e) R_C`` and translation ``t_C <- t_C + n`` in the
  camera frame (x, y lateral, z depth along the optical axis).

What it simulates (eye-in-hand, ``X = gripper_T_cam``, ``Z = base_T_target``):

* a six-joint arm (UR5-like Denavit-Hartenberg table) whose *true* geometry differs from the
  nominal one the controller reports by joint zero offsets and link-length errors
  (``arm_error``): the reported ``base_T_gripper`` is the nominal forward kinematics of the joint
  angles that put the true flange where the camera must be, so the robot error depends on the
  pose, millimetres as on real arms;
* camera stations on a sphere cap above the target (30-60 degrees off the target's normal,
  0.3-0.6 m away, random roll about the optical axis), reached by numerical inverse kinematics of
  the true arm;
* PnP-like camera noise: tilts (about x, y) larger than the rotation about the optical axis,
  depth noise several times the lateral noise, independent per station;
* optionally white robot noise on top of the arm error, and a wrong board size (the camera's
  translations scaled by ``board_scale``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# ------------------------------------------------------------------------------ rotations


def _hat(v):
    v = np.asarray(v, float)
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def expm_so3(v):
    """Rodrigues' formula, ``(..., 3) -> (..., 3, 3)``."""
    v = np.asarray(v, float)
    th = np.linalg.norm(v, axis=-1)[..., None, None]
    K = _hat(v)
    small = th < 1e-8
    ths = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th**2 / 6.0, np.sin(ths) / ths)
    b = np.where(small, 0.5 - th**2 / 24.0, (1.0 - np.cos(ths)) / ths**2)
    return np.eye(3) + a * K + b * (K @ K)


def logm_so3(R):
    """Rotation vector of ``R`` (``(..., 3, 3) -> (..., 3)``), accurate near 0 and pi."""
    R = np.asarray(R, float)
    Rf = R.reshape(-1, 3, 3)
    c = np.clip((np.trace(Rf, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    th = np.arccos(c)
    w = np.stack([Rf[:, 2, 1] - Rf[:, 1, 2], Rf[:, 0, 2] - Rf[:, 2, 0], Rf[:, 1, 0] - Rf[:, 0, 1]], -1)
    s = np.sin(th)
    out = np.where((s > 1e-6)[:, None], w * (th / (2.0 * np.where(s > 1e-6, s, 1.0)))[:, None], 0.5 * w)
    # near pi the skew part vanishes: the axis from the symmetric part, its sign from the skew part
    for i in np.flatnonzero(th > np.pi - 1e-3):
        B = (Rf[i] + Rf[i].T) / 2.0 - c[i] * np.eye(3)
        k = B[np.argmax(np.diag(B))]
        k = k / np.linalg.norm(k)
        out[i] = (-k if k @ w[i] < 0 else k) * th[i]
    return out.reshape(R.shape[:-2] + (3,))


def transform(R, t):
    T = np.zeros(np.broadcast_shapes(np.shape(R)[:-2], np.shape(t)[:-1]) + (4, 4))
    T[..., :3, :3], T[..., :3, 3], T[..., 3, 3] = R, t, 1.0
    return T


def inverse(T):
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    return transform(Rt, -(Rt @ T[..., :3, 3:])[..., 0])


def random_rotation(rng):
    q = rng.normal(size=4)
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


# ------------------------------------------------------------------------------ the arm

#: UR5-like standard DH table: d, a, alpha per joint (metres, radians).
DH_D = np.array([0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823])
DH_A = np.array([0.0, -0.425, -0.39225, 0.0, 0.0, 0.0])
DH_ALPHA = np.array([np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0])


@dataclass
class Arm:
    d: np.ndarray
    a: np.ndarray
    alpha: np.ndarray
    offset: np.ndarray          # joint zero offsets (rad)

    def fk(self, q):
        """Flange poses ``(..., 4, 4)`` of joint angles ``(..., 6)``."""
        q = np.asarray(q, float) + self.offset
        T = np.broadcast_to(np.eye(4), q.shape[:-1] + (4, 4)).copy()
        for j in range(6):
            ct, st = np.cos(q[..., j]), np.sin(q[..., j])
            ca, sa = np.cos(self.alpha[j]), np.sin(self.alpha[j])
            A = np.zeros(q.shape[:-1] + (4, 4))
            A[..., 0, 0], A[..., 0, 1], A[..., 0, 2], A[..., 0, 3] = ct, -st * ca, st * sa, self.a[j] * ct
            A[..., 1, 0], A[..., 1, 1], A[..., 1, 2], A[..., 1, 3] = st, ct * ca, -ct * sa, self.a[j] * st
            A[..., 2, 1], A[..., 2, 2], A[..., 2, 3] = sa, ca, self.d[j]
            A[..., 3, 3] = 1.0
            T = T @ A
        return T

    def ik(self, T_goal, q0, iterations: int = 60):
        """Joint angles ``(N, 6)`` whose flange poses are ``T_goal`` ``(N, 4, 4)``, by damped Newton
        steps from ``q0`` (finite-difference Jacobians, all stations at once), and which converged."""
        q = np.array(q0, float)

        def res(q):
            T = self.fk(q)
            return np.concatenate([logm_so3(np.swapaxes(T_goal[:, :3, :3], -1, -2) @ T[:, :3, :3]),
                                   T[:, :3, 3] - T_goal[:, :3, 3]], -1)

        h = 1e-7
        for _ in range(iterations):
            r = res(q)
            if np.abs(r).max() < 1e-12:
                break
            J = np.stack([(res(q + h * np.eye(6)[j]) - r) / h for j in range(6)], -1)       # (N, 6, 6)
            lam = 1e-6 + 1e-2 * np.linalg.norm(r, axis=-1)[:, None, None] ** 2
            JT = np.swapaxes(J, -1, -2)
            dq = np.linalg.solve(JT @ J + lam * np.eye(6), (JT @ r[..., None]))[..., 0]
            q = q - np.clip(dq, -0.3, 0.3)
        return q, np.abs(res(q)).max(-1) < 1e-10


def nominal_arm() -> Arm:
    return Arm(DH_D.copy(), DH_A.copy(), DH_ALPHA.copy(), np.zeros(6))


def perturbed_arm(rng, joint_offset_deg: float, link_mm: float) -> Arm:
    """The true arm: joint zero offsets and link lengths off by the given standard deviations."""
    arm = nominal_arm()
    arm.offset = np.radians(joint_offset_deg) * rng.normal(size=6)
    arm.d = arm.d + 1e-3 * link_mm * rng.normal(size=6)
    arm.a = arm.a + 1e-3 * link_mm * rng.normal(size=6) * (arm.a != 0)
    return arm


# ------------------------------------------------------------------------------ recordings


@dataclass
class Recording:
    base_T_gripper: np.ndarray      # (N, 4, 4) as the controller reports it
    cam_T_target: np.ndarray        # (N, 4, 4) as the camera measures it
    X: np.ndarray                   # true gripper_T_cam
    Z: np.ndarray                   # true base_T_target
    robot_error_deg: np.ndarray     # (N,) the reported robot pose's rotation error
    robot_error_mm: np.ndarray      # (N,) ... and translation error


def _look_at(eye, target, roll):
    """Camera pose ``base_T_cam`` at ``eye`` with z towards ``target`` (OpenCV frame), rolled."""
    z = target - eye
    z = z / np.linalg.norm(z)
    up = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.95 else np.array([1.0, 0.0, 0.0])
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z], 1) @ expm_so3(np.array([0.0, 0.0, roll]))
    return transform(R, eye)


def record(rng, n: int, *, robot_rot_deg=0.0, robot_trans_mm=0.0, cam_tilt_deg=0.1, cam_roll_deg=0.03,
           cam_lateral_mm=0.3, cam_depth_mm=1.5, joint_offset_deg=0.03, link_mm=0.3, board_scale=1.0,
           cone_deg=(30.0, 60.0), distance=(0.3, 0.6)) -> Recording:
    """``n`` stations of an eye-in-hand cell (see the module docstring); noise as 1-sigma values."""
    true_arm, nom = perturbed_arm(rng, joint_offset_deg, link_mm), nominal_arm()
    # the camera on the flange: 5-10 cm off, looking roughly along the flange's z axis
    X = transform(expm_so3(np.radians(15.0) * rng.normal(size=3)) @ expm_so3(np.array([0, 0, rng.uniform(-np.pi, np.pi)])),
                  np.array([rng.uniform(-0.08, 0.08), rng.uniform(-0.08, 0.08), rng.uniform(0.03, 0.1)]))
    centre = np.array([rng.uniform(-0.55, -0.4), rng.uniform(-0.2, 0.2), 0.0])
    Z = transform(expm_so3(np.array([np.pi, 0.0, 0.0])) @ expm_so3(np.array([0, 0, rng.uniform(-np.pi, np.pi)])), centre)
    # the target's z points into the table (away from a camera above it): its normal is -z of base
    # a pool of joint configurations of the nominal arm, the starts of the inverse kinematics
    lo = np.array([np.pi / 2, -2.4, 0.3, -3.2, -2.6, -np.pi])
    hi = np.array([3 * np.pi / 2, -0.6, 2.4, 0.2, -0.5, np.pi])
    pool_q = rng.uniform(lo, hi, size=(4000, 6))
    pool_T = nom.fk(pool_q)
    G, C, err_r, err_t = [], [], [], []
    for _ in range(20):
        m = 3 * (n - len(G)) + 4
        off = np.radians(rng.uniform(*cone_deg, m))
        az = rng.uniform(-np.pi, np.pi, m)
        r = rng.uniform(*distance, m)
        eyes = centre + r[:, None] * np.stack([np.sin(off) * np.cos(az), np.sin(off) * np.sin(az), np.cos(off)], -1)
        base_T_cam = np.array([_look_at(e, centre + rng.normal(scale=0.02, size=3) * [1, 1, 0], rng.uniform(-np.pi, np.pi))
                               for e in eyes])
        flange_true = base_T_cam @ inverse(X)
        # start from the pool member nearest in position and orientation
        dp = np.linalg.norm(flange_true[:, None, :3, 3] - pool_T[None, :, :3, 3], axis=-1)
        dr = 3.0 - np.einsum("mij,pij->mp", flange_true[:, :3, :3], pool_T[:, :3, :3])
        q, ok = true_arm.ik(flange_true, pool_q[np.argmin(dp + 0.1 * dr, 1)])
        for k in np.flatnonzero(ok):
            if len(G) == n:
                break
            reported = nom.fk(q[k])
            cam_T_target = inverse(base_T_cam[k]) @ Z
            dR = logm_so3(flange_true[k, :3, :3].T @ reported[:3, :3])
            err_r.append(np.degrees(np.linalg.norm(dR)))
            err_t.append(1000.0 * np.linalg.norm(reported[:3, 3] - flange_true[k, :3, 3]))
            # white robot noise (documented frames: gripper-frame rotation, base-frame translation)
            Gn = reported.copy()
            Gn[:3, :3] = Gn[:3, :3] @ expm_so3(np.radians(robot_rot_deg) * rng.normal(size=3))
            Gn[:3, 3] += 1e-3 * robot_trans_mm * rng.normal(size=3)
            # PnP-like camera noise in the camera frame (left rotation, camera-frame translation)
            Cn = cam_T_target.copy()
            Cn[:3, 3] *= board_scale
            e = np.radians([cam_tilt_deg, cam_tilt_deg, cam_roll_deg]) * rng.normal(size=3)
            Cn[:3, :3] = expm_so3(e) @ Cn[:3, :3]
            Cn[:3, 3] += 1e-3 * np.array([cam_lateral_mm, cam_lateral_mm, cam_depth_mm]) * rng.normal(size=3)
            G.append(Gn)
            C.append(Cn)
        if len(G) == n:
            break
    else:
        raise RuntimeError("could not reach enough camera stations")
    return Recording(np.array(G), np.array(C), X, Z, np.array(err_r), np.array(err_t))


def pose_error(T_est, T_true):
    """``dtheta`` (rad, ``R_true = Exp(dtheta) R_est``) and ``dt = t_true - t_est`` (m)."""
    return logm_so3(T_true[:3, :3] @ T_est[:3, :3].T), T_true[:3, 3] - T_est[:3, 3]
