"""The refinement's two implementations of its per-station arithmetic (numpy, and the numba kernels
of handeye.refinement._numba_kernels) agree to rounding, kernel by kernel and on whole refinements;
the choice between them (HANDEYE_KERNELS) and the lazy import of numba; the refinement's own
rotation log and retraction against handeye.se3."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import seeded

from handeye import Noise, reduced, se3, simulate
from handeye.errors import OptionError
from handeye.motions import robot_poses
from handeye.refinement import _kernels, model, solver
from handeye.refinement import variance as V

SRC = Path(__file__).resolve().parents[1] / "src"
SETUPS = ("eye_in_hand", "eye_to_hand")


def _rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / max(float(np.max(np.abs(b))), 1e-300))


def _stations(rng, n, setup):
    st = simulate.stations(rng, n, setup=setup)
    return simulate.add_noise(rng, st, robot_rot=2e-4, robot_trans=2e-4, sensor_rot=np.radians(0.1),
                              sensor_trans=1e-3)


def _both(monkeypatch, f):
    """``f()`` under HANDEYE_KERNELS=numpy and =numba."""
    monkeypatch.setenv("HANDEYE_KERNELS", "numpy")
    a = f()
    monkeypatch.setenv("HANDEYE_KERNELS", "numba")
    b = f()
    return a, b


# --- the choice of implementation ---------------------------------------------------------------

def test_auto_uses_numpy_on_few_stations_and_numba_on_many_only_when_installed(monkeypatch):
    monkeypatch.delenv("HANDEYE_KERNELS", raising=False)
    monkeypatch.setattr(_kernels, "_available", True)
    assert not _kernels.use_numba(_kernels.NUMBA_MIN_STATIONS - 1)
    assert _kernels.use_numba(_kernels.NUMBA_MIN_STATIONS)
    monkeypatch.setattr(_kernels, "_available", False)          # numba absent: numpy at every size
    assert not _kernels.use_numba(10**7)
    with pytest.raises(OptionError, match="numba is not installed"):
        monkeypatch.setenv("HANDEYE_KERNELS", "numba")
        _kernels.use_numba(10)
    monkeypatch.setattr(_kernels, "_available", True)
    monkeypatch.setenv("HANDEYE_KERNELS", "numpy")
    assert not _kernels.use_numba(10**7)
    monkeypatch.setenv("HANDEYE_KERNELS", "Numba ")
    assert _kernels.use_numba(3)
    monkeypatch.setenv("HANDEYE_KERNELS", "fortran")
    with pytest.raises(OptionError, match="auto, numpy, numba"):
        _kernels.use_numba(10)


def test_refinement_without_numba_runs_the_numpy_path(monkeypatch):
    """With numba absent (auto), the kernels module is never asked for a kernel."""
    monkeypatch.delenv("HANDEYE_KERNELS", raising=False)
    monkeypatch.setattr(_kernels, "_available", False)
    monkeypatch.setattr(_kernels, "NUMBA_MIN_STATIONS", 1)

    def forbidden():
        raise AssertionError("a numba kernel was asked for")

    monkeypatch.setattr(_kernels, "_k", forbidden)
    st = _stations(seeded(3), 12, "eye_in_hand")
    rf = solver.refine(st.base_T_gripper, st.cam_T_target, st.X, st.Z)
    assert rf.converged


def _run(code, **env):
    e = {k: v for k, v in os.environ.items() if k != "HANDEYE_KERNELS"}
    e.update(PYTHONPATH=str(SRC), **env)
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=e, timeout=300)


def test_import_help_and_small_calibrations_do_not_import_numba():
    code = """
import sys, runpy, warnings
import numpy as np
import handeye
from handeye import simulate
assert 'numba' not in sys.modules, 'import handeye'
sys.argv = ['handeye', '--help']
try:
    runpy.run_module('handeye', run_name='__main__')
except SystemExit:
    pass
assert 'numba' not in sys.modules, 'handeye --help'
rng = np.random.default_rng(0)
st = simulate.add_noise(rng, simulate.stations(rng, 20), sensor_rot=1e-3, sensor_trans=1e-3)
with warnings.catch_warnings():
    warnings.simplefilter('ignore')
    handeye.calibrate(st.base_T_gripper, st.cam_T_target)
assert 'numba' not in sys.modules, 'a 20-station calibration'
print('ok')
"""
    r = _run(code)
    assert r.returncode == 0 and r.stdout.strip().endswith("ok"), r.stderr[-3000:]


# --- the refinement's own rotation formulas against se3 ------------------------------------------

def test_log_through_the_quaternion_equals_se3_log_at_every_angle(rng):
    axes = rng.normal(size=(400, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate([[0.0, 1e-12, 1e-8, 1e-5, 1e-3], rng.uniform(0, np.pi, 385),
                             np.pi - np.array([0.0, 1e-12, 1e-9, 1e-6, 1e-4, 1e-2, 0.1, 0.3, 0.5, 1.0])])
    R = se3.exp_so3(axes * angles[:, None])
    got, want = model._log_so3(R), se3.log_so3(R)
    # at exactly pi the sign of the vector is arbitrary: compare the rotations there
    near = angles > np.pi - 1e-9
    np.testing.assert_allclose(got[~near], want[~near], rtol=0, atol=2e-14)
    np.testing.assert_allclose(se3.exp_so3(got[near]), R[near], rtol=0, atol=1e-13)
    assert np.all(np.linalg.norm(got, axis=1) <= np.pi + 1e-15)


def test_retraction_is_exp_on_the_left(rng):
    T = se3.random_poses(rng, 1)[0]
    for d in np.concatenate([rng.normal(size=(20, 6)), rng.normal(size=(5, 6)) * 1e-9, np.zeros((1, 6))]):
        out = model._retract(T, d)
        np.testing.assert_allclose(out[:3, :3], se3.exp_so3(d[:3]) @ T[:3, :3], rtol=0, atol=1e-15 * 8)
        np.testing.assert_allclose(out[:3, 3], T[:3, 3] + d[3:6], rtol=0, atol=0)
        assert out[3].tolist() == [0.0, 0.0, 0.0, 1.0]


# --- kernel by kernel ------------------------------------------------------------------------------

@pytest.mark.parametrize("setup", SETUPS)
@pytest.mark.parametrize("estimate_scale", [False, True])
def test_model_kernel_equals_numpy(setup, estimate_scale, monkeypatch, rng):
    st = _stations(rng, 40, setup)
    P = robot_poses(st.base_T_gripper, setup)
    # away from the optimum, and rotation residuals near a half-turn too
    X = model._retract(st.X, rng.normal(size=6) * 0.05)
    Z = model._retract(st.Z, rng.normal(size=6) * 0.05)
    C = st.cam_T_target.copy()
    C[:5, :3, :3] = se3.exp_so3(rng.normal(size=(5, 3)) * 1e-3) @ (se3.rot(rng.normal(size=(5, 3)), np.pi - 1e-3 * np.arange(5)) @ C[:5, :3, :3])
    (J, Jn, r), (Jk, Jnk, rk) = _both(monkeypatch, lambda: model._model(P, C, X, Z, 0.93, setup, estimate_scale))
    assert J.shape == Jk.shape == (40, 6, 13 if estimate_scale else 12) and Jn.shape == Jnk.shape == (40, 6, 12)
    for a, b in ((r, rk), (J, Jk), (Jn, Jnk)):
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-12 * np.abs(a).max())
    r2, r2k = _both(monkeypatch, lambda: model._residual_vectors(P, C, X, Z, 0.93))
    np.testing.assert_array_equal(r2, r)
    np.testing.assert_array_equal(r2k, rk)
    # the kernel writes every entry of the arrays it is given (the refinement reuses them)
    monkeypatch.setenv("HANDEYE_KERNELS", "numba")
    out = tuple(np.full_like(a, np.nan) for a in (Jk, Jnk, rk))
    got = model._model(P, C, X, Z, 0.93, setup, estimate_scale, out=out)
    assert all(g is o for g, o in zip(got, out))
    for a, b in zip(got, (Jk, Jnk, rk)):
        np.testing.assert_array_equal(a, b)


def _linearization(rng, n, setup, kind="auto", p_fixed=None):
    st = _stations(rng, n, setup)
    P = robot_poses(st.base_T_gripper, setup)
    J, Jall, r = model._jacobians(P, st.cam_T_target, st.X, st.Z, 1.0, setup, False, stacked=True)
    if p_fixed is not None:
        J = J @ solver.fixed_basis(reduced.fixed_directions(12), 12)
    E = V.component_columns(kind)
    theta = rng.uniform(1e-7, 1e-6, len(E))
    return E, Jall, J, r, theta


@pytest.mark.parametrize("kind", ["auto", "diagonal", "lumped"])
@pytest.mark.parametrize("setup", SETUPS)
def test_covariance_factor_and_sums_kernels_equal_numpy(kind, setup, monkeypatch, rng):
    E, Jall, J, r, theta = _linearization(rng, 50, setup, kind, p_fixed=kind == "diagonal" or None)
    w = rng.uniform(0.3, 1.0, len(J))
    S, Sk = _both(monkeypatch, lambda: V.component_covariance(theta, E, Jall))
    np.testing.assert_allclose(Sk, S, rtol=0, atol=1e-13 * np.abs(S).max())
    f, fk = _both(monkeypatch, lambda: V._factor(S))
    np.testing.assert_allclose(fk[0], f[0], rtol=1e-10, atol=1e-12 * np.abs(f[0]).max())
    assert abs(fk[1] - f[1]) < 1e-10 * abs(f[1]) and np.array_equal(fk[2], f[2])
    g, gk = _both(monkeypatch, lambda: V._factor_components(theta, E, Jall))
    for a in (g, gk):
        np.testing.assert_allclose(a[0], f[0], rtol=1e-10, atol=1e-12 * np.abs(f[0]).max())
        assert abs(a[1] - f[1]) < 1e-10 * abs(f[1]) and np.array_equal(a[2], f[2])
    Pinv = f[0]
    (H, b, d2), (Hk, bk, d2k) = _both(monkeypatch, lambda: V._weighted_sums(Pinv, J, r, w))
    for a, c in ((H, Hk), (b, bk), (d2, d2k)):
        np.testing.assert_allclose(c, a, rtol=0, atol=1e-11 * np.abs(a).max())
    Hinv = np.linalg.inv(H)
    hb = Hinv @ b
    for args in ((), (r,), (r, hb)):
        s, sk = _both(monkeypatch, lambda: V._column_sums(Jall, J, Pinv, w, Hinv, *args))
        assert s.keys() == sk.keys()
        for key in s:
            np.testing.assert_allclose(sk[key], s[key], rtol=0, atol=1e-11 * np.abs(s[key]).max(), err_msg=key)
    Wt = rng.normal(size=(len(E), len(E)))
    Wt = Wt @ Wt.T
    B, Bk = _both(monkeypatch, lambda: V.kenward_roger_sum(E, Jall, J, Pinv, w, Wt))
    np.testing.assert_allclose(Bk, B, rtol=0, atol=1e-11 * np.abs(B).max())


def test_factor_kernel_refuses_what_numpy_refuses(monkeypatch, rng):
    E, Jall, J, r, theta = _linearization(rng, 9, "eye_in_hand")
    S = V.component_covariance(theta, E, Jall)
    S[4] = -S[4]                                               # one station not positive definite
    f, fk = _both(monkeypatch, lambda: V._factor(S))
    assert f is None and fk is None
    th = theta.copy()
    th[:2] = 0.0
    th[2:] = -th[2:]                                           # negative variances: none is
    f, fk = _both(monkeypatch, lambda: V._factor_components(th, E, Jall))
    assert f is None and fk is None
    S = V.component_covariance(theta, E, Jall)
    u = np.full(6, 0.4) + rng.uniform(0, 0.01, 6)
    S[2] = (np.outer(u, u) + 5e-16 * np.eye(6)) * 1e-6       # nearly singular: flagged
    f, fk = _both(monkeypatch, lambda: V._factor(S))
    assert f is not None and fk is not None and f[2][2] and fk[2][2] and np.array_equal(f[2], fk[2])


# --- whole refinements -------------------------------------------------------------------------------

CASES = [dict(), dict(estimate_scale=True), dict(fixed=True), dict(noise="diagonal"), dict(loss="huber"),
         dict(noise=Noise(robot_rot=2e-4, robot_trans=2e-4, sensor_rot=np.radians(0.1), sensor_trans=1e-3),
              estimate_scale=True)]
NAMES = ["default", "scale", "dof4", "diagonal", "huber", "given-noise"]
RUNS = [(setup, i) for setup in SETUPS for i in range(len(CASES)) if setup == "eye_in_hand" or not CASES[i].get("fixed")]


@pytest.mark.parametrize("setup, i", RUNS, ids=[f"{s}-{NAMES[i]}" for s, i in RUNS])
def test_refinement_is_the_same_on_both_paths(setup, i, monkeypatch):
    """Whole refinements (Gauss-Newton, REML, Kenward-Roger, Satterthwaite) on both paths: the same
    iterations and results to rounding, for both setups, the scale, the 4-dof model (``fixed``),
    another noise model and a robust loss."""
    case = CASES[i]
    rng = seeded(710 + SETUPS.index(setup) + 10 * i)
    if case.get("fixed"):
        st = simulate.add_noise(rng, simulate.scara_stations(rng, 15), sensor_rot=np.radians(0.1), sensor_trans=1e-3)
        case = dict(fixed=reduced.fixed_directions(12))
    else:
        st = _stations(rng, 25, setup)
    # from a perturbed start, so that several iterations run
    X0 = model._retract(st.X, rng.normal(size=6) * 1e-3)
    Z0 = model._retract(st.Z, rng.normal(size=6) * 1e-3)
    a, b = _both(monkeypatch, lambda: solver.refine(st.base_T_gripper, st.cam_T_target, X0, Z0, setup=setup, **case))
    assert a.n_iterations == b.n_iterations and a.converged == b.converged and a.kind == b.kind
    # with a robust loss the components are frozen after ROBUST_NOISE_UPDATES updates, not at a
    # fixed point: the iteration carries rounding to 1e-9, and to 1e-6 along the components' flat
    # ridge (which moves no residual covariance: compared through residual_cov)
    robust = bool(case.get("loss"))
    tol = 1e-8 if robust else 1e-10
    names = ("X", "Z", "covariance_full", "mahalanobis", "weights", "residual_cov") + (() if robust or a.theta is None
                                                                                         else ("theta",))
    for name in names:
        np.testing.assert_allclose(getattr(b, name), getattr(a, name), rtol=tol,
                                   atol=tol * np.abs(getattr(a, name)).max(), err_msg=name)
    assert abs(a.scale - b.scale) < 1e-12 and abs(a.cost - b.cost) <= tol * a.cost
    for key in () if a.kind is None else ("dof_effective",) + (() if robust else ("sigmas_std",)):
        va = np.array([v if v is not None else np.nan for v in a.noise[key].values()], float)
        vb = np.array([v if v is not None else np.nan for v in b.noise[key].values()], float)
        np.testing.assert_allclose(vb, va, rtol=10 * tol, err_msg=key)
