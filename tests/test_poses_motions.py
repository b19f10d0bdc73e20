"""Pose validation, motion pairing and the Lemma 2 diagnostics."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import handeye
from handeye import motions, se3, simulate
from handeye.errors import DegenerateMotionError, NearDegenerateWarning, PoseError


def good(n=5, seed=0):
    return se3.random_poses(np.random.default_rng(seed), n)


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda T: T.__setitem__((2, 0, 1), np.nan), "NaN"),
        (lambda T: T.__setitem__((3, 3, 0), 0.5), "last row"),
        (lambda T: T.__setitem__((1, slice(None, 3), 0), -T[1, :3, 0]), "reflection"),
        (lambda T: T.__setitem__((4, 0, 0), T[4, 0, 0] + 1e-3), "not orthonormal"),
    ],
)
def test_bad_pose_names_index_and_defect(mutate, match):
    T = good()
    mutate(T)
    with pytest.raises(PoseError, match=match) as info:
        se3.check_poses(T, "base_T_gripper")
    assert info.value.index == next(i for i in range(5) if not np.allclose(T[i], good()[i], equal_nan=False))
    assert "base_T_gripper[" in str(info.value)


def test_shape_and_empty_errors():
    with pytest.raises(PoseError, match="shape"):
        se3.check_poses(np.zeros((3, 3, 3)))
    with pytest.raises(PoseError, match="empty"):
        se3.check_poses(np.zeros((0, 4, 4)))


def test_orthonormalize_is_opt_in_and_bounded():
    T = good()
    T[2, :3, :3] *= 1.0 + 5e-4
    with pytest.raises(PoseError, match="orthonormalize=True"):
        se3.check_poses(T)
    fixed = se3.check_poses(T, orthonormalize=True)
    assert np.abs(fixed[2, :3, :3].T @ fixed[2, :3, :3] - np.eye(3)).max() < 1e-12
    assert T[2, 0, 0] != fixed[2, 0, 0]  # input untouched, copy repaired
    T[1, :3, :3] *= 1.1
    with pytest.raises(PoseError):
        se3.check_poses(T, orthonormalize=True)


def test_quat_from_matrix_matches_scipy_including_half_turns():
    R = np.concatenate([Rotation.random(500, random_state=1).as_matrix(),
                        se3.rot(np.random.default_rng(2).normal(size=(50, 3)), np.full(50, np.pi))])
    q = se3.quat_from_matrix(R)
    ref = Rotation.from_matrix(R).as_quat(canonical=True)
    # at exactly pi, q and -q are both canonical (w = 0): compare up to sign
    err = np.minimum(np.abs(q - ref).max(1), np.abs(q + ref).max(1))
    assert err.max() < 1e-12


def test_counts_must_match():
    st = simulate.stations(np.random.default_rng(0), 6)
    with pytest.raises(PoseError, match="5 sensor poses for 6 robot poses"):
        handeye.calibrate(st.base_T_gripper, st.cam_T_target[:5])


def test_too_few_stations():
    st = simulate.stations(np.random.default_rng(0), 2)
    with pytest.raises(DegenerateMotionError, match="at least 3 stations"):
        handeye.calibrate(st.base_T_gripper, st.cam_T_target)


@pytest.mark.parametrize("pairing, count", [("all", 15), ("consecutive", 5), ("reference", 5), ("auto", 15)])
def test_pairings(pairing, count):
    st = simulate.stations(np.random.default_rng(1), 6)
    A, B, pairs = motions.motions_from_poses(st.base_T_gripper, st.cam_T_target, pairing=pairing)
    assert len(A) == count == len(pairs)
    np.testing.assert_allclose(A @ st.X, st.X @ B, atol=1e-10)
    res = handeye.calibrate(st.base_T_gripper, st.cam_T_target, pairing=pairing)
    assert max(se3.pose_error(res.X, st.X)) < 1e-7


def test_strided_pairing_is_linear_and_order_free():
    pairs = motions.station_pairs(1000, "auto", order=np.arange(1000))
    assert 1000 <= len(pairs) <= 4000
    assert len({tuple(sorted(p)) for p in pairs.tolist()}) == len(pairs)
    st = simulate.add_noise(np.random.default_rng(2), simulate.stations(np.random.default_rng(3), 60),
                            sensor_rot=1e-3, sensor_trans=1e-3)
    perm = np.random.default_rng(4).permutation(60)
    r1 = handeye.calibrate(st.base_T_gripper, st.cam_T_target)
    r2 = handeye.calibrate(st.base_T_gripper[perm], st.cam_T_target[perm])
    np.testing.assert_allclose(r1.X, r2.X, atol=1e-10)


def test_bad_pairing_and_setup_names():
    st = simulate.stations(np.random.default_rng(1), 4)
    with pytest.raises(handeye.HandEyeError, match="pairing must be one of"):
        handeye.calibrate(st.base_T_gripper, st.cam_T_target, pairing="random")
    with pytest.raises(handeye.HandEyeError, match="setup must be"):
        handeye.calibrate(st.base_T_gripper, st.cam_T_target, setup="eye-on-hand")
    with pytest.raises(handeye.HandEyeError, match="out of range"):
        handeye.calibrate(st.base_T_gripper, st.cam_T_target, pairing="reference", reference=7)


def test_near_parallel_axes_warn_and_are_kept_in_result():
    rng = np.random.default_rng(5)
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
    X = simulate.random_transform(np.random.default_rng(11))
    B = se3.make(se3.rot([[1.0, 0, 0], [np.cos(0.5), np.sin(0.5), 0]], [1.0, 1.0]), np.zeros((2, 3)))
    A = X @ B @ se3.inv(X)
    from handeye.diagnostics import check_motions
    d = check_motions(A, B)
    assert abs(d.axis_spread_deg - np.degrees(0.5)) < 1e-9
    assert abs(d.max_axis_angle_deg - np.degrees(0.5)) < 1e-6


def test_scara_motion_reports_unobservable_axis():
    rng = np.random.default_rng(6)
    X = simulate.random_transform(rng)
    G = se3.make(se3.rot(np.tile([0, 0, 1.0], (6, 1)), rng.uniform(-2, 2, 6)), rng.normal(size=(6, 3)))
    C = se3.inv(X) @ se3.inv(G) @ se3.random_poses(rng, 1)[0]
    with pytest.raises(DegenerateMotionError, match="translation of X along") as info:
        handeye.calibrate(G, C)
    np.testing.assert_allclose(np.abs(info.value.unobservable_axis), [0, 0, 1], atol=1e-9)


def test_mispaired_stations_are_flagged():
    st = simulate.stations(np.random.default_rng(7), 10)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = handeye.calibrate(st.base_T_gripper, st.cam_T_target[::-1])
    assert any("different rotation angles" in w for w in res.warnings)


def test_clean_data_have_no_warnings():
    st = simulate.stations(np.random.default_rng(8), 10)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = handeye.calibrate(st.base_T_gripper, st.cam_T_target)
    assert res.warnings == []
    assert res.diagnostics.n_motions == 45 and res.diagnostics.sigma_min_G > 0


def test_millimetres_read_as_metres_are_flagged():
    st = simulate.add_noise(np.random.default_rng(12), simulate.stations(np.random.default_rng(13), 10),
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
    st = simulate.add_noise(np.random.default_rng(14), simulate.stations(np.random.default_rng(15), 12),
                            sensor_rot=1e-3, sensor_trans=1e-3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        bad = handeye.calibrate(st.base_T_gripper, se3.inv(st.cam_T_target), refine=False)
        good = handeye.calibrate(st.base_T_gripper, st.cam_T_target)
    assert any("fit poorly" in w and "handeye doctor" in w for w in bad.warnings)
    assert not any("fit poorly" in w for w in good.warnings)


@pytest.mark.parametrize("method", handeye.solvers.names())
def test_closed_form_is_order_free_for_every_solver(method):
    """Re-listing the stations reverses some all-pairs motions; every closed form is symmetric in
    the direction of a motion, so X does not change (no canonical sort needed)."""
    from conftest import seeded

    rng = seeded(21)
    st = simulate.add_noise(rng, simulate.stations(rng, 12), robot_rot=1e-3, robot_trans=1e-3,
                            sensor_rot=2e-3, sensor_trans=2e-3)
    perm = rng.permutation(12)
    a = handeye.calibrate(st.base_T_gripper, st.cam_T_target, method=method, refine=False)
    b = handeye.calibrate(st.base_T_gripper[perm], st.cam_T_target[perm], method=method, refine=False)
    np.testing.assert_allclose(b.X, a.X, atol=1e-10)


@pytest.mark.parametrize("method", ["zhuang_roth", "andreff", "tsai_lenz"])
def test_closed_form_is_continuous_where_a_value_sort_would_flip(method):
    """Two stations with equal first pose coordinate swap places in any value-based station order
    when that coordinate moves by 1e-13; X must move by about as little (a canonical sort reversed
    one motion there and made X jump by a fraction of the noise level)."""
    from conftest import seeded

    rng = seeded(22)
    st = simulate.stations(rng, 10)
    ns = simulate.add_noise(rng, st, robot_rot=2e-3, robot_trans=2e-3, sensor_rot=4e-3, sensor_trans=4e-3)
    G, C = ns.base_T_gripper.copy(), ns.cam_T_target.copy()
    z = np.array([0.0, 0.0, 1.0])
    # rotate station 7 about base z (and its camera consistently) until G[7, 0, 0] == G[3, 0, 0]
    r, phi = np.hypot(G[7, 0, 0], G[7, 1, 0]), np.arctan2(G[7, 1, 0], G[7, 0, 0])
    if abs(G[3, 0, 0]) >= r:                        # swap the roles if station 7 cannot reach it
        G[[3, 7]], C[[3, 7]] = G[[7, 3]], C[[7, 3]]
        r, phi = np.hypot(G[7, 0, 0], G[7, 1, 0]), np.arctan2(G[7, 1, 0], G[7, 0, 0])
    ang = min((s * np.arccos(G[3, 0, 0] / r) - phi for s in (1, -1)), key=lambda a: abs(np.angle(np.exp(1j * a))))
    Rz = se3.make(se3.rot(z, ang), np.zeros(3))
    G[7] = Rz @ G[7]
    C[7] = C[7] @ se3.inv(st.Z) @ se3.inv(Rz) @ st.Z
    assert abs(G[7, 0, 0] - G[3, 0, 0]) < 1e-12
    out = []
    for eps in (-1e-13, 1e-13):
        Gp = G.copy()
        Gp[7, :3, :3] = se3.rot(z, eps) @ Gp[7, :3, :3]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            out.append(handeye.calibrate(Gp, C, method=method, refine=False).X)
    np.testing.assert_allclose(out[0], out[1], atol=1e-9)
