"""The one motion builder (:func:`handeye.motions.build`), the one robot-side helper
(:func:`handeye.motions.robot_poses`) and the motion representation (:class:`Motions`) whose
quaternions, angles and axes are computed once and shared."""

from __future__ import annotations

import collections

import numpy as np
import pytest
from conftest import seeded
from scipy.spatial.transform import Rotation

import handeye
from handeye import motions, se3, simulate
from handeye.motions import Motions
from handeye.noise import perturb

SETUPS = ["eye_in_hand", "eye_to_hand"]


def _noisy(rng, n, setup="eye_in_hand"):
    return simulate.add_noise(rng, simulate.stations(rng, n, setup=setup),
                              robot_rot=1e-3, robot_trans=1e-3, sensor_rot=1e-3, sensor_trans=1e-3)


@pytest.mark.parametrize("setup", SETUPS)
def test_robot_poses_close_the_chain_and_are_an_involution(setup, rng):
    st = simulate.stations(rng, 7, setup=setup)
    P = motions.robot_poses(st.base_T_gripper, setup)
    # P_i X C_i = Z at every station: the definition of the robot side
    np.testing.assert_allclose(P @ st.X @ st.cam_T_target, np.broadcast_to(st.Z, P.shape), atol=1e-12)
    np.testing.assert_allclose(motions.robot_poses(P, setup), st.base_T_gripper, atol=1e-14)
    np.testing.assert_allclose(motions.robot_poses(st.base_T_gripper, setup, inverse=True), se3.inv(P), atol=1e-14)
    expect_same = setup == "eye_in_hand"
    assert (P is st.base_T_gripper or np.array_equal(P, st.base_T_gripper)) == expect_same
    # the hyphenated spelling is the same setup; an unknown one is refused
    np.testing.assert_array_equal(motions.robot_poses(st.base_T_gripper, setup.replace("_", "-")), P)
    with pytest.raises(handeye.HandEyeError, match="setup must be"):
        motions.robot_poses(st.base_T_gripper, "eye_on_hand")


@pytest.mark.parametrize("setup", SETUPS)
@pytest.mark.parametrize("pairing", ["all", "consecutive", "reference", "strided"])
def test_build_is_the_documented_formula(setup, pairing, rng):
    st = _noisy(rng, 9, setup)
    G, C = st.base_T_gripper, st.cam_T_target
    m = motions.build(G, C, setup=setup, pairing=pairing, reference=2)
    i, j = m.pairs[:, 0], m.pairs[:, 1]
    Gs = G if setup == "eye_in_hand" else se3.inv(G)
    np.testing.assert_allclose(m.A, se3.inv(Gs[i]) @ Gs[j], atol=1e-13)
    np.testing.assert_allclose(m.B, C[i] @ se3.inv(C[j]), atol=1e-13)
    np.testing.assert_array_equal(m.pairs, motions.station_pairs(9, pairing, reference=2))
    assert m.setup == setup and len(m) == m.n_motions == len(m.pairs)
    # the tuple forms are views of the same builder
    A, B, pairs = motions.motions_from_poses(G, C, setup=setup, pairing=pairing, reference=2)
    np.testing.assert_array_equal(A, m.A)
    np.testing.assert_array_equal(B, m.B)
    np.testing.assert_array_equal(pairs, m.pairs)


@pytest.mark.parametrize("setup", SETUPS)
def test_build_batches_trials_and_pair_sets(setup, rng):
    """Stations (T, N) with shared pairs give (T, M) motions; stations (T, N) with pair sets
    (S, M, 2) give (T, S, M) motions: each the builder on one trial and one pair set."""
    st = simulate.stations(rng, 6, setup=setup)
    T = 4
    G = perturb(rng, np.broadcast_to(st.base_T_gripper, (T, 6, 4, 4)), 1e-2, 1e-2)
    C = perturb(rng, np.broadcast_to(st.cam_T_target, (T, 6, 4, 4)), 1e-2, 1e-2, side="left")
    pairs = motions.station_pairs(6, "all")
    m = motions.build(G, C, setup=setup, pairs=pairs)
    assert m.A.shape == (T, 15, 4, 4) and m.qa.shape == (T, 15, 4)
    for t in range(T):
        one = motions.build(G[t], C[t], setup=setup, pairing="all")
        np.testing.assert_array_equal(m.A[t], one.A)
        np.testing.assert_array_equal(m.B[t], one.B)
        np.testing.assert_array_equal(m.qa[t], one.qa)
    # leave-one-out pair sets: station ids of the kept stations
    keep = np.array([np.delete(np.arange(6), s) for s in range(6)])              # (6, 5)
    sub = motions.station_pairs(5, "all")
    P = keep[:, sub]                                                              # (6, 10, 2)
    mb = motions.build(G, C, setup=setup, pairs=P)
    assert mb.A.shape == (T, 6, 10, 4, 4)
    for t in range(T):
        for s in range(6):
            one = motions.build(G[t, keep[s]], C[t, keep[s]], setup=setup, pairing="all")
            np.testing.assert_allclose(mb.A[t, s], one.A, atol=1e-15)
            np.testing.assert_allclose(mb.B[t, s], one.B, atol=1e-15)


def test_rotation_quantities_match_the_references(rng):
    st = _noisy(rng, 12)
    # some motions at and near 180 degrees, and one that does not rotate
    G = st.base_T_gripper.copy()
    G[1] = G[0] @ se3.make(se3.rot(rng.normal(size=3), np.pi), [0.1, 0.0, 0.0])
    G[2] = G[0] @ se3.make(se3.rot(rng.normal(size=3), np.pi - 1e-9), [0.0, 0.1, 0.0])
    G[3] = G[0] @ se3.make(np.eye(3), [0.0, 0.0, 0.1])
    m = motions.build(G, st.cam_T_target, setup="eye_in_hand", pairing="all")
    for q, T, ang, ax in ((m.qa, m.A, m.angle_a, m.axis_a), (m.qb, m.B, m.angle_b, m.axis_b)):
        ref = Rotation.from_matrix(T[:, :3, :3]).as_quat(canonical=True)
        assert np.minimum(np.abs(q - ref).max(1), np.abs(q + ref).max(1)).max() < 1e-12
        assert (q[:, 3] >= 0).all()
        rv = Rotation.from_matrix(T[:, :3, :3]).magnitude()
        np.testing.assert_allclose(ang, rv, atol=1e-7)
        np.testing.assert_allclose(ang, se3.rotation_angle(T[:, :3, :3]), atol=1e-15)
        n = np.linalg.norm(ax, axis=-1)
        moving = ang > 1e-12
        np.testing.assert_allclose(n[moving], 1.0, atol=1e-14)
        assert (n[~moving] == 0).all()
        # axis times angle is the rotation vector, up to the sign at exactly pi
        rvec = Rotation.from_matrix(T[:, :3, :3]).as_rotvec()
        d = np.minimum(np.abs(ax * ang[:, None] - rvec).max(1), np.abs(ax * ang[:, None] + rvec).max(1))
        assert d.max() < 1e-7
    assert not (m.angle_a > 1e-12).all()                       # the translation-only motion
    np.testing.assert_allclose(m.q_robot, se3.quat_from_matrix(G[:, :3, :3]), atol=0)
    np.testing.assert_allclose(m.q_sensor, se3.quat_from_matrix(st.cam_T_target[:, :3, :3]), atol=0)


def test_quantities_are_computed_once_and_read_only(rng, monkeypatch):
    st = _noisy(rng, 8)
    m = motions.build(st.base_T_gripper, st.cam_T_target, setup="eye_in_hand")
    calls = []
    orig = se3.quat_from_matrix
    monkeypatch.setattr(se3, "quat_from_matrix", lambda R: calls.append(np.shape(R)) or orig(R))
    for _ in range(3):
        m.qa, m.qb, m.angle_a, m.angle_b, m.axis_a, m.axis_b, m.quats
    # each station rotation converted once; the 28 motions' quaternions are products of those
    # (issue 14: one conversion per station, not per motion)
    assert calls == [(8, 3, 3), (8, 3, 3)]
    assert m.qa is m.qa and m.quats[0] is m.qa
    for name in ("qa", "qb", "angle_a", "angle_b", "axis_a", "axis_b"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(m, name)[..., 0] = 0.0
    with pytest.raises(AttributeError):
        m.A = m.B                                              # frozen


def test_scaled_and_take_keep_the_computed_rotations(rng):
    st = _noisy(rng, 7)
    m = motions.build(st.base_T_gripper, st.cam_T_target, setup="eye_in_hand")
    qa, ang = m.qa, m.angle_b
    s = m.scaled(0.25)
    assert s.qa is qa and s.angle_b is ang                   # not recomputed
    assert s.axis_a is m.axis_a                              # computed on either: shared
    np.testing.assert_array_equal(s.A[..., :3, :3], m.A[..., :3, :3])
    np.testing.assert_allclose(s.A[..., :3, 3], 0.25 * m.A[..., :3, 3], rtol=1e-15)
    np.testing.assert_allclose(s.B[..., :3, 3], 0.25 * m.B[..., :3, 3], rtol=1e-15)
    np.testing.assert_allclose(s.robot[..., :3, 3], 0.25 * m.robot[..., :3, 3], rtol=1e-15)
    assert np.shares_memory(s.A, m.A) is False               # the original is left alone
    keep = np.flatnonzero((m.pairs != 3).all(axis=1))
    t = m.take(keep)
    np.testing.assert_array_equal(t.A, m.A[keep])
    np.testing.assert_array_equal(t.qa, m.qa[keep])
    np.testing.assert_array_equal(t.angle_b, m.angle_b[keep])
    np.testing.assert_array_equal(t.pairs, m.pairs[keep])
    fresh = Motions(t.A, t.B)            # from the matrices, not the station quaternions: equal to rounding
    np.testing.assert_allclose(fresh.qa, t.qa, rtol=0, atol=1e-15)
    np.testing.assert_allclose(fresh.axis_b, t.axis_b, rtol=0, atol=1e-14)
    # a batch of problems scaled per problem
    G = np.stack([st.base_T_gripper, st.base_T_gripper])
    C = np.stack([st.cam_T_target, st.cam_T_target])
    mb = motions.build(G, C, setup="eye_in_hand", pairing="all").scaled(np.array([1.0, 2.0]))
    np.testing.assert_allclose(mb.A[1, :, :3, 3], 2.0 * mb.A[0, :, :3, 3], rtol=1e-15)


@pytest.mark.parametrize("method", handeye.solvers.names())
def test_every_solver_takes_the_quaternions_instead_of_converting(method, monkeypatch):
    """``solver(A, B, quats=m.quats)`` is the same X as ``solver(A, B)``, converts no motion
    rotation, and leaves the shared quaternions as they were (including motions near 180 deg,
    where the solvers re-sign them)."""
    rng = seeded(31)
    st = _noisy(rng, 10)
    G, C = st.base_T_gripper.copy(), st.cam_T_target.copy()
    if method != "shiu_ahmad":           # documented restriction: no motion near 180 degrees
        G[1] = G[0] @ se3.make(se3.rot(rng.normal(size=3), np.pi - 1e-3), [0.1, 0.0, 0.0])
        C[1] = se3.inv(st.X) @ se3.inv(G[1]) @ st.Z               # exact for station 1
    m = motions.build(G, C, setup="eye_in_hand", pairing="all")
    L = float(np.sqrt(np.mean(np.sum(m.A[:, :3, 3] ** 2, -1))))
    ms = m.scaled(1.0 / L)
    solve = handeye.solvers.get(method)
    X_plain = solve(ms.A, ms.B)
    qa, qb = (np.array(q) for q in ms.quats)
    orig = se3.quat_from_matrix
    converted = []
    monkeypatch.setattr(se3, "quat_from_matrix", lambda R: converted.append(np.shape(R)) or orig(R))
    X_quats = solve(ms.A, ms.B, quats=ms.quats)
    assert [s for s in converted if s[-3:-2] == (len(m),)] == []
    np.testing.assert_allclose(X_quats, X_plain, atol=1e-14)
    np.testing.assert_array_equal(ms.qa, qa)
    np.testing.assert_array_equal(ms.qb, qb)


def test_as_motions():
    A = np.broadcast_to(np.eye(4), (3, 4, 4))
    m = motions.as_motions(A, A)
    assert isinstance(m, Motions) and m.pairs is None and m.robot is None and m.q_robot is None
    assert motions.as_motions(m) is m
    with pytest.raises(handeye.HandEyeError):
        motions.as_motions(m, A)
    with pytest.raises(handeye.HandEyeError):
        motions.as_motions(A)


def _record_conversions(monkeypatch) -> collections.Counter:
    """Count, per rotation matrix (by its bytes), how often it is converted to a quaternion or a
    scipy Rotation (every rotation conversion of handeye goes through one of these two)."""
    seen: collections.Counter = collections.Counter()

    def record(R):
        for r in np.asarray(R, dtype=float).reshape(-1, 3, 3):
            seen[r.tobytes()] += 1

    orig_q = se3.quat_from_matrix
    monkeypatch.setattr(se3, "quat_from_matrix", lambda R, *a, **k: (record(R), orig_q(R, *a, **k))[1])
    class Counting:
        """scipy's Rotation as se3 sees it, counting from_matrix (scipy before 1.15 has an
        immutable Rotation type: its attribute cannot be patched, the name se3 uses can; no other
        module calls scipy's rotations, tests/test_architecture.py)."""

        def __getattr__(self, name):
            return getattr(Rotation, name)

        @staticmethod
        def from_matrix(R, *a, **k):
            record(R)
            return Rotation.from_matrix(R, *a, **k)

    for module in (se3, se3.rotations):
        monkeypatch.setattr(module, "Rotation", Counting())
    return seen


@pytest.mark.parametrize("setup", SETUPS)
@pytest.mark.parametrize("refine", [False, True])
def test_one_calibrate_converts_each_rotation_once(setup, refine, rng, monkeypatch):
    """One ``calibrate`` converts each station rotation (as given: base_T_gripper and cam_T_target)
    to a quaternion exactly once and no motion rotation at all: the motions' quaternions are
    products of the station ones, shared by the Lemma 2 checks, the solver, sigma_min(G) and the
    half-turn check (before the one motion representation each motion was converted three times;
    before issue 14's lean path, once)."""
    st = _noisy(rng, 12, setup)
    G, C = st.base_T_gripper, st.cam_T_target
    m = motions.build(G, C, setup=setup)
    seen = _record_conversions(monkeypatch)
    res = handeye.calibrate(G, C, setup=setup, refine=refine)
    assert se3.pose_error(res.X, st.X)[0] < 1.0                     # it did calibrate (deg)
    per_motion = [seen[r.tobytes()] for r in np.concatenate([m.A[:, :3, :3], m.B[:, :3, :3]])]
    assert per_motion == [0] * (2 * len(m)), collections.Counter(per_motion)
    per_station = [seen[r.tobytes()] for r in np.concatenate([G[:, :3, :3], C[:, :3, :3]])]
    assert per_station == [1] * (2 * len(G)), collections.Counter(per_station)
