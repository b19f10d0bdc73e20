"""The scale check: the sensor-to-robot translation scale estimated with every calibration."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from conftest import seeded

import handeye
from handeye import simulate
from handeye.diagnostics import SCALE_TOLERANCE

NOISE = dict(robot_rot=np.radians(0.03), robot_trans=2e-4, sensor_rot=np.radians(0.05),
             sensor_trans=(2e-4, 2e-4, 1e-3))


def scaled(rng, n, factor, **noise):
    st = simulate.stations(rng, n)
    ns = simulate.add_noise(rng, st, **(noise or NOISE))
    C = ns.cam_T_target.copy()
    C[:, :3, 3] *= factor
    return ns.base_T_gripper, C


def run(G, C, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return handeye.calibrate(G, C, **kw)


@pytest.mark.parametrize("refine", [True, False])
def test_five_percent_scale_error_is_flagged_with_its_causes(refine):
    """A target 5 % off in scale (20 stations) is flagged in every one of 20 data sets: the
    scale's standard deviation here is about 0.1 %, so a miss would take a 30-sigma error."""
    rng = seeded(31)
    for _ in range(20):
        G, C = scaled(rng, 20, 1.05)
        res = run(G, C, refine=refine)
        sc = res.diagnostics.scale_check
        assert not sc["consistent"] and abs(sc["scale"] - 1.05) < 0.01, sc
        assert any("square or tag size" in w and "focal length" in w and "units" in w for w in res.warnings)
        assert {"check": "scale", "reason": sc["message"]} in res.diagnostics.implausible
        assert "scale_check" in res.to_dict()["diagnostics"]


@pytest.mark.parametrize("refine", [True, False])
def test_clean_data_never_fire_the_scale_check(refine):
    """60 clean data sets of 6-30 stations: the check warns only beyond 1 % AND beyond its
    99.9 % interval, so a clean set would need both to fail."""
    rng = seeded(32)
    for k in range(60):
        G, C = scaled(rng, [6, 8, 12, 30][k % 4], 1.0)
        res = run(G, C, refine=refine)
        sc = res.diagnostics.scale_check
        assert sc["consistent"], sc
        assert abs(sc["scale"] - 1.0) < max(SCALE_TOLERANCE, 4.5 * sc["std"])
        assert not res.diagnostics.implausible


def test_clean_data_with_robot_kinematic_error_do_not_fire():
    """Pose-dependent robot error (joint offsets, link lengths) is not mistaken for a scale error."""
    rng = seeded(33)
    for _ in range(8):
        st = simulate.arm_stations(rng, 12)
        ns = simulate.add_pnp_noise(rng, st, sensor_rot=np.radians(0.05), sensor_trans=2e-4)
        res = run(ns.base_T_gripper, ns.cam_T_target)
        assert res.diagnostics.scale_check["consistent"], res.diagnostics.scale_check


def test_scale_check_is_skipped_when_the_scale_is_estimated():
    rng = seeded(34)
    G, C = scaled(rng, 12, 3.0)
    res = run(G, C, estimate_scale=True)
    assert res.diagnostics.scale_check is None and abs(res.scale - 1 / 3.0) < 0.005
    assert not res.diagnostics.implausible


def test_both_files_in_millimetres_read_as_metres_are_implausible():
    rng = seeded(35)
    st = simulate.add_noise(rng, simulate.stations(rng, 10), **NOISE)
    G, C = st.base_T_gripper.copy(), st.cam_T_target.copy()
    G[:, :3, 3] *= 1000.0
    C[:, :3, 3] *= 1000.0
    res = run(G, C)
    checks = [b["check"] for b in res.diagnostics.implausible]
    assert "units" in checks
    assert any("millimetres read as metres" in w and "units='mm'" in w for w in res.warnings)  # the CLI: --units mm
    ok = run(st.base_T_gripper, st.cam_T_target)
    assert not ok.diagnostics.implausible


@pytest.mark.parametrize("setup", ["eye_in_hand", "eye_to_hand"])
@pytest.mark.parametrize("pairing", ["all", "strided"])
@pytest.mark.parametrize("scattered", [False, True])
def test_closed_form_scale_jackknife_equals_the_explicit_leave_one_out_refits(setup, pairing, scattered, monkeypatch):
    """calibration._closed_form_scale (every leave-one-out fit from one set of normal equations)
    gives the scale of the least squares on the motions and the jackknife std of N explicit
    refits, each on the motions that do not involve the left-out station; with the incidence
    product (few stations) and with the scattered sums (many)."""
    from handeye import calibration, motions, refinement

    if scattered:
        monkeypatch.setattr(calibration, "_INCIDENCE_MAX", 0)

    rng = seeded(61)
    for _ in range(3):
        n = int(rng.integers(5, 16))
        st = simulate.add_noise(rng, simulate.stations(rng, n, setup=setup), sensor_rot=np.radians(0.1),
                                sensor_trans=1e-3)
        C = st.cam_T_target.copy()
        C[:, :3, 3] *= rng.uniform(0.8, 1.2)
        m = motions.build(st.base_T_gripper, C, setup=setup, pairing=pairing)
        R_X = st.X[:3, :3]
        s, sd = calibration._closed_form_scale(m, R_X, n, refinement)
        A, B, pairs = m.A, m.B, m.pairs
        assert abs(s - refinement.solve_translation_and_scale(A, B, R_X)[1]) < 1e-10 * s
        loo = np.array([refinement.solve_translation_and_scale(A[keep], B[keep], R_X)[1]
                        for keep in ((pairs != k).all(1) for k in range(n))])
        assert abs(sd - np.sqrt((n - 1) / n * np.sum((loo - loo.mean()) ** 2))) < 1e-8 * sd
