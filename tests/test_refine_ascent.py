"""handeye.refinement.ascent: the update of the variance components never lowers the REML
likelihood, never accepts inf or NaN, and holds components at their floors."""

from __future__ import annotations

import numpy as np

from handeye.refinement import ascent
from handeye.refinement.variance import _scoring_solve, _newton_solve


def _concave(opt):
    """A likelihood in log-variance with its maximum at ``opt`` (and -inf for theta <= 0)."""
    def evaluate(t):
        t = np.asarray(t, float)
        if not np.all(t > 0):
            return -np.inf, None
        return -float(np.sum((np.log(t) - np.log(opt)) ** 2)), "payload"
    return evaluate


def _steps(*props, halvings=ascent.HALVINGS):
    return lambda held: iter([((lambda p=p: p), halvings) for p in props])


def test_an_overshooting_step_is_halved_until_the_likelihood_does_not_fall():
    floors = np.full(2, 1e-12)
    theta = np.array([1.0, 1.0])
    ev = _concave(np.array([2.0, 0.5]))
    l0 = ev(theta)[0]
    up = ascent.update(theta, floors, theta, ev, l0, _steps(np.array([80.0, 1e-2])))
    assert not up.stationary and up.loglik >= l0 and up.loglik == ev(up.theta)[0]
    assert np.all(up.theta < np.array([80.0, 1.0])) and np.all(up.theta > np.array([1.0, 1e-2]))


def test_steps_are_bounded_to_a_factor_per_update_and_to_the_floors():
    floors = np.array([1e-3, 1e-3])
    theta = np.array([1.0, 1.0])
    ev = _concave(np.array([1e6, 1e-9]))
    up = ascent.update(theta, floors, theta, ev, ev(theta)[0], _steps(np.array([1e6, 0.0])))
    assert np.allclose(up.theta, [ascent.MAX_FACTOR, 1.0 / ascent.MAX_FACTOR])
    low = np.array([2e-3, 1.0])
    up = ascent.update(low, floors, theta, ev, ev(low)[0], _steps(np.array([1e-9, 1.0])))
    assert up.theta[0] >= floors[0]


def test_nan_inf_and_non_rising_proposals_leave_the_components_and_say_stationary():
    floors = np.full(2, 1e-12)
    theta = np.array([2.0, 0.5])                        # the maximum
    ev = _concave(theta.copy())
    l0 = ev(theta)[0]
    up = ascent.update(theta, floors, theta, ev, l0,
                       _steps(np.array([np.nan, 1.0]), np.array([np.inf, 1.0]), None, np.array([3.0, 0.4])))
    assert up.stationary and np.array_equal(up.theta, theta) and up.loglik == l0


def test_a_component_at_its_floor_is_held_unless_the_likelihood_rises_when_it_grows():
    floors = np.array([1e-8, 1e-8])
    start = np.array([1.0, 1.0])
    theta = np.array([1.0, 1e-8])                        # component 1 at its floor
    flat = lambda t: (-(np.log(t[0])) ** 2 - 1e-3 * t[1], None)     # noqa: E731 (falls as it grows)
    held, probe = ascent.floor_holds(theta, floors, start, flat, flat(theta)[0])
    assert held.tolist() == [False, True] and probe is None
    rise = _concave(np.array([1.0, 0.3]))               # its maximum is well above the floor
    held, probe = ascent.floor_holds(theta, floors, start, rise, rise(theta)[0])
    assert held.tolist() == [False, False] and probe is not None and probe[1] > rise(theta)[0]
    up = ascent.update(theta, floors, start, rise, rise(theta)[0], _steps(np.array([1.0, 1e-8])))
    assert up.theta[1] > 2 * floors[1] and not up.stationary


def test_rounding_rows_of_the_information_are_held_not_divided_by():
    # a negative diagonal (rounding in F's cancelling sums, components at their floors) made
    # the scaling overflow and nnls raise on inf; such a component keeps its value
    F = np.array([[4.0, 1e8, 0.1], [1e8, -2.6e17, 1e8], [0.1, 1e8, 3.0]])
    g = np.array([8.0, 1e11, 6.0])
    theta = np.array([1.0, 1e-15, 1.0])
    with np.errstate(all="raise"):
        out = _scoring_solve(F, g, 1e-16, theta)
        assert np.all(np.isfinite(out)) and out[1] == theta[1]
        Fn = F.copy()
        Fn[0, 2] = Fn[2, 0] = np.nan
        out = _newton_solve(F, np.abs(F), g - F @ theta, theta, 1e-16, held=np.array([False, True, False]))
        assert np.all(np.isfinite(out)) and out[1] == theta[1]
        out = _scoring_solve(Fn, g, 1e-16, theta)
        assert np.all(np.isfinite(out)) and np.array_equal(out[[0, 2]], theta[[0, 2]])


def test_noise_standard_errors_are_finite_when_rounding_makes_the_information_indefinite():
    # F summed from cancelling terms came out indefinite on a 6-station SCARA set of the fuzz
    # (benchmarks/fuzz_nocrash.py): the pseudo-inverse's diagonal went negative, the std NaN
    from handeye.refinement.variance import sigma_stds

    F = np.array([[4.0e12, 3.9e12, 1.0e6], [3.9e12, 3.7e12, 1.0e6], [1.0e6, 1.0e6, 2.0e10]])
    assert np.linalg.eigvalsh(F)[0] < 0 and np.diag(np.linalg.pinv(F)).min() < 0
    theta = np.array([1e-6, 1e-6, 1e-5])
    sd = sigma_stds(theta, F, np.array([True, True, True]))
    assert all(v is not None and np.isfinite(v) and v >= 0 for v in sd)
    assert sigma_stds(theta, F, np.array([True, False, True]))[1] is None
