"""A calibration's cross-validation is computed when first read (handeye.result.Deferred, issue 14):
the same numbers as computed at once, from copies taken at calibration time, computed once, kept
by pickle, copy and dataclasses.replace."""

from __future__ import annotations

import copy
import dataclasses
import pickle
import warnings

import numpy as np
import pytest
from conftest import seeded

import handeye
from handeye import refinement as refine
from handeye import result, simulate
from handeye import validation as V

SR, ST = np.radians(0.05), 0.0003
NOISE = refine.Noise(robot_rot=np.radians(0.03), robot_trans=5e-4, sensor_rot=SR, sensor_trans=ST)


def _stations(rng, n, setup="eye_in_hand"):
    st = simulate.stations(rng, n, setup=setup)
    return simulate.add_pnp_noise(rng, st, sensor_rot=SR, sensor_trans=ST, robot_rot=np.radians(0.03),
                                  robot_trans=5e-4)


def _calibrate(*a, **k):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return handeye.calibrate(*a, **k)


def _eager(monkeypatch, G, C, **kw):
    """The calibration with its cross-validation computed inside calibrate (as before it was deferred)."""
    with monkeypatch.context() as mp:
        mp.setattr(V, "deferred_cross_validation", lambda *a, **k: V.cross_validation_of_fit(*a, **k))
        cal = _calibrate(G, C, **kw)
    assert isinstance(cal.__dict__["_deferred_cross_validation"], dict)
    return cal


@pytest.mark.parametrize("setup", ["eye_in_hand", "eye_to_hand"])
def test_deferred_equals_eager(monkeypatch, setup):
    """Estimated and given noise, unknown scale, robust mode (inliers renumbered): the deferred
    cross-validation is the one computed at once, to the bit."""
    rng = seeded(501)
    for kw in ({}, {"noise": NOISE}, {"estimate_scale": True}, {"robust": True}):
        st = _stations(rng, 9, setup)
        C = st.cam_T_target.copy()
        if kw.get("robust"):
            C[3, :3, 3] += 0.03                                   # an outlier station
        lazy = _calibrate(st.base_T_gripper, C, setup=setup, **kw)
        assert isinstance(lazy.__dict__["_deferred_cross_validation"], result.Deferred)
        eager = _eager(monkeypatch, st.base_T_gripper, C, setup=setup, **kw)
        assert lazy.cross_validation == eager.cross_validation
        assert lazy.to_dict()["cross_validation"] == eager.to_dict()["cross_validation"]
        assert lazy.summary() == eager.summary()
        if kw.get("robust"):
            assert lazy.cross_validation["stations"] == [int(i) + 1 for i in np.flatnonzero(lazy.inliers)]
            assert 4 not in lazy.cross_validation["stations"]


def test_deferred_reduced_calibration(monkeypatch):
    """calibrate(dof=4): the held directions are taken along."""
    rng = seeded(502)
    st = simulate.add_pnp_noise(rng, simulate.planar_stations(rng, 10), sensor_rot=SR, sensor_trans=ST,
                                robot_rot=np.radians(0.02), robot_trans=2e-4)
    z = float(st.X[2, 3])
    lazy = _calibrate(st.base_T_gripper, st.cam_T_target, dof=4, camera_z=z)
    eager = _eager(monkeypatch, st.base_T_gripper, st.cam_T_target, dof=4, camera_z=z)
    assert lazy.cross_validation == eager.cross_validation and lazy.cross_validation["test"]["dof"] > 0


def test_computed_once_when_read(monkeypatch):
    """Nothing is computed by calibrate; the first read computes it, later reads return it."""
    calls = []
    real = V.cross_validation_of_fit

    def counted(*a, **k):
        calls.append(1)
        return real(*a, **k)

    monkeypatch.setattr(V, "cross_validation_of_fit", counted)
    st = _stations(seeded(503), 8)
    cal = _calibrate(st.base_T_gripper, st.cam_T_target)
    assert calls == []
    first = cal.cross_validation
    assert calls == [1] and cal.cross_validation is first and calls == [1]
    assert _calibrate(st.base_T_gripper, st.cam_T_target, refine=False).cross_validation is None


def test_inputs_changed_afterwards_change_nothing(monkeypatch):
    """The deferred computation works on copies: changing the input arrays (or the result's X)
    after calibrate does not change the cross-validation."""
    st = _stations(seeded(504), 8)
    G, C = st.base_T_gripper.copy(), st.cam_T_target.copy()
    want = _eager(monkeypatch, G, C).cross_validation
    cal = _calibrate(G, C)
    G[:, :3, 3] += 0.1
    C[:] = np.eye(4)
    cal.X[:3, 3] += 0.5
    assert cal.cross_validation == want


def test_pickle_copy_replace_keep_it():
    """pickle, copy.deepcopy and dataclasses.replace carry the computed section (not the pending
    computation: a pickled result needs no handeye internals to be read back)."""
    st = _stations(seeded(505), 8)
    want = _calibrate(st.base_T_gripper, st.cam_T_target).cross_validation
    for make in (lambda c: pickle.loads(pickle.dumps(c)), copy.deepcopy, copy.copy,
                 lambda c: dataclasses.replace(c, warnings=[])):
        cal = _calibrate(st.base_T_gripper, st.cam_T_target)
        out = make(cal)
        assert isinstance(out.__dict__["_deferred_cross_validation"], dict)
        assert out.cross_validation == want


def test_field_default_and_assignment():
    """The field keeps its dataclass behaviour: default None, assignable, listed in fields()."""
    cal = result.Calibration(X=np.eye(4), Z=np.eye(4), setup="eye_in_hand", method="m", pairing="all",
                             n_stations=3, n_motions=3, residual_rot_deg=np.zeros(3), residual_trans_mm=np.zeros(3),
                             diagnostics=None)
    assert cal.cross_validation is None
    assert "cross_validation" in [f.name for f in dataclasses.fields(cal)]
    cal.cross_validation = {"skipped": "x"}
    assert cal.cross_validation == {"skipped": "x"}
    cal.cross_validation = result.Deferred(dict, skipped="y")
    assert cal.cross_validation == {"skipped": "y"}


def test_given_noise_cannot_change_afterwards():
    """The deferred cross-validation keeps the given noise object itself: that is safe because a
    Noise is frozen and its arrays are read-only (what this test guards)."""
    cov = np.stack([np.diag([SR**2] * 3 + [ST**2] * 3)] * 8)
    noise = refine.Noise(robot_rot=np.radians(0.03), robot_trans=5e-4, sensor_cov=cov)
    with pytest.raises(dataclasses.FrozenInstanceError):
        noise.sensor_cov = cov
    with pytest.raises(ValueError):
        noise.sensor_cov[0, 0, 0] = 1.0
    with pytest.raises(ValueError):
        noise.subset(np.ones(8, bool)).sensor_cov[0, 0, 0] = 1.0
