"""The refinement itself: Gauss-Newton with variance components, robust weights, covariance."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import DegenerateMotionError, HandEyeError
from ..motions import robot_poses
from . import ascent as _ascent
from .model import _jacobians, _model, _quad, _residual_vectors, _retract
from ..noise import KINDS, Noise, as_noise
from .variance import (
    sigma_stds,
    _COMPONENT_NAMES,
    _COMPONENTS,
    _evaluate,
    _factor,
    _factor_components,
    _weighted_sums,
    _reml_newton_step_columns,
    _reml_terms_columns,
    component_columns,
    component_covariance,
    kenward_roger,
    kenward_roger_sum,
    MIN_DOF_PER_COMPONENT,
    MODEL_DESCRIPTIONS,
    RELATIVE_FLOOR,
    satterthwaite_dof,
    VARIANCE_FLOOR,
)


LOSSES = ("linear", "huber", "cauchy")


NOISE_MODELS = KINDS


#: Mahalanobis radius (6 dof) beyond which robust losses down-weight a station: sqrt(chi2_6(0.95)).
ROBUST_RADIUS = float(np.sqrt(12.5916))


#: While the variance components still change by more than this (relative to the largest of their
#: unit) per iteration, they are updated by Fisher scoring, as the refinement always did (robust
#: far from the optimum, where Newton's quadratic model of the restricted likelihood is not);
#: nearer, by Newton steps (scoring when a Newton step does not raise the likelihood).
NEAR_OPTIMUM = 5e-2


#: With a robust loss, the variance components are updated this many times, then frozen.
ROBUST_NOISE_UPDATES = 10


def _newton_step(H: np.ndarray, g: np.ndarray, *, singular: str | None = None) -> np.ndarray:
    """The Gauss-Newton step ``-H^-1 g`` of the normal equations, solved with ``H`` scaled to a
    unit diagonal (rotations in radians and translations in metres differ by orders).

    With ``singular`` (a message with a ``{cond}`` field), a numerically singular ``H`` (smallest
    eigenvalue of the scaled matrix under 1e-12 of the largest) raises a
    :class:`~handeye.errors.DegenerateMotionError` (Zhuang & Roth 1991, Lemma 2: the stations do
    not determine the unknowns).  Used by :func:`refine` and the joint rig refinement.
    """
    d = np.sqrt(np.clip(np.diag(H), 1e-300, None))
    Hn = H / np.outer(d, d)
    if singular is not None:
        lam = np.linalg.eigvalsh(Hn)
        if lam[0] <= 1e-12 * lam[-1]:
            raise DegenerateMotionError(singular.format(cond=lam[-1] / max(lam[0], 1e-300)), "parallel_axes")
    return -np.linalg.solve(Hn, g / d) / d


def fixed_basis(fixed, p: int) -> np.ndarray | None:
    """Orthonormal basis ``N (p, p')`` of the parameter directions ``delta`` with ``fixed @ delta
    = 0`` (the refinement's ``fixed``: values held instead of estimated), or None."""
    if fixed is None:
        return None
    Fx = np.atleast_2d(np.asarray(fixed, dtype=float))
    if Fx.ndim != 2 or Fx.shape[1] != p or not np.all(np.isfinite(Fx)):
        raise HandEyeError(f"fixed must be a finite (m, {p}) array of tangent directions, got shape {Fx.shape}")
    _, sv, Vt = np.linalg.svd(Fx)
    return Vt[int(np.sum(sv > 1e-12 * max(sv[0], 1e-300))):].T


def _robust_weights(d2: np.ndarray, loss: str) -> np.ndarray:
    if loss == "linear":
        return np.ones_like(d2)
    c2 = ROBUST_RADIUS**2
    if loss == "huber":
        d = np.sqrt(d2)
        return np.where(d <= ROBUST_RADIUS, 1.0, ROBUST_RADIUS / np.maximum(d, 1e-300))
    return 1.0 / (1.0 + d2 / c2)


@dataclass
class Refinement:
    """Output of :func:`refine`."""

    X: np.ndarray
    Z: np.ndarray
    scale: float
    covariance: np.ndarray           # (6, 6) X: [dtheta, dt]
    covariance_Z: np.ndarray         # (6, 6) Z: [dtheta, dt] in Z's parent frame
    scale_std: float | None
    covariance_full: np.ndarray      # (p, p) [X, Z (, s)]
    noise: dict                      # description of the noise model used
    noise_estimated: bool
    mahalanobis: np.ndarray          # (N,) sqrt(r_i^T Sigma_i^-1 r_i) at the optimum
    weights: np.ndarray              # (N,) robust weights at the optimum
    cost_initial: float              # sum of squared Mahalanobis residuals, final noise model
    cost: float
    n_iterations: int
    converged: bool
    residual_cov: np.ndarray = field(repr=False, default=None)  # (N, 6, 6) Sigma_i
    kind: str | None = None          # estimated model's name, None when given
    theta: np.ndarray | None = None  # its variance components

    def summary(self) -> str:
        """A short text: convergence, cost, the 1-sigma uncertainty of X (deg, mm), the noise model."""
        sd = np.sqrt(np.clip(np.diag(self.covariance), 0.0, None))
        lines = [f"maximum-likelihood refinement of X and Z: {'converged' if self.converged else 'NOT converged'} in "
                 f"{self.n_iterations} iterations over {len(self.mahalanobis)} stations; cost (sum of squared "
                 f"Mahalanobis residuals) {self.cost_initial:.4g} -> {self.cost:.4g}",
                 "  X std rotation [deg]: " + " ".join(f"{v:.4f}" for v in np.degrees(sd[:3]))
                 + ", translation [mm]: " + " ".join(f"{v:.3f}" for v in 1000.0 * sd[3:])
                 + " (1 sigma, X's parent frame; [dtheta, dt], R_true = Exp(dtheta) R_est)",
                 f"  noise model: {self.kind + ', estimated from the residuals' if self.noise_estimated else 'given'}"]
        if self.scale_std is not None:
            lines.append(f"  sensor scale {self.scale:.6f} +- {self.scale_std:.6f} (1 sigma)")
        return "\n".join(lines)


def station_mahalanobis(base_T_gripper, cam_T_target, X, Z, rf: Refinement, *, setup: str = "eye_in_hand",
                        noise="auto") -> np.ndarray:
    """``sqrt(r_i^T Sigma_i^-1 r_i)`` ``(N,)`` of every station (fitted or not) under ``rf``'s
    noise model; ``noise`` is the model given to the refinement (needed when it was given)."""
    P = robot_poses(np.asarray(base_T_gripper, float), setup)
    C = np.asarray(cam_T_target, float)
    _, Jg, Js, r = _jacobians(P, C, X, Z, rf.scale, setup, False)
    if rf.kind is not None:
        S = component_covariance(rf.theta, component_columns(rf.kind), np.concatenate([Jg, Js], -1))
    else:
        Cg, Cs = noise.covariances(len(P))
        S = Jg @ Cg @ np.swapaxes(Jg, -1, -2) + Js @ Cs @ np.swapaxes(Js, -1, -2)
    return np.sqrt(_quad(r, np.linalg.inv(S)))


def refine(
    base_T_gripper,
    cam_T_target,
    X0: np.ndarray,
    Z0: np.ndarray,
    *,
    setup: str = "eye_in_hand",
    noise: str | Noise = "auto",
    loss: str = "linear",
    estimate_scale: bool = False,
    scale0: float = 1.0,
    max_iterations: int = 200,
    tol: float = 1e-9,
    noise_tol: float = 1e-5,
    noise_updates: int | None = None,
    small_sample: bool = True,
    fixed: np.ndarray | None = None,
    theta0: tuple | None = None,
) -> Refinement:
    """Maximum-likelihood refinement of X and Z (and the sensor scale) from a closed form.

    Parameters
    ----------
    base_T_gripper, cam_T_target : ndarray (N, 4, 4)
        Validated absolute poses, metres.
    X0, Z0 : ndarray (4, 4)
        Initial estimates (closed form).
    setup : {"eye_in_hand", "eye_to_hand"}
    noise : {"auto", "diagonal", "isotropic"} or Noise
        Estimated noise model, or a given one (module docstring).
    loss : {"linear", "huber", "cauchy"}
        Robust loss on each station's Mahalanobis residual (6 dof), radius
        :data:`ROBUST_RADIUS`; applied by iterative reweighting.  The covariance is then the
        inverse of the weighted information (an approximation).
    estimate_scale : bool
        Also estimate the scale of the sensor translations (starting from ``scale0``).
    max_iterations, tol, noise_tol : int, float, float
        Iteration limit; convergence when the Gauss-Newton step is below ``tol`` (relative) and
        no variance component changed by more than ``noise_tol`` of the largest one of its unit.
    noise_updates : int or None
        ``None`` (default, linear loss): update the variance components until convergence; an
        integer freezes them after that many updates (robust losses: :data:`ROBUST_NOISE_UPDATES`).
    small_sample : bool
        Apply the Kenward-Roger correction to the covariance when the noise is estimated.
    fixed : ndarray (m, p), optional
        Tangent directions held at their starting values: every update ``delta`` satisfies
        ``fixed @ delta = 0`` (parameters ``[dtheta_X, dt_X, dtheta_Z, dt_Z (, ds)]``).  For what
        the data cannot determine and the user gives (:mod:`handeye.reduced`): the model is
        solved in the complement ``delta = N eta`` (``N`` an orthonormal basis of the null space
        of ``fixed``), the residual dof is ``6 N - (p - m)``, and the covariance ``N H_N^-1 N^T``
        has zero variance along the held directions.
    theta0 : (kind, theta), optional
        Variance components to start from (a previous fit's ``Refinement.kind`` and ``theta`` on
        the same stations), used when the estimated model is that ``kind``: the iteration then
        starts next to its fixed point (the scale check refits with the scale free), and its
        first update of the components is the Newton step (scoring only where that step does not
        raise the restricted likelihood), as near the optimum.

    Raises
    ------
    HandEyeError
        Too few stations, bad covariance shapes or non-PSD covariances, singular residual
        covariances.
    DegenerateMotionError
        The information matrix is singular: the stations do not determine X (and Z, s).
    """
    G = np.asarray(base_T_gripper, float)
    C = np.asarray(cam_T_target, float)
    n = len(G)
    if loss not in LOSSES:
        raise HandEyeError(f"loss must be one of {LOSSES}, got {loss!r}")
    p = 13 if estimate_scale else 12
    if n < 3:
        raise DegenerateMotionError(f"refinement needs at least 3 stations, got {n}", "too_few_motions")
    P = robot_poses(G, setup)
    X, Z, s = np.array(X0, float), np.array(Z0, float), float(scale0)
    basis = fixed_basis(fixed, p)
    if basis is not None:
        p = basis.shape[1]
    dof = 6 * n - p

    noise = as_noise(noise)
    given = noise.given
    if given:
        Cg, Cs = noise.covariances(n)
        kind = None
    else:
        kind = noise.estimate
        if dof < MIN_DOF_PER_COMPONENT * len(_COMPONENTS[kind]):
            kind = "lumped"
        E = component_columns(kind)          # each component: columns of [J_robot | J_sensor]
        if dof <= 0:
            raise DegenerateMotionError(
                f"{n} stations leave no residual degrees of freedom to estimate the noise level "
                f"(6 N - {p} = {dof}); give the noise (handeye.Noise) or record more stations",
                "too_few_motions")

    def covs(Jall, theta):
        if given:
            J_g, J_s = Jall[:, :, :6], Jall[:, :, 6:]
            return J_g @ Cg @ np.swapaxes(J_g, -1, -2) + J_s @ Cs @ np.swapaxes(J_s, -1, -2)
        return component_covariance(theta, E, Jall)

    def inverse(S, factored=None):
        """``Sigma^-1`` of the covariances ``S`` (a function of none: formed only to name a
        station whose covariance is singular, when ``factored``, their :func:`_factor`, is given)."""
        f = (_factor(S) if factored is None else factored) if not callable(S) else factored
        if f is None or f[2].any():
            S = S() if callable(S) else S
            d = np.sqrt(np.clip(np.diagonal(S, axis1=1, axis2=2), 1e-300, None))
            bad = f[2] if f is not None else np.linalg.eigvalsh(S / (d[:, :, None] * d[:, None, :]))[:, 0] <= 1e-14
            lam = np.linalg.eigvalsh(S)
            i = int(np.argmax(bad)) if bad.any() else int(np.argmin(lam[:, 0]))
            raise HandEyeError(
                f"station {i}: the noise model leaves the residual covariance singular (eigenvalues "
                f"{lam[i].tolist()}); give non-zero noise for the rotations and translations of at "
                "least one of the two poses")
        return f[0]

    Jm, Jall, r = _model(P, C, X, Z, s, setup, estimate_scale)
    J = Jm if basis is None else Jm @ basis
    theta = None
    started_near = False
    if not given:
        # isotropic start: rotation and translation residual variances split between the poses
        vr = max(np.mean(r[:, :3] ** 2), VARIANCE_FLOOR)
        vt = max(np.mean(r[:, 3:] ** 2), VARIANCE_FLOOR)
        start = {"robot": (vr / 2, vt / 2), "sensor": (vr / 2, vt / 2)} if kind != "lumped" else \
            {"sensor": (vr, vt)}
        theta = np.array([start[pose][0 if idx[0] < 3 else 1] for pose, idx in _COMPONENTS[kind]])
        # relative floors keep every residual covariance positive definite when a component is
        # driven to zero (sigma at least 1e-4 of the start's rotation / translation sigma)
        floors = np.maximum(np.array([(vr if idx[0] < 3 else vt) * RELATIVE_FLOOR for _, idx in _COMPONENTS[kind]]),
                            VARIANCE_FLOOR)
        theta_start = theta.copy()      # where a component at its floor is probed toward (ascent)
        if theta0 is not None and theta0[0] == kind and len(theta0[1]) == len(theta):
            # components held at their floors restart from the isotropic start: from the floor the
            # clipped scoring steps would climb (or not) far more slowly than they converge
            t0 = np.asarray(theta0[1], dtype=float)
            theta = np.where(t0 > 4 * floors, t0, theta)
            started_near = True
    X_init, Z_init, s_init = X.copy(), Z.copy(), s
    unit = None if given else np.array([idx[0] < 3 for _, idx in _COMPONENTS[kind]])   # rad^2 (else m^2)
    if noise_updates is None and loss != "linear":
        # with a robust loss the weights and the variance components feed each other and drift
        # together very slowly; freeze the components after ROBUST_NOISE_UPDATES updates
        noise_updates = ROBUST_NOISE_UPDATES
    w = np.ones(n)
    converged = False
    broken = [False]
    it = 0
    dtheta = 0.0 if started_near else np.inf
    for it in range(1, max_iterations + 1):
        if not given and (noise_updates is None or it <= noise_updates):
            # one REML (Fisher-scoring) step of the variance components at the current
            # linearization, then a Gauss-Newton step with the new weights: the two converge
            # together, so the result does not depend on where X started.
            broken = [False]
            f0 = _factor_components(theta, E, Jall)
            Pinv = inverse(lambda: component_covariance(theta, E, Jall), f0)
            w = np.ones(n) if loss == "linear" else _robust_weights(_quad(r, Pinv), loss)
            ev0 = _evaluate(None, r, J, w, factored=f0)

            def evaluate(t):
                e = _evaluate(None, r, J, w, factored=_factor_components(t, E, Jall))
                return (-np.inf, None) if e is None else (e["loglik"], e)

            def proposals(held):
                # far from the optimum (the last update changed a component by more than
                # NEAR_OPTIMUM of the largest of its unit) the Fisher-scoring step, halved in
                # log-variance (robust); near it first the Newton step, which converges at
                # Newton's rate, then the scoring step when the Newton step does not rise
                try:
                    newton, fisher = _reml_newton_step_columns(E, Jall, r, J, Pinv, w, theta, floors, H=ev0["H"],
                                                               b=ev0["b"], hb=ev0["hb"],
                                                               newton=dtheta <= NEAR_OPTIMUM, held=held)
                except (ValueError, np.linalg.LinAlgError):
                    # the information of the linearization is singular: no step can be computed,
                    # and the components are not known to be converged
                    broken[0] = True
                    return
                if newton is not None:
                    yield (lambda: newton), 0
                yield fisher, _ascent.HALVINGS

            # a monotone, safeguarded ascent of the restricted likelihood (handeye.refinement.ascent):
            # components at their floors held while the likelihood says they would not grow, no
            # component changed by more than a factor 100 in one update, a step taken only if the
            # likelihood does not fall (else halved in log-variance)
            # (the floors are probed near the optimum, where convergence is decided: the last
            # update changed no component by more than NEAR_OPTIMUM)
            up = _ascent.update(theta, floors, theta_start, evaluate, ev0["loglik"], proposals,
                                probe=dtheta <= NEAR_OPTIMUM)
            new, ev = up.theta, up.evaluation
            del ev0, f0     # (N, 6, 6) arrays
            # change relative to the largest component of the same unit (rad^2 or m^2)
            ref = np.where(unit, new[unit].max(), new[~unit].max() if (~unit).any() else 1.0)
            dtheta = float(np.max(np.abs(new - theta) / ref))
            theta = new
            # the accepted step's evaluation holds Sigma^-1, H and g at the new components
            Pinv = inverse(component_covariance(theta, E, Jall)) if ev is None or ev["bad"].any() else ev["Pinv"]
        else:
            Pinv = inverse(covs(Jall, theta))
            dtheta = 0.0
            ev = None
        w = np.ones(n) if loss == "linear" else _robust_weights(_quad(r, Pinv), loss)
        if ev is not None and loss == "linear":
            H, g = ev["H"], ev["b"]
        else:
            H, g, _ = _weighted_sums(Pinv, J, r, w)
        delta = _newton_step(H, g, singular=(
            "the stations do not determine X and Z: the refinement's information matrix is singular "
            "(condition {cond:.3g}); check that the robot rotates about at least two different axes")
            if it == 1 else None)
        if basis is not None:
            delta = basis @ delta
        X = _retract(X, delta[:6])
        Z = _retract(Z, delta[6:12])
        if estimate_scale:
            s = s + delta[12]
        # (the last linearization's arrays are not needed any more: the kernels write into them)
        Jm, Jall, r = _model(P, C, X, Z, s, setup, estimate_scale, out=(Jm, Jall, r))
        J = Jm if basis is None else Jm @ basis
        step = float(np.max(np.abs(delta[:12]) / (1.0 + np.abs(np.concatenate([X[:3, 3], Z[:3, 3]])).max())))
        frozen = given or (noise_updates is not None and it >= noise_updates)
        if step < tol and (frozen or dtheta < noise_tol):
            converged = not broken[0]
            break

    # final noise model, information and covariance at the optimum
    S = covs(Jall, theta)
    Pinv = inverse(S)
    d2 = _quad(r, Pinv)
    w = _robust_weights(d2, loss)
    if not given:
        # the level (a common factor of the weights, which does not move the optimum) from
        # chi^2 / dof at the optimum; at the REML fixed point the factor is 1
        factor = float(np.sum(w * d2)) / dof
        theta, S, Pinv, d2 = theta * factor, S * factor, Pinv / factor, d2 / factor
        w = _robust_weights(d2, loss)
    H, _, _ = _weighted_sums(Pinv, J, r, w)
    cov = np.linalg.inv(H)
    cov = 0.5 * (cov + cov.T)
    r0 = _residual_vectors(P, C, X_init, Z_init, s_init)
    cost0 = float(_quad(r0, Pinv).sum())
    if given:
        desc = {"model": "given", "level": "given", "pose_noise": noise.to_dict()}
    else:
        F, A, _ = _reml_terms_columns(E, Jall, J, Pinv, w, Hinv=cov)
        active = theta > 4 * floors
        blocks = [slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12)] + ([slice(12, 13)] if estimate_scale else [])
        if basis is None:
            nu = satterthwaite_dof(cov, A, F, active, blocks)
        else:
            nu = satterthwaite_dof(basis @ cov @ basis.T, basis[None] @ A @ basis.T[None], F, active, blocks)
        if small_sample:
            cov = kenward_roger(cov, A, None, F, active,
                                weighted_B=lambda Wt: kenward_roger_sum(E[active], Jall, J, Pinv, w, Wt))
        sig = np.sqrt(theta)
        robot = np.array([pose == "robot" for pose, _ in _COMPONENTS[kind]])
        share = None
        if robot.any():
            Sr = component_covariance(np.where(robot, theta, 0.0), E, Jall)
            share = {"rotation": float(np.trace(Sr[:, :3, :3], axis1=1, axis2=2).sum()
                                       / np.trace(S[:, :3, :3], axis1=1, axis2=2).sum()),
                     "translation": float(np.trace(Sr[:, 3:, 3:], axis1=1, axis2=2).sum()
                                          / np.trace(S[:, 3:, 3:], axis1=1, axis2=2).sum())}
        desc = {"model": MODEL_DESCRIPTIONS[kind],
                "level": "estimated from the residuals (restricted maximum likelihood)",
                "dof": int(dof),
                "dof_effective": {"X_rotation": nu[0], "X_translation": nu[1],
                                  "Z_rotation": nu[2], "Z_translation": nu[3],
                                  **({"scale": nu[4]} if estimate_scale else {})},
                "sigmas": {name: float(v) for name, v in zip(_COMPONENT_NAMES[kind], sig)},
                "sigmas_std": dict(zip(_COMPONENT_NAMES[kind], sigma_stds(theta, F, active))),
                **({"robot_share": share} if share else {}),
                "pose_noise": noise.to_dict()}   # the model asked for (the estimates: "sigmas")
    if basis is not None:
        cov = basis @ cov @ basis.T
    return Refinement(
        X=X, Z=Z, scale=s, covariance=cov[:6, :6], covariance_Z=cov[6:12, 6:12],
        scale_std=float(np.sqrt(cov[12, 12])) if estimate_scale else None, covariance_full=cov,
        noise=desc, noise_estimated=not given, mahalanobis=np.sqrt(d2), weights=w,
        cost_initial=cost0, cost=float(np.sum(d2)), n_iterations=it, converged=converged,
        residual_cov=S, kind=kind, theta=theta,
    )
