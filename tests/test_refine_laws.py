"""Laws of the maximum-likelihood refinement (issue 13): a change of frame moves the refined X
and Z exactly as it moves the truth, and their covariances transform with it.

The ML problem is geometric: re-expressing the base, gripper or camera frame re-expresses the
data, the noise model (isotropic robot noise; the sensor's tilt / optical-axis / lateral / depth
components are unchanged by a rotation about the optical axis, and a given sensor covariance is
rotated with the frame) and hence the optimum.  The closed-form start is not always equivariant
(test_solver_laws.FIRST_ORDER_FRAME); the refinement does not depend on its start, so the results
agree to the refinement's convergence tolerance.

For ``X' = L X M`` (L, M rigid) the covariance ``[dtheta, dt]`` with ``R_true = Exp(dtheta) R_est``,
``t_true = t_est + dt`` transforms by ``J = [[R_L, 0], [-R_L [R_X t_M]x, R_L]]``:
``Sigma' = J Sigma J^T``.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from conftest import seeded

import handeye
from handeye import se3, simulate

NOISE = dict(robot_rot=5e-4, robot_trans=5e-4, sensor_rot=1e-3, sensor_trans=(5e-4, 5e-4, 2.5e-3))


def cov_map(X, L, M):
    """J of ``X' = L X M`` acting on ``[dtheta, dt]`` (module docstring)."""
    RL = L[:3, :3]
    J = np.zeros((6, 6))
    J[:3, :3] = J[3:, 3:] = RL
    J[3:, :3] = -RL @ se3.skew(X[:3, :3] @ M[:3, 3])
    return J


def calibrate(G, C, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return handeye.calibrate(G, C, **kw)


def rot_about_z(rng):
    return se3.make(se3.rot([0.0, 0.0, 1.0], rng.uniform(-np.pi, np.pi)), rng.normal(scale=0.05, size=3))



#: (setup, noise) -> largest move of X (in its own standard deviations) and largest relative change
#: of a standard deviation between equivalent frames.  Measured over 30 seed offsets: given noise
#: 7e-10 sigma and 4e-14; estimated ("auto") noise, eye-in-hand, 1.6e-6 sigma and 6e-7 (the
#: variance components stop at noise_tol, not at their exact optimum).  Eye-to-hand with estimated
#: noise: the REML components of the robot and the sensor rotation are nearly confounded there
#: (a flat ridge of the likelihood); the alternation of Fisher scoring used to stop at
#: start-dependent points of it (a base-frame change moved X by up to 0.19 sigma, 5 of 30 offsets
#: over 1e-3), the Newton steps of the variance components converge along it: measured at 30
#: offsets (0-29000) at most 2.3e-4 sigma and 2.5e-5 relative.
TOLERANCE = {"given": (1e-8, 1e-12), "auto": (2e-5, 1e-5), ("eye_to_hand", "auto"): (1e-3, 2e-4)}
CASES = [("eye_in_hand", "given"), ("eye_to_hand", "given"), ("eye_in_hand", "auto"), ("eye_to_hand", "auto")]


@pytest.mark.parametrize("setup, noise", CASES)
@pytest.mark.parametrize("frame", ["base", "gripper", "camera"])
def test_refined_X_Z_and_covariances_follow_a_change_of_frame(setup, noise, frame):
    """Base frame: any rigid change.  Gripper frame: rotations only - the robot's rotation error
    turns the flange about its own origin, so moving the gripper origin changes the noise model
    itself (the optimum moves by a fraction of the noise, as it should).  Camera frame: turned
    about its optical axis and shifted, which keeps the sensor model's tilt / optical-axis and
    lateral / depth components."""
    rng = seeded(50)
    st = simulate.add_noise(rng, simulate.stations(rng, 14, setup=setup), **NOISE)
    G, C = st.base_T_gripper, st.cam_T_target
    T = rot_about_z(rng) if frame == "camera" else se3.random_poses(rng, 1)[0]
    if frame == "gripper":
        T[:3, 3] = 0.0
    I = np.eye(4)
    Ti = se3.inv(T)
    eih = setup == "eye_in_hand"
    # the data change, and (L, M) of X' = L X M and of Z' = L Z M
    G1, C1, (LX, MX), (LZ, MZ) = {
        "base": (T @ G, C, (I, I) if eih else (T, I), (T, I) if eih else (I, I)),
        "gripper": (G @ T, C, (Ti, I) if eih else (I, I), (I, I) if eih else (Ti, I)),
        "camera": (G, T @ C, (I, Ti), (I, I)),
    }[frame]
    kw = dict(setup=setup, noise=dict(NOISE) if noise == "given" else "auto")
    a, b = calibrate(G, C, **kw), calibrate(G1, C1, **kw)
    assert a.refined and b.refined
    move_tol, std_tol = TOLERANCE.get((setup, noise), TOLERANCE[noise])
    for est, ref, cov, cov_ref, L, M in ((b.X, a.X, b.covariance, a.covariance, LX, MX),
                                         (b.Z, a.Z, b.covariance_Z, a.covariance_Z, LZ, MZ)):
        expected = L @ ref @ M
        J = cov_map(ref, L, M)
        cov_exp = J @ cov_ref @ J.T
        sd = np.sqrt(np.diag(cov_exp))
        d = np.concatenate([se3.log_so3(est[:3, :3] @ expected[:3, :3].T), est[:3, 3] - expected[:3, 3]])
        assert np.max(np.abs(d) / sd) < move_tol, np.abs(d) / sd
        assert np.max(np.abs(np.sqrt(np.diag(cov)) / sd - 1)) < std_tol
        np.testing.assert_allclose(cov, cov_exp, rtol=0, atol=10 * std_tol * sd.max() ** 2)


def test_a_given_sensor_covariance_rotates_with_the_camera_frame():
    """Anisotropic sensor covariance, general camera rotation: the data and the covariance (given
    in the camera frame) are re-expressed together, and X -> X V^-1 with its covariance mapped."""
    rng = seeded(51)
    st = simulate.add_noise(rng, simulate.stations(rng, 14), **NOISE)
    G, C = st.base_T_gripper, st.cam_T_target
    A = rng.normal(size=(6, 6)) * [1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 3e-3]
    Sc = A @ A.T + 1e-8 * np.eye(6)
    Sg = np.diag([5e-4] * 3 + [5e-4] * 3) ** 2
    V = se3.random_poses(rng, 1)[0]
    RV = np.kron(np.eye(2), V[:3, :3])
    a = calibrate(G, C, noise=dict(robot_cov=Sg, sensor_cov=Sc))
    b = calibrate(G, V @ C, noise=dict(robot_cov=Sg, sensor_cov=RV @ Sc @ RV.T))
    Vi = se3.inv(V)
    J = cov_map(a.X, np.eye(4), Vi)
    cov_exp = J @ a.covariance @ J.T
    sd = np.sqrt(np.diag(cov_exp))
    expected = a.X @ Vi
    d = np.concatenate([se3.log_so3(b.X[:3, :3] @ expected[:3, :3].T), b.X[:3, 3] - expected[:3, 3]])
    assert np.max(np.abs(d) / sd) < TOLERANCE["given"][0]
    assert np.max(np.abs(np.sqrt(np.diag(b.covariance)) / sd - 1)) < TOLERANCE["given"][1]
