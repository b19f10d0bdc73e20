"""handeye.validate: new-station validation, leave-one-out cross-validation, drift, touch test.

Statistical tests are sized so that a correct implementation fails with probability below
1e-4 (binomial tails / KS at 1e-4), while the usual mistakes (forgetting the calibration's own
covariance, or the sharing of its error between stations) fail them reliably.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from conftest import seeded
from scipy.stats import kstest

import handeye
from handeye import refinement as refine
from handeye import se3, simulate
from handeye import validation as V
from handeye.errors import HandEyeError, InputFileError, UsageError

SR, ST = np.radians(0.05), 0.0003          # PnP-like sensor noise (tilt, lateral; depth 5x)
RR, RT = np.radians(0.03), 0.0005          # robot noise
TRUE = refine.Noise(robot_rot=RR, robot_trans=RT,
                    sensor_cov=np.diag([SR**2, SR**2, (SR / 3) ** 2, ST**2, ST**2, (5 * ST) ** 2]))


def _data(rng, n, X=None, Z=None):
    st = simulate.stations(rng, n, X=X, Z=Z)
    return simulate.add_pnp_noise(rng, st, sensor_rot=SR, sensor_trans=ST, robot_rot=RR, robot_trans=RT)


def _given_fit(st, noise=TRUE):
    """A refinement with the noise given (no REML: fast, and the tests are exact in the linear limit)."""
    rf = refine.refine(st.base_T_gripper, st.cam_T_target, st.X, st.Z, noise=noise)
    m = V.model_from_fit(st.base_T_gripper, st.cam_T_target, rf.X, rf.Z, setup="eye_in_hand", noise=noise)
    return rf, m


def _calibrate(*a, **k):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return handeye.calibrate(*a, **k)


def test_leave_one_out_matches_refits(rng):
    """The deletion identities give the prediction error of a refit without the station."""
    st = _data(rng, 9)
    rf, m = _given_fit(st)
    cv = V.cross_validate(model=m, base_T_gripper=st.base_T_gripper, cam_T_target=st.cam_T_target)
    J, Jg, Js, r = m.jacobians(st.base_T_gripper, st.cam_T_target)
    for i in range(9):
        keep = np.arange(9) != i
        rfi = refine.refine(st.base_T_gripper[keep], st.cam_T_target[keep], rf.X, rf.Z, noise=TRUE)
        e = refine.station_residuals(st.base_T_gripper[i:i + 1], st.cam_T_target[i:i + 1], rfi.X, rfi.Z)[0]
        rot, tr = np.degrees(np.linalg.norm(e[:3])), 1000 * np.linalg.norm(e[3:])
        assert cv.rotation_deg[i] == pytest.approx(rot, rel=0.02, abs=1e-4)
        assert cv.translation_mm[i] == pytest.approx(tr, rel=0.02, abs=1e-3)
        # its Mahalanobis distance against the refit's own prediction covariance
        Ji = J[i]
        Vi = m.station_cov(Jg[i:i + 1], Js[i:i + 1])[0] + Ji @ rfi.covariance_full @ Ji.T
        assert cv.mahalanobis2[i] == pytest.approx(float(e @ np.linalg.solve(Vi, e)), rel=0.03)


def test_verdicts_calibrated_with_given_noise():
    """With the true noise given, the new-station and leave-one-out p-values are uniform (KS at
    1e-4 over 150 data sets), and a camera moved by 2 mm / 0.2 deg is caught."""
    rng = seeded(151)
    p_new, p_loo, p_moved, p_naive = [], [], [], []
    for _ in range(150):
        st = _data(rng, 8)
        rf, m = _given_fit(st)
        new = _data(rng, 6, X=st.X, Z=st.Z)
        cal = None
        v = V.validate(cal, new.base_T_gripper, new.cam_T_target, model=m)
        p_new.append(v.p_value)
        p_loo.append(V.cross_validate(model=m, base_T_gripper=st.base_T_gripper, cam_T_target=st.cam_T_target,
                                      draws=1000, seed=int(rng.integers(1 << 30))).p_value)
        d = rng.normal(size=3)
        a = rng.normal(size=3)
        Xm = se3.make(se3.rot(a, np.radians(0.2)) @ st.X[:3, :3], st.X[:3, 3] + 0.002 * d / np.linalg.norm(d))
        moved = _data(rng, 6, X=Xm, Z=st.Z)
        p_moved.append(V.validate(cal, moved.base_T_gripper, moved.cam_T_target, model=m).p_value)
        # the mistake of ignoring the calibration's own covariance
        m0 = V.Model(**{**m.__dict__, "cov": np.zeros_like(m.cov)})
        m0.cov = 1e-30 * np.eye(len(m.cov))
        p_naive.append(V.validate(cal, new.base_T_gripper, new.cam_T_target, model=m0).p_value)
    assert kstest(p_new, "uniform").pvalue > 1e-4
    assert kstest(p_loo, "uniform").pvalue > 1e-4
    assert np.mean(np.array(p_moved) < 0.05) > 0.8
    # ignoring the calibration's covariance over-rejects: visibly non-uniform
    assert kstest(p_naive, "uniform").pvalue < 1e-4 or np.mean(np.array(p_naive) < 0.05) > 0.12


def test_verdict_with_estimated_noise_passes_and_detects():
    """Default calibrate (noise estimated by REML) at 6 stations, the fewest where the default
    noise model has its six components: consistent calibrations pass validate and compare (the
    simulated null; measured 0.94-0.96 in benchmarks/bench_validate.py: below 75 % of 40 fails
    with p = 2e-4 even at a true rate of 0.92), and a camera moved by 1 cm is caught by both."""
    rng = seeded(152)
    ok, caught, same, moved = [], [], [], []
    for k in range(40):
        st = _data(rng, 6)
        cal = _calibrate(st.base_T_gripper, st.cam_T_target)
        m = V.model_of(cal)
        new = _data(rng, 10, X=st.X, Z=st.Z)
        ok.append(V.validate(cal, new.base_T_gripper, new.cam_T_target, model=m, draws=100, seed=k).consistent)
        Xm = se3.make(se3.rot(rng.normal(size=3), np.radians(0.2)) @ st.X[:3, :3],
                      st.X[:3, 3] + 0.01 * se3.rot(rng.normal(size=3), 1.0)[:, 0])
        mv = _data(rng, 10, X=Xm, Z=st.Z)
        caught.append(not V.validate(cal, mv.base_T_gripper, mv.cam_T_target, model=m, draws=100, seed=k).consistent)
        if k % 2 == 0:
            again = _data(rng, 6, X=st.X, Z=st.Z)
            cal2 = _calibrate(again.base_T_gripper, again.cam_T_target)
            same.append(not V.compare(cal, cal2, models=(m, V.model_of(cal2)), draws=100, seed=k).moved)
            mv2 = _data(rng, 6, X=Xm, Z=st.Z)
            moved.append(V.compare(cal, _calibrate(mv2.base_T_gripper, mv2.cam_T_target), draws=100, seed=k).moved)
    assert np.mean(ok) >= 0.75 and np.mean(same) >= 0.7           # 20 pairs: below 14 fails with p = 6e-4
    assert np.mean(caught) >= 0.9 and np.mean(moved) >= 0.85


def test_simulated_calibrations_reestimate_the_noise(rng):
    """The simulated null distributions re-estimate the noise in every draw as the refinement
    does (REML, about unbiased, spread as its few degrees of freedom say) and re-fit X and Z with
    those weights (parameter errors at least as large as the known-noise H^-1 says: Kackar &
    Harville 1984); the draws are reproducible from the seed and kept in the model."""
    st = _data(rng, 6)
    m = V.model_of(_calibrate(st.base_T_gripper, st.cam_T_target))
    th, d, Hi = V._simulated_calibrations(m, 400, 3)
    assert np.isfinite(th).all() and (th > 0).all() and np.isfinite(d).all()
    ur = V._unit_rot(m.kind)
    for sel in (ur, ~ur):
        ratio = th[:, sel].sum(1) / m.theta_sim[sel].sum()
        assert 0.7 < ratio.mean() < 1.5                               # REML: about unbiased
        assert 0.2 < ratio.std() / ratio.mean() < 1.0                  # 24 residual dof: wide
    Hinv_sim = V._information_inv(m, m.theta_sim[None])[0]             # the noise the draws simulate
    z = np.linalg.solve(np.linalg.cholesky(Hinv_sim), d.T).T
    assert 0.95 < np.mean(np.sum(z ** 2, 1)) / m.p < 1.7
    assert V._simulated_calibrations(m, 400, 3)[0] is th                # cached
    m.null_cache.clear()
    assert np.array_equal(V._simulated_calibrations(m, 400, 3)[0], th)  # reproducible


def test_target_moved(rng):
    """A target moved between the recordings fails the plain test but not target_moved=True."""
    st = _data(rng, 10)
    rf, m = _given_fit(st)
    Z2 = se3.make(se3.rot([0, 0, 1], 0.3) @ st.Z[:3, :3], st.Z[:3, 3] + [0.05, 0.02, 0.0])
    new = _data(rng, 8, X=st.X, Z=Z2)
    assert V.validate(None, new.base_T_gripper, new.cam_T_target, model=m).p_value < 1e-6
    v = V.validate(None, new.base_T_gripper, new.cam_T_target, model=m, target_moved=True)
    assert v.dof == 6 * 8 - 6
    assert se3.pose_error(v.Z_new[None], Z2[None])[1][0] < 5.0           # mm: Z re-estimated
    assert v.p_value > 1e-4


def test_cross_validation_in_calibration_and_file(tmp_path, rng):
    st = _data(rng, 10)
    cal = _calibrate(st.base_T_gripper, st.cam_T_target)
    cv = cal.cross_validation
    assert cv["n_stations"] == 10 and len(cv["rotation_deg"]["per_station"]) == 10
    assert "leave-one-out" in cal.summary()
    path = tmp_path / "r.yaml"
    handeye.io.write_result(cal, path)
    back = handeye.io.load_calibration(path)
    assert back.cross_validation["verdict"] == cv["verdict"]
    new = _data(rng, 5, X=st.X, Z=st.Z)
    a = V.validate(cal, new.base_T_gripper, new.cam_T_target)
    b = V.validate(back, new.base_T_gripper, new.cam_T_target)
    assert a.statistic == pytest.approx(b.statistic, rel=1e-9)
    assert a.p_value == pytest.approx(b.p_value, rel=1e-9)
    # a hostile cross_validation section is refused naming the field
    text = path.read_text().replace("p_station:", "p_station_x:", 1)
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    with pytest.raises(InputFileError, match="cross_validation.p_station"):
        handeye.io.load_calibration(bad)


def test_robust_calibration_cross_validates_its_inliers(rng):
    st = _data(rng, 12)
    C = st.cam_T_target.copy()
    C[3, :3, 3] += [0.05, 0.0, 0.0]
    cal = _calibrate(st.base_T_gripper, C, robust=True)
    assert not cal.inliers[3]
    assert 4 not in cal.cross_validation["stations"] and len(cal.cross_validation["stations"]) == 11


def test_compare_laws(rng):
    st = _data(rng, 10)
    a = _calibrate(st.base_T_gripper, st.cam_T_target)
    st2 = _data(rng, 10, X=st.X, Z=st.Z)
    b = _calibrate(st2.base_T_gripper, st2.cam_T_target)
    same = V.compare(a, a)
    assert same.blocks["X"]["statistic"] == pytest.approx(0.0, abs=1e-12) and not same.moved
    ab, ba = V.compare(a, b), V.compare(b, a)
    assert ab.blocks["X"]["statistic"] == pytest.approx(ba.blocks["X"]["statistic"], rel=1e-9)
    Xm = se3.make(st.X[:3, :3], st.X[:3, 3] + [0.02, 0.0, 0.0])
    st3 = _data(rng, 10, X=Xm, Z=st.Z)
    c = _calibrate(st3.base_T_gripper, st3.cam_T_target)
    far = V.compare(a, c)
    assert far.moved and "MOVED" in far.summary()
    assert far.blocks["X"]["translation_mm"] == pytest.approx(20.0, abs=3.0)
    assert not far.blocks["Z"]["p_value"] < 1e-6
    with pytest.raises(HandEyeError, match="no covariance"):
        V.compare(a, _calibrate(st.base_T_gripper, st.cam_T_target, refine=False))


def test_touch(rng):
    st = _data(rng, 10)
    cal = _calibrate(st.base_T_gripper, st.cam_T_target)
    G = st.base_T_gripper[:3]
    pb = np.array([[0.1, 0.0, 0.0], [0.0, 0.05, 0.0], [0.02, -0.03, 0.01]])
    pb = pb @ st.Z[:3, :3].T + st.Z[:3, 3]                      # points on the target, base frame
    cam = se3.inv(G @ st.X)
    pc = np.einsum("kab,kb->ka", cam[:, :3, :3], pb) + cam[:, :3, 3]
    t = V.touch(cal, pb, pc, base_T_gripper=G, camera_point_cov=1e-4)
    assert t.distance_mm.max() < 10 and (t.bound_mm > 0).all()
    # a camera point 30 mm off is far beyond every bound
    off = V.touch(cal, pb, pc + [0.03, 0, 0], base_T_gripper=G, camera_point_cov=1e-4)
    assert not off.consistent and off.p_value < 1e-6
    # the tool tip from flange poses and a TCP gives the same robot points
    tcp = np.array([0.0, 0.0, 0.15])
    Gt = np.stack([se3.make(np.eye(3), p - tcp) for p in pb])
    t2 = V.touch(cal, None, pc, base_T_gripper=G, camera_point_cov=1e-4, tcp=tcp, touch_pose=Gt)
    assert np.allclose(t2.error_mm, t.error_mm)
    with pytest.raises(UsageError):
        V.touch(cal, pb, pc)                                   # eye-in-hand needs the robot pose
    with pytest.raises(HandEyeError, match="point 2"):
        V.touch(cal, pb, np.array([pc[0], [np.nan, 0, 0], pc[2]]), base_T_gripper=G)


def test_camera_point_from_pixel():
    from handeye.vision.intrinsics import Intrinsics

    intr = Intrinsics(K=[[600, 0, 320], [0, 610, 240], [0, 0, 1]])
    p = np.array([[0.1, -0.05, 0.8], [0.0, 0.0, 0.5]])
    uv = np.column_stack([600 * p[:, 0] / p[:, 2] + 320, 610 * p[:, 1] / p[:, 2] + 240])
    assert np.allclose(V.camera_point_from_pixel(uv, p[:, 2], intr), p)
    with pytest.raises(HandEyeError, match="depth"):
        V.camera_point_from_pixel(uv, [0.8, -1.0], intr)


def test_hostile_inputs(rng):
    st = _data(rng, 8)
    cal = _calibrate(st.base_T_gripper, st.cam_T_target)
    new = _data(rng, 4, X=st.X, Z=st.Z)
    with pytest.raises(HandEyeError, match="robot poses but"):
        V.validate(cal, new.base_T_gripper, new.cam_T_target[:3])
    bad = new.cam_T_target.copy()
    bad[2, 0, 3] = np.nan
    with pytest.raises(HandEyeError, match=r"cam_T_target\[2\]"):
        V.validate(cal, new.base_T_gripper, bad)
    with pytest.raises(HandEyeError, match="not refined"):
        V.validate(_calibrate(st.base_T_gripper, st.cam_T_target, refine=False), new.base_T_gripper, new.cam_T_target)
    given = _calibrate(st.base_T_gripper, st.cam_T_target, noise=TRUE)
    assert V.validate(given, new.base_T_gripper, new.cam_T_target).dof_noise is None
    given.noise = {"model": "given", "level": "given"}          # a given noise per station is not recorded
    with pytest.raises(HandEyeError, match="noise was given"):
        V.model_of(given)
    with pytest.raises(HandEyeError):
        V.validate(cal, new.base_T_gripper[:1], new.cam_T_target[:1], target_moved=True)


def test_change_statistic_laws():
    """The part of the new-station statistic that a change of the calibration explains (T):
    with the true noise given, its p-values are uniform on consistent data (KS at 1e-4 over 150
    data sets), it catches a camera moved by 2 mm / 0.2 deg far more often than the summed
    statistic Q alone (a move of 0.75 mm / 0.075 deg, whose non-centrality lies on 12 instead of
    36 dof: measured 0.55-0.70 against 0.33-0.45 at four seed offsets), the verdict that
    combines both keeps its level, and the suggested change of X covers the true move at 95 %
    (Mahalanobis under X_change_cov; 150 data sets, SE 0.018: outside 0.87-0.995 has p < 1e-4)."""
    from scipy.stats import chi2

    rng = seeded(153)
    p_ch, p_comb, caught_q, caught_t, caught, inside = [], [], [], [], [], []
    for _ in range(150):
        st = _data(rng, 8)
        rf, m = _given_fit(st)
        new = _data(rng, 6, X=st.X, Z=st.Z)
        v = V.validate(None, new.base_T_gripper, new.cam_T_target, model=m)
        assert v.dof == 36 and v.dof_change == 12
        p_ch.append(v.p_change)
        p_comb.append(v.p_value)
        assert min(v.p_all, v.p_change) <= v.p_value <= min(1.0, 2 * min(v.p_all, v.p_change)) + 1e-12
        a, d = rng.normal(size=3), rng.normal(size=3)
        dtheta, dt = np.radians(0.075) * a / np.linalg.norm(a), 0.00075 * d / np.linalg.norm(d)
        Xm = se3.make(se3.exp_so3(dtheta) @ st.X[:3, :3], st.X[:3, 3] + dt)
        mv = _data(rng, 6, X=Xm, Z=st.Z)
        w = V.validate(None, mv.base_T_gripper, mv.cam_T_target, model=m)
        caught_q.append(w.p_all < 0.05)
        caught_t.append(w.p_change < 0.05)
        caught.append(not w.consistent)
        e = w.X_change - np.concatenate([dtheta, dt])
        inside.append(e @ np.linalg.solve(w.X_change_cov, e) < chi2.ppf(0.95, 6))
    assert kstest(p_ch, "uniform").pvalue > 1e-4
    assert kstest(p_comb, "uniform").pvalue > 1e-4
    assert np.mean(caught_t) > np.mean(caught_q) + 0.1
    assert np.mean(caught) >= np.mean(caught_q)
    assert 0.87 < np.mean(inside) < 0.995


def test_change_reported(rng):
    """A large camera move: the verdict says so, and the file and summary give the suggested
    change of X next to what an unchanged X stays below."""
    st = _data(rng, 10)
    rf, m = _given_fit(st)
    from scipy.stats import chi2

    st = _data(rng, 10)
    rf, m = _given_fit(st)
    dtheta, dt = np.radians(0.5) * np.array([1.0, 2.0, 3.0]) / np.sqrt(14.0), np.array([0.012, 0.0, 0.0])
    Xm = se3.make(se3.exp_so3(dtheta) @ st.X[:3, :3], st.X[:3, 3] + dt)
    mv = _data(rng, 8, X=Xm, Z=st.Z)
    v = V.validate(None, mv.base_T_gripper, mv.cam_T_target, model=m)
    d = v.to_dict()
    assert not v.consistent and v.p_value < 1e-6
    e = v.X_change - np.concatenate([dtheta, dt])
    assert e @ np.linalg.solve(v.X_change_cov, e) < chi2.isf(1e-5, 6)
    c = d["X_change"]
    assert c["rotation_deg"] > 3 * c["bound_95_rotation_deg"] and c["translation_mm"] > 3 * c["bound_95_translation_mm"]
    assert set(d["test"]["parts"]) == {"all", "calibration_change"}
    assert "suggest X changed by" in v.summary()
    # one new station: T is all of Q (6 dof), and the change of X is not determined
    one = V.validate(None, mv.base_T_gripper[:1], mv.cam_T_target[:1], model=m)
    assert one.dof_change == 6 and one.statistic_change == pytest.approx(one.statistic, rel=1e-6)
    assert one.p_value == pytest.approx(one.p_all, rel=1e-9)


def _scara(rng, n, X=None, Z=None):
    st = simulate.planar_stations(rng, n, X=X, Z=Z)
    return simulate.add_pnp_noise(rng, st, sensor_rot=SR, sensor_trans=ST, robot_rot=np.radians(0.02),
                                  robot_trans=2e-4)


def test_reduced_calibrations_are_validated_on_what_they_estimate():
    """calibrate(dof=4) holds X's position along the robot's axis at the given value: validate,
    compare and the leave-one-out test work on the 11 estimated directions (the given one has
    zero variance; compare used to raise LinAlgError on it), keep their level (consistent SCARA
    data pass; 24 data sets, below 17 passes has p < 1e-4 at a true rate of 0.95), catch a camera
    moved by 3 mm / 0.3 deg, and never suggest a change along the given direction."""
    rng = seeded(154)
    ok, caught, same, moved = [], [], [], []
    for k in range(24):
        st = _scara(rng, 10)
        z = float(st.X[2, 3])
        cal = _calibrate(st.base_T_gripper, st.cam_T_target, dof=4, camera_z=z)
        assert cal.cross_validation["test"]["p_value"] >= 0.0
        m = V.model_of(cal)
        assert m.basis.shape == (12, 11) and abs(m.cov[5, 5]) < 1e-20 and m.dof == 6 * 10 - 11
        new = _scara(rng, 8, X=st.X, Z=st.Z)
        v = V.validate(cal, new.base_T_gripper, new.cam_T_target, model=m, draws=100, seed=k)
        assert v.dof_change == 11 and abs(v.X_change[5]) < 1e-12
        ok.append(v.consistent)
        a, d = rng.normal(size=3), rng.normal(size=2)
        Xm = se3.make(se3.exp_so3(np.radians(0.3) * a / np.linalg.norm(a)) @ st.X[:3, :3],
                      st.X[:3, 3] + np.r_[0.003 * d / np.linalg.norm(d), 0.0])
        mv = _scara(rng, 8, X=Xm, Z=st.Z)
        caught.append(not V.validate(cal, mv.base_T_gripper, mv.cam_T_target, model=m, draws=100, seed=k).consistent)
        if k % 2 == 0:
            again = _scara(rng, 10, X=st.X, Z=st.Z)
            dr = V.compare(cal, _calibrate(again.base_T_gripper, again.cam_T_target, dof=4, camera_z=z), draws=100,
                           seed=k)
            assert dr.blocks["X"]["dof"] == 5 and dr.blocks["X"]["given_directions"]["dof_not_tested"] == 1
            same.append(not dr.moved)
            mv2 = _scara(rng, 10, X=Xm, Z=st.Z)
            moved.append(V.compare(cal, _calibrate(mv2.base_T_gripper, mv2.cam_T_target, dof=4, camera_z=z),
                                   draws=100, seed=k).moved)
    assert np.sum(ok) >= 17 and np.sum(same) >= 8                  # 12 pairs: below 8 has p < 1e-4
    assert np.mean(caught) >= 0.75 and np.mean(moved) >= 0.6


def test_model_without_pose_noise_is_at_the_calibrations_own_X(rng):
    """A calibration without a pose-level noise model (from images): the noise is estimated from
    its stations, but the model - what validate and compare test - is at the calibration's own X
    and Z, not at the pose-level refit's."""
    import dataclasses

    st = _data(rng, 10)
    cal = _calibrate(st.base_T_gripper, st.cam_T_target)
    X = se3.make(se3.rot([0, 0, 1], 1e-3) @ cal.X[:3, :3], cal.X[:3, 3] + 1e-4)   # not the pose-level optimum
    img = dataclasses.replace(cal, X=X, noise={})
    m = V.model_of(img)
    assert np.array_equal(m.X, X) and np.array_equal(m.Z, cal.Z)
    assert "estimated from the calibration's stations" in m.source
