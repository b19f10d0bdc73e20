"""handeye.allpairs: the all-pairs sums from station sums equal the explicit sums over the
N (N - 1) / 2 motions (docs/allpairs.md), whatever the signs of the station quaternions."""

from __future__ import annotations

import numpy as np
import pytest

import handeye
from conftest import seeded
from handeye import allpairs, motions, se3, simulate
from handeye.solvers import translation, zhuang_roth
from handeye.solvers._rotation import consistent_quaternions, sign_free_rotation

SETUPS = ["eye_in_hand", "eye_to_hand"]


def _stations(rng, n, setup, kind):
    """Look-at stations with noise, or random rotations (many motions beyond 150 degrees, where
    the station signs need the two-step or the sign-free rule)."""
    if kind == "look-at":
        st = simulate.add_noise(rng, simulate.stations(rng, n, setup=setup), sensor_rot=np.radians(0.3),
                                sensor_trans=2e-3, robot_rot=np.radians(0.05))
        return st.base_T_gripper, st.cam_T_target
    G = se3.random_poses(rng, n)
    X, Z = se3.random_poses(rng, 2)
    C = se3.inv(X) @ motions.robot_poses(G, setup, inverse=True) @ Z
    noise = se3.make(se3.exp_so3(rng.normal(scale=3e-3, size=(n, 3))), rng.normal(scale=1e-3, size=(n, 3)))
    return G, noise @ C


def _explicit_normal(m):
    """The solver's own eq. (13) normal matrix, summed over the explicit motions."""
    qa, qb = consistent_quaternions(m.A[..., :3, :3], m.B[..., :3, :3], quats=m.quats)
    a, b = qa[..., :3], qb[..., :3]
    rows = np.concatenate([(a - b)[..., None], se3.skew(a + b)], axis=-1)
    return np.einsum("...mri,...mrj->...ij", rows, rows)


def _rel(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


@pytest.mark.parametrize("setup", SETUPS)
@pytest.mark.parametrize("kind", ["look-at", "random"])
@pytest.mark.parametrize("n", [3, 7, 25])
def test_normal_matrix_equals_the_explicit_sum(setup, kind, n):
    rng = seeded(100 + n)
    for _ in range(5):
        m = motions.build(*_stations(rng, n, setup, kind), setup=setup, pairing="all")
        assert m.all_pairs
        assert _rel(zhuang_roth.normal_matrix_all_pairs(m), _explicit_normal(m)) < 1e-12


@pytest.mark.parametrize("setup", SETUPS)
def test_the_normal_matrix_does_not_depend_on_the_signs_of_the_station_quaternions(setup):
    rng = seeded(3)
    G, C = _stations(rng, 15, setup, "random")
    m = motions.build(G, C, setup=setup, pairing="all")
    ref = zhuang_roth.normal_matrix_all_pairs(m)
    for _ in range(5):
        flipped = motions.build(G, C, setup=setup, pairing="all")
        sp, sc = (np.where(rng.random((15, 1)) < 0.5, -1.0, 1.0) for _ in range(2))
        flipped._cache["q_robot"] = m.q_robot * sp
        flipped._cache["q_sensor"] = m.q_sensor * sc
        assert _rel(zhuang_roth.normal_matrix_all_pairs(flipped), ref) < 1e-12


@pytest.mark.parametrize("setup", SETUPS)
@pytest.mark.parametrize("kind", ["look-at", "random"])
def test_every_sign_rule_gives_the_same_signs(setup, kind, monkeypatch):
    """The reference-station rule, the two-step rule and the sign-free first estimate agree."""
    rng = seeded(11)
    m = motions.build(*_stations(rng, 20, setup, kind), setup=setup, pairing="all")
    args = (m.q_robot, m.q_sensor, m.robot[..., :3, :3], m.sensor[..., :3, :3])
    default = allpairs.consistent_sensor_quaternions(*args)
    monkeypatch.setattr(allpairs, "TWO_STEP_MAX", 0)
    no_two_step = allpairs.consistent_sensor_quaternions(*args)
    monkeypatch.setattr(allpairs, "SIGN_SAFE_ANGLE", 0.0)
    sign_free = allpairs.consistent_sensor_quaternions(*args)
    for other in (no_two_step, sign_free):
        d = np.sum(default * other, -1)
        assert (d > 0).all() or (d < 0).all()


@pytest.mark.parametrize("setup", SETUPS)
@pytest.mark.parametrize("kind", ["look-at", "random"])
def test_pair_moment_is_the_ordered_pair_sum(setup, kind):
    rng = seeded(5)
    m = motions.build(*_stations(rng, 9, setup, kind), setup=setup, pairing="all")
    qs = allpairs.consistent_sensor_quaternions(m.q_robot, m.q_sensor, m.robot[..., :3, :3], m.sensor[..., :3, :3])
    n = 9
    i, j = np.nonzero(~np.eye(n, dtype=bool))
    a = allpairs._hamilton(allpairs._conj(m.q_robot[i]), m.q_robot[j])[:, :3]
    b = allpairs._hamilton(qs[i], allpairs._conj(qs[j]))[:, :3]
    v = np.concatenate([a, b], -1)
    assert _rel(allpairs.pair_moment(allpairs.station_moment(m.q_robot, qs)), v.T @ v) < 1e-12
    # and a_ij, b_ij are the quaternions of the motions, up to one common sign per motion
    qa, qb = se3.quat_from_matrix(m.A[:, :3, :3]), se3.quat_from_matrix(m.B[:, :3, :3])
    k = np.flatnonzero(i < j)
    fa = allpairs._hamilton(allpairs._conj(m.q_robot[i[k]]), m.q_robot[j[k]])
    assert np.allclose(np.abs(np.sum(fa * qa, -1)), 1.0, atol=1e-12)
    fb = allpairs._hamilton(qs[i[k]], allpairs._conj(qs[j[k]]))
    assert np.allclose(np.abs(np.sum(fb * qb, -1)), 1.0, atol=1e-12)


@pytest.mark.parametrize("setup", SETUPS)
@pytest.mark.parametrize("kind", ["look-at", "random"])
def test_translation_normal_equations_equal_the_explicit_sums(setup, kind):
    rng = seeded(21)
    for n in (3, 12):
        m = motions.build(*_stations(rng, n, setup, kind), setup=setup, pairing="all")
        R_X = se3.random_poses(rng, 1)[0, :3, :3]
        H, g = allpairs.translation_normal_equations(m.robot, m.sensor, R_X)
        A, B = m.A, m.B
        # the explicit rows of both directions of every motion (solvers.translation)
        rows = np.concatenate([A[:, :3, :3] - np.eye(3), np.swapaxes(A[:, :3, :3], -1, -2) - np.eye(3)])
        Ai, Bi = se3.inv(A), se3.inv(B)
        rhs = np.concatenate([B[:, :3, 3] @ R_X.T - A[:, :3, 3], Bi[:, :3, 3] @ R_X.T - Ai[:, :3, 3]])
        H_ex = np.einsum("mki,mkj->ij", rows, rows)
        g_ex = np.einsum("mki,mk->i", rows, rhs)
        assert _rel(H, H_ex) < 1e-12
        assert _rel(g, g_ex) < 1e-12
        assert np.allclose(np.linalg.solve(H, g), translation.solve_translation(A, B, R_X), rtol=0, atol=1e-12)


@pytest.mark.parametrize("setup", SETUPS)
def test_motion_translation_sums_and_rotation_scatter(setup):
    rng = seeded(8)
    m = motions.build(*_stations(rng, 11, setup, "look-at"), setup=setup, pairing="all")
    sa, sb = allpairs.motion_translation_sums(m.robot, m.sensor)
    assert np.isclose(sa, np.sum(m.A[:, :3, 3] ** 2), rtol=1e-12)
    assert np.isclose(sb, np.sum(m.B[:, :3, 3] ** 2), rtol=1e-12)
    D = m.A[:, :3, :3] - np.eye(3)
    assert _rel(allpairs.rotation_scatter(m.robot), np.einsum("mki,mkj->ij", D, D)) < 1e-12
    assert _rel(allpairs.sign_free_rotation(m.robot[:, :3, :3], m.sensor[:, :3, :3]),
                sign_free_rotation(m.A[:, :3, :3], m.B[:, :3, :3])) < 1e-10


@pytest.mark.parametrize("setup", SETUPS)
@pytest.mark.parametrize("kind", ["look-at", "random"])
def test_solve_axxb_on_all_pairs_equals_the_solver_on_the_explicit_motions(setup, kind):
    rng = seeded(31)
    for n in (5, 20):
        m = motions.build(*_stations(rng, n, setup, kind), setup=setup, pairing="all")
        X = handeye.solve_axxb(m, check=False)
        assert not m._formed, "the station form must not form the motions"
        X_ex = handeye.solve_axxb(m.A, m.B, check=False)
        assert np.max(np.abs(X - X_ex)) < 1e-12


def test_batched_trials_equal_one_at_a_time():
    rng = seeded(41)
    Gs, Cs = zip(*(_stations(rng, 10, "eye_in_hand", k) for k in ("look-at", "random", "look-at")))
    G, C = np.stack(Gs), np.stack(Cs)
    Xb = handeye.solve_axxb(motions.build(G, C, setup="eye_in_hand", pairing="all"), check=False)
    for t in range(3):
        Xt = handeye.solve_axxb(motions.build(G[t], C[t], setup="eye_in_hand", pairing="all"), check=False)
        assert np.max(np.abs(Xb[t] - Xt)) < 1e-12


def test_calibrate_default_pairing_matches_the_explicit_motions():
    """calibrate's closed form (all pairs, station form) equals the solver on the explicit motions."""
    rng = seeded(51)
    G, C = _stations(rng, 30, "eye_in_hand", "look-at")
    res = handeye.calibrate(G, C, refine=False)
    A, B, _ = motions.motions_from_poses(G, C, pairing="all")
    assert res.n_motions == len(A)
    assert np.max(np.abs(res.X - handeye.solve_axxb(A, B))) < 1e-12


def test_calibrate_all_pairs_of_many_stations_never_forms_them(monkeypatch):
    """pairing="all" above AUTO_ALL_MAX stations: the estimate is over every pair (station form),
    the per-motion diagnostics read the strided subset; no all-pairs stack is formed."""
    rng = seeded(61)
    n = motions.AUTO_ALL_MAX + 50
    G, C = _stations(rng, n, "eye_in_hand", "look-at")
    formed = []
    orig = motions._motion_stacks

    def spy(m):
        formed.append(m.all_pairs)
        return orig(m)

    monkeypatch.setattr(motions, "_motion_stacks", spy)
    res = handeye.calibrate(G, C, pairing="all", refine=False)
    assert not any(formed)
    assert res.n_motions == res.diagnostics.n_motions == n * (n - 1) // 2
    monkeypatch.setattr(motions, "_motion_stacks", orig)
    A, B, _ = motions.motions_from_poses(G, C, pairing="all")
    assert np.max(np.abs(res.X - handeye.solve_axxb(A, B))) < 1e-12



@pytest.mark.parametrize("setup", SETUPS)
def test_consistent_signs_of_one_problem_equal_those_of_a_batch(setup):
    """consistent_sensor_quaternions indexes one problem directly and a batch by take_along_axis:
    the same signs, for look-at and random stations (the two-step and sign-free rules included)."""
    rng = seeded(23)
    for kind in ("look-at", "random"):
        for _ in range(5):
            G, C = _stations(rng, 12, setup, kind)
            P = motions.robot_poses(G, setup)
            qp, qc = se3.quat_from_matrix(P[:, :3, :3]), se3.quat_from_matrix(C[:, :3, :3])
            one = allpairs.consistent_sensor_quaternions(qp, qc, P[:, :3, :3], C[:, :3, :3])
            batch = allpairs.consistent_sensor_quaternions(np.stack([qp, qp]), np.stack([qc, qc]),
                                                           np.stack([P[:, :3, :3]] * 2), np.stack([C[:, :3, :3]] * 2))
            np.testing.assert_array_equal(batch[0], one)
            np.testing.assert_array_equal(batch[1], one)
