"""Laws every registered AX = XB solver must obey (DESIGN.md, "Solvers").

Parametrized over ``handeye.solvers.names()``: a solver added to the registry is tested here
without further work.  Solvers with a documented restriction that a law's data violate declare
it in ``RESTRICTED`` with the error they must raise instead.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from conftest import seeded
import handeye
from handeye import se3, simulate
from handeye.noise import perturb
from handeye.errors import DegenerateMotionError, HandEyeError, SolverError
from handeye.motions import motions_from_poses
from handeye.solvers.zhuang_roth import TAN_LIMIT

METHODS = handeye.solvers.names()
#: method -> error it raises on data that contain motions at exactly 180 degrees.
RESTRICTED_HALF_TURN: dict[str, type] = {"shiu_ahmad": HandEyeError}
#: methods that may raise (never return garbage) when X's own rotation is near 180 degrees.
RESTRICTED_X_NEAR_PI: dict[str, type] = {"zhuang_roth_tan": SolverError}


def motions_for(rng, X, n=12, angle=None):
    """Exact motions B (random, or all with the given angle) and A = X B X^-1."""
    if angle is None:
        B = se3.random_poses(rng, n, translation_scale=0.3)
    else:
        B = se3.make(se3.rot(rng.normal(size=(n, 3)), np.full(n, angle)), rng.normal(scale=0.3, size=(n, 3)))
    A = X @ B @ se3.inv(X)
    return A, B


def near_pi_X(rng):
    return se3.make(se3.rot(rng.normal(size=3), np.pi - 1e-7), rng.normal(scale=0.1, size=3))


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_exact_data_recover_X(method, seed):
    rng = seeded(seed)
    X = simulate.random_transform(rng)
    A, B = motions_for(rng, X)
    X_est = handeye.solve_axxb(A, B, method=method)
    r, t = se3.pose_error(X_est, X)
    assert r < 1e-9 * 57.3 and t < 1e-9 * 1000, (r, t)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("setup", ["eye_in_hand", "eye_to_hand"])
def test_calibrate_recovers_X_and_Z(method, setup):
    rng = seeded(3)
    st = simulate.stations(rng, 10, setup=setup)
    if method in RESTRICTED_X_NEAR_PI and np.tan(se3.rotation_angle(st.X[:3, :3]) / 2) > TAN_LIMIT:
        # the documented restriction (X within ~1.1 deg of 180): it must raise, never answer;
        # simulate's eye-to-hand X is there at seed offset 2000 (179.7 deg)
        with pytest.raises(RESTRICTED_X_NEAR_PI[method]):
            handeye.calibrate(st.base_T_gripper, st.cam_T_target, setup=setup, method=method)
        return
    res = handeye.calibrate(st.base_T_gripper, st.cam_T_target, setup=setup, method=method)
    assert max(se3.pose_error(res.X, st.X)) < 1e-7
    assert max(se3.pose_error(res.Z, st.Z)) < 1e-7
    assert res.residual_trans_mm.max() < 1e-6


@pytest.mark.parametrize("method", METHODS)
def test_station_order_does_not_matter(method):
    rng = seeded(4)
    st = simulate.add_noise(rng, simulate.stations(rng, 12), robot_rot=1e-3, robot_trans=1e-3,
                            sensor_rot=2e-3, sensor_trans=2e-3)
    res = handeye.calibrate(st.base_T_gripper, st.cam_T_target, method=method)
    perm = rng.permutation(12)
    res_p = handeye.calibrate(st.base_T_gripper[perm], st.cam_T_target[perm], method=method)
    np.testing.assert_allclose(res_p.X, res.X, atol=1e-9)
    np.testing.assert_allclose(res_p.residual_trans_mm, res.residual_trans_mm[perm], atol=1e-6)


@pytest.mark.parametrize("method", METHODS)
def test_swapping_A_and_B_gives_inverse(method):
    rng = seeded(5)
    X = simulate.random_transform(rng)
    A, B = motions_for(rng, X)
    X_ab = handeye.solve_axxb(A, B, method=method)
    X_ba = handeye.solve_axxb(B, A, method=method)
    np.testing.assert_allclose(X_ba @ X_ab, np.eye(4), atol=1e-9)


@pytest.mark.parametrize("method", METHODS)
def test_exact_half_turn_motions(method):
    rng = seeded(6)
    X = simulate.random_transform(rng)
    A1, B1 = motions_for(rng, X, n=6, angle=np.pi)
    A2, B2 = motions_for(rng, X, n=4)
    A, B = np.concatenate([A1, A2]), np.concatenate([B1, B2])
    if method in RESTRICTED_HALF_TURN:
        with pytest.raises(RESTRICTED_HALF_TURN[method]):
            handeye.solve_axxb(A, B, method=method)
        return
    r, t = se3.pose_error(handeye.solve_axxb(A, B, method=method), X)
    assert r < 1e-8 and t < 1e-6


HALF_TURN_STATIONS = {
    # three stations: half-turns about x and y (and z = x y) from the first; four rotation
    # solutions fit exactly (X times the Klein group), the lever arms pick the true one
    "I,Rx,Ry": ("", "x", "y"),
    # repeated stations: motions that do not rotate carry no axis
    "I,Rx,Ry,Rz,I,Rx": ("", "x", "y", "z", "", "x"),
    # one general motion and half-turns about axes perpendicular to it
    "I,Rz(60),Rx,Ry": ("", "z60", "x", "y"),
}


def _station_rotations(names):
    axes = {"x": [1.0, 0, 0], "y": [0, 1.0, 0], "z": [0, 0, 1.0]}
    return np.array([np.eye(3) if not n else se3.rot(np.array(axes[n[0]]), np.radians(float(n[1:] or 180)))
                     for n in names])


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("case", list(HALF_TURN_STATIONS))
def test_half_turn_stations_are_solved_exactly_with_every_pairing(method, case):
    """Stations whose motions are all 0 or 180 degrees (Zhuang & Roth's Table I setting) but whose
    translations fix X: exact with every method and pairing, for either setup and any X."""
    rng = seeded(13)
    for setup in ("eye_in_hand", "eye_to_hand"):
        for _ in range(3):
            X, Z = simulate.random_transform(rng), simulate.random_transform(rng)
            names = HALF_TURN_STATIONS[case]
            robot = se3.make(_station_rotations(names), rng.normal(scale=0.3, size=(len(names), 3)))
            hand = robot if setup == "eye_in_hand" else se3.inv(robot)
            cam_T_target = se3.inv(X) @ se3.inv(hand) @ Z
            for pairing in ("all", "reference", "consecutive"):
                if method in RESTRICTED_HALF_TURN:
                    with pytest.raises(RESTRICTED_HALF_TURN[method]):
                        handeye.calibrate(robot, cam_T_target, setup=setup, method=method, pairing=pairing)
                    continue
                # the rotations alone admit X and Rot(e, pi) X for the coordinate axes e (robot
                # side); a method restricted near 180 degrees may reach any of them and must
                # raise, never answer, when one is there
                rivals = [X[:3, :3]] + [se3.rot(e, np.pi) @ X[:3, :3] for e in np.eye(3)]
                if method in RESTRICTED_X_NEAR_PI and max(np.tan(se3.rotation_angle(R) / 2) for R in rivals) > TAN_LIMIT:
                    try:
                        res = handeye.calibrate(robot, cam_T_target, setup=setup, method=method, pairing=pairing)
                    except RESTRICTED_X_NEAR_PI[method]:
                        continue
                else:
                    res = handeye.calibrate(robot, cam_T_target, setup=setup, method=method, pairing=pairing)
                r, t = se3.pose_error(res.X, X)
                assert r < 1e-7 and t < 1e-6, (setup, pairing, r, t)


@pytest.mark.parametrize("method", METHODS)
def test_noisy_motions_near_half_turn_are_as_good_as_others(method):
    """Motions at 178-182 degrees (axes flipping with noise) are as accurate as 90-degree ones.

    A method with the documented half-turn restriction must raise on every such trial rather
    than return a number, and be accurate on the trials it does solve."""
    rng = seeded(7)
    errors = {}
    for label, angles in (("near_pi", (np.pi - 0.035, np.pi + 0.035)), ("ninety", (np.pi / 2 - 0.035, np.pi / 2 + 0.035))):
        err = []
        for _ in range(30):
            X = simulate.random_transform(rng)
            n = 10
            B = se3.make(se3.rot(rng.normal(size=(n, 3)), rng.uniform(*angles, n)), rng.normal(scale=0.3, size=(n, 3)))
            A = X @ B @ se3.inv(X)
            A = perturb(rng, A, 1e-3, 1e-4)
            B = perturb(rng, B, 1e-3, 1e-4)
            try:
                err.append(se3.pose_error(handeye.solve_axxb(A, B, method=method), X)[0])
            except HandEyeError as e:
                if method not in RESTRICTED_HALF_TURN or not isinstance(e, RESTRICTED_HALF_TURN[method]):
                    raise
        errors[label] = np.median(err) if err else 0.0
    if method in RESTRICTED_HALF_TURN:
        assert errors["ninety"] < 0.5, errors  # what it does solve, it solves well
        return
    assert errors["near_pi"] < 2.0 * errors["ninety"] + 1e-3, errors


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("angle", [np.pi - 1e-7, np.pi - 1e-3, np.pi])
def test_X_near_half_turn(method, angle):
    rng = seeded(8)
    X = se3.make(se3.rot(rng.normal(size=3), angle), rng.normal(scale=0.1, size=3))
    A, B = motions_for(rng, X)
    try:
        X_est = handeye.solve_axxb(A, B, method=method)
    except HandEyeError as e:
        if method in RESTRICTED_X_NEAR_PI and isinstance(e, RESTRICTED_X_NEAR_PI[method]):
            return
        raise
    r, t = se3.pose_error(X_est, X)
    assert r < 1e-7 and t < 1e-5, (r, t)


@pytest.mark.parametrize("method", METHODS)
def test_parallel_axes_raise(method):
    rng = seeded(9)
    X = simulate.random_transform(rng)
    B = se3.make(se3.rot(np.tile([0.0, 0.0, 1.0], (5, 1)), rng.uniform(0.3, 2.0, 5)), rng.normal(size=(5, 3)))
    A = X @ B @ se3.inv(X)
    with pytest.raises(DegenerateMotionError) as info:
        handeye.solve_axxb(A, B, method=method)
    assert info.value.condition == "parallel_axes"
    np.testing.assert_allclose(np.abs(info.value.unobservable_axis), np.abs(X[:3, :3] @ [0, 0, 1]), atol=1e-9)


@pytest.mark.parametrize("method", METHODS)
def test_pure_translations_and_single_motion_raise(method):
    rng = seeded(10)
    X = simulate.random_transform(rng)
    B = se3.make(np.tile(np.eye(3), (4, 1, 1)), rng.normal(size=(4, 3)))
    A = X @ B @ se3.inv(X)
    with pytest.raises(DegenerateMotionError, match="rotat"):
        handeye.solve_axxb(A, B, method=method)
    A, B = motions_for(rng, X, n=1)
    with pytest.raises(DegenerateMotionError, match="only 1 motion"):
        handeye.solve_axxb(A, B, method=method)


@pytest.mark.parametrize("method", METHODS)
def test_metres_and_millimetres_give_the_same_X(method):
    rng = seeded(11)
    st = simulate.add_noise(rng, simulate.stations(rng, 10), robot_rot=1e-3, robot_trans=1e-3,
                            sensor_rot=2e-3, sensor_trans=2e-3)
    A, B, _ = motions_from_poses(st.base_T_gripper, st.cam_T_target)
    X_m = handeye.solve_axxb(A, B, method=method)
    mm = np.diag([1.0, 1.0, 1.0, 1.0])
    A_mm, B_mm = A.copy(), B.copy()
    A_mm[:, :3, 3] *= 1000.0
    B_mm[:, :3, 3] *= 1000.0
    X_mm = handeye.solve_axxb(A_mm, B_mm, method=method) @ mm
    np.testing.assert_allclose(X_mm[:3, :3], X_m[:3, :3], atol=1e-9)
    np.testing.assert_allclose(X_mm[:3, 3] / 1000.0, X_m[:3, 3], atol=1e-9)


@pytest.mark.parametrize("method", METHODS)
def test_batched_equals_one_at_a_time(method):
    rng = seeded(12)
    X = simulate.random_transform(rng)
    As, Bs = zip(*[motions_for(rng, X, n=8) for _ in range(3)])
    A = perturb(rng, np.stack(As), 1e-3, 1e-3)
    B = np.stack(Bs)
    Xb = handeye.solve_axxb(A, B, method=method)
    for k in range(3):
        np.testing.assert_allclose(Xb[k], handeye.solve_axxb(A[k], B[k], method=method), atol=1e-9)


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


# ---- frame changes, inversions, duplicates, order, continuity (issue 13) -----------------------
#
# A X = X B is a statement about frames: re-expressing the robot motions in another gripper frame
# (A -> W A W^-1) or the sensor motions in another camera frame (B -> V B V^-1) must give
# X -> W X and X -> X V^-1.  An estimator that is a function of the geometry alone does this
# exactly on noisy data too.  Some published forms are not: they drop an equation (the scalar
# rows of q_A q_X = q_X q_B in Zhuang & Roth 1991 eq. (13) and Daniilidis 1999 eq. (31)), fix the
# units with a data-dependent length scale (Andreff 2001's joint system), or write the translation
# equations in the robot's frame (Shiu & Ahmad 1989, used by every method: a camera-frame
# translation t_V changes the residual by (R_X R_B - R_A R_X) R_V^T t_V, zero only for exact data).
# For those the law holds to first order in the noise, which is tested instead.

#: (side, kind) -> methods that obey the frame-change law only to first order in the noise.
FIRST_ORDER_FRAME: dict[tuple[str, str], set[str]] = {
    ("A", "rotation"): {"zhuang_roth", "zhuang_roth_tan", "daniilidis"},
    ("A", "rigid"): {"zhuang_roth", "zhuang_roth_tan", "daniilidis", "andreff"},
    ("B", "rotation"): {"zhuang_roth", "zhuang_roth_tan", "daniilidis"},
    ("B", "rigid"): set(METHODS),
}
#: first-order bound: a frame change moves X by at most this many noise sigmas per (1 + |t| m)
#: (zhuang_roth, zhuang_roth_tan, daniilidis, 5370 draws at sigma = 1e-6: median 0.16, 99.9 %
#: 0.84, largest 1.24; the tail falls by a decade per 0.2, so a draw passes 2.0 with p < 1e-8).
FIRST_ORDER_GAIN = 2.0
#: a 1e-9 perturbation of the data moves X by at most this many times 1e-9 (largest over 30 seed
#: offsets and every method: 2.2; a sign flip or branch switch would give ~1e6, the noise level).
CONTINUITY_GAIN = 20.0


def noisy_motions(rng, n=12, sigma=1e-3, X=None):
    """Motions turning 17 to 160 degrees (half turns have their own laws) with noise ``sigma``."""
    X = simulate.random_transform(rng) if X is None else X
    B = se3.make(se3.rot(rng.normal(size=(n, 3)), rng.uniform(0.3, 2.8, n)), rng.normal(scale=0.3, size=(n, 3)))
    A = X @ B @ se3.inv(X)
    return perturb(rng, A, sigma, sigma), perturb(rng, B, sigma, sigma)


def deviation(X1, X2):
    """Largest of the rotation angle (rad) and translation distance (m) between transforms."""
    r, t = se3.pose_error(X1, X2)
    return max(np.radians(r), t / 1000.0)


def solve_or_skip(A, B, method):
    """X, or None when the method raises its documented near-half-turn error for X."""
    try:
        return handeye.solve_axxb(A, B, method=method)
    except HandEyeError as e:
        if method in RESTRICTED_X_NEAR_PI and isinstance(e, RESTRICTED_X_NEAR_PI[method]):
            return None
        raise


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("side", ["A", "B"])
@pytest.mark.parametrize("kind", ["rotation", "rigid"])
def test_frame_change_equivariance(method, side, kind):
    """A -> W A W^-1 gives X -> W X; B -> V B V^-1 gives X -> X V^-1 (exactly, or to first order
    in the noise where the method's equations are written in one frame: FIRST_ORDER_FRAME)."""
    rng = seeded(30)
    first_order = method in FIRST_ORDER_FRAME[(side, kind)]
    sigma = 1e-6 if first_order else 1e-3
    done = 0
    for _ in range(6):
        A, B = noisy_motions(rng, sigma=sigma)
        T = se3.random_poses(rng, 1)[0]
        if kind == "rotation":
            T[:3, 3] = 0.0
        X0 = solve_or_skip(A, B, method)
        if side == "A":
            X1, expected = solve_or_skip(T @ A @ se3.inv(T), B, method), None if X0 is None else T @ X0
        else:
            X1, expected = solve_or_skip(A, T @ B @ se3.inv(T), method), None if X0 is None else X0 @ se3.inv(T)
        if X0 is None or X1 is None:
            continue
        done += 1
        dev = deviation(X1, expected)
        if first_order:
            assert dev < FIRST_ORDER_GAIN * sigma * (1 + np.linalg.norm(T[:3, 3])), dev
        else:
            assert dev < 1e-12, dev
    assert done >= 3


@pytest.mark.parametrize("method", METHODS)
def test_inverting_motions_leaves_X_unchanged(method):
    """(A_k, B_k) -> (A_k^-1, B_k^-1) is the same constraint: A^-1 X = X B^-1."""
    rng = seeded(31)
    for _ in range(3):
        A, B = noisy_motions(rng)
        X0 = handeye.solve_axxb(A, B, method=method)
        k = rng.random(len(A)) < 0.5
        A1, B1 = A.copy(), B.copy()
        A1[k], B1[k] = se3.inv(A[k]), se3.inv(B[k])
        assert deviation(handeye.solve_axxb(A1, B1, method=method), X0) < 1e-12


@pytest.mark.parametrize("method", METHODS)
def test_duplicated_motions_leave_X_unchanged(method):
    rng = seeded(32)
    for _ in range(3):
        A, B = noisy_motions(rng)
        X0 = handeye.solve_axxb(A, B, method=method)
        X2 = handeye.solve_axxb(np.concatenate([A, A]), np.concatenate([B, B]), method=method)
        assert deviation(X2, X0) < 1e-12


@pytest.mark.parametrize("method", METHODS)
def test_motion_order_does_not_matter(method):
    rng = seeded(33)
    for _ in range(3):
        A, B = noisy_motions(rng)
        X0 = handeye.solve_axxb(A, B, method=method)
        p = rng.permutation(len(A))
        assert deviation(handeye.solve_axxb(A[p], B[p], method=method), X0) < 1e-12


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("where", ["generic", "half_turn_motions", "X_near_half_turn"])
def test_X_is_continuous_in_the_data(method, where):
    """A 1e-9 perturbation of every motion moves X by O(1e-9), also where sign choices are made:
    motions within the noise of 180 degrees (their quaternions' signs flip) and X near 180."""
    rng = seeded(34)
    eps = 1e-9
    gains = []
    for _ in range(4):
        X = near_pi_X(rng) if where == "X_near_half_turn" else simulate.random_transform(rng)
        if where == "half_turn_motions":
            A1, B1 = motions_for(rng, X, n=6, angle=np.pi)
            A2, B2 = motions_for(rng, X, n=6)
            A, B = np.concatenate([A1, A2]), np.concatenate([B1, B2])
            A, B = perturb(rng, A, 1e-3, 1e-3), perturb(rng, B, 1e-3, 1e-3)
        else:
            A, B = noisy_motions(rng, X=X)
        try:
            X0 = handeye.solve_axxb(A, B, method=method)
            X1 = handeye.solve_axxb(perturb(rng, A, eps, eps), perturb(rng, B, eps, eps), method=method)
        except HandEyeError as e:
            restricted = {**RESTRICTED_HALF_TURN} if where == "half_turn_motions" else dict(RESTRICTED_X_NEAR_PI)
            if method in restricted and isinstance(e, restricted[method]):
                continue
            raise
        gains.append(deviation(X1, X0) / eps)
    assert not gains or max(gains) < CONTINUITY_GAIN, gains


# ---- AX = ZB (robot-world): the same laws on absolute poses --------------------------------------
#
# A_i X = Z B_i (eye-in-hand: A = base_T_gripper, B = target_T_cam).  A new base frame (A -> W A)
# gives Z -> W Z; a new gripper frame (A -> A U) gives X -> U^-1 X; a new camera frame
# (B -> B V) gives X -> X V; a new target frame (B -> V B) gives Z -> Z V^-1.  Rotations of any
# of the four frames leave every registered method exactly equivariant; a translation does for
# the methods whose translation step is written in the frame that moved (first order otherwise).

from handeye.solvers.robot_world import axzb_names  # noqa: E402

AXZB_METHODS = axzb_names()
#: frame -> AX = ZB methods that obey the law for a translated frame only to first order.
AXZB_FIRST_ORDER: dict[str, set[str]] = {
    "base": {"li"}, "gripper": {"li"}, "camera": set(AXZB_METHODS), "target": {"li"},
}


def noisy_absolute(rng, n=10, sigma=1e-3):
    X, Z = simulate.random_transform(rng), simulate.random_transform(rng, (10, 170), (0.1, 1.0))
    A = se3.random_poses(rng, n, translation_scale=0.5)
    B = se3.inv(Z) @ A @ X
    return perturb(rng, A, sigma, sigma), perturb(rng, B, sigma, sigma)


@pytest.mark.parametrize("method", AXZB_METHODS)
@pytest.mark.parametrize("frame", ["base", "gripper", "camera", "target"])
@pytest.mark.parametrize("kind", ["rotation", "rigid"])
def test_axzb_frame_change_equivariance(method, frame, kind):
    rng = seeded(35)
    first_order = kind == "rigid" and method in AXZB_FIRST_ORDER[frame]
    sigma = 1e-6 if first_order else 1e-3
    for _ in range(4):
        A, B = noisy_absolute(rng, sigma=sigma)
        T = se3.random_poses(rng, 1)[0]
        if kind == "rotation":
            T[:3, 3] = 0.0
        X0, Z0 = handeye.solve_axzb(A, B, method=method)
        A1, B1, X_exp, Z_exp = {
            "base": (T @ A, B, X0, T @ Z0),
            "gripper": (A @ T, B, se3.inv(T) @ X0, Z0),
            "camera": (A, B @ T, X0 @ T, Z0),
            "target": (A, T @ B, X0, Z0 @ se3.inv(T)),
        }[frame]
        X1, Z1 = handeye.solve_axzb(A1, B1, method=method)
        dev = max(deviation(X1, X_exp), deviation(Z1, Z_exp))
        if first_order:
            assert dev < FIRST_ORDER_GAIN * sigma * (1 + np.linalg.norm(T[:3, 3])), dev
        else:
            assert dev < 1e-12, dev


@pytest.mark.parametrize("method", AXZB_METHODS)
def test_axzb_station_order_and_duplicates_leave_X_and_Z_unchanged(method):
    rng = seeded(36)
    for _ in range(3):
        A, B = noisy_absolute(rng)
        X0, Z0 = handeye.solve_axzb(A, B, method=method)
        p = rng.permutation(len(A))
        X1, Z1 = handeye.solve_axzb(A[p], B[p], method=method)
        X2, Z2 = handeye.solve_axzb(np.concatenate([A, A]), np.concatenate([B, B]), method=method)
        assert max(deviation(X1, X0), deviation(Z1, Z0), deviation(X2, X0), deviation(Z2, Z0)) < 1e-12


@pytest.mark.parametrize("method", AXZB_METHODS)
def test_axzb_is_continuous_in_the_data(method):
    rng = seeded(37)
    eps = 1e-9
    for _ in range(4):
        A, B = noisy_absolute(rng)
        X0, Z0 = handeye.solve_axzb(A, B, method=method)
        X1, Z1 = handeye.solve_axzb(perturb(rng, A, eps, eps), perturb(rng, B, eps, eps), method=method)
        assert max(deviation(X1, X0), deviation(Z1, Z0)) < CONTINUITY_GAIN * eps
