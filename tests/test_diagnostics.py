"""diagnostics: the Lemma 2 checks (axis spread, unobservable axis), mis-pairing, units and
poor-fit warnings."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from conftest import seeded
import handeye
from handeye import se3, simulate
from handeye.errors import DegenerateMotionError, NearDegenerateWarning


def test_near_parallel_axes_warn_and_are_kept_in_result():
    rng = seeded(5)
    X = simulate.random_transform(rng)
    G = se3.make(se3.rot(np.array([[0, 0, 1.0]]) + rng.normal(scale=0.03, size=(6, 3)),
                         rng.uniform(-2, 2, 6)), rng.normal(size=(6, 3)))
    Z = se3.random_poses(rng, 1)[0]
    C = se3.inv(X) @ se3.inv(G) @ Z
    with pytest.warns(NearDegenerateWarning, match="nearly degenerate"):
        res = handeye.calibrate(G, C)
    assert any("spread" in w for w in res.warnings)
    assert res.diagnostics.axis_spread_deg < 10


def test_two_motion_diagnostics_are_the_axis_angle():
    X = simulate.random_transform(seeded(11))
    B = se3.make(se3.rot([[1.0, 0, 0], [np.cos(0.5), np.sin(0.5), 0]], [1.0, 1.0]), np.zeros((2, 3)))
    A = X @ B @ se3.inv(X)
    from handeye.diagnostics import check_motions
    d = check_motions(A, B)
    assert abs(d.axis_spread_deg - np.degrees(0.5)) < 1e-9
    assert abs(d.max_axis_angle_deg - np.degrees(0.5)) < 1e-6


def test_scara_motion_reports_unobservable_axis():
    rng = seeded(6)
    X = simulate.random_transform(rng)
    G = se3.make(se3.rot(np.tile([0, 0, 1.0], (6, 1)), rng.uniform(-2, 2, 6)), rng.normal(size=(6, 3)))
    C = se3.inv(X) @ se3.inv(G) @ se3.random_poses(rng, 1)[0]
    with pytest.raises(DegenerateMotionError, match="translation of X along") as info:
        handeye.calibrate(G, C)
    np.testing.assert_allclose(np.abs(info.value.unobservable_axis), [0, 0, 1], atol=1e-9)


def test_mispaired_stations_are_flagged():
    st = simulate.stations(seeded(7), 10)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = handeye.calibrate(st.base_T_gripper, st.cam_T_target[::-1])
    assert any("different rotation angles" in w for w in res.warnings)


def test_clean_data_have_no_warnings():
    st = simulate.stations(seeded(8), 10)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = handeye.calibrate(st.base_T_gripper, st.cam_T_target)
    assert res.warnings == []
    assert res.diagnostics.n_motions == 45 and res.diagnostics.sigma_min_G > 0


def test_millimetres_read_as_metres_are_flagged():
    st = simulate.add_noise(seeded(12), simulate.stations(seeded(13), 10),
                            sensor_rot=1e-3, sensor_trans=1e-3)
    G, C = st.base_T_gripper.copy(), st.cam_T_target.copy()
    G[:, :3, 3] *= 1000.0
    C[:, :3, 3] *= 1000.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = handeye.calibrate(G, st.cam_T_target, refine=False)
        scaled = handeye.calibrate(st.base_T_gripper, C, refine=False)
    assert any("same units" in w and "robot" in w for w in res.warnings)
    assert any("same units" in w and "sensor" in w for w in scaled.warnings)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        free = handeye.calibrate(st.base_T_gripper, C, estimate_scale=True)
    assert not any("same units" in w for w in free.warnings)


def test_inverted_sensor_poses_give_a_poor_fit_warning_clean_data_do_not():
    st = simulate.add_noise(seeded(14), simulate.stations(seeded(15), 12),
                            sensor_rot=1e-3, sensor_trans=1e-3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        bad = handeye.calibrate(st.base_T_gripper, se3.inv(st.cam_T_target), refine=False)
        good = handeye.calibrate(st.base_T_gripper, st.cam_T_target)
    assert any("fit poorly" in w and "handeye doctor" in w for w in bad.warnings)
    assert not any("fit poorly" in w for w in good.warnings)


# ---- the lean station-sum path (issue 14): each replaced algorithm against the one it replaces ----

def _explicit_loo(J, r):
    """Leave-one-out prediction errors by N explicit refits of a linear least squares whose fitted
    residuals are ``r`` (``r_k = J_k theta_hat + c_k``): without station i the fit moves by ``d``
    minimizing ``sum_{k != i} |J_k d + r_k|^2``, and station i's prediction error is ``J_i d + r_i``."""
    n, _, p = J.shape
    # r are least-squares residuals: orthogonal to J
    assert np.abs(np.einsum("nki,nk->i", J, r)).max() <= 1e-9 * (1.0 + np.abs(r).max() * n)
    out = np.empty(n)
    for i in range(n):
        keep = np.arange(n) != i
        d = -np.linalg.lstsq(J[keep].reshape(-1, p), r[keep].reshape(-1), rcond=None)[0]
        out[i] = np.linalg.norm(J[i] @ d + r[i])
    return out


@pytest.mark.parametrize("setup", ["eye_in_hand", "eye_to_hand"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_vectorized_leave_one_out_equals_the_explicit_refits(setup, seed):
    """The PRESS identity of diagnostics._leave_one_out (all N leave-one-out fits in one step)
    gives the prediction errors of N explicit refits, for the translation and the rotation
    systems of the outlier check, with and without an outlier station."""
    from handeye import diagnostics, motions

    rng = seeded(40 + seed)
    n = int(rng.integers(8, 25))
    st = simulate.add_noise(rng, simulate.stations(rng, n, setup=setup), sensor_rot=np.radians(0.1),
                            sensor_trans=1e-3, robot_rot=1e-4, robot_trans=1e-4)
    C = st.cam_T_target.copy()
    if seed == 2:
        C[1] = se3.make(se3.rot([0, 1.0, 0], 0.05), [0.02, 0, 0]) @ C[1]
    P = motions.robot_poses(st.base_T_gripper, setup)
    X, Z, rot, trans = diagnostics._fit_absolute(P, C, st.X)
    RG, RC = P[:, :3, :3], C[:, :3, :3]
    eye = np.broadcast_to(np.eye(3), RG.shape)
    # translation: residuals of the fitted (t_X, t_Z) with the fitted rotations
    Jt = np.concatenate([RG, -eye], axis=2)
    et = np.einsum("nij,nj->ni", RG @ X[:3, :3], C[:, :3, 3]) + P[:, :3, 3] + Jt @ np.r_[X[:3, 3], Z[:3, 3]]
    assert np.allclose(1e3 * _explicit_loo(Jt, et), trans, rtol=1e-10, atol=1e-12)
    assert np.allclose(diagnostics._leave_one_out(Jt, et), _explicit_loo(Jt, et), rtol=1e-10, atol=1e-15)
    # rotation: the linearized residuals omega_i + R_Ci^T a - b at the fitted rotations; the fit's
    # residuals are the least-squares ones only to first order, so the law is checked on the
    # linear system's own residuals
    Jr = np.concatenate([np.swapaxes(RC, -1, -2), -eye], axis=2)
    omega = se3.log_so3(Z[:3, :3].T @ RG @ X[:3, :3] @ RC)
    ab = -np.linalg.lstsq(Jr.reshape(-1, 6), omega.reshape(-1), rcond=None)[0]
    er = omega + Jr @ ab
    assert np.allclose(diagnostics._leave_one_out(Jr, er), _explicit_loo(Jr, er), rtol=1e-10, atol=1e-15)


def test_median_is_numpys():
    from handeye.diagnostics import median

    rng = seeded(3)
    for n in (1, 2, 3, 10, 11, 190):
        x = rng.normal(size=n)
        assert median(x) == float(np.median(x))


@pytest.mark.parametrize("side", ["right", "left"])
def test_off_axis_from_the_quaternion_moment_equals_scipys_mean_and_products(side):
    """diagnostics._off_axis from the 4 x 4 moment equals the explicit construction with scipy's
    chordal mean and the N quaternion products it replaced."""
    from scipy.spatial.transform import Rotation

    from handeye.diagnostics import _off_axis

    rng = seeded(8)
    for tilt in (0.0, 2.0, 40.0):
        st = simulate.add_noise(rng, simulate.planar_stations(rng, 15, tilt_deg=tilt), sensor_rot=1e-3)
        R = st.cam_T_target[:, :3, :3] if side == "left" else st.base_T_gripper[:, :3, :3]
        r = Rotation.from_matrix(R)
        mean_inv = r.mean().inv()
        v = (mean_inv * r if side == "right" else r * mean_inv).as_quat()[:, :3]
        lam, vec = np.linalg.eigh(v.T @ v)
        q, axis = _off_axis(R, side)
        # both sum N unit-size terms: rounding of ~N eps in absolute terms, whatever the size of q
        assert abs(q - 4.0 * (max(lam[0], 0) + max(lam[1], 0))) <= 1e-10 * q + 100 * len(R) * np.finfo(float).eps
        assert abs(abs(axis @ vec[:, -1]) - 1.0) < 1e-9
