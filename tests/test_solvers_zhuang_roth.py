"""Zhuang & Roth 1991 specifics: Table I, its half-turn trap, the paper form, the one-motion family."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import seeded
import handeye
from handeye import se3, simulate
from handeye.noise import perturb
from handeye.errors import AmbiguousSolutionError, DegenerateMotionError, SolverError
from handeye.solvers.shiu_ahmad import one_motion_family
from handeye.solvers.zhuang_roth import rotation, rotation_from_axes

# Table I of Zhuang & Roth 1991: every motion is a rotation by pi.
K_A = np.array([[0.851, 0.441, 0.286], [0.430, 0.901, 0.062]])
K_B = np.array([[0.802, 0.383, 0.459], [0.752, 0.643, -0.149]])
X_AXIS, X_ANGLE = np.array([0.718, 0.573, 0.396]), 0.90745


def axis_angle(R):
    rv = se3.log_so3(R)
    w = np.linalg.norm(rv)
    return rv / w, w


def test_table_I_from_signed_axes():
    k, w = axis_angle(rotation_from_axes(K_A, K_B))
    np.testing.assert_allclose(k, X_AXIS, atol=1e-3)
    assert abs(w - X_ANGLE) < 1e-3


def test_table_I_from_matrices_is_ambiguous_and_says_so():
    A = se3.make(se3.rot(K_A, np.full(2, np.pi)), np.zeros(3))
    B = se3.make(se3.rot(K_B, np.full(2, np.pi)), np.zeros(3))
    with pytest.raises(AmbiguousSolutionError, match="not 180 degrees") as info:
        handeye.solve_axxb(A, B)
    cands = info.value.candidates
    angles = sorted(axis_angle(c[:3, :3])[1] for c in cands)
    assert abs(angles[0] - X_ANGLE) < 1e-3
    assert abs(angles[1] - 2.9965) < 2e-3
    # both candidates satisfy the (consistent part of the) rotation equations to table precision
    for c in cands:
        E = A[:, :3, :3] @ c[:3, :3] - c[:3, :3] @ B[:, :3, :3]
        assert np.abs(E).max() < 5e-3
    # the second one is X Rot(k_B1 x k_B2, pi), up to the table's own inconsistency: each candidate
    # is the least-squares solution for the axis signs it implies, and the printed axes disagree
    # by 0.027 deg in the angle between the two motions (a rigid X preserves it), which the two
    # sign patterns spread differently (0.084 deg measured); exact data give 1e-12 (next test)
    n = np.cross(K_B[0], K_B[1])
    X1 = min(cands, key=lambda c: axis_angle(c[:3, :3])[1])
    X2 = max(cands, key=lambda c: axis_angle(c[:3, :3])[1])
    a, b = (K / np.linalg.norm(K, axis=1, keepdims=True) for K in (K_A, K_B))
    inconsistency = abs(np.degrees(np.arccos(a[0] @ a[1]) - np.arccos(b[0] @ b[1])))
    assert se3.rotation_error_deg(X2[:3, :3], X1[:3, :3] @ se3.rot(n, np.pi)) < 6 * inconsistency


@pytest.mark.parametrize("method", sorted(set(handeye.solvers.names()) - {"shiu_ahmad", "andreff"}))
def test_two_exact_half_turns_give_X_and_its_flip_whatever_the_kernel(method):
    """Table I's law on exact data: the two candidates are X and X Rot(k_B1 x k_B2, pi) to rounding,
    whatever the solver and BLAS kernel (the sign pattern a solver reaches first does not matter)."""
    rng = seeded(11)
    for _ in range(5):
        X = se3.make(simulate.random_transform(rng)[:3, :3], np.zeros(3))
        kb = rng.normal(size=(2, 3))
        B = se3.make(se3.rot(kb, np.full(2, np.pi)), np.zeros(3))
        A = X @ B @ se3.inv(X)
        # the tan form may reach the candidate that is near 180 degrees itself, its documented
        # restriction: it must raise then too (never answer)
        with pytest.raises((AmbiguousSolutionError, SolverError) if method == "zhuang_roth_tan" else AmbiguousSolutionError) as info:
            handeye.solve_axxb(A, B, method=method)
        if not isinstance(info.value, AmbiguousSolutionError):
            assert "180" in str(info.value)
            continue
        flip = X[:3, :3] @ se3.rot(np.cross(kb[0], kb[1]), np.pi)
        errs = sorted(min(se3.rotation_error_deg(c[:3, :3], X[:3, :3]), se3.rotation_error_deg(c[:3, :3], flip))
                      for c in info.value.candidates)
        assert errs[-1] < 1e-9
        assert se3.rotation_error_deg(info.value.candidates[0][:3, :3], info.value.candidates[1][:3, :3]) > 179.0


def test_one_non_half_turn_motion_removes_the_ambiguity():
    rng = seeded(0)
    X = se3.make(se3.rot(X_AXIS, X_ANGLE), [0.1, 0.2, 0.3])
    B = se3.make(se3.rot(K_B, np.full(2, np.pi)), rng.normal(size=(2, 3)) * [0, 0, 0])
    B = np.concatenate([B, se3.make(se3.rot([[0.3, -0.2, 0.9]], [1.0]), [[0.1, 0.0, 0.2]])])
    A = X @ B @ se3.inv(X)
    np.testing.assert_allclose(handeye.solve_axxb(A, B), X, atol=1e-9)


def test_screw_pitch_resolves_half_turns_when_present():
    """All half-turns about coplanar axes, but with translation along the axes: unique."""
    X = se3.make(se3.rot(X_AXIS, X_ANGLE), [0.1, 0.2, 0.3])
    B = se3.make(se3.rot(K_B, np.full(2, np.pi)), K_B / np.linalg.norm(K_B, axis=1, keepdims=True) * 0.2)
    A = X @ B @ se3.inv(X)
    np.testing.assert_allclose(handeye.solve_axxb(A, B), X, atol=1e-9)


def test_three_non_coplanar_half_turns_are_unique():
    rng = seeded(2)
    X = simulate.random_transform(rng)
    B = se3.make(se3.rot(np.eye(3) + 0.1, np.full(3, np.pi)), np.zeros((3, 3)))
    A = X @ B @ se3.inv(X)
    np.testing.assert_allclose(handeye.solve_axxb(A, B)[:3, :3], X[:3, :3], atol=1e-9)


def test_rotation_from_axes_rejects_bad_input():
    with pytest.raises(DegenerateMotionError):
        rotation_from_axes(K_A[:1], K_B[:1])
    with pytest.raises(DegenerateMotionError, match="Lemma 2"):
        rotation_from_axes([[0, 0, 1.0], [0, 0, -1.0]], [[1.0, 0, 0], [-1.0, 0, 0]])
    with pytest.raises(ValueError, match="k_A\\[1\\]"):
        rotation_from_axes([[0, 0, 1.0], [0, 0, 0]], K_B)
    with pytest.raises(ValueError, match="shape"):
        rotation_from_axes(K_A, K_B[:, :2])


def test_z_zero_means_no_rotation():
    k = np.array([[1.0, 0, 0], [0, 1.0, 0]])
    np.testing.assert_allclose(rotation_from_axes(k, k), np.eye(3), atol=1e-15)


def _near_pi_errors(rng, eps, noise, trials=20):
    err_h, err_tan = [], []
    for _ in range(trials):
        X = se3.make(se3.rot(rng.normal(size=3), np.pi - eps), [0.0, 0.0, 0.0])
        B = se3.random_poses(rng, 10)
        A = X @ B @ se3.inv(X)
        if noise:
            A = perturb(rng, A, noise, 0.0)
        err_h.append(se3.rotation_error_deg(rotation(A[:, :3, :3], B[:, :3, :3]), X[:3, :3]))
        err_tan.append(se3.rotation_error_deg(rotation(A[:, :3, :3], B[:, :3, :3], form="tan"), X[:3, :3]))
    return np.median(err_h), np.median(err_tan)


def test_paper_form_is_singular_at_half_turn_X_homogeneous_is_not():
    rng = seeded(3)
    # exact data: the paper's G is rank-deficient at X = pi; it raises, never returns garbage
    with pytest.raises(handeye.SolverError, match="180 degrees"):
        _near_pi_errors(rng, 0.0, 0.0, trials=1)
    # noisy data (0.06 deg): tan(w/2) would amplify the noise; it refuses instead
    with pytest.raises(handeye.SolverError, match="singularity-free"):
        _near_pi_errors(rng, 0.0, 1e-3, trials=1)
    # ... while the homogeneous form stays at noise level
    errs = []
    for _ in range(20):
        X = se3.make(se3.rot(rng.normal(size=3), np.pi), [0.0, 0.0, 0.0])
        B = se3.random_poses(rng, 10)
        A = perturb(rng, X @ B @ se3.inv(X), 1e-3, 0.0)
        errs.append(se3.rotation_error_deg(rotation(A[:, :3, :3], B[:, :3, :3]), X[:3, :3]))
    assert np.median(errs) < 0.05
    # away from pi both forms agree
    h, tan = _near_pi_errors(rng, 0.5, 1e-4)
    assert tan < 1.5 * h + 1e-3


def test_one_motion_family_members_all_satisfy_AX_XB():
    rng = seeded(4)
    X = simulate.random_transform(rng)
    for angle in (0.7, np.pi):
        B = se3.make(se3.rot(rng.normal(size=3), angle), rng.normal(size=3))
        A = X @ B @ se3.inv(X)
        fam = one_motion_family(A, B)
        betas = np.linspace(-np.pi, np.pi, 13)
        members = fam.member(betas, s=np.linspace(-1, 1, 13))
        np.testing.assert_allclose(A @ members, members @ B, atol=1e-9)
        # the family contains the true X: R_X^T R_X(beta) is a rotation about k_B
        R_rel = fam.R_X0.T @ X[:3, :3]
        k_B = np.linalg.solve(fam.R_X0, fam.k_A)
        np.testing.assert_allclose(R_rel @ k_B, k_B, atol=1e-9)


def test_one_motion_family_rejects_bad_motions():
    with pytest.raises(DegenerateMotionError, match="does not rotate"):
        one_motion_family(np.eye(4), np.eye(4))
    A = se3.make(se3.rot([0, 0, 1.0], 0.5), [0, 0, 0])
    B = se3.make(se3.rot([0, 0, 1.0], 0.6), [0, 0, 0])
    with pytest.raises(DegenerateMotionError, match="Lemma 4"):
        one_motion_family(A, B)


def test_calibrate_default_is_zhuang_roth():
    rng = seeded(5)
    st = simulate.stations(rng, 6)
    assert handeye.calibrate(st.base_T_gripper, st.cam_T_target).method == "zhuang_roth"
