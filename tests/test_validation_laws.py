"""Laws of the fast leave-one-out cross-validation (issue 14): every vectorized or shared step of
:mod:`handeye.validation` equals the explicit computation it replaces, on calibrations of both
setups, with the noise estimated and given, over several seeds."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from conftest import seeded

import handeye
from handeye import refinement as refine
from handeye import simulate
from handeye import validation as V
from handeye.result import norm_bound

SR, ST = np.radians(0.05), 0.0003
NOISE = refine.Noise(robot_rot=np.radians(0.03), robot_trans=5e-4, sensor_rot=SR, sensor_trans=ST)


def _stations(rng, n, setup):
    st = simulate.stations(rng, n, setup=setup)
    return simulate.add_pnp_noise(rng, st, sensor_rot=SR, sensor_trans=ST, robot_rot=np.radians(0.03),
                                  robot_trans=5e-4)


def _fit(rng, n, setup, given):
    """A refined fit, its model (information only, as calibrate builds it) and its stations' parts."""
    st = _stations(rng, n, setup)
    G, C = st.base_T_gripper, st.cam_T_target
    rf = refine.refine(G, C, st.X, st.Z, setup=setup, noise=NOISE if given else "auto")
    m, parts = V._model_from_fit(G, C, rf.X, rf.Z, setup=setup, scale=rf.scale, kind=rf.kind, theta=rf.theta,
                                 noise=NOISE if given else None, information_only=True)
    return G, C, rf, m, parts


def _explicit_loo_null(J, Li, h, U, dof, draws, seed):
    """The simulated leave-one-out null as first written: w = (I - Pi) z formed per draw, with the
    hat matrix Pi of the whitened Jacobian built explicitly (not from a QR factor)."""
    n, _, p = J.shape
    Jw = (Li @ J).reshape(6 * n, p)
    Pi = Jw @ np.linalg.pinv(Jw)
    z = np.random.default_rng(seed).standard_normal((draws, 6 * n))
    w = z - z @ Pi.T
    live = h < 1.0 - 1e-6
    inv_den = np.where(live, 1.0 / np.where(live, 1.0 - h, 1.0), 0.0)
    k = live.sum(1)
    out = np.empty(draws)
    for t in range(draws):
        D = np.array([np.sum(inv_den[i] * (U[i].T @ w[t, 6 * i:6 * i + 6]) ** 2) for i in range(n)])
        if dof is None:
            out[t] = D.sum()
            continue
        rest = np.sum(w[t] ** 2) - D
        tt = np.where(rest > 0, D * np.maximum(dof - k, 1) / np.where(rest > 0, rest, 1.0), V.T_CAP)
        out[t] = np.minimum(tt, V.T_CAP).sum()
    return out


def _whitened(m, parts):
    J, r, S = parts
    L = np.linalg.cholesky(S)
    Li = np.linalg.inv(L)
    Vw = Li @ (J @ m.Hinv @ np.swapaxes(J, -1, -2)) @ np.swapaxes(Li, -1, -2)
    h, U = np.linalg.eigh(0.5 * (Vw + np.swapaxes(Vw, -1, -2)))
    return J, Li, h, U


@pytest.mark.parametrize("setup", ["eye_in_hand", "eye_to_hand"])
@pytest.mark.parametrize("given", [False, True])
def test_loo_null_equals_explicit_projection(setup, given):
    """The null distribution from two matrix products per block of draws equals the explicit
    projection of every draw (same draws, to rounding), with the level estimated and given."""
    rng = seeded(401)
    for n in (6, 11):
        _, _, _, m, parts = _fit(rng, n, setup, given)
        J, Li, h, U = _whitened(m, parts)
        seed = int(rng.integers(1 << 30))
        fast = V._loo_null(J, Li, h, U, m.dof, 250, seed)
        slow = _explicit_loo_null(J, Li, h, U, m.dof, 250, seed)
        np.testing.assert_allclose(fast, slow, rtol=1e-10)
        assert (m.dof is None) == given


def test_loo_null_blocks_and_kept_draws_are_the_fresh_generators(monkeypatch):
    """The kept standard normal draws are those of a fresh generator (read-only, so that no caller
    can change them), and the null computed in many blocks of draws equals the one-block null."""
    rng = seeded(402)
    _, _, _, m, parts = _fit(rng, 7, "eye_in_hand", False)
    J, Li, h, U = _whitened(m, parts)
    seed = int(rng.integers(1 << 30))
    z = V._loo_normals(seed, 300, 42)
    np.testing.assert_array_equal(z, np.random.default_rng(seed).standard_normal((300, 42)))
    assert V._loo_normals(seed, 300, 42) is z and not z.flags.writeable
    with pytest.raises(ValueError):
        z[0, 0] = 1.0
    one = V._loo_null(J, Li, h, U, m.dof, 300, seed)
    old = V._loo_z.copy()
    try:
        V._loo_z.clear()
        again = V._loo_null(J, Li, h, U, m.dof, 300, seed)
    finally:
        V._loo_z.clear()
        V._loo_z.update(old)
    np.testing.assert_array_equal(one, again)
    # many blocks of 37 draws (drawn one block after the other from one generator)
    monkeypatch.setattr(V, "LOO_BLOCK", 37 * 42)
    many = V._loo_null(J, Li, h, U, m.dof, 300, seed)
    np.testing.assert_allclose(many, one, rtol=1e-12)


@pytest.mark.parametrize("setup", ["eye_in_hand", "eye_to_hand"])
def test_cross_validation_of_fit_equals_cross_validate(setup):
    """calibrate's cross-validation (the model's own Jacobians and residuals reused) equals
    cross_validate on the model rebuilt from the stations, exactly, with the noise estimated and
    given; and the robust calibrations' numbering of their inliers is kept."""
    rng = seeded(403)
    for given in (False, True):
        for n in (6, 9):
            G, C, rf, m, _ = _fit(rng, n, setup, given)
            stations = np.sort(rng.choice(3 * n, n, replace=False))
            got = V.cross_validation_of_fit(G, C, rf, setup=setup, noise=NOISE if given else None, stations=stations)
            m2 = V.model_from_fit(G, C, rf.X, rf.Z, setup=setup, scale=rf.scale, kind=rf.kind, theta=rf.theta,
                                  noise=NOISE if given else None, information_only=True)
            want = V.cross_validate(model=m2, base_T_gripper=G, cam_T_target=C).to_dict()
            want["stations"] = [int(i) + 1 for i in stations]
            assert got == want


def test_model_information_equals_explicit_sum():
    """The information of model_from_fit (one matrix product) equals sum_n J_n^T S_n^-1 J_n."""
    rng = seeded(404)
    for setup in ("eye_in_hand", "eye_to_hand"):
        _, _, _, m, (J, r, S) = _fit(rng, 8, setup, False)
        H = sum(J[i].T @ np.linalg.inv(S[i]) @ J[i] for i in range(len(J)))
        np.testing.assert_allclose(np.linalg.inv(m.Hinv), H, rtol=1e-8, atol=1e-8 * np.abs(H).max())
        np.testing.assert_allclose(m.Hinv, np.linalg.inv(H), rtol=1e-7, atol=1e-10 * np.abs(m.Hinv).max())


def test_bounds_of_both_blocks_in_one_call():
    """_bounds computes the rotation and translation bounds in one call: equal to one call each."""
    rng = seeded(405)
    for dof in (None, 7, 40):
        A = rng.normal(size=(9, 6, 6))
        cov = A @ np.swapaxes(A, 1, 2) * np.r_[[1e-6] * 3, [1e-8] * 3]
        br, bt = V._bounds(cov, 0.95, dof)
        np.testing.assert_array_equal(br, np.degrees(norm_bound(cov[:, :3, :3], 0.95, dof)))
        np.testing.assert_array_equal(bt, 1000.0 * norm_bound(cov[:, 3:, 3:], 0.95, dof))


def test_calibrate_cross_validation_reproducible_and_seeded():
    """The cross-validation a calibration carries is a function of its data (the null's draws
    are seeded), identical on a second call with its draws kept or drawn anew."""
    rng = seeded(406)
    st = _stations(rng, 10, "eye_in_hand")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a = handeye.calibrate(st.base_T_gripper, st.cam_T_target).cross_validation
        old = V._loo_z.copy()
        V._loo_z.clear()
        try:
            b = handeye.calibrate(st.base_T_gripper, st.cam_T_target).cross_validation
        finally:
            V._loo_z.clear()
            V._loo_z.update(old)
    assert a == b


@pytest.mark.parametrize("setup", ["eye_in_hand", "eye_to_hand"])
def test_target_moved_fit_equals_explicit_gls(setup):
    """validate(target_moved=True): the re-fitted target pose and Q equal the generalized least
    squares with V = blockdiag(S_j) + J Sigma J^T formed explicitly (the Woodbury factor is
    computed once, in _prediction_statistic)."""
    from scipy.linalg import block_diag

    rng = seeded(407)
    for given in (False, True):
        st = _stations(rng, 8, setup)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cal = handeye.calibrate(st.base_T_gripper, st.cam_T_target, setup=setup, **({"noise": NOISE} if given else {}))
        new = simulate.add_pnp_noise(
            rng, simulate.stations(rng, 5, X=st.X, Z=st.Z, setup=setup), sensor_rot=SR, sensor_trans=ST)
        m = V.model_of(cal, noise=NOISE if given else None)
        v = V.validate(None, new.base_T_gripper, new.cam_T_target, model=m, target_moved=True, draws=0)
        J, Jg, Js, r = m.jacobians(new.base_T_gripper, new.cam_T_target)
        S = m.station_cov(Jg, Js)
        keep = np.r_[np.ones(6, bool), np.zeros(6, bool), np.ones(m.p - 12, bool)]
        Jk = J[:, :, keep].reshape(30, -1)
        Vfull = block_diag(*S) + Jk @ m.cov[np.ix_(keep, keep)] @ Jk.T
        L = J[:, :, 6:12].reshape(30, 6)
        Wi = np.linalg.inv(Vfull)
        dz = -np.linalg.solve(L.T @ Wi @ L, L.T @ Wi @ r.ravel())
        Z_new = np.array(m.Z)
        Z_new[:3, :3] = handeye.se3.exp_so3(dz[:3]) @ m.Z[:3, :3]
        Z_new[:3, 3] = m.Z[:3, 3] + dz[3:]
        np.testing.assert_allclose(v.Z_new, Z_new, rtol=0, atol=1e-12)
        res = r.ravel() + L @ dz
        assert v.statistic == pytest.approx(float(res @ Wi @ res), rel=1e-8)


def test_distributions_equal_scipy_stats():
    """validation's chi2 / F functions (scipy.special, no scipy.stats import) give scipy.stats'
    numbers, bit for bit, on and off their supports and at invalid parameters."""
    from scipy import stats

    x = np.r_[-1.0, -0.0, 0.0, 1e-300, 1e-12, 0.3, 1.0, 5.5, 40.0, 123.4, 1e4, np.inf, np.nan]
    q = np.r_[-0.1, 0.0, 1e-300, 1e-12, 0.01, 0.05, 0.5, 0.95, 1.0 - 1e-12, 1.0, 1.1, np.nan]
    dfs = [-1.0, 0.0, 0.5, 1, 2, 3, 6, 11.5, 30, 1e3, 1e6, np.inf]
    with np.errstate(all="ignore"):          # scipy.stats' own pdf at x = inf
        _compare_with_stats(stats, x, q, dfs)
    rng = seeded(408)
    xs, d1, d2 = rng.exponential(5.0, 200), rng.integers(1, 80, 200), rng.uniform(0.5, 300, 200)
    np.testing.assert_array_equal(V.fdist.sf(xs, d1, d2), stats.f.sf(xs, d1, d2))
    np.testing.assert_array_equal(V.chi2.sf(xs, d1), stats.chi2.sf(xs, d1))


def _compare_with_stats(stats, x, q, dfs):
    from handeye.stats import DF_INFINITE

    for df in dfs:
        for name in ("sf", "cdf", "pdf"):
            np.testing.assert_array_equal(getattr(V.chi2, name)(x, df), getattr(stats.chi2, name)(x, df))
            assert np.array_equal(getattr(V.chi2, name)(x[5], df), getattr(stats.chi2, name)(x[5], df), equal_nan=True)
        np.testing.assert_array_equal(V.chi2.isf(q, df), stats.chi2.isf(q, df))
        for dfd in dfs:
            if dfd > DF_INFINITE:       # the limit chi2(df) / df there (scipy before 1.15: NaN)
                continue
            np.testing.assert_array_equal(V.fdist.sf(x, df, dfd), stats.f.sf(x, df, dfd))


def test_information_of_simulated_components_equals_explicit():
    """_information_inv (one batched product) equals the inverse of sum_n J_n^T (sum_k theta_k
    M_nk)^-1 J_n per draw, and _combine equals the explicit sum over components."""
    rng = seeded(409)
    for setup in ("eye_in_hand", "eye_to_hand"):
        st = _stations(rng, 7, setup)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cal = handeye.calibrate(st.base_T_gripper, st.cam_T_target, setup=setup)
        m = V.model_of(cal)
        theta = m.theta[None] * rng.uniform(0.3, 3.0, (5, len(m.theta)))
        S = V._combine(theta, m.Mk_fit)
        for b in range(5):
            Sb = sum(theta[b, k] * m.Mk_fit[k] for k in range(len(m.theta)))
            np.testing.assert_allclose(S[b], Sb, rtol=1e-13, atol=1e-13 * np.abs(Sb).max())
            H = sum(m.J_fit[i].T @ np.linalg.inv(Sb[i]) @ m.J_fit[i] for i in range(len(m.J_fit)))
            np.testing.assert_allclose(V._information_inv(m, theta[b:b + 1])[0], np.linalg.inv(H), rtol=1e-7,
                                       atol=1e-9 * np.abs(np.linalg.inv(H)).max())


def test_cross_validation_in_threads_equals_serial():
    """Calibrations cross-validated in several threads at once (the kept draws are shared)
    give the serial results."""
    from concurrent.futures import ThreadPoolExecutor

    rng = seeded(410)
    data = [_stations(rng, n, "eye_in_hand") for n in (6, 7, 8, 9, 10, 11)]

    def cv(st):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return handeye.calibrate(st.base_T_gripper, st.cam_T_target).cross_validation

    want = [cv(st) for st in data]
    V._loo_z.clear()
    with ThreadPoolExecutor(4) as ex:
        got = list(ex.map(cv, data * 2))
    assert got == want * 2
