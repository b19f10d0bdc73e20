"""The image path models robot pose error (issue 10, item 1): laws on synthetic pixels.

Pixels are projected exactly from the true poses and perturbed by Gaussian noise; the robot poses
handed to the refinement carry per-station errors.  The refinement with the robot taken as exact
(the model before) forces that error into X and its covariance ignores it; the refinement with
the robot error estimated must cover the truth at the nominal rate.
"""

import numpy as np
import pytest

pytest.importorskip("cv2")

from conftest import seeded  # noqa: E402
from test_vision_intrinsics import _fd  # noqa: E402
from handeye import se3  # noqa: E402
from handeye.noise import perturb  # noqa: E402
from handeye.refinement import Noise  # noqa: E402
from handeye.vision import intrinsics as I  # noqa: E402
from handeye.vision.pnp import pose_jacobian  # noqa: E402
from handeye.result import norm_bound  # noqa: E402
from handeye.vision.refine_reprojection import (  # noqa: E402
    _correct,
    refine_reprojection,
    reprojection_jacobian,
)
from handeye.vision.render import default_camera, visible_stations  # noqa: E402
from handeye.vision.targets import Detection, parse_target  # noqa: E402

INTR = default_camera()
BOARD = parse_target("chessboard:9x6:0.025")
ROBOT_ROT, ROBOT_TRANS, PIXEL = np.radians(0.05), 1e-3, 0.3


def synthetic(rng, n, *, robot=True, setup="eye_in_hand"):
    """Stations, pixel detections from the true poses, and the robot poses as reported."""
    st = visible_stations(rng, n, BOARD, INTR, setup=setup)
    P = np.einsum("nij,mj->nmi", st.cam_T_target[:, :3, :3], BOARD.points) + st.cam_T_target[:, None, :3, 3]
    uv = INTR.project(P)
    dets = [Detection(BOARD.ids, u + rng.normal(scale=PIXEL, size=u.shape), BOARD.points) for u in uv]
    G = perturb(rng, st.base_T_gripper, ROBOT_ROT, ROBOT_TRANS) if robot else st.base_T_gripper.copy()
    return st, dets, G


def _err(fit, X):
    return np.concatenate([se3.log_so3(X[:3, :3] @ fit.X[:3, :3].T), X[:3, 3] - fit.X[:3, 3]])


def test_robot_jacobian_matches_finite_differences():
    rng = seeded(31)
    for setup in ("eye_in_hand", "eye_to_hand"):
        st, dets, G = synthetic(rng, 3, setup=setup)
        obj, idx = dets[0].object_points, np.zeros(len(dets[0]), int)
        X, Z = st.X, st.Z

        def pix(d):
            Gc = _correct(G[:1], d[None])
            H = se3.inv(Gc) if setup == "eye_in_hand" else Gc
            return reprojection_jacobian(X, Z, H, INTR, obj, idx)[0].ravel()

        H = se3.inv(G[:1]) if setup == "eye_in_hand" else G[:1]
        J = reprojection_jacobian(X, Z, H, INTR, obj, idx, robot=setup)[3].reshape(-1, 6)
        eps = 1e-7
        num = np.stack([(pix(eps * e) - pix(-eps * e)) / (2 * eps) for e in np.eye(6)], -1)
        assert np.allclose(J, num, rtol=1e-5, atol=1e-3 * np.abs(num).max()), setup


def test_covariance_includes_robot_error_and_covers():
    """95 % bounds with the robot error estimated hold the truth at about the nominal rate; with
    the robot taken as exact they almost never do (its error is forced into X).  The coverage
    itself, over many more trials of rendered images, is measured in benchmarks/bench_vision.py
    (docs/benchmarks.md, "vision"); here the law at 20 trials."""
    rng = seeded(32)
    trials = 20
    hit_new, hit_old, err_new, err_old = [], [], [], []
    for _ in range(trials):
        st, dets, G = synthetic(rng, 10)
        X0, Z0 = perturb(rng, st.X, 0.01, 0.005), perturb(rng, st.Z, 0.01, 0.005)
        for fit, hits, errs in ((refine_reprojection(G, dets, INTR, X0, Z0, station_tests_on=False), hit_new, err_new),
                                (refine_reprojection(G, dets, INTR, X0, Z0, robot_noise="exact"), hit_old, err_old)):
            d = _err(fit, st.X)
            hits.append(np.linalg.norm(d[:3]) <= norm_bound(fit.cov_X[:3, :3], 0.95, fit.dof) and
                        np.linalg.norm(d[3:]) <= norm_bound(fit.cov_X[3:, 3:], 0.95, fit.dof))
            errs.append(np.linalg.norm(d[3:]))
    # both bounds hold with probability about 0.9 for a correct covariance: fewer than 12 of 20
    # then has probability 6e-5.  The exact-robot covariance is far too small (~0 %; more than 6
    # of 20 has probability 3e-5 even at a rate of 0.05).
    assert np.mean(hit_new) >= 0.6, np.mean(hit_new)
    assert np.mean(hit_old) <= 0.3, np.mean(hit_old)
    # and modelling the robot error makes X itself better
    assert np.median(err_new) < 0.8 * np.median(err_old)


def test_variance_components_are_recovered_and_tests_say_which_side():
    rng = seeded(33)
    sr, st_, sp = [], [], []
    for _ in range(12):
        st, dets, G = synthetic(rng, 12)
        fit = refine_reprojection(G, dets, INTR, st.X, st.Z, station_tests_on=False)
        sr.append(fit.robot_sigma[0])
        st_.append(fit.robot_sigma[1])
        sp.append(fit.sigma_px)
        c = fit.consistency
        assert not c["robot_fits"] and c["p_value"] < 1e-6
        assert "robot side carries the error" in c["verdict"] and "estimated from the data" in c["verdict"]
        assert fit.noise_description()["sigmas"]["robot_trans"] == pytest.approx(fit.robot_sigma[1])
        assert fit.cov_X.shape == (6, 6) and np.all(np.linalg.eigvalsh(fit.cov_X) > 0)
    assert abs(np.median(sp) / PIXEL - 1) < 0.05
    assert abs(np.median(st_) / ROBOT_TRANS - 1) < 0.3
    assert abs(np.median(sr) / ROBOT_ROT - 1) < 0.4


def test_exact_robot_is_found_exact_and_changes_little():
    """Without robot error the F test accepts (its false-alarm rate is 1e-3), the robot components
    are estimated near zero, and X is as good as with the exact-robot model."""
    rng = seeded(34)
    rejections, e_new, e_old, ratios = 0, [], [], []
    for _ in range(8):
        st, dets, G = synthetic(rng, 8, robot=False)
        new = refine_reprojection(G, dets, INTR, st.X, st.Z, station_tests_on=False)
        old = refine_reprojection(G, dets, INTR, st.X, st.Z, robot_noise="exact")
        rejections += not new.consistency["robot_fits"]
        d = _err(new, old.X)
        assert d @ np.linalg.solve(old.cov_X, d) < 6.0            # less than a typical error apart
        ratio = np.sqrt(np.diag(new.cov_X) / np.diag(old.cov_X))
        assert np.all(ratio > 0.95), ratio          # never claims more than pixel noise allows
        ratios.append(ratio.max())                  # a robot level estimated > 0 by chance widens it
        assert "fit the images within the pixel noise" in new.consistency["verdict"] or not new.consistency["robot_fits"]
        e_new.append(np.linalg.norm(_err(new, st.X)[3:]))
        e_old.append(np.linalg.norm(_err(old, st.X)[3:]))
    assert rejections <= 1
    assert np.median(ratios) < 1.5, ratios
    assert np.median(e_new) <= 1.25 * np.median(e_old)


def test_given_robot_noise_is_used_and_validated():
    rng = seeded(35)
    st, dets, G = synthetic(rng, 8)
    fit = refine_reprojection(G, dets, INTR, st.X, st.Z, robot_noise=Noise(robot_rot=ROBOT_ROT, robot_trans=ROBOT_TRANS),
                              station_tests_on=False)
    assert fit.robot_model == "given" and fit.robot_sigma == pytest.approx((ROBOT_ROT, ROBOT_TRANS))
    assert not fit.variance_components["robot_rot"]["estimated"] and fit.variance_components["pixel"]["estimated"]
    exact = refine_reprojection(G, dets, INTR, st.X, st.Z, robot_noise=Noise(robot_rot=0.0, robot_trans=0.0))
    assert exact.robot_model == "exact" and exact.robot_sigma is None
    from handeye.errors import HandEyeError

    with pytest.raises(HandEyeError, match="both robot_rot and robot_trans"):
        refine_reprojection(G, dets, INTR, st.X, st.Z, robot_noise=Noise(robot_rot=0.001, robot_trans=0.0))
    with pytest.raises(HandEyeError, match="robot_noise must be one of"):
        refine_reprojection(G, dets, INTR, st.X, st.Z, robot_noise="sometimes")


def test_pose_and_handeye_jacobians_use_left_perturbations():
    rng = seeded(0)
    intr = I.Intrinsics([[600, 0, 320], [0, 600, 240], [0, 0, 1]], [-0.1, 0.02, 0, 0])
    obj = rng.uniform(-0.1, 0.1, (5, 3)) * [1, 1, 0]
    C = se3.make(se3.rot([1, 2, 3], 0.4), [0.01, 0.02, 0.5])

    def moved(T, d):
        return se3.make(se3.exp_so3(d[:3]) @ T[:3, :3], T[:3, 3] + d[3:])
    _, J = pose_jacobian(intr, obj, C)
    num = _fd(lambda d: pose_jacobian(intr, obj, moved(C, d))[0].ravel(), np.zeros(6))
    assert np.allclose(J.reshape(-1, 6), num, rtol=1e-5, atol=1e-3)
    X = se3.make(se3.rot([0, 1, 1], 0.5), [0.03, -0.05, 0.1])
    Z = se3.make(se3.rot([1, 0, 1], 1.0), [0.5, 0.2, 0.1])
    H = se3.inv(Z @ se3.inv(C) @ se3.inv(X))[None]       # one station with cam_T_target = C
    idx = np.zeros(len(obj), int)
    _, Jh, _ = reprojection_jacobian(X, Z, H, intr, obj, idx, with_intrinsics=True)

    def f(d):
        i2 = intr.with_params(intr.params + d[12:])
        return reprojection_jacobian(moved(X, d[:6]), moved(Z, d[6:12]), H, i2, obj, idx)[0].ravel()
    num = _fd(f, np.zeros(12 + intr.params.size))
    assert np.allclose(Jh.reshape(len(obj) * 2, -1), num, rtol=1e-5, atol=1e-3)


def test_reprojection_refinement_is_consistent_with_its_covariance():
    """Synthetic pixels with 0.3 px noise: X errors normalized by the covariance are chi^2(6)."""
    rng = seeded(7)
    intr = default_camera()
    t = parse_target("chessboard:9x6:0.025")
    st = visible_stations(rng, 8, t, intr)
    P = np.einsum("nij,mj->nmi", st.cam_T_target[:, :3, :3], t.points) + st.cam_T_target[:, None, :3, 3]
    uv = intr.project(P)
    chi2, errs = [], []
    for _ in range(25):
        dets = [Detection(t.ids, u + rng.normal(scale=0.3, size=u.shape), t.points) for u in uv]
        X0 = perturb(rng, st.X, 0.01, 0.005)
        Z0 = perturb(rng, st.Z, 0.01, 0.005)
        fit = refine_reprojection(st.base_T_gripper, dets, intr, X0, Z0)
        assert fit.converged
        d = np.concatenate([se3.log_so3(st.X[:3, :3] @ fit.X[:3, :3].T), st.X[:3, 3] - fit.X[:3, 3]])
        chi2.append(d @ np.linalg.solve(fit.cov_X, d))
        errs.append(se3.pose_error(fit.X, st.X))
        assert abs(fit.sigma_px - 0.3) < 0.03
    assert 3.5 < np.mean(chi2) < 9.5, np.mean(chi2)
    assert np.median([e[1] for e in errs]) < 0.5


def test_diverged_variance_components_raise_a_handeye_error_not_a_traceback():
    """A robot component driven to zero makes the Helmert system infinite (seen on a leave-one-out
    subset at seed offset 1000): a HandEyeError (caught by the leave-one-out test), never nnls's
    ValueError."""
    import numpy as np
    import pytest

    from handeye.errors import HandEyeError
    from handeye.vision.refine_reprojection import _helmert

    Npix = np.eye(12)
    prior = np.r_[np.zeros(6), np.full(6, np.inf)]
    Ninv = np.eye(12)
    cols = (np.arange(6, 9), np.arange(9, 12))
    with pytest.raises(HandEyeError, match="variance components diverged"):
        _helmert(Npix, prior, Ninv, cols, (20, 3, 3), (1.0, 1.0, 1.0), (True, True, True))
