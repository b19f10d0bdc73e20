"""Honest error bars with the noise estimated: REML variance components, Satterthwaite degrees of
freedom, the Kenward-Roger small-sample covariance, convergence independent of the start, and
coverage of the 95 % regions at few stations (plain noise and an arm with kinematic error)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from conftest import seeded

import handeye
from handeye import refinement as R
from handeye import se3, simulate

PLAIN = dict(robot_rot=np.radians(0.05), robot_trans=1e-3, sensor_rot=np.radians(0.1),
             sensor_trans=(3e-4, 3e-4, 1.5e-3))


def _dense_problem(rng, n=5, K=3, p=4):
    Mk = []
    for _ in range(K):
        L = rng.normal(size=(n, 6, 3))
        Mk.append(L @ np.swapaxes(L, -1, -2))
    Mk = np.stack(Mk)
    theta = rng.uniform(0.5, 2.0, K)
    S = np.tensordot(theta, Mk, 1) + 0.1 * np.eye(6)
    W = np.linalg.inv(S)
    J = rng.normal(size=(n, 6, p))
    return Mk, W, J


def _block_diag(blocks):
    n = len(blocks)
    out = np.zeros((6 * n, 6 * n))
    for i, b in enumerate(blocks):
        out[6 * i:6 * i + 6, 6 * i:6 * i + 6] = b
    return out


def test_reml_terms_match_the_dense_formulas(rng):
    Mk, W, J = _dense_problem(rng)
    n, p = J.shape[0], J.shape[2]
    w = np.ones(n)
    F, A, Hinv, B = R._reml_terms(Mk, J, W, w, with_B=True)
    Wd = _block_diag(W)
    Jd = J.reshape(-1, p)
    Md = [_block_diag(M) for M in Mk]
    H = Jd.T @ Wd @ Jd
    Pi = Wd - Wd @ Jd @ np.linalg.inv(H) @ Jd.T @ Wd
    np.testing.assert_allclose(Hinv, np.linalg.inv(H), rtol=1e-10)
    for k in range(len(Mk)):
        np.testing.assert_allclose(A[k], Jd.T @ Wd @ Md[k] @ Wd @ Jd, rtol=1e-10, atol=1e-12)
        for m in range(len(Mk)):
            np.testing.assert_allclose(F[k, m], np.trace(Pi @ Md[k] @ Pi @ Md[m]), rtol=1e-9)
            np.testing.assert_allclose(B[k, m], Jd.T @ Wd @ Md[k] @ Wd @ Md[m] @ Wd @ Jd, rtol=1e-9, atol=1e-12)


def test_one_component_reml_is_the_unbiased_variance_and_dof_is_6n_minus_p(rng):
    # Sigma = theta M: REML is r^T M^-1 r / (6 N - p) in one step, and nu = 6 N - p
    Mk, _, J = _dense_problem(rng, n=7, K=1)
    M = Mk[0] + 0.1 * np.eye(6)
    r = rng.normal(size=(7, 6))
    Wm = np.linalg.inv(M)
    # residuals orthogonal to the columns of J in the metric of M (as at a Gauss-Newton optimum)
    Jd, Wd = J.reshape(-1, 4), _block_diag(Wm)
    rd = r.reshape(-1)
    rd = rd - Jd @ np.linalg.solve(Jd.T @ Wd @ Jd, Jd.T @ Wd @ rd)
    r = rd.reshape(7, 6)
    for theta0 in (0.3, 5.0):
        got = R._reml_step(M[None], r, J, Wm / theta0, np.ones(7), 0.0)
        np.testing.assert_allclose(got, [rd @ Wd @ rd / (42 - 4)], rtol=1e-8)
    F, A, Hinv = R._reml_terms(M[None], J, Wm, np.ones(7))
    nu = R.satterthwaite_dof(Hinv, A, F, np.array([True]), [slice(0, 2), slice(2, 4)])
    np.testing.assert_allclose(nu, [38.0, 38.0], rtol=1e-8)


def test_kenward_roger_only_widens(rng):
    _, st, ns = None, *[simulate.stations(rng, 8)] * 2
    ns = simulate.add_noise(rng, st, **PLAIN)
    c0 = handeye.calibrate(ns.base_T_gripper, ns.cam_T_target, refine=False)
    a = R.refine(ns.base_T_gripper, ns.cam_T_target, c0.X, c0.Z, small_sample=False)
    b = R.refine(ns.base_T_gripper, ns.cam_T_target, c0.X, c0.Z)
    np.testing.assert_allclose(a.X, b.X, atol=1e-14)
    lam = np.linalg.eigvalsh(b.covariance_full - a.covariance_full)
    assert lam.min() > -1e-12 * np.abs(lam).max()
    assert np.trace(b.covariance) > np.trace(a.covariance)
    # given noise: nothing is estimated, nothing is adjusted
    g1 = R.refine(ns.base_T_gripper, ns.cam_T_target, c0.X, c0.Z, noise=R.Noise(**PLAIN))
    g2 = R.refine(ns.base_T_gripper, ns.cam_T_target, c0.X, c0.Z, noise=R.Noise(**PLAIN), small_sample=False)
    np.testing.assert_allclose(g1.covariance, g2.covariance, rtol=1e-12)


@pytest.mark.parametrize("model", ["auto", "isotropic"])
def test_refined_x_does_not_depend_on_the_start(model):
    """Variance components iterated to convergence: starts 20 deg and 5 cm off reach the same X
    (the old two-update freeze moved X by a sizeable fraction of sigma between starts)."""
    rng = seeded(31)
    for _ in range(4):
        st = simulate.stations(rng, 10)
        ns = simulate.add_pnp_noise(rng, st, sensor_rot=np.radians(0.1), sensor_trans=3e-4,
                                    robot_rot=np.radians(0.03), robot_trans=5e-4)
        G, C = ns.base_T_gripper, ns.cam_T_target
        ref = handeye.calibrate(G, C, noise=model)
        sd = np.sqrt(np.diag(ref.covariance))
        for _ in range(3):
            ax = rng.normal(size=3)
            X0 = se3.make(se3.rot(ax, np.radians(20.0)) @ st.X[:3, :3], st.X[:3, 3] + rng.normal(scale=0.03, size=3))
            Z0 = se3.make(se3.rot(rng.normal(size=3), np.radians(20.0)) @ st.Z[:3, :3],
                          st.Z[:3, 3] + rng.normal(scale=0.05, size=3))
            rf = R.refine(G, C, X0, Z0, noise=model)
            assert rf.converged
            d = np.concatenate([se3.log_so3(rf.X[:3, :3] @ ref.X[:3, :3].T), rf.X[:3, 3] - ref.X[:3, 3]])
            # measured: at most 0.0015 sigma; with the old freeze after two updates up to 20 sigma
            assert np.max(np.abs(d) / sd) < 1e-2, np.abs(d) / sd


def _coverage(rng, n, trials, make):
    hits = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for _ in range(trials):
            G, C, X = make(rng, n)
            cal = handeye.calibrate(G, C)
            u = cal.to_dict()["uncertainty"]["X"]
            er, et = se3.pose_error(cal.X, X)
            hits.append((er <= u["bound_rotation_deg"], et <= u["bound_translation_mm"]))
    return np.mean(hits, 0)


def _plain(rng, n):
    st = simulate.stations(rng, n)
    ns = simulate.add_noise(rng, st, **PLAIN)
    return ns.base_T_gripper, ns.cam_T_target, st.X


def test_coverage_at_six_stations_with_the_noise_estimated():
    # benchmark (docs/benchmarks.md, realdata): 0.93-0.95.  Plain chi-square bounds with the
    # ML noise level cover about 0.85 here.  200 trials: a coverage of 0.93 passes the 0.87
    # bound with probability > 1 - 1e-4 (binomial, both bounds together).
    cov = _coverage(seeded(41), 6, 200, _plain)
    assert (cov >= 0.87).all() and (cov <= 0.995).all(), cov


def test_summary_reports_noise_levels_and_few_dof():
    rng = seeded(43)
    st = simulate.arm_stations(rng, 7)
    ns = simulate.add_pnp_noise(rng, st, sensor_rot=np.radians(0.05), sensor_trans=2e-4)
    cal = handeye.calibrate(ns.base_T_gripper, ns.cam_T_target)
    text = cal.summary()
    assert "is only the starting estimate" in text
    assert "robot poses" in text and "camera:" in text and "about the optical axis" in text
    assert "effective degrees of freedom" in text
    d = cal.to_dict()["uncertainty"]
    lv = d["noise_levels"]
    assert lv["robot"]["robot_trans"]["unit"] == "mm" and lv["robot"]["robot_rot"]["unit"] == "deg"
    assert 0 <= lv["robot_share_of_residual_variance"]["translation"] <= 1
    assert d["X"]["dof_rotation"] > 0 and d["X"]["dof_rotation"] < 6 * 7
    from handeye.report import render_report
    html = render_report(cal.to_dict())
    assert "id='noise-levels'" in html and "robot poses" in html
    big = simulate.add_pnp_noise(rng, simulate.arm_stations(rng, 40), sensor_rot=np.radians(0.05), sensor_trans=2e-4)
    assert "effective degrees of freedom" not in handeye.calibrate(big.base_T_gripper, big.cam_T_target).summary()


@pytest.mark.parametrize("kind", ["auto", "auto5", "diagonal", "isotropic", "lumped"])
def test_column_form_of_the_reml_terms_equals_the_component_matrices(kind, rng, monkeypatch):
    """The refinement's hot path (columns of [J_robot | J_sensor], blocked over stations) gives
    the same F, A, H^-1, B and scoring step as the dense per-component matrices."""
    from handeye import simulate

    st = simulate.add_noise(rng, simulate.stations(rng, 13), sensor_rot=1e-3, sensor_trans=1e-3, robot_rot=1e-4,
                            robot_trans=1e-4)
    J, Jg, Js = R.station_jacobians(st.base_T_gripper, st.cam_T_target, st.X, st.Z)
    E = R.variance.component_columns(kind)
    Jall = np.concatenate([Jg, Js], -1)
    theta = rng.uniform(1e-7, 1e-6, len(E))
    Mk = R._component_matrices(kind, Jg, Js)
    S = np.tensordot(theta, Mk, 1)
    np.testing.assert_allclose(R.variance.component_covariance(theta, E, Jall), S, rtol=1e-12, atol=1e-12 * np.abs(S).max())
    W, w = np.linalg.inv(S), rng.uniform(0.5, 1.0, len(J))
    monkeypatch.setattr(R.variance, "TERMS_BLOCK", 5)        # several blocks
    F, A, Hinv, B = R._reml_terms(Mk, J, W, w, with_B=True)
    for a, b in zip((F, A, Hinv), R.variance._reml_terms_columns(E, Jall, J, W, w)):
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-11 * np.abs(a).max())
    # B only enters Kenward-Roger contracted with the weights of the components, never formed
    Wt = rng.normal(size=(len(E), len(E)))
    Wt = Wt @ Wt.T
    want = np.einsum("kl,klpq->pq", Wt, B)
    np.testing.assert_allclose(R.variance.kenward_roger_sum(E, Jall, J, W, w, Wt), want, rtol=0,
                               atol=1e-11 * np.abs(want).max())


def _linearized_reml(rng, n, kind="auto"):
    """A fixed linearization (the truth's Jacobians, noisy residuals) and the REML pieces."""
    st = simulate.add_noise(rng, simulate.stations(rng, n), **PLAIN)
    J, Jg, Js = R.station_jacobians(st.base_T_gripper, st.cam_T_target, st.X, st.Z)
    r = R.station_residuals(st.base_T_gripper, st.cam_T_target, st.X, st.Z)
    E = R.variance.component_columns(kind)
    Jall = np.concatenate([Jg, Js], -1)
    return E, Jall, r, J


def _iterate(step, E, Jall, r, J, theta, its):
    V = R.variance
    w = np.ones(len(J))
    floor = np.full(len(theta), 1e-24)
    out = [theta]
    for _ in range(its):
        P = np.linalg.inv(V.component_covariance(theta, E, Jall))
        theta = step(E, Jall, r, J, P, w, theta, floor)
        out.append(theta)
    return out


def test_reml_newton_step_reaches_the_fixed_point_of_fisher_scoring_at_newtons_rate():
    """At one linearization, the average-information / observed-information Newton step of the
    refinement converges to the point Fisher scoring converges to (the REML estimate; on the
    components' flat ridge the same least-norm point), and gets there quadratically: Newton's last
    steps are at rounding, scoring's 40th still far from it."""
    V = R.variance
    rng = seeded(61)
    E, Jall, r, J = _linearized_reml(rng, 10)
    def scoring(E, Ja, r, J, P, w, t, f):
        # Fisher scoring on the residuals of the weighted least squares (J^T W r = 0, where its
        # r^T W M_k W r is the REML score's r^T Pi M_k Pi r)
        p = J.shape[-1]
        WJ = P @ J
        beta = np.linalg.solve(J.reshape(-1, p).T @ WJ.reshape(-1, p), WJ.reshape(-1, p).T @ r.reshape(-1))
        return V._reml_step_columns(E, Ja, r - J @ beta, J, P, w, f)

    fisher = _iterate(scoring, E, Jall, r, J, np.full(len(E), 1e-6), 300)
    ref = fisher[-1]
    # from within 30 % of it (far from the optimum the refinement falls back to scoring steps)
    newton = _iterate(lambda *a: V._reml_newton_step_columns(*a)[0], E, Jall, r, J,
                      ref * rng.uniform(0.7, 1.3, len(ref)), 12)
    # the same residual covariances (what X, Z and their covariance depend on) and components
    S_f = V.component_covariance(ref, E, Jall)
    S_n = V.component_covariance(newton[-1], E, Jall)
    np.testing.assert_allclose(S_n, S_f, rtol=0, atol=1e-7 * np.abs(S_f).max())
    # (scoring's point on the flat ridge wanders by rounding amplified along it, about 1e-5)
    np.testing.assert_allclose(newton[-1], ref, rtol=0, atol=1e-4 * ref.max())
    # Newton's last steps are at rounding; scoring's after 40 steps are not
    assert np.max(np.abs(newton[-1] - newton[-2])) < 1e-10 * ref.max()
    assert np.max(np.abs(fisher[40] - fisher[39])) > 100 * np.max(np.abs(newton[-1] - newton[-2]))


def test_newton_step_takes_no_step_along_components_the_data_cannot_tell_apart():
    """Eye-in-hand, isotropic robot translation noise and sensor lateral + depth noise of equal
    size give the same residual covariance (an exactly flat direction of the REML likelihood): the
    step leaves the least-norm point of that ridge where it is, so rounding is not amplified."""
    V = R.variance
    rng = seeded(62)
    E, Jall, r, J = _linearized_reml(rng, 12)
    F = V._reml_terms_columns(E, Jall, J, np.linalg.inv(V.component_covariance(np.full(len(E), 1e-6), E, Jall)),
                              np.ones(len(J)))[0]
    d = np.sqrt(np.diag(F))
    lam = np.linalg.eigvalsh(F / np.outer(d, d))
    assert lam[0] < V.NULL_INFORMATION * lam[-1]              # the flat direction exists
    its = _iterate(lambda *a: V._reml_newton_step_columns(*a)[0], E, Jall, r, J, np.full(len(E), 1e-6), 15)
    last = np.array(its[-4:])
    assert np.ptp(last, axis=0).max() < 1e-9 * last.max()     # converged, no wandering along the ridge


def test_refinement_with_estimated_noise_converges_in_few_iterations():
    """The arm + PnP data at 6-10 stations (nearly confounded components) took 40 or more
    iterations with Fisher scoring alone; the Newton steps take a few."""
    rng = seeded(63)
    for n in (6, 8, 10):
        st = simulate.add_pnp_noise(rng, simulate.arm_stations(rng, n), sensor_rot=np.radians(0.05), sensor_trans=2e-4)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            c = handeye.calibrate(st.base_T_gripper, st.cam_T_target, refine=False)
        rf = R.refine(st.base_T_gripper, st.cam_T_target, c.X, c.Z)
        assert rf.converged and rf.n_iterations <= 25, (n, rf.n_iterations)
