"""se3's rotation and quaternion code against scipy.spatial.transform.Rotation.

Every hand-written function of se3 (kept only where benchmarks/bench_rotation.py measures it
faster than scipy) is compared with scipy at the identity, near the identity, at random
rotations and near (and at) a half-turn, in both quaternion orders.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from conftest import seeded
from handeye import se3
from handeye.errors import PoseError


def _regimes(rng, n: int = 200) -> dict:
    """Rotation vectors for each regime: identity, near identity, random, near pi, at pi."""
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    return {
        "identity": np.zeros((4, 3)),
        "near_identity": axes * rng.uniform(1e-12, 1e-5, size=(n, 1)),
        "random": Rotation.random(n, random_state=rng).as_rotvec(),
        "near_pi": axes * (np.pi - rng.uniform(1e-9, 1e-3, size=(n, 1))),
        "at_pi": axes * np.pi,
    }


REGIMES = ("identity", "near_identity", "random", "near_pi", "at_pi")


def _same_quat(q, ref):
    """Quaternions equal up to the sign (at pi the canonical sign is a tie broken by rounding)."""
    d = np.minimum(np.abs(q - ref).max(-1), np.abs(q + ref).max(-1))
    return d.max()


@pytest.mark.parametrize("regime", REGIMES)
@pytest.mark.parametrize("scalar_first", [False, True])
def test_quat_from_matrix_matches_scipy(regime, scalar_first):
    rv = _regimes(seeded(11))[regime]
    R = Rotation.from_rotvec(rv).as_matrix()
    q = se3.quat_from_matrix(R, scalar_first=scalar_first)
    ref = Rotation.from_matrix(R).as_quat(canonical=True, scalar_first=scalar_first)
    assert _same_quat(q, ref) < 1e-14
    w = q[..., 0] if scalar_first else q[..., 3]
    assert (w >= 0).all()
    if regime != "at_pi":          # away from the tie the canonical sign agrees exactly
        np.testing.assert_allclose(q, ref, atol=1e-14)
    # batched over leading axes, same values
    qb = se3.quat_from_matrix(R.reshape(2, -1, 3, 3) if len(R) % 2 == 0 else R[None], scalar_first=scalar_first)
    np.testing.assert_array_equal(qb.reshape(-1, 4), q)


@pytest.mark.parametrize("regime", REGIMES)
@pytest.mark.parametrize("scalar_first", [False, True])
def test_matrix_from_quat_round_trips(regime, scalar_first):
    rv = _regimes(seeded(12))[regime]
    R = Rotation.from_rotvec(rv).as_matrix()
    q = se3.quat_from_matrix(R, scalar_first=scalar_first)
    np.testing.assert_allclose(se3.matrix_from_quat(q, scalar_first=scalar_first), R, atol=2e-15)
    np.testing.assert_allclose(se3.matrix_from_quat(-3.0 * q, scalar_first=scalar_first), R, atol=2e-15)


@pytest.mark.parametrize("regime", REGIMES)
def test_log_so3_inverts_exp(regime):
    rv = _regimes(seeded(13))[regime]
    R = Rotation.from_rotvec(rv).as_matrix()
    got = se3.log_so3(R)
    np.testing.assert_allclose(se3.exp_so3(got), R, atol=1e-12)
    assert (np.linalg.norm(got, axis=1) <= np.pi + 1e-12).all()
    np.testing.assert_allclose(np.linalg.norm(got, axis=1), se3.rotation_angle(R), atol=1e-12)
    if regime != "at_pi":          # the axis sign of a half-turn is a tie
        np.testing.assert_allclose(got, rv, atol=1e-12, rtol=1e-9)
    np.testing.assert_array_equal(se3.log_so3(R[None])[0], got)      # batched over leading axes


def test_log_so3_keeps_tiny_angles(rng):
    rv = rng.normal(size=(50, 3)) * 1e-13
    np.testing.assert_allclose(se3.log_so3(se3.exp_so3(rv)), rv, atol=1e-20, rtol=1e-6)


@pytest.mark.parametrize("regime", REGIMES)
def test_exp_so3_is_rodrigues(regime):
    rv = _regimes(seeded(14))[regime]
    th = np.linalg.norm(rv, axis=1)[:, None, None]
    K = se3.skew(rv)
    safe = np.where(th > 0, th, 1.0)
    rodrigues = np.eye(3) + np.where(th > 0, np.sin(safe) / safe, 1.0) * K \
        + np.where(th > 0, (1 - np.cos(safe)) / safe**2, 0.5) * (K @ K)
    np.testing.assert_allclose(se3.exp_so3(rv), rodrigues, atol=1e-14)


def test_cross_and_skew_match_numpy(rng):
    u, v = rng.normal(size=(2, 7, 5, 3))
    np.testing.assert_allclose(se3.cross(u, v), np.cross(u, v), atol=1e-15)
    np.testing.assert_allclose(se3.cross(u[0, 0], v), np.cross(u[0, 0], v), atol=1e-15)   # broadcasting
    np.testing.assert_allclose(np.einsum("...ij,...j->...i", se3.skew(u), v), np.cross(u, v), atol=1e-15)
    S = se3.skew(u)
    np.testing.assert_array_equal(S, -np.swapaxes(S, -1, -2))


@pytest.mark.parametrize("scalar_first", [False, True])
def test_quat_product_matrices_are_the_hamilton_product(scalar_first, rng):
    p, q = Rotation.random(2 * 50, random_state=rng).as_quat().reshape(2, 50, 4)
    pq = (Rotation.from_quat(p) * Rotation.from_quat(q)).as_quat()
    if scalar_first:
        p, q, pq = p[:, [3, 0, 1, 2]], q[:, [3, 0, 1, 2]], pq[:, [3, 0, 1, 2]]
    left = np.einsum("nij,nj->ni", se3.quat_left(p, scalar_first=scalar_first), q)
    right = np.einsum("nij,nj->ni", se3.quat_right(q, scalar_first=scalar_first), p)
    assert _same_quat(left, pq) < 1e-14 and _same_quat(right, pq) < 1e-14
    np.testing.assert_allclose(left, right, atol=1e-15)     # the same product, not a sign apart
    # orthogonal for unit quaternions; L(q)^T = L(q*)
    L = se3.quat_left(p, scalar_first=scalar_first)
    np.testing.assert_allclose(np.swapaxes(L, -1, -2) @ L, np.broadcast_to(np.eye(4), L.shape), atol=1e-14)


@pytest.mark.parametrize("regime", ("random", "near_pi", "at_pi"))
def test_nearest_rotation_projects_onto_so3(regime, rng):
    R = Rotation.from_rotvec(_regimes(rng)[regime]).as_matrix()
    np.testing.assert_allclose(se3.nearest_rotation(R), R, atol=1e-13)
    noisy = R + 1e-3 * rng.normal(size=R.shape)
    P = se3.nearest_rotation(noisy)
    np.testing.assert_allclose(np.swapaxes(P, -1, -2) @ P, np.broadcast_to(np.eye(3), P.shape), atol=1e-13)
    np.testing.assert_allclose(np.linalg.det(P), 1.0, atol=1e-13)
    # a reflection is projected to a rotation, never returned
    assert (np.linalg.det(se3.nearest_rotation(-R)) > 0).all()


# ------------------------------------------------------------------ check_quat / norm_quat

def test_check_quat_accepts_four_digit_quaternions(rng):
    q = Rotation.random(500, random_state=rng).as_quat()
    typed = np.round(q, 4)
    np.testing.assert_array_equal(se3.check_quat(typed), typed)      # checks, does not repair
    n = se3.norm_quat(typed)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-15)
    # normalizing does not move the rotation by more than the rounding did
    err = Rotation.from_quat(n).inv() * Rotation.from_quat(q)
    assert err.magnitude().max() < 4e-4


@pytest.mark.parametrize("bad,message", [
    ([0, 0, 0, 0], r"\[2\]: quaternion \(qx, qy, qz, qw\) is zero"),
    ([0, 0, 0, 1.01], r"\[2\]: quaternion \(qx, qy, qz, qw\) = \[0.0, 0.0, 0.0, 1.01\] has norm 1.01, not 1"),
    ([0, np.nan, 0, 1], r"\[2\]: qy = nan is not a finite number"),
    ([0, 0, 0, 1e300], r"\[2\]: .* has norm"),
])
def test_check_quat_names_the_row(bad, message):
    q = np.array([[0, 0, 0, 1], [0, 0, 1, 0], bad], dtype=float)
    with pytest.raises(PoseError, match=message) as info:
        se3.check_quat(q, "robot.csv")
    assert info.value.index == 2 and info.value.name == "robot.csv"


def test_check_quat_scalar_first_names_its_columns():
    with pytest.raises(PoseError, match=r"\(qw, qx, qy, qz\) = \[2.0, 0.0, 0.0, 0.0\]"):
        se3.check_quat([[2.0, 0, 0, 0]], scalar_first=True)
    with pytest.raises(PoseError, match=r"\[7\]: qw = inf"):
        se3.check_quat([[np.inf, 0, 0, 0]], scalar_first=True, first_index=7)


def test_one_tolerance_at_its_edge():
    edge = se3.QUAT_NORM_TOL
    se3.check_quat([[0, 0, 0, 1 + 0.9 * edge], [0, 0, 0, 1 - 0.9 * edge]])
    for w in (1 + 1.1 * edge, 1 - 1.1 * edge):
        with pytest.raises(PoseError, match="not 1"):
            se3.check_quat([[0, 0, 0, w]])


def test_poses_from_quat_rows_uses_the_pair(rng):
    q = Rotation.random(20, random_state=rng).as_quat()
    t = rng.normal(size=(20, 3))
    rows = np.concatenate([t, np.round(q, 4)], 1)
    T = se3.poses_from_quat_rows(rows)
    np.testing.assert_allclose(T[:, :3, :3], se3.matrix_from_quat(se3.norm_quat(np.round(q, 4))), atol=1e-15)
    wxyz = np.concatenate([t, np.round(q, 4)[:, [3, 0, 1, 2]]], 1)
    np.testing.assert_allclose(se3.poses_from_quat_rows(wxyz, scalar_first=True), T, atol=1e-15)


# ------------------------------------------------------------------ SO(3) Jacobians

def _jacobian_regimes(rng):
    r = _regimes(rng, 20)
    return {"identity": r["identity"][:1], "near_identity": r["near_identity"], "random": r["random"],
            "near_pi": r["near_pi"] * (1 - 1e-2)}     # the log (and J_l^-1) is singular at pi itself


@pytest.mark.parametrize("regime", ("identity", "near_identity", "random", "near_pi"))
def test_right_jacobian_against_finite_differences(regime):
    phis = _jacobian_regimes(seeded(15))[regime]
    h = 1e-6
    for phi in phis:
        Jr = se3.right_jacobian_so3(phi)
        R = se3.exp_so3(phi)
        num = np.stack([se3.log_so3(R.T @ se3.exp_so3(phi + h * e)) - se3.log_so3(R.T @ se3.exp_so3(phi - h * e))
                        for e in np.eye(3)], -1) / (2 * h)
        np.testing.assert_allclose(Jr, num, atol=1e-7)
    np.testing.assert_allclose(se3.right_jacobian_so3(-phis), np.swapaxes(se3.right_jacobian_so3(phis), -1, -2),
                               atol=1e-14)        # J_l(phi) = J_r(-phi) = J_r(phi)^T


def test_inverse_left_jacobian():
    rng = seeded(1)
    for phi in [rng.normal(size=3), 1e-6 * rng.normal(size=3), np.array([0.0, 0.0, 3.0])]:
        u = 1e-7 * rng.normal(size=3)
        got = se3.log_so3(se3.exp_so3(u) @ se3.exp_so3(phi)) - phi
        np.testing.assert_allclose(got, se3.left_jacobian_inv_so3(phi) @ u, atol=1e-12)


def test_matrix_from_one_quaternion_is_scipys():
    """se3.matrix_from_quat's one-quaternion formula equals scipy's conversion (unnormalized input,
    both orders, 180 degrees)."""
    from conftest import seeded
    from scipy.spatial.transform import Rotation

    rng = seeded(4)
    qs = list(rng.normal(size=(50, 4))) + [np.array([1.0, 0, 0, 0]), np.array([0, 0, 0, 2.0]), np.array([0, 1e-9, 0, 1.0])]
    for q in qs:
        for first in (False, True):
            ref = Rotation.from_quat(q, scalar_first=first).as_matrix()
            np.testing.assert_allclose(se3.matrix_from_quat(q, scalar_first=first), ref, rtol=0, atol=2e-15)


def test_quat_from_matrix_is_the_shepperd_formula_bit_for_bit():
    """se3.quat_from_matrix's stacked operations compute every entry of K = 4 q q^T in the order of
    the written formulas, so it equals the entry-by-entry evaluation exactly (the numba kernels of
    the refinement repeat that evaluation and must agree with the numpy path to the last bit)."""
    from conftest import seeded

    R = Rotation.random(2000, random_state=seeded(9)).as_matrix()
    R[:3] = [np.diag([1.0, -1, -1]), np.diag([-1.0, -1, 1]), np.eye(3)]
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R.reshape(-1, 9).T
    K = np.stack([1 + r00 - r11 - r22, 1 - r00 + r11 - r22, 1 - r00 - r11 + r22, 1 + r00 + r11 + r22,
                  r01 + r10, r02 + r20, r12 + r21, r21 - r12, r02 - r20, r10 - r01])
    rows = np.array([[0, 4, 5, 7], [4, 1, 6, 8], [5, 6, 2, 9], [7, 8, 9, 3]])
    q = np.take_along_axis(K, rows[np.argmax(K[:4], axis=0)].T, axis=0)
    q *= np.where(q[3] < 0, -1.0, 1.0) / np.sqrt(np.einsum("ij,ij->j", q, q))
    np.testing.assert_array_equal(se3.quat_from_matrix(R), q.T)
    np.testing.assert_array_equal(se3.quat_from_matrix(R, scalar_first=True), q[[3, 0, 1, 2]].T)
