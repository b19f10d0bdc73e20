"""The closed form's sums written out (no per-motion rows or products formed) equal the explicit
stacked least squares they replace, on random motions of every kind (near 180 degrees included)."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import seeded
from handeye import calibration, motions, refinement, se3, simulate
from handeye.solvers import translation, zhuang_roth


def _motions(rng, n):
    st = simulate.add_noise(rng, simulate.stations(rng, n), robot_rot=1e-3, sensor_rot=1e-3, sensor_trans=1e-3)
    return st, motions.build(st.base_T_gripper, st.cam_T_target, setup="eye_in_hand", pairing="strided")


@pytest.mark.parametrize("trial", range(5))
def test_rotation_normal_matrix_equals_stacked_rows(trial):
    rng = seeded(40 + trial)
    qa = se3.quat_from_matrix(se3.random_poses(rng, 50)[:, :3, :3])
    qb = rng.normal(size=(50, 4))
    qb /= np.linalg.norm(qb, axis=-1, keepdims=True)
    a, b = qa[:, :3], qb[:, :3]
    C = np.concatenate([(a - b)[..., None], se3.skew(a + b)], axis=-1).reshape(-1, 4)
    v = np.concatenate([a, b], -1)
    N = ((v.T @ v).reshape(36) @ zhuang_roth._K.reshape(36, 16)).reshape(4, 4)
    np.testing.assert_allclose(N, C.T @ C, rtol=0, atol=1e-12 * np.abs(C.T @ C).max())


@pytest.mark.parametrize("weighted", [False, True])
def test_translation_equals_explicit_two_direction_least_squares(weighted):
    rng = seeded(11 + weighted)
    st, m = _motions(rng, 37)
    A, B = m.A, m.B
    R_X = se3.nearest_rotation(st.X[:3, :3] + 1e-3 * rng.normal(size=(3, 3)))
    w = rng.uniform(0.2, 2.0, len(A)) if weighted else np.ones(len(A))
    # both directions stacked, rows (R_A - I) t = R_X t_B - t_A and those of (A^-1, B^-1)
    Ai, Bi = se3.inv(A), se3.inv(B)
    rows = np.concatenate([A[:, :3, :3] - np.eye(3), Ai[:, :3, :3] - np.eye(3)])
    rhs = np.concatenate([B[:, :3, 3] @ R_X.T - A[:, :3, 3], Bi[:, :3, 3] @ R_X.T - Ai[:, :3, 3]])
    sw = np.sqrt(np.concatenate([w, w]))[:, None]
    t_ref = np.linalg.lstsq((rows * sw[:, :, None]).reshape(-1, 3), (rhs * sw).reshape(-1), rcond=None)[0]
    t = translation.solve_translation(A, B, R_X, weights=w if weighted else None)
    np.testing.assert_allclose(t, t_ref, rtol=0, atol=1e-12 * np.linalg.norm(t_ref))
    # a batch of problems gives each problem's own solution
    tb = translation.solve_translation(np.stack([A, A]), np.stack([B, B]), np.stack([R_X, R_X]))
    np.testing.assert_allclose(tb, np.stack([translation.solve_translation(A, B, R_X)] * 2), rtol=0, atol=1e-15)


def test_motion_quaternions_equal_the_formed_stacks():
    _, m = _motions(seeded(3), 41)
    for q, T in ((m.qa, m.A), (m.qb, m.B)):
        ref = se3.quat_from_matrix(T[:, :3, :3])
        np.testing.assert_allclose(np.abs(np.einsum("mi,mi->m", q, ref)), 1.0, atol=1e-12)
        assert (q[:, 3] >= 0).all()


def test_closed_form_scale_equals_explicit_rows():
    rng = seeded(8)
    st, m = _motions(rng, 30)
    R_X = st.X[:3, :3]
    s, sd = calibration._closed_form_scale(m, R_X, 30, refinement)
    A, B, pairs = m.A, m.B, m.pairs

    def fit(keep):
        rows = np.concatenate([A[keep, :3, :3] - np.eye(3), -(B[keep, :3, 3] @ R_X.T)[:, :, None]], -1)
        return np.linalg.lstsq(rows.reshape(-1, 4), -A[keep, :3, 3].reshape(-1), rcond=None)[0][3]

    np.testing.assert_allclose(s, fit(slice(None)), rtol=1e-12)
    loo = np.array([fit(~(pairs == k).any(1)) for k in range(30)])
    np.testing.assert_allclose(sd, np.sqrt(29 / 30 * np.sum((loo - loo.mean()) ** 2)), rtol=1e-8)


def test_scale_normal_equations_written_out_equal_the_rows():
    """The many-motion form of the closed-form scale's per-motion normal equations equals the rows'
    products (the few-motion form)."""
    rng = seeded(9)
    st, m = _motions(rng, 30)
    A, B, R_X = m.A, m.B, st.X[:3, :3]
    rows = np.concatenate([A[:, :3, :3] - np.eye(3), -(B[:, :3, 3] @ R_X.T)[:, :, None]], -1)
    rowsT = np.swapaxes(rows, -1, -2)
    Nm, bm = calibration._scale_normal_equations(A, B, R_X)
    np.testing.assert_allclose(Nm, (rowsT @ rows).reshape(-1, 16), rtol=0, atol=1e-12)
    np.testing.assert_allclose(bm, (rowsT @ -A[:, :3, 3:])[:, :, 0], rtol=0, atol=1e-12)


def test_many_motion_products_equal_the_few_motion_forms():
    """Beyond motions._FEW_MOTIONS the motion stacks and quaternions take the forms that gather less;
    they equal the 4 x 4 products and the converted stacks."""
    n = motions._FEW_MOTIONS // 4 + 50                     # strided: about 4 n motions, beyond the switch
    _, m = _motions(seeded(21), n)
    assert len(m.pairs) > motions._FEW_MOTIONS
    i, j = m.pairs[:, 0], m.pairs[:, 1]
    np.testing.assert_allclose(m.A, se3.inv(m.robot)[i] @ m.robot[j], rtol=0, atol=1e-13)
    np.testing.assert_allclose(m.B, m.sensor[i] @ se3.inv(m.sensor)[j], rtol=0, atol=1e-13)
    for q, T in ((m.qa, m.A), (m.qb, m.B)):
        ref = se3.quat_from_matrix(T[:, :3, :3])
        np.testing.assert_allclose(np.abs(np.einsum("mi,mi->m", q, ref)), 1.0, atol=1e-12)
        assert (q[:, 3] >= 0).all()
