"""Joint maximum-likelihood refinement of several cameras and targets recorded at the same stations.

Model (the station model of :mod:`handeye.refinement.model`, once per observation).  An
observation ``o`` is camera ``k`` seeing target ``t`` at station ``i``; it predicts Z_t::

    (1)  Z_t = P_i X_k C_o,      P_i = base_T_gripper[i]  (eye-to-hand: its inverse),

with the residual ``r_o = [Log(R_Zo R_Zt^T), t_Zo - t_Zt]`` and the Jacobians of
:func:`handeye.refinement.model._jacobians` (eqs. (3), (4) there) for ``X = X_k``, ``Z = Z_t``.
The parameters are ``[X_1 .. X_K, Z_1 .. Z_T]``, each ``[dtheta, dt]`` with the updates
``R <- Exp(dtheta) R``, ``t <- t + dt``.

Noise (the one noise model, :class:`handeye.noise.Noise`): the robot pose noise of station i
enters every observation made at station i, the sensor noise is independent per observation.
The observations of one station are therefore correlated: the residuals of station i, stacked
over its observations, have the covariance

    (2)  Sigma_i = Jg_i Sigma_g Jg_i^T + blockdiag_o(Js_o Sigma_c Js_o^T),

a block per station (not per observation).  This is what makes the camera-to-camera transform
better determined than two separate calibrations make it: the robot error of a station moves all
cameras together, and the joint model knows that.  Each station's block has one 6-row slot per
(camera, target) pair of the data; a slot the station does not observe has zero residual, zero
Jacobian and a decoupled unit covariance (it adds nothing to the cost, the information or the
log-determinant), so every station is one ``(6 S, 6 S)`` block and all stations are handled as
one stacked array.

The variance components are those of the single-camera refinement (``COMPONENTS`` of
:mod:`handeye.noise`), estimated by the same REML Fisher scoring
(:func:`handeye.refinement.variance._reml_step`), with the same Kenward-Roger small-sample
covariance and Satterthwaite degrees of freedom; ``per_camera=True`` gives every camera its own
sensor components.  With one camera and one target the model, and so the result, is exactly
that of :func:`handeye.refinement.refine`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import DegenerateMotionError, HandEyeError, OptionError
from ..noise import as_noise
from . import ascent as _ascent
from .model import _jacobians, _retract
from .solver import _newton_step
from .variance import (
    sigma_stds,
    _COMPONENT_NAMES,
    _COMPONENTS,
    _reml_loglik,
    _reml_step,
    _reml_terms,
    kenward_roger,
    MIN_DOF_PER_COMPONENT,
    MODEL_DESCRIPTIONS,
    RELATIVE_FLOOR,
    satterthwaite_dof,
    VARIANCE_FLOOR,
)


@dataclass
class JointRefinement:
    """Output of :func:`refine_joint`."""

    X: np.ndarray                    # (K, 4, 4)
    Z: np.ndarray                    # (T, 4, 4)
    covariance: np.ndarray           # (6K + 6T, 6K + 6T), [X_1 .. X_K, Z_1 .. Z_T], each [dtheta, dt]
    dof_effective: dict              # Satterthwaite dof: {"X": [(rot, trans)] * K, "Z": [(rot, trans)] * T}
    noise: dict                      # description of the noise model used
    noise_estimated: bool
    residuals: np.ndarray            # (M, 6) per observation at the optimum
    mahalanobis: np.ndarray          # (N,) per station, sqrt(r_i^T Sigma_i^-1 r_i) over its observations
    cost: float
    n_iterations: int
    converged: bool
    kind: str | None = None
    theta: np.ndarray | None = field(default=None, repr=False)
    dof_terms: tuple | None = field(default=None, repr=False)   # (A, F, active) of the variance components
    #: With ``estimate_scale``: the sensor scale of every (camera, target) pair observed, ``(S,)``,
    #: the pairs ``(S, 2)`` (camera, target indices, in the order of ``camera * T + target``), and
    #: their effective dof; the covariance then has ``6K + 6T + S`` rows, the scales last.
    scale: np.ndarray | None = None
    scale_pairs: np.ndarray | None = None
    dof_scale: list | None = None


def _components(kind: str, n_cameras: int, per_camera: bool) -> list:
    """``(name, pose, idx, camera or None)`` of the variance components."""
    out = []
    for name, (pose, idx) in zip(_COMPONENT_NAMES[kind], _COMPONENTS[kind]):
        if pose == "sensor" and per_camera and n_cameras > 1:
            out += [(f"{name}[{k}]", pose, idx, k) for k in range(n_cameras)]
        else:
            out.append((name, pose, idx, None))
    return out


def refine_joint(P, C, station, camera, target, X0, Z0, *, setup: str = "eye_in_hand", noise="auto",
                 per_camera: bool = False, max_iterations: int = 200, tol: float = 1e-9, noise_tol: float = 1e-5,
                 small_sample: bool = True, estimate_scale: bool = False, scale0=None,
                 theta0: tuple | None = None) -> JointRefinement:
    """Joint ML refinement of K hand-eye transforms and T target poses (module docstring).

    Parameters
    ----------
    P : ndarray (N, 4, 4)
        Robot-side poses of the stations (:func:`handeye.motions.robot_poses`).
    C : ndarray (M, 4, 4)
        The observations' ``cam_T_target``; ``station``, ``camera``, ``target`` ``(M,)`` say
        which station, camera and target each one is (at most one per (station, camera, target)).
    X0, Z0 : ndarray (K, 4, 4), (T, 4, 4)
        Starting values (closed forms).
    noise : estimated model name, Noise or dict
        As in :func:`handeye.refinement.refine`; given noise must be the same for every station
        (sigmas or one 6x6 covariance per pose).
    per_camera : bool
        Estimate the sensor variance components of every camera separately.
    estimate_scale : bool
        Also estimate one sensor scale per (camera, target) pair observed: its translations are
        multiplied by ``s`` (the ``s`` of :mod:`handeye.refinement.model`, eq. (1), column ``ds``
        of eq. (3)), starting from ``scale0`` (``(S,)``, default 1).  The robot's translations are
        metric, so every pair's scale is determined; a camera's and a target's share of it are not.
    theta0 : (kind, theta), optional
        Variance components to start from (a previous fit's ``kind`` and ``theta`` on the same
        observations), as in :func:`handeye.refinement.refine`.

    Raises
    ------
    DegenerateMotionError
        Too few residual degrees of freedom, or a singular information matrix.
    HandEyeError
        A singular residual covariance, variance components that collapse.
    """
    P = np.asarray(P, float)
    C = np.asarray(C, float)
    station, camera, target = (np.asarray(a, dtype=np.intp) for a in (station, camera, target))
    X, Z = np.array(X0, float), np.array(Z0, float)
    n, m, K, T = len(P), len(C), len(X), len(Z)
    pairs, slot = np.unique(camera * T + target, return_inverse=True)
    slot = slot.ravel()
    S, D, p = len(pairs), 6 * len(pairs), 6 * (K + T) + (len(pairs) if estimate_scale else 0)
    q = 6 * (K + T)                                             # the pose parameters; the scales follow
    slot_camera = pairs // T
    scale = np.ones(S) if scale0 is None else np.array(scale0, dtype=float).reshape(-1)
    if scale.shape != (S,) or not np.all(np.isfinite(scale) & (scale > 0)):
        raise HandEyeError(f"scale0: {S} positive finite scales expected (one per camera and target pair)")
    grid = np.full((n, S), -1)
    grid[station, slot] = np.arange(m)
    if (grid[station, slot] != np.arange(m)).any():
        raise HandEyeError("two observations of the same target by the same camera at the same station")
    dof = 6 * m - p
    if dof <= 0:
        raise DegenerateMotionError(f"{m} observations leave no residual degrees of freedom for {K} camera(s) and {T} "
                                    f"target(s) (6 M - {p} = {dof}); record more stations", "too_few_motions")
    miss = np.repeat(grid < 0, 6, axis=1)                       # (N, D): slots a station does not observe
    offset = np.zeros((n, D, D))
    offset[:, np.arange(D), np.arange(D)] = miss
    noise = as_noise(noise)
    given = noise.given
    if given:
        if noise.has_covariance and any(getattr(noise, f) is not None and getattr(noise, f).ndim == 3
                                        for f in ("robot_cov", "sensor_cov")):
            raise OptionError("noise: a rig calibration takes one covariance per pose (6x6), not one per station")
        Cg, Cs = (c[0] for c in noise.covariances(1))
        kind, comps = None, []
    else:
        kind = noise.estimate
        comps = _components(kind, K, per_camera)
        if dof < MIN_DOF_PER_COMPONENT * len(comps):
            kind = "lumped"
            comps = _components(kind, K, False)

    def linearize(X, Z):
        J = np.zeros((n, D, p))
        Jg = np.zeros((n, D, 6))
        Js = np.zeros((n, D, 6))
        r = np.zeros((n, D))
        for s in range(S):                                     # one vectorized call per (camera, target)
            o = np.flatnonzero(slot == s)
            k, t = int(slot_camera[s]), int(pairs[s] % T)
            Jo, Jgo, Jso, ro = _jacobians(P[station[o]], C[o], X[k], Z[t], scale[s], setup, estimate_scale)
            rows, st = slice(6 * s, 6 * s + 6), station[o]
            J[st, rows, 6 * k:6 * k + 6] = Jo[:, :, :6]
            J[st, rows, 6 * (K + t):6 * (K + t) + 6] = Jo[:, :, 6:12]
            if estimate_scale:
                J[st, rows, q + s] = Jo[:, :, 12]
            Jg[st, rows], Js[st, rows], r[st, rows] = Jgo, Jso, ro
        return J, Jg, Js, r

    def matrices(Jg, Js):
        """Residual covariance per unit variance of each component ``(nc, N, D, D)``."""
        out = []
        for _, pose, idx, cam in comps:
            if pose == "robot":
                Jc = Jg[:, :, list(idx)]
                out.append(Jc @ np.swapaxes(Jc, -1, -2))
                continue
            M = np.zeros((n, D, D))
            for s in range(S):
                if cam is None or slot_camera[s] == cam:
                    b = slice(6 * s, 6 * s + 6)
                    Jc = Js[:, b][:, :, list(idx)]
                    M[:, b, b] = Jc @ np.swapaxes(Jc, -1, -2)
            out.append(M)
        return np.stack(out)

    def given_cov(Jg, Js):
        Sg = Jg @ Cg @ np.swapaxes(Jg, -1, -2)
        for s in range(S):
            b = slice(6 * s, 6 * s + 6)
            Sg[:, b, b] += Js[:, b] @ Cs @ np.swapaxes(Js[:, b], -1, -2)
        return Sg

    def inverse(Sig):
        Sr = Sig + offset
        d = np.sqrt(np.clip(np.diagonal(Sr, axis1=1, axis2=2), 1e-300, None))
        Sn = Sr / (d[:, :, None] * d[:, None, :])
        try:
            L = np.linalg.cholesky(Sn)
            bad = np.diagonal(L, axis1=1, axis2=2).min(1) ** 2 <= 1e-14
        except np.linalg.LinAlgError:
            bad = np.linalg.eigvalsh(Sn)[:, 0] <= 1e-14
        if bad.any():
            i = int(np.argmax(bad))
            raise HandEyeError(f"station {i}: the noise model leaves the residual covariance singular; give non-zero "
                               "noise for the rotations and translations of at least one of the two poses")
        Li = np.linalg.inv(L)
        W = (np.swapaxes(Li, -1, -2) @ Li) / (d[:, :, None] * d[:, None, :])
        return W * ~(miss[:, :, None] | miss[:, None, :])

    def quad(r, W):
        return np.einsum("na,nab,nb->n", r, W, r)

    J, Jg, Js, r = linearize(X, Z)
    w = np.ones(n)
    theta = floors = unit = None
    if not given:
        obs_r = r.reshape(n, S, 6)[grid >= 0]
        vr = max(np.mean(obs_r[:, :3] ** 2), VARIANCE_FLOOR)
        vt = max(np.mean(obs_r[:, 3:] ** 2), VARIANCE_FLOOR)
        unit = np.array([idx[0] < 3 for _, _, idx, _ in comps])
        if kind == "lumped":
            theta = np.where(unit, vr, vt)
        else:
            theta = np.where(unit, vr / 2, vt / 2)
        floors = np.maximum(np.where(unit, vr, vt) * RELATIVE_FLOOR, VARIANCE_FLOOR)
        theta_start = theta.copy()
        if theta0 is not None and theta0[0] == kind and len(theta0[1]) == len(theta):
            # as in refine(): components held at their floors restart from the isotropic start
            t0 = np.asarray(theta0[1], dtype=float)
            theta = np.where(t0 > 4 * floors, t0, theta)
    converged, it, dtheta = False, 0, 0.0
    broken = [False]
    for it in range(1, max_iterations + 1):
        if not given:
            Mk = matrices(Jg, Js)
            W = inverse(np.tensordot(theta, Mk, 1))

            def evaluate(t):
                ll = _reml_loglik(t, Mk, r, J, w, offset=offset)
                return ll, None

            def proposals(held):
                try:
                    step = _reml_step(Mk, r, J, W, w, floors, theta=theta, held=held)
                except (ValueError, np.linalg.LinAlgError):
                    broken[0] = True        # no step can be computed: not known to be converged
                    return
                yield (lambda: step), _ascent.HALVINGS

            # the monotone safeguarded REML ascent of handeye.refinement.ascent, as in refine()
            broken = [False]
            new = _ascent.update(theta, floors, theta_start, evaluate,
                                 _reml_loglik(theta, Mk, r, J, w, offset=offset), proposals).theta
            ref = np.where(unit, new[unit].max(), new[~unit].max() if (~unit).any() else 1.0)
            dtheta = float(np.max(np.abs(new - theta) / ref))
            theta = new
            W = inverse(np.tensordot(theta, Mk, 1))
        else:
            W = inverse(given_cov(Jg, Js))
        JtW = np.swapaxes(J, -1, -2) @ W
        H = (JtW @ J).sum(0)
        g = (JtW @ r[:, :, None]).sum(0)[:, 0]
        delta = _newton_step(H, g, singular=(
            "the stations do not determine every camera and target: the joint information matrix is singular "
            "(condition {cond:.3g})") if it == 1 else None)
        X = np.stack([_retract(X[k], delta[6 * k:6 * k + 6]) for k in range(K)])
        Z = np.stack([_retract(Z[t], delta[6 * (K + t):6 * (K + t) + 6]) for t in range(T)])
        if estimate_scale:
            scale = scale + delta[q:]
            if not np.all(scale > 0):
                raise HandEyeError("the sensor scales are not determined by these stations (a scale went negative "
                                   "in the refinement): the robot must translate as well as rotate between stations")
        J, Jg, Js, r = linearize(X, Z)
        size = 1.0 + max(np.abs(X[:, :3, 3]).max(), np.abs(Z[:, :3, 3]).max())
        if float(np.max(np.abs(delta)) / size) < tol and (given or dtheta < noise_tol):
            converged = not broken[0]
            break

    if given:
        W = inverse(given_cov(Jg, Js))
        d2 = quad(r, W)
    else:
        Mk = matrices(Jg, Js)
        W = inverse(np.tensordot(theta, Mk, 1))
        d2 = quad(r, W)
        factor = float(np.sum(d2)) / dof            # the level at the optimum (1 at the REML fixed point)
        theta, W, d2 = theta * factor, W / factor, d2 / factor
    H = np.einsum("nap,nab,nbq->pq", J, W, J)
    cov = np.linalg.inv(H)
    cov = 0.5 * (cov + cov.T)
    blocks = [slice(6 * b + h, 6 * b + h + 3) for b in range(K + T) for h in (0, 3)]
    blocks += [slice(q + j, q + j + 1) for j in range(p - q)]
    if given:
        desc = {"model": "given", "level": "given", "pose_noise": noise.to_dict()}
        nu = [float("inf")] * len(blocks)
        terms = None
    else:
        F, A, _, B = _reml_terms(Mk, J, W, w, with_B=True)
        active = theta > 4 * floors
        nu = satterthwaite_dof(cov, A, F, active, blocks)
        if small_sample:
            cov = kenward_roger(cov, A, B, F, active)
        sig = np.sqrt(theta)
        desc = {"model": MODEL_DESCRIPTIONS[kind] + (", sensor components per camera" if per_camera and K > 1
                                                     and kind != "lumped" else ""),
                "level": "estimated from the residuals (restricted maximum likelihood)",
                "dof": int(dof),
                "sigmas": {c[0]: float(v) for c, v in zip(comps, sig)},
                "sigmas_std": dict(zip((c[0] for c in comps), sigma_stds(theta, F, active))),
                "pose_noise": noise.to_dict()}
        terms = (A, F, active)
    nu_scale = list(np.asarray(nu, float)[2 * (K + T):])
    nu = np.asarray(nu, float)[:2 * (K + T)].reshape(K + T, 2)
    obs_r = r.reshape(n, S, 6)[station, slot]
    return JointRefinement(
        X=X, Z=Z, covariance=cov, dof_effective={"X": nu[:K].tolist(), "Z": nu[K:].tolist()}, noise=desc,
        noise_estimated=not given, residuals=obs_r, mahalanobis=np.sqrt(d2), cost=float(np.sum(d2)),
        n_iterations=it, converged=converged, kind=kind, theta=theta, dof_terms=terms,
        scale=scale if estimate_scale else None,
        scale_pairs=np.stack([slot_camera, pairs % T], 1) if estimate_scale else None,
        dof_scale=[float(v) for v in nu_scale] if estimate_scale else None)


def derived_dof(L: np.ndarray, cov: np.ndarray, terms) -> float:
    """Satterthwaite degrees of freedom of ``tr(L C L^T)`` (:func:`satterthwaite_dof` for a linear
    function ``L`` of the parameters, e.g. the rotation or translation of a camera-to-camera
    transform); ``terms`` is :attr:`JointRefinement.dof_terms`; ``inf`` when the noise was given."""
    if terms is None:
        return float("inf")
    A, F, act = terms[0], terms[1], np.flatnonzero(terms[2])
    if len(act) == 0:
        return float("inf")
    LC = L @ cov
    v = float(np.trace(LC @ L.T))
    grad = np.einsum("ij,kjl,il->k", LC, A, LC)[act]
    var = float(grad @ np.linalg.pinv(F[np.ix_(act, act)]) @ grad)
    return float(v * v / var) if var > 0 else float("inf")
