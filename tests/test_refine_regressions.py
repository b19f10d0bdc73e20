"""Recorded inputs that once broke the refinement (``tests/data/regressions/<name>/``, each with a
README saying what happened)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import handeye
from handeye.cli import main
from handeye.motions import robot_poses
from handeye.refinement import refine
from handeye.refinement import variance as V
from handeye.refinement.model import _jacobians

REGRESSIONS = Path(__file__).resolve().parent / "data" / "regressions"
REML_NAN = REGRESSIONS / "reml-nan-6-stations"


def _poses(path: Path) -> np.ndarray:
    return np.loadtxt(path, delimiter=",", skiprows=1).reshape(-1, 4, 4)


@pytest.fixture(scope="module")
def reml_nan():
    return _poses(REML_NAN / "robot.csv"), _poses(REML_NAN / "sensor.csv")


def test_reml_nan_set_calibrates_on_the_command_line(capsys):
    # the README's command: it stopped with an internal error (ValueError from nnls)
    code = main(["calibrate", "--robot", str(REML_NAN / "robot.csv"), "--sensor", str(REML_NAN / "sensor.csv"),
                 "--setup", "eye-in-hand"])
    out, err = capsys.readouterr()
    assert "internal error" not in err
    assert code == 0, err
    assert "gripper_T_cam" in out and "95% bounds" in out


def test_reml_nan_set_gives_a_finite_result_with_a_covariance(reml_nan):
    G, C = reml_nan
    with np.errstate(over="raise", invalid="raise", divide="raise"):
        cal = handeye.calibrate(G, C, setup="eye_in_hand")
    assert cal.refined and cal.noise_estimated
    assert np.all(np.isfinite(cal.X)) and np.all(np.isfinite(cal.Z))
    assert cal.covariance.shape == (6, 6) and np.all(np.isfinite(cal.covariance))
    assert np.linalg.eigvalsh(cal.covariance)[0] > 0
    assert all(np.isfinite(v) for v in cal.noise["sigmas"].values())
    assert "did not converge" not in " ".join(cal.warnings)


def test_reml_nan_set_estimate_is_a_reml_stationary_point_or_at_its_floor(reml_nan):
    """At the refinement's optimum, with the restricted likelihood of its final linearization:
    every free component is stationary (derivative in log-variance ~0), and every component at its
    floor is a boundary maximum (moved alone up to 10 % of the largest of its unit, the likelihood
    only falls)."""
    G, C = reml_nan
    cf = handeye.calibrate(G, C, setup="eye_in_hand", refine=False)
    rf = refine(G, C, cf.X, cf.Z, setup="eye_in_hand")
    assert rf.converged and rf.noise_estimated and np.all(np.isfinite(rf.theta))
    J, Jg, Js, r = _jacobians(robot_poses(G, "eye_in_hand"), C, rf.X, rf.Z, 1.0, "eye_in_hand", False)
    Mk = V._component_matrices(rf.kind, Jg, Js)
    w = np.ones(len(G))

    def ll(t):
        return V._reml_loglik(t, Mk, r, J, w)

    th = rf.theta
    l0 = ll(th)
    assert np.isfinite(l0)
    unit = np.array([idx[0] < 3 for _, idx in V._COMPONENTS[rf.kind]])
    # the floors of refine(): RELATIVE_FLOOR of the closed form's residual variance per unit; a
    # component this far below the largest of its unit is at (or next to) its floor
    low = th <= 1e-6 * np.array([th[unit == u].max() for u in unit])
    assert low.any(), "this set's estimate has components at their floors (the case that crashed)"
    for k in range(len(th)):
        if low[k]:
            ref = th[unit == unit[k]].max()
            for f in (1e-6, 1e-4, 1e-2, 1e-1):
                t = th.copy()
                t[k] = f * ref
                assert ll(t) <= l0 + 1e-9 * abs(l0), (k, f)
        else:
            h = 1e-4
            up, dn = th.copy(), th.copy()
            up[k] *= np.exp(h)
            dn[k] *= np.exp(-h)
            grad = (ll(up) - ll(dn)) / (2 * h)
            assert abs(grad) < 1e-3, (k, grad)


SIGMA_NAN = REGRESSIONS / "sigma-nan-scara-6-stations"


def test_sigma_nan_scara_set_reports_finite_noise_standard_errors(capsys):
    # its README's command printed "lateral 0.03 +- nan mm" (an indefinite REML information)
    code = main(["calibrate", "--robot", str(SIGMA_NAN / "robot.csv"), "--sensor", str(SIGMA_NAN / "sensor.csv"),
                 "--setup", "eye-to-hand", "--dof", "4", "--camera-z", "0.004182395046456717"])
    out, err = capsys.readouterr()
    assert "internal error" not in err and code in (0, 3), err
    assert "estimated noise per station" in out
    assert " nan" not in out.lower() and " inf" not in out.lower()
    cal = handeye.calibrate(_poses(SIGMA_NAN / "robot.csv"), _poses(SIGMA_NAN / "sensor.csv"), setup="eye_to_hand",
                            dof=4, camera_z=0.004182395046456717)
    assert all(v is None or (np.isfinite(v) and v >= 0) for v in cal.noise["sigmas_std"].values())
