"""The update of the variance components: a monotone, safeguarded ascent of the REML likelihood.

Fisher scoring and the Newton step (:mod:`handeye.refinement.variance`) solve the REML
equations, but neither need raise the restricted likelihood: with components near zero they
overshoot, and a component driven to its floor makes the weights extreme.  So one update here

1. holds a component at its floor (within a factor 2) while the likelihood says it would not
   grow: moved alone to the geometric mean of its floor and its start, the likelihood does not
   rise (such a probe that does rise is itself the update, and frees the component);
2. bounds every proposed step to a factor :data:`MAX_FACTOR` per component (a box in
   log-variance) and to the floors;
3. takes a step only if the restricted likelihood does not fall, and otherwise halves it in
   log-variance (``theta' <- sqrt(theta' theta)``), at most the step's number of halvings;
4. when no proposal rises, leaves the components where they are and says so (``stationary``):
   no ascent is left from there along the proposed steps, within rounding.

Neither inf nor NaN can be accepted: a candidate whose likelihood is not finite is rejected.
The same safeguards as :func:`handeye.vision.refine_reprojection` (Helmert's step halved in
log-variance until the REML likelihood does not fall; a component at its floor held there while
its score says it would shrink), on the pose engine's components; used by
:func:`handeye.refinement.refine` and the joint rig refinement.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


#: Largest factor by which one update may change a variance component.
MAX_FACTOR = 100.0


#: Halvings (in log-variance) of a rejected scoring step: 40 leave the components unchanged to
#: about 1e-12 of their log, so a step still rejected then means no ascent is left.
HALVINGS = 40


#: A candidate is taken when its restricted log-likelihood is at least the current one minus this
#: fraction of its magnitude (rounding in the log-determinants).
FALL_TOLERANCE = 1e-9


#: A component is at its floor within this factor (and then held, see the module docstring).
AT_FLOOR = 2.0


@dataclass
class Update:
    """One update: the new components, the evaluation and likelihood there (the current ones
    when ``stationary``), the components held at their floors, and whether no proposal rose."""

    theta: np.ndarray
    evaluation: object
    loglik: float
    held: np.ndarray
    stationary: bool


def _accepted(ll: float, l0: float) -> bool:
    if not np.isfinite(ll):
        return False
    if not np.isfinite(l0):
        return True                 # anything finite is better than a non-positive-definite start
    return ll >= l0 - FALL_TOLERANCE * abs(l0)


def bounded(proposal, theta: np.ndarray, floors: np.ndarray):
    """``proposal`` limited to a factor :data:`MAX_FACTOR` of ``theta`` per component and to the
    floors; None when it is missing or not finite."""
    if proposal is None:
        return None
    prop = np.asarray(proposal, float)
    if prop.shape != theta.shape or not np.all(np.isfinite(prop)):
        return None
    return np.maximum(np.clip(prop, theta / MAX_FACTOR, theta * MAX_FACTOR), floors)


def floor_holds(theta, floors, start, evaluate, l0):
    """Which components at their floors stay held, and the best probe that raised the likelihood.

    ``evaluate(theta) -> (loglik, payload)``.  Returns ``(held, probe)``; ``probe`` is None or
    ``(theta, loglik, payload)``: one component at its floor moved alone to ``sqrt(floor start)``
    (1e-4 of the start's variance with the relative floors), where the likelihood is higher."""
    theta = np.asarray(theta, float)
    low = theta <= AT_FLOOR * floors
    held = low.copy()
    best = None
    for k in np.flatnonzero(low):
        t = theta.copy()
        t[k] = max(float(np.sqrt(floors[k] * max(start[k], floors[k]))), AT_FLOOR * 2.0 * floors[k])
        ll, payload = evaluate(t)
        # a rise within rounding does not free it (it would cycle between floor and probe)
        if _accepted(ll, l0) and ll > l0 + FALL_TOLERANCE * max(abs(l0), 1.0) and (best is None or ll > best[1]):
            best = (t, ll, payload)
    if best is not None:
        held[np.flatnonzero(best[0] != theta)] = False
    return held, best


def update(theta, floors, start, evaluate, l0, proposals, *, probe: bool = True) -> Update:
    """The monotone safeguarded update of the variance components (module docstring).

    ``proposals(held)`` yields ``(proposal, halvings)`` pairs in the order they are tried, each
    ``proposal`` a function of none giving the proposed components (computed only when reached)
    with the components ``held`` unchanged.  ``evaluate(theta) -> (loglik, payload)``, ``-inf``
    where the residual covariances are not positive definite; ``l0`` the current likelihood.
    ``probe=False``: the components at their floors are held without asking the likelihood (one
    evaluation each saved; the refinement probes near the optimum, where it decides convergence)."""
    theta = np.asarray(theta, float)
    if probe:
        held, best = floor_holds(theta, floors, start, evaluate, l0)
        if best is not None:
            return Update(best[0], best[2], best[1], held, False)
    else:
        held = theta <= AT_FLOOR * np.asarray(floors, float)
    for propose, halvings in proposals(held):
        new = bounded(propose(), theta, floors)
        if new is None or np.array_equal(new, theta):
            continue
        for _ in range(halvings + 1):
            ll, payload = evaluate(new)
            if _accepted(ll, l0):
                return Update(new, payload, ll, held, False)
            new = np.sqrt(new * theta)
    return Update(theta, None, l0, held, True)
