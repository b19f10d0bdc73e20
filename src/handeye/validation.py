"""Validation of a calibration (``handeye.validate``, ``handeye.compare``, ``handeye.touch``):
prediction of new stations, leave-one-out cross-validation, drift between two calibrations,
and the touch test.  (The module is ``validation``, so that it cannot hide the function
``handeye.validate``.)

Every check compares an observed error with what the calibration itself predicts for it: the
covariance of X and Z (and the sensor scale) propagated to first order to the predicted pose or
point, plus the pose noise of the refinement's noise model (:mod:`handeye.refinement`, the same
Jacobians and the same variance components), and states a verdict with its test statistic,
degrees of freedom and p-value.

New stations (:func:`validate`)
    Each new station ``j`` predicts Z, ``Z_j = P_j X S(C_j)``; its residual ``r_j`` (the
    refinement's 6-vector, :func:`handeye.refinement.station_residuals`) is the error of the
    predicted target pose ``inv(P_j X) Z`` against the measured one, expressed in Z's parent
    frame (the same angle in degrees and length in millimetres in every frame).  Under the
    calibration's model, ``r_j = J_j d + e_j`` with ``d ~ N(0, Sigma)`` the estimation error of
    (X, Z, s), shared by all new stations, and ``e_j ~ N(0, S_j)`` the station's pose noise, so
    the stacked residual has covariance ``V = blockdiag(S_j) + J Sigma J^T`` and
    ``Q = r^T V^-1 r`` is chi-square with ``6 M`` degrees of freedom (computed through the
    Woodbury identity, never forming V).  With it the verdict uses ``T``, the part of ``Q`` a
    change of the calibrated parameters explains (:func:`_prediction_statistic`, on
    ``rank(J^T V^-1 J)`` dof): a moved camera puts its whole non-centrality into ``T``.  The
    verdict's p-value is that of ``min(p_Q, p_T)`` (the min-P combination, Westfall & Young 1993),
    and the GLS estimate of that change of X is reported (``X_change``).  When the noise was
    estimated, ``Q`` and ``T`` are computed with
    the estimated components (each floored at COMPONENT_FLOOR of the largest of its unit,
    :func:`_floored`) and their p-values are read off their joint distribution *simulated* under the
    calibration's linearized model (:func:`_simulated_calibrations`, :func:`_simulated_p_new`):
    simulated calibration noise, the variance components re-estimated by REML in every draw as
    the refinement estimates them, the parameters re-fitted with those weights, simulated new
    stations, the same statistic.  That is the exact small-sample distribution of ``Q`` in the
    linearized Gaussian model at the estimated noise (a parametric bootstrap of the test:
    Davison & Hinkley 1997, ch. 4; Halekoh & Hojsgaard 2014 for tests in mixed models).  Why not
    an F approximation: the analytic reference ``Q / (6 M) ~ lam F(6 M, nu)`` (``nu`` the
    Satterthwaite 1946 dof of the estimated noise level along V, ``lam`` the second-order
    inflation by the uncertainty of the noise model's *shape*, Kackar & Harville 1984; Kenward
    & Roger 1997; :func:`_dof_noise`) expands Q to second order in the estimated components.
    With 6 stations the six components of the default model are estimated from 24 residual
    dof, often at zero (the non-negativity boundary), far outside that expansion: measured, the
    F reference passes 0.920 (model-exact noise) and 0.935 (arm with kinematic error) of
    consistent calibrations at 6 stations (400 data sets each; docs/validation.md, "Why the
    p-values are simulated").  The F approximation still gives the per-station
    p-values and bounds, and the full test when there are no calibration stations to simulate.
    ``target_moved=True`` re-estimates the target pose Z from the new stations (the target was
    moved between the recordings) and tests X alone on ``6 M - 6`` degrees of freedom.

Leave-one-out (:func:`cross_validate`, run by every refined :func:`handeye.calibrate`)
    Every station is predicted from the fit without it, by the Gauss-Markov deletion identities
    at the refinement's optimum (no refit; Cook & Weisberg 1982, ch. 2): with ``V_i = J_i H^-1
    J_i^T``, the leave-one-out prediction error is ``e_(i) = S_i (S_i - V_i)^-1 r_i`` with
    covariance ``S_i (S_i - V_i)^-1 S_i`` (= ``S_i + J_i H_(i)^-1 J_i^T``) and Mahalanobis
    distance ``D_i = r_i^T (S_i - V_i)^-1 r_i``.  With the noise level re-estimated without the
    station, ``t_i = D_i (dof - k) / (dof - D_i)`` and ``t_i / k ~ F(k, dof - k)`` (``k`` = 6
    less the directions the fit determines entirely).  The verdict sums the ``t_i``: the sum of
    the plain ``D_i`` is fixed by the estimated noise level, the sum of the externally
    studentized ones grows when some stations are predicted worse than their error bar says
    (outliers, heavy tails, a wrong shape of the noise model).  Its null distribution is
    simulated (the linearized model with the estimated noise shape, level re-estimated in every
    draw: a parametric bootstrap of the statistic), so the p-value is honest at 6 stations.

Drift (:func:`compare`)
    ``dX = [Log(R_new R_old^T), t_new - t_old]`` (X's parent frame) against the two
    calibrations' covariances: ``Q = dX^T (Sigma_old + Sigma_new)^-1 dX``.  With an estimated
    noise, Q (at the floored components) is referred to its distribution simulated under both
    calibrations' models (the same simulated calibrations as for new stations); without the
    stations to simulate, ``Q / 6 ~ F(6, nu)`` with ``nu`` the Welch-Satterthwaite combination
    of the two calibrations' effective degrees of freedom (which ignores the uncertainty of the
    noise model's shape: measured 0.90-0.93 pass rates at 6-20 stations).

Touch test (:func:`touch`)
    A point touched with the robot's tool tip (base frame) and measured by the camera (camera
    frame): the camera point mapped into the base frame through X (and the robot pose for
    eye-in-hand) against the touched one, with the covariance of X, the robot's estimated pose
    noise and the given measurement noise of the two points propagated to first order.
"""

from __future__ import annotations

import dataclasses
import threading
import warnings
from dataclasses import dataclass, field

import numpy as np

from . import se3
from .stats import chi2, f as fdist
from .motions import robot_poses
from .errors import HandEyeError, HandEyeWarning, UsageError

#: Level of the verdicts: a consistent calibration passes with probability about 1 - ALPHA.
ALPHA = 0.05
#: Strong evidence: p below this is reported as "clearly inconsistent".
ALPHA_STRONG = 0.001
#: Below this many residual degrees of freedom per variance component, the uncertainty of the
#: estimated noise model is evaluated with every component at least COMPONENT_FLOOR times the
#: largest of its unit (rad^2 or m^2): a component estimated near zero from few stations may
#: well not be zero.
SMALL_SAMPLE_DOF_PER_COMPONENT = 12
COMPONENT_FLOOR = 0.05
#: Draws of the simulated null distribution of the leave-one-out statistic.
LOO_DRAWS = 500
#: Draws of the simulated null distributions of the new-station and drift statistics when the
#: noise was estimated (Monte Carlo error of the p-value about 0.011 at 0.05 with 400 draws; the
#: test keeps its level for any number of draws).
NULL_DRAWS = 400
#: Fisher-scoring iterations of the variance components in every simulated calibration.
NULL_REML_ITERATIONS = 25
#: Stations x draws of one block of the simulated calibrations (bounds the memory).
NULL_BLOCK = 40000
#: Above this many stations the cross-validation is skipped (the per-station lists would bloat
#: the result; outliers among that many stations are :mod:`handeye.robust`'s job).
LOO_MAX_STATIONS = 5000
#: Cap of an externally studentized statistic (a station holding all the residual), kept finite
#: so that result files hold finite numbers.
T_CAP = 1e9


# ------------------------------------------------------------------------------ distributions


# chi2 and fdist (scipy.stats' F) come from handeye.stats, the one home of the distributions


# ------------------------------------------------------------------------------ the model


@dataclass
class Model:
    """The statistical model of a refined calibration at its optimum (what every check needs).

    ``cov`` is the covariance of the parameters ``[dtheta_X, dt_X, dtheta_Z, dt_Z (, ds)]``
    (Kenward-Roger adjusted when the noise was estimated, as the result reports it), ``Hinv``
    the plain inverse information, ``F`` the REML information of the variance components
    ``theta`` (None when the noise was given), ``A`` the derivatives ``-dH/dtheta_k``.

    With values given instead of estimated (``calibrate(dof=4)``: X's position along the robot's
    axis, and its yaw with ``camera_yaw``; :func:`handeye.reduced.fixed_directions`), ``basis``
    ``N (p, p')`` spans the estimated directions: the information is that of ``N^T J`` and every
    covariance ``N (.) N^T`` is zero along the given ones, as the refinement reports it
    (``J_fit`` holds the reduced Jacobians ``J N``).
    """

    X: np.ndarray
    Z: np.ndarray
    scale: float
    setup: str
    estimate_scale: bool
    kind: str | None
    theta: np.ndarray | None
    noise: object | None                # a given refine.Noise (kind None)
    cov: np.ndarray
    Hinv: np.ndarray
    F: np.ndarray | None
    A: np.ndarray | None
    active: np.ndarray | None
    dof: int | None                     # residual dof 6 N - p of the fit (None: noise given)
    n_fit: int
    source: str = ""
    F_test: np.ndarray | None = None    # F for the uncertainty of the noise model in the tests
    J_fit: np.ndarray | None = None     # (N, 6, p) Jacobians of the calibration's stations
    Mk_fit: np.ndarray | None = None    # (K, N, 6, 6) their variance-component matrices
    theta_sim: np.ndarray | None = None  # the components the simulated null distributions use
    basis: np.ndarray | None = None     # (p, p') the estimated directions when some are given (dof=4)
    null_cache: dict = field(default_factory=dict, repr=False)   # simulated calibrations by (draws, seed)

    @property
    def p(self) -> int:
        return 13 if self.estimate_scale else 12

    def jacobians(self, base_T_gripper, cam_T_target):
        """``J (M, 6, p)``, ``Jg``, ``Js (M, 6, 6)``, residuals ``r (M, 6)`` of stations."""
        from . import refinement as _refine

        P = robot_poses(np.asarray(base_T_gripper, float), self.setup)
        return _refine._jacobians(P, np.asarray(cam_T_target, float), self.X, self.Z, self.scale, self.setup,
                                  self.estimate_scale)

    def components(self, Jg, Js) -> np.ndarray | None:
        """``M_ik`` ``(K, M, 6, 6)`` of the estimated model (None when the noise was given)."""
        from . import refinement as _refine

        return None if self.kind is None else _refine._component_matrices(self.kind, Jg, Js)

    def station_cov(self, Jg, Js, Mk=None) -> np.ndarray:
        """Pose-noise covariance ``S_j`` ``(M, 6, 6)`` of the residuals of stations."""
        if self.kind is not None:
            Mk = self.components(Jg, Js) if Mk is None else Mk
            return np.tensordot(self.theta, Mk, 1)
        Cg, Cs = _given_covariances(self.noise, len(Jg))
        return Jg @ Cg @ np.swapaxes(Jg, -1, -2) + Js @ Cs @ np.swapaxes(Js, -1, -2)

    def robot_cov(self) -> np.ndarray:
        """The robot's pose-noise covariance ``[rotation (gripper frame), translation (base)]``."""
        from . import refinement as _refine

        out = np.zeros((6, 6))
        if self.kind is not None:
            for th, (pose, idx) in zip(self.theta, _refine._COMPONENTS[self.kind]):
                if pose == "robot":
                    out[list(idx), list(idx)] += th
            return out
        Cg, _ = _given_covariances(self.noise, 1)
        return np.array(Cg[0])

    def sensor_cov(self) -> np.ndarray:
        """The sensor's pose-noise covariance ``[rotation, translation]`` (camera frame)."""
        from . import refinement as _refine

        out = np.zeros((6, 6))
        if self.kind is not None:
            for th, (pose, idx) in zip(self.theta, _refine._COMPONENTS[self.kind]):
                if pose == "sensor":
                    out[list(idx), list(idx)] += th
            return out
        _, Cs = _given_covariances(self.noise, 1)
        return np.array(Cs[0])

    def theta_cov(self) -> np.ndarray | None:
        """``Var(theta_hat) = 2 F^-1`` over the active components (zeros elsewhere)."""
        if self.F is None:
            return None
        act = np.flatnonzero(self.active)
        out = np.zeros_like(self.F)
        if len(act):
            out[np.ix_(act, act)] = 2.0 * np.linalg.pinv(self.F[np.ix_(act, act)])
        return out


def _given_covariances(noise, n: int):
    """Robot and sensor covariances ``(n, 6, 6)`` of a given Noise for n stations; per-station
    covariances apply to their own stations only."""
    for c, name in ((noise.robot_cov, "robot_cov"), (noise.sensor_cov, "sensor_cov")):
        if c is not None and np.ndim(c) == 3 and len(c) != n:
            raise UsageError(f"the noise gives per-station {name} covariances ({len(c)} stations): they do not apply "
                             f"to {n} other stations; pass noise= with one 6x6 covariance (or sigmas) per pose")
    return noise.covariances(n)


def given_noise_record(noise) -> dict:
    """The given noise as plain data for a result's noise model (``robot_cov`` and
    ``sensor_cov``, 6x6 ``[rotation (rad), translation (m)]`` in the refinement's frames); empty
    when it is given per station (it then does not apply to other stations)."""
    for c in (noise.robot_cov, noise.sensor_cov):
        if c is not None and np.ndim(c) == 3:
            return {}
    Cg, Cs = noise.covariances(1)
    return {"robot_cov": [[float(v) for v in row] for row in Cg[0]],
            "sensor_cov": [[float(v) for v in row] for row in Cs[0]],
            "covariance_order": "rotation (rad), translation (m); robot: gripper-frame rotation, base-frame "
                                "translation; sensor: camera frame"}


def _kind_of(sigmas: dict) -> str | None:
    from . import refinement as _refine

    keys = set(sigmas)
    for kind, names in _refine._COMPONENT_NAMES.items():
        if set(names) == keys:
            return kind
    return None


def _as_noise(noise):
    from . import refinement as _refine

    if noise is None or isinstance(noise, _refine.Noise) or hasattr(noise, "covariances"):
        return noise                     # refine.Noise, or the one model handeye.noise.Noise
    if isinstance(noise, dict):
        known = [f.name for f in dataclasses.fields(_refine.Noise)]
        unknown = [str(k) for k in noise if k not in known]
        if unknown:
            from .errors import OptionError

            raise OptionError(f"noise: unknown key(s) {', '.join(map(repr, unknown))}; known keys: {', '.join(known)}")
        return _refine.Noise(**noise)
    raise UsageError(f"noise must be a handeye.refinement.Noise or a dict of its fields, got {type(noise).__name__}")


def _full(m: Model, M: np.ndarray) -> np.ndarray:
    """``N M N^T`` for matrices ``(..., p', p')`` of the estimated directions (identity without
    given values)."""
    N = m.basis
    return M if N is None else N @ M @ N.T


def _fixed_of(cal, p: int):
    """The directions a calibration held at given values (``calibrate(dof=4)``), or None."""
    g = getattr(cal, "given", None)
    if not g:
        return None
    from . import reduced

    return reduced.fixed_directions(p, np.asarray(cal.X, float) if g.get("camera_yaw_deg") is not None else None)


def _sqrt_psd(S: np.ndarray) -> np.ndarray:
    """``L (..., q, q)`` with ``L L^T = S`` for symmetric positive semi-definite ``S`` (zero
    along the directions a given value holds, where a Cholesky factor does not exist)."""
    lam, U = np.linalg.eigh(0.5 * (S + np.swapaxes(S, -1, -2)))
    return U * np.sqrt(np.clip(lam, 0.0, None))[..., None, :]


def model_from_fit(base_T_gripper, cam_T_target, X, Z, *, setup: str, scale: float = 1.0,
                   estimate_scale: bool = False, kind: str | None = None, theta=None, noise=None,
                   source: str = "", information_only: bool = False, fixed=None) -> Model:
    """The model of a refinement at ``(X, Z, scale)`` on its stations: information, covariance
    (Kenward-Roger adjusted for an estimated noise, as :func:`handeye.refinement.refine` reports it)
    and the REML information of the variance components ``theta`` of model ``kind`` (or a given
    ``noise``).  ``fixed (m, p)``: directions held at given values, as the refinement's
    ``fixed`` (:class:`Model`, ``basis``)."""
    return _model_from_fit(base_T_gripper, cam_T_target, X, Z, setup=setup, scale=scale,
                           estimate_scale=estimate_scale, kind=kind, theta=theta, noise=noise, source=source,
                           information_only=information_only, fixed=fixed)[0]


def _model_from_fit(base_T_gripper, cam_T_target, X, Z, *, setup: str, scale: float = 1.0,
                    estimate_scale: bool = False, kind: str | None = None, theta=None, noise=None,
                    source: str = "", information_only: bool = False, fixed=None):
    """:func:`model_from_fit`, and what the leave-one-out test needs of the same stations (so that
    it is not computed twice): ``(model, (J, r, S))`` with the full Jacobians ``J (N, 6, p)``, the
    residuals ``r (N, 6)`` and the stations' noise covariances ``S (N, 6, 6)``."""
    from . import refinement as _refine

    G = np.asarray(base_T_gripper, float)
    C = np.asarray(cam_T_target, float)
    n = len(G)
    m = Model(X=np.asarray(X, float), Z=np.asarray(Z, float), scale=float(scale), setup=setup,
              estimate_scale=bool(estimate_scale), kind=kind, theta=None if theta is None else np.asarray(theta, float),
              noise=noise, cov=None, Hinv=None, F=None, A=None, active=None, dof=None, n_fit=n, source=source)
    J_all, Jg, Js, r = m.jacobians(G, C)
    from .refinement.solver import fixed_basis

    N = m.basis = fixed_basis(fixed, m.p)
    J = J_all if N is None else J_all @ N             # the estimated directions only
    Mk = m.components(Jg, Js)
    m.J_fit, m.Mk_fit = J, Mk
    S = m.station_cov(Jg, Js, Mk)
    W = _inv_spd(S, "calibration station")
    pp = J.shape[-1]
    H = J.reshape(6 * n, pp).T @ (W @ J).reshape(6 * n, pp)          # sum_n J_n^T W_n J_n
    try:
        Hinv = np.linalg.inv(H)
    except np.linalg.LinAlgError:
        raise HandEyeError("the calibration's stations do not determine X and Z (singular information)") from None
    Hinv = 0.5 * (Hinv + Hinv.T)
    m.Hinv = m.cov = _full(m, Hinv)
    if kind is not None:
        m.dof = 6 * n - J.shape[-1]
    if kind is not None and not information_only:
        F, A, _, B = _refine._reml_terms(Mk, J, W, np.ones(n), with_B=True)
        unit_rot = np.array([idx[0] < 3 for _, idx in _refine._COMPONENTS[kind]])
        ref = np.where(unit_rot, m.theta[unit_rot].max(), m.theta[~unit_rot].max() if (~unit_rot).any() else 1.0)
        # a component at the refinement's floor (1e-8 of its kind's initial variance) is not estimated
        active = m.theta > 1e-6 * ref
        m.F, m.A, m.active = F, _full(m, A), active
        m.cov = _full(m, _refine.kenward_roger(Hinv, A, B, F, active))
        m.F_test = F
        m.theta_sim = m.theta
        K = len(m.theta)
        if m.dof < SMALL_SAMPLE_DOF_PER_COMPONENT * K:
            # few residual dof per component: a component estimated near zero would get a
            # variance near zero (Var(theta_k) ~ theta_k^2); its true value may be far from
            # zero, so the uncertainty of the noise model is evaluated with every component at
            # least COMPONENT_FLOOR of the largest of its unit (measured: bench_validate.py)
            th = m.theta.copy()
            for u in (True, False):
                sel = unit_rot == u
                if sel.any():
                    th[sel] = np.maximum(th[sel], COMPONENT_FLOOR * th[sel].max())
            Wf = _inv_spd(np.tensordot(th, Mk, 1), "calibration station")
            m.F_test = _refine._reml_terms(Mk, J, Wf, np.ones(n))[0]
            m.theta_sim = th
    return m, (J_all, r, S)


def model_of(calibration, *, noise=None) -> Model:
    """The statistical model of a refined :class:`~handeye.Calibration` (or a result file's
    reloaded one, :func:`handeye.io.load_calibration`), rebuilt at its X, Z (and scale) from
    the stations it was fitted on (its inliers) and its noise model.

    ``noise`` (a :class:`handeye.refinement.Noise` or a dict of its fields) is needed when the
    calibration's noise was given (a result records that it was given, not its values); it
    replaces the calibration's noise model otherwise.
    """
    cal = calibration
    if not getattr(cal, "refined", False):
        raise HandEyeError("the calibration was not refined (closed form only, refine=False): it has no covariance "
                         "to validate against; calibrate with the default refinement")
    if cal.base_T_gripper is None or cal.cam_T_target is None:
        raise HandEyeError("the calibration holds no stations (a result file without its 'samples' section): the "
                         "covariance of X and Z cannot be propagated to new stations")
    G, C = np.asarray(cal.base_T_gripper, float), np.asarray(cal.cam_T_target, float)
    if cal.inliers is not None:
        inl = np.asarray(cal.inliers, bool)
        G, C = G[inl], C[inl]
    scale = 1.0 if cal.scale is None else float(cal.scale)
    noise = _as_noise(noise)
    desc = cal.noise or {}
    source = ""
    if noise is None and isinstance(desc.get("pose_noise"), dict):
        # the noise in handeye.noise's schema, when the result records it and it was given
        from .noise import Noise as _Noise

        pn = _Noise.from_dict(desc["pose_noise"])
        if getattr(pn, "given", False):
            noise, source = pn, "the noise given to the calibration"
    if noise is None and desc.get("robot_cov") is not None and desc.get("sensor_cov") is not None:
        from . import refinement as _refine

        try:
            noise = _refine.Noise(robot_cov=np.array(desc["robot_cov"], float),
                                  sensor_cov=np.array(desc["sensor_cov"], float))
            noise.covariances(1)
        except (TypeError, ValueError) as e:
            raise HandEyeError(f"the calibration's given noise covariances are not valid 6x6 covariances: {e}") from None
        source = "the noise given to the calibration"
    if noise is not None:
        kind, theta, source = None, None, source or "the noise given to the check"
    elif desc.get("sigmas") and _kind_of(desc["sigmas"]) is not None:
        kind = _kind_of(desc["sigmas"])
        from . import refinement as _refine

        theta = np.array([desc["sigmas"][k] for k in _refine._COMPONENT_NAMES[kind]], float) ** 2
        if not (np.isfinite(theta).all() and (theta >= 0).all()):
            raise HandEyeError("the calibration's noise sigmas are not finite non-negative numbers")
        theta = np.maximum(theta, _refine.VARIANCE_FLOOR)
        source = "the calibration's estimated noise model"
    elif desc.get("model") != "given":
        # an image calibration (pixel-level noise) or a result without its noise model: the
        # pose-level noise model is estimated from the calibration's own stations at its X, Z
        from . import refinement as _refine

        fixed = _fixed_of(cal, 13 if cal.scale is not None else 12)
        rf = _refine.refine(G, C, cal.X, cal.Z, setup=cal.setup, estimate_scale=cal.scale is not None, scale0=scale,
                            fixed=fixed)
        kind, theta = rf.kind, rf.theta
        source = "a pose-level noise model estimated from the calibration's stations"
        # the model at the calibration's own X and Z (what is validated), with the noise the
        # pose-level refit estimated
        return model_from_fit(G, C, cal.X, cal.Z, setup=cal.setup, scale=scale, estimate_scale=cal.scale is not None,
                              kind=kind, theta=theta, source=source, fixed=fixed)
    else:
        raise HandEyeError("the calibration's noise was given, and a result records that it was given, not its "
                         "values: pass the same noise (noise=, its robot and sensor sigmas)")
    return model_from_fit(G, C, cal.X, cal.Z, setup=cal.setup, scale=scale, estimate_scale=cal.scale is not None,
                          kind=kind, theta=theta, noise=noise, source=source,
                          fixed=_fixed_of(cal, 13 if cal.scale is not None else 12))


def noise_of(calibration) -> tuple:
    """The pose noise a refined calibration estimated (or was given), as the per-axis sigmas a
    study or a plan draws from (:class:`handeye.noise.Noise`), and where it came from.

    The calibration's noise model is resolved as :func:`model_of` resolves it (the estimated
    variance components; the given noise when the result records it; for an image calibration,
    the pose-level noise estimated from its stations); given covariances give the sigmas of
    their diagonals.  Raises :class:`HandEyeError` when the calibration has no usable noise model
    (not refined, no stations, a given noise whose values the result does not record)."""
    from .noise import Noise

    m = model_of(calibration)
    if m.kind is not None:
        noise = Noise.from_components(m.kind, np.sqrt(np.maximum(np.asarray(m.theta, float), 0.0)))
        return noise, m.source
    n = m.noise
    if getattr(n, "has_covariance", False) or not hasattr(n, "sigmas"):
        Cg, Cs = _given_covariances(n, 1)
        dg, ds = np.sqrt(np.maximum(np.diag(Cg[0]), 0.0)), np.sqrt(np.maximum(np.diag(Cs[0]), 0.0))
        return (Noise(robot_rot=dg[:3], robot_trans=dg[3:], sensor_rot=ds[:3], sensor_trans=ds[3:]),
                f"{m.source} (the sigmas of its covariances' diagonals)")
    return n, m.source


def _inv_spd(S: np.ndarray, what: str) -> np.ndarray:
    """Inverses of symmetric positive definite 6x6 blocks, with an error naming the station."""
    d = np.sqrt(np.clip(np.diagonal(S, axis1=-2, axis2=-1), 1e-300, None))
    Sn = S / (d[..., :, None] * d[..., None, :])
    lam = np.linalg.eigvalsh(Sn)
    bad = lam[..., 0] <= 1e-13 * np.maximum(lam[..., -1], 1e-300)
    if bad.any():
        i = int(np.argmax(bad))
        raise HandEyeError(f"{what} {i + 1}: the noise model leaves its residual covariance singular (give non-zero "
                           "noise for the rotations and translations of at least one of the two poses)")
    return np.linalg.inv(Sn) / (d[..., :, None] * d[..., None, :])


def _bounds(cov: np.ndarray, level: float, dof) -> tuple[np.ndarray, np.ndarray]:
    """95 % bounds (deg, mm) of the rotation angle and translation length of errors with
    per-station covariances ``cov`` ``(M, 6, 6)`` (:func:`handeye.result.norm_bound`)."""
    from .result import norm_bound

    n = len(cov)
    b = norm_bound(np.concatenate([cov[:, :3, :3], cov[:, 3:, 3:]]), level, dof)     # one call for both blocks
    return np.degrees(b[:n]), 1000.0 * b[n:]


def _verdict_words(p: float, level: float = ALPHA) -> str:
    if p >= level:
        return f"consistent (p = {p:.3g} >= {level:g})"
    if p >= ALPHA_STRONG:
        return f"NOT consistent at the {100 * level:g} % level (p = {p:.3g})"
    return f"NOT consistent: clearly beyond the error bars (p = {p:.2g} < {ALPHA_STRONG:g})"


def _floats(v) -> list:
    """A list of Python floats (plain data for result files)."""
    return np.asarray(v, float).tolist()


def _errors(r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation angle (deg) and translation length (mm) of 6-vector errors ``(M, 6)``."""
    return np.degrees(np.linalg.norm(r[:, :3], axis=1)), 1000.0 * np.linalg.norm(r[:, 3:], axis=1)


# ------------------------------------------------------------------------------ new stations


@dataclass
class Validation:
    """Prediction errors of stations against what the calibration predicts for them.

    Per station (``rotation_deg``, ``translation_mm``): the error of the predicted target pose;
    ``bound_rotation_deg`` / ``bound_translation_mm`` the 95 % bounds the calibration's
    covariance and the pose noise predict for it; ``mahalanobis2`` its squared Mahalanobis
    distance, ``p_station`` its p-value; ``calibration_share`` the fraction of the predicted
    translation variance that comes from the calibration's own uncertainty (the rest is pose
    noise).  ``statistic`` (on ``dof`` and, for an estimated noise, ``dof_noise`` degrees of
    freedom), ``p_value`` and ``consistent`` are the joint test.
    """

    kind: str                         # "new_stations" or "leave_one_out"
    setup: str
    n_stations: int
    rotation_deg: np.ndarray
    translation_mm: np.ndarray
    bound_rotation_deg: np.ndarray
    bound_translation_mm: np.ndarray
    mahalanobis2: np.ndarray
    p_station: np.ndarray
    calibration_share: np.ndarray
    statistic: float
    dof: float
    dof_noise: float | None
    p_value: float
    test: str
    consistent: bool
    level: float = ALPHA
    stations: list = field(default_factory=list)       # 1-based station numbers
    notes: list = field(default_factory=list)
    # new stations that repeat the calibration's own (1-based, ``stations`` numbering; with the
    # calibration station each repeats, 1-based): no independent check (:func:`own_stations`)
    own_stations: list = field(default_factory=list)
    target_moved: bool = False
    Z_new: np.ndarray | None = None
    noise_scale: float = 1.0          # lam of Q / dof ~ lam F(dof, dof_noise)
    # new stations: the verdict combines Q (``statistic``, every direction, its p-value
    # ``p_all``) and T, the part of Q a change of the calibration explains (``statistic_change``
    # on ``dof_change``, ``p_change``); ``X_change`` the change of X ``[dtheta, dt]`` the new
    # stations suggest (R_new = Exp(dtheta) R_X) with its covariance under an unchanged X
    p_all: float | None = None
    statistic_change: float | None = None
    dof_change: int | None = None
    p_change: float | None = None
    X_change: np.ndarray | None = None
    X_change_cov: np.ndarray | None = None

    @property
    def verdict(self) -> str:
        return _verdict_words(self.p_value, self.level)

    def to_dict(self) -> dict:
        what = ("new stations predicted from the calibration" if self.kind == "new_stations"
                else "every calibration station predicted from the fit without it (leave-one-out)")
        rms_r = float(np.sqrt(np.mean(self.rotation_deg ** 2)))
        rms_t = float(np.sqrt(np.mean(self.translation_mm ** 2)))
        out = {
            "what": what,
            "definition": "per station, the error of the predicted target pose (cam_T_target from X, Z and the robot "
                          "pose) against the measured one: rotation angle (deg) and translation length (mm); bounds "
                          "are the 95 % bounds predicted by the calibration's covariance plus the estimated pose noise",
            "n_stations": int(self.n_stations),
            "station_numbering": "1-based",
            "stations": [int(s) for s in self.stations],
            "rotation_deg": {"rms": rms_r, "max": float(self.rotation_deg.max()),
                             "per_station": _floats(self.rotation_deg)},
            "translation_mm": {"rms": rms_t, "max": float(self.translation_mm.max()),
                               "per_station": _floats(self.translation_mm)},
            "predicted_bound_95": {"rotation_deg": _floats(self.bound_rotation_deg),
                                   "translation_mm": _floats(self.bound_translation_mm)},
            "mahalanobis_squared": _floats(self.mahalanobis2),
            "p_station": _floats(self.p_station),
            "calibration_share_of_predicted_translation_variance": _floats(self.calibration_share),
            "test": {"description": self.test, "statistic": float(self.statistic), "dof": float(self.dof),
                     "dof_noise": None if self.dof_noise is None or not np.isfinite(self.dof_noise)
                     else float(self.dof_noise),
                     "p_value": float(self.p_value), "level": float(self.level)},
            "consistent": bool(self.consistent),
            "verdict": self.verdict,
            "notes": list(self.notes),
        }
        if self.own_stations:
            out["calibration_stations_repeated"] = {
                "what": "stations (1-based) that repeat a station of the calibration itself (robot and sensor poses "
                        "equal): the calibration was fitted to them, so this is not an independent check and the "
                        "statistics are optimistic",
                "stations": [int(k) for k, _ in self.own_stations],
                "calibration_stations": [int(f) for _, f in self.own_stations]}
        if self.statistic_change is not None:
            out["test"]["parts"] = {
                "all": {"what": "summed Mahalanobis distance of the prediction errors (every direction)",
                        "statistic": float(self.statistic), "dof": float(self.dof), "p_value": float(self.p_all)},
                "calibration_change": {"what": "the part of it that a change of the calibration explains (a moved "
                                               "camera or target)", "statistic": float(self.statistic_change),
                                       "dof": int(self.dof_change), "p_value": float(self.p_change)}}
        if self.X_change is not None:
            out["X_change"] = self._change_dict()
        if self.target_moved:
            out["target_moved"] = True
            if self.Z_new is not None:
                from .result import describe_pose

                out["Z_new"] = describe_pose(self.Z_new)
        return out

    def _change(self):
        """Angle (deg) and length (mm) of the suggested change of X and their 95 % bounds under an
        unchanged X, or None when the new stations do not determine it (rank below 6)."""
        from .result import norm_bound

        C = self.X_change_cov
        if self.X_change is None or C is None or not np.all(np.isfinite(C)) or np.any(np.diag(C) < 0):
            return None
        d = self.X_change
        return (float(np.degrees(np.linalg.norm(d[:3]))), 1000.0 * float(np.linalg.norm(d[3:])),
                float(np.degrees(norm_bound(C[None, :3, :3], 0.95, None)[0])),
                1000.0 * float(norm_bound(C[None, 3:, 3:], 0.95, None)[0]))

    def _change_dict(self) -> dict:
        c = self._change()
        out = {"definition": "the change of X that best explains the new stations' prediction errors (generalized "
                             "least squares, the calibration's own uncertainty included): [dtheta (rad), dt (m)] in X's "
                             "parent frame, R_new = Exp(dtheta) R_X, t_new = t_X + dt; bounds: what an unchanged X "
                             "stays below in 95 % of recordings",
               "vector": [float(v) for v in self.X_change]}
        if c is not None:
            out.update(rotation_deg=c[0], translation_mm=c[1], bound_95_rotation_deg=c[2],
                       bound_95_translation_mm=c[3])
        else:
            out["note"] = "the new stations do not determine every direction of X"
        return out

    def lines(self) -> list:
        """Summary lines (shared by :meth:`summary` and the calibration's summary)."""
        rms_r = np.sqrt(np.mean(self.rotation_deg ** 2))
        rms_t = np.sqrt(np.mean(self.translation_mm ** 2))
        head = ("validation on new stations" if self.kind == "new_stations"
                else "leave-one-out cross-validation (each station predicted from the others)")
        out = [f"{head}: {self.n_stations} stations, prediction errors rms {rms_r:.4f} deg / {rms_t:.3f} mm "
               f"(max {self.rotation_deg.max():.4f} deg / {self.translation_mm.max():.3f} mm); "
               f"predicted 95 % bounds median {np.median(self.bound_rotation_deg):.4f} deg / "
               f"{np.median(self.bound_translation_mm):.3f} mm"]
        nu = "" if self.dof_noise is None or not np.isfinite(self.dof_noise) else f", noise estimated on {self.dof_noise:.1f} dof"
        if self.statistic_change is None:
            out.append(f"  verdict: {self.verdict}; {self.test}: statistic {self.statistic:.4g} on {self.dof:g} dof{nu}")
        else:
            out.append(f"  verdict: {self.verdict}; {self.test}: Q = {self.statistic:.4g} on {self.dof:g} dof "
                       f"(p = {self.p_all:.3g}), T = {self.statistic_change:.4g} on {self.dof_change} dof "
                       f"(p = {self.p_change:.3g}){nu}")
        c = self._change()
        if c is not None:
            out.append(f"  the new stations suggest X changed by {c[0]:.4f} deg / {c[1]:.3f} mm (an unchanged X stays "
                       f"below {c[2]:.4f} deg / {c[3]:.3f} mm in 95 % of recordings)")
        worst = np.argsort(self.p_station)[:3]
        beyond = [k for k in worst if self.p_station[k] < self.level]
        if beyond:
            out.append("  beyond their 95 % error bars: " + ", ".join(
                f"station {self.stations[k]} ({self.rotation_deg[k]:.4f} deg / {self.translation_mm[k]:.3f} mm, "
                f"bound {self.bound_rotation_deg[k]:.4f} / {self.bound_translation_mm[k]:.3f}, p = {self.p_station[k]:.2g})"
                for k in beyond))
        out += [f"  note: {n}" for n in self.notes]
        return out

    def summary(self) -> str:
        """Readable text: the verdict, then one line per station."""
        lines = self.lines()
        lines.append("  station  rot [deg]  bound [deg]  trans [mm]  bound [mm]  p")
        for k in range(self.n_stations):
            lines.append(f"  {self.stations[k]:7d}  {self.rotation_deg[k]:9.4f}  {self.bound_rotation_deg[k]:11.4f}  "
                         f"{self.translation_mm[k]:10.3f}  {self.bound_translation_mm[k]:10.3f}  {self.p_station[k]:.3g}")
        return "\n".join(lines)


def validate(calibration, base_T_gripper, cam_T_target, *, noise=None, target_moved: bool = False,
             level: float = ALPHA, model: Model | None = None, draws: int = NULL_DRAWS, seed: int = 0) -> Validation:
    """Predict new stations from a calibration and test the prediction errors against the error
    bars the calibration predicts for them (module docstring).

    Parameters
    ----------
    calibration : Calibration
        A refined calibration (:func:`handeye.calibrate`, or a result file reloaded by
        :func:`handeye.io.load_calibration`, which keeps its stations).
    base_T_gripper, cam_T_target : array_like (M, 4, 4)
        New stations (robot and sensor poses, metres) recorded with the same camera mounting
        (and the same target placement, unless ``target_moved``).
    noise : handeye.refinement.Noise or dict, optional
        The pose noise, needed when the calibration's noise was given.
    target_moved : bool
        The target was moved between the recordings: Z is re-estimated from the new stations
        and only X is tested (``6 M - 6`` degrees of freedom; at least 2 new stations).
    level : float
        Level of the verdict (default 0.05: a consistent calibration passes 95 % of the time).
    draws, seed : int
        Draws of the simulated null distribution of the joint statistic when the noise was
        estimated (:func:`_simulated_calibrations`), and its seed (the verdict is reproducible).

    Returns
    -------
    Validation
    """
    if not 0 < level < 1:
        raise UsageError(f"level must be in (0, 1), got {level!r}")
    cal = calibration
    m = model if model is not None else model_of(cal, noise=noise)
    G = se3.check_poses(base_T_gripper, "base_T_gripper")
    C = se3.check_poses(cam_T_target, "cam_T_target")
    if G.ndim != 3 or C.ndim != 3:
        raise HandEyeError(f"new stations must have shape (M, 4, 4); got {G.shape} and {C.shape}")
    if len(G) != len(C):
        raise HandEyeError(f"{len(G)} robot poses but {len(C)} sensor poses: one of each per new station")
    M = len(G)
    if M < 1 or (target_moved and M < 2):
        raise HandEyeError(f"{M} new station(s): validation needs at least {2 if target_moved else 1}"
                           + (" when the target moved (its pose is re-estimated from them)" if target_moved else ""))
    own = own_stations(cal, G, C)
    J, Jg, Js, r = m.jacobians(G, C)
    r_new = r
    Mk = m.components(Jg, Js)
    S = m.station_cov(Jg, Js, Mk)
    Sinv = _inv_spd(S, "new station")
    keep = np.ones(m.p, bool)
    if target_moved:
        keep[6:12] = False
    Jk = J[:, :, keep]
    Sig = m.cov[np.ix_(keep, keep)]
    Lz = J[:, :, 6:12] if target_moved else None
    Dk = _tested_directions(m, keep)
    fitted = {}
    Q, T, A_pinv, g, rank = (v[0] for v in _prediction_statistic(r[None], Sinv[None], Jk, Sig[None], Lz, Dk,
                                                                   fitted=fitted))
    Q, T = float(Q), float(T)
    dofQ = 6 * M - (6 if target_moved else 0)
    dofT = int(min(rank, dofQ))
    n_tested = int(Dk.shape[1]) if Dk is not None else int(keep.sum())
    # the change of the calibrated parameters the new stations suggest (r + J delta minimal)
    delta = -A_pinv @ g
    notes = []
    Z_new = None
    if target_moved:
        # the target pose re-fitted from the new stations (generalized least squares in the
        # linearized model r + L delta, L = dr/dZ): Q is then minimized over Z
        # (L^T V^-1 L and L^T V^-1 r as _prediction_statistic computed them)
        Lam_inv = np.linalg.inv(fitted["Lam"][0])
        dz = -Lam_inv @ fitted["bz"][0]
        r = r + (Lz @ dz)
        Z_new = _retract(m.Z, dz)
        notes.append("the target was moved: its pose was re-estimated from the new stations and X alone is tested")
    if m.basis is not None:
        notes.append("the calibration holds given values (dof=4): T tests changes of what it estimated, and the "
                     "suggested change of X is zero along the given ones")
    # per-station predicted covariance and Mahalanobis distance
    Vj = S + Jk @ Sig @ np.swapaxes(Jk, -1, -2)
    if target_moved:
        # residuals after the Z fit: each station's marginal covariance V_jj - L_j Lam^-1 L_j^T
        Vall = Vj - np.einsum("map,pq,mbq->mab", Lz, Lam_inv, Lz)
        Vj = 0.5 * (Vall + np.swapaxes(Vall, -1, -2))
        d2 = np.einsum("ma,mab,mb->m", r, np.linalg.pinv(Vj, hermitian=True), r)
    else:
        d2 = np.einsum("ma,mab,mb->m", r, _inv_spd(Vj, "new station"), r)
    calvar = np.trace((Jk @ Sig @ np.swapaxes(Jk, -1, -2))[:, 3:, 3:], axis1=1, axis2=2)
    share = calvar / np.maximum(np.trace(Vj[:, 3:, 3:], axis1=1, axis2=2), 1e-300)
    two = (f"two statistics of the {M} new stations (joint: the calibration's error is shared by all of them): "
           f"Q, their summed Mahalanobis distance on {dofQ} dof, and T, the part of Q that a change of the "
           f"calibration explains (a moved camera, a bumped target) on {dofT} dof; the verdict's p-value is that "
           "of the smaller of their two p-values")
    nu, lam = None, 1.0
    if m.kind is not None:
        nu, lam = _dof_noise(m, S, J, Mk, keep, target_moved)
        p_st = fdist.sf(d2 / (6.0 * lam), 6, nu)
        if m.J_fit is not None and m.theta_sim is not None and draws > 0:
            Q, T, pQ, pT, p, used = _simulated_p_new(m, J, Mk, r_new, keep, target_moved, draws, seed)
            test = (f"{two}, against their joint distribution simulated under the calibration's model with the "
                    f"noise re-estimated in every draw ({used} draws; Q's F approximation: Q / {dofQ} ~ "
                    f"{lam:.3f} F({dofQ}, {nu:.0f}))")
        else:
            pQ = float(fdist.sf(Q / (dofQ * lam), dofQ, nu))
            pT = float(fdist.sf(T / (dofT * lam), dofT, nu)) if dofT > 0 else 1.0
            p = min(1.0, 2.0 * min(pQ, pT))
            test = (f"{two} (Bonferroni), each by an F test, Q / {dofQ} ~ {lam:.3f} F({dofQ}, nu) (the factor: the "
                    "uncertainty of the estimated noise model's shape)")
        if nu < 15:
            notes.append(f"the noise was estimated from {m.n_fit} stations (about {nu:.0f} effective degrees of "
                         "freedom): the F quantiles are wide, so only large inconsistencies are detected")
    else:
        pQ, pT, p = _min_p_known(Q, T, dofQ, dofT)
        p_st = chi2.sf(d2, 6)
        test = f"{two}; noise given: Q ~ chi2({dofQ}), T ~ chi2({dofT}), independent of Q - T"
    br, bt = _bounds(Vj * (lam if nu is not None else 1.0), 0.95, nu)
    if m.source and "estimated from the calibration's stations" in m.source:
        notes.append("the calibration holds no pose-level noise model (image calibration): "
                     "the pose noise was estimated from its stations at its X and Z")
    if len(own):
        notes.insert(0, _own_note(own, M))
        warnings.warn(notes[0], HandEyeWarning, stacklevel=2)
    rot, tr = _errors(r)
    return Validation(kind="new_stations", setup=m.setup, n_stations=M, rotation_deg=rot, translation_mm=tr,
                      bound_rotation_deg=br, bound_translation_mm=bt, mahalanobis2=d2, p_station=p_st,
                      calibration_share=share, statistic=Q, dof=dofQ, dof_noise=nu, p_value=p, test=test,
                      consistent=bool(p >= level), level=level, stations=list(range(1, M + 1)), notes=notes,
                      target_moved=target_moved, Z_new=Z_new, noise_scale=lam,
                      own_stations=[(int(j) + 1, int(f) + 1) for j, f in own],
                      p_all=pQ, statistic_change=T, dof_change=dofT, p_change=pT, X_change=delta[:6],
                      X_change_cov=A_pinv[:6, :6] if rank >= n_tested else None)


def own_stations(calibration, base_T_gripper, cam_T_target) -> np.ndarray:
    """New stations that repeat the calibration's own: ``(K, 2)`` pairs ``(new, calibration)`` of
    0-based indices, robot and sensor poses both equal to
    :data:`handeye.diagnostics.DUPLICATE_TOL` (:func:`handeye.diagnostics.duplicate_stations`);
    empty when the calibration holds no stations."""
    from .diagnostics import duplicate_stations

    G0, C0 = getattr(calibration, "base_T_gripper", None), getattr(calibration, "cam_T_target", None)
    if G0 is None or C0 is None or not len(G0):
        return np.zeros((0, 2), int)
    n = len(G0)
    G, C = np.asarray(base_T_gripper, float), np.asarray(cam_T_target, float)
    # the calibration's stations first: a new station that repeats one is (repeat >= n, first < n)
    dup = duplicate_stations(np.concatenate([np.asarray(G0, float), G]), np.concatenate([np.asarray(C0, float), C]))
    dup = dup[(dup[:, 0] >= n) & (dup[:, 1] < n)]
    return np.stack([dup[:, 0] - n, dup[:, 1]], axis=1) if len(dup) else np.zeros((0, 2), int)


def _own_note(own: np.ndarray, M: int) -> str:
    from .diagnostics import DUPLICATE_TOL

    listed = ", ".join(f"{j + 1} = {f + 1}" for j, f in own[:5]) + (", ..." if len(own) > 5 else "")
    which = f"all {M} stations are" if len(own) == M else f"{len(own)} of the {M} stations are"
    return (f"not an independent check: {which} the calibration's own (robot and sensor poses equal to "
            f"{DUPLICATE_TOL:g} to its stations; validated = calibration station: {listed}). The calibration was "
            "fitted to them, so their prediction errors are smaller than a new station's and the verdict is "
            "optimistic; validate on stations recorded apart from the calibration (the result's leave-one-out "
            "cross-validation is the check on its own stations)")


def _retract(T, d):
    out = np.array(T, float)
    out[:3, :3] = se3.exp_so3(d[:3]) @ T[:3, :3]
    out[:3, 3] = T[:3, 3] + d[3:6]
    return out


#: The noise's degrees of freedom for the new-station test are computed on at most this many
#: new stations (a random subset beyond: they are a property of the calibration, not of M).
DOF_MAX_STATIONS = 150


def _dof_noise(m: Model, S, J, Mk, keep, target_moved: bool) -> tuple[float, float]:
    """Degrees of freedom ``nu`` and scale ``lam`` of the estimated noise for the new-station
    statistic: ``Q / q ~ lam F(q, nu)``.

    With estimated variance components ``theta_hat`` (``Var = 2 F^-1``, REML) the statistic
    ``Q = r^T W(theta_hat) r`` varies with the noise *level* along ``V``: ``nu`` is the
    Satterthwaite (1946) dof of ``tr(W V_hat) / q``, ``nu = 2 q^2 / (g^T Var g)`` with
    ``g_k = tr(W dV_k)`` and ``dV_k = blockdiag(M_jk) + J (H^-1 A_k H^-1) J^T``.  Errors in
    the *shape* of the noise model (how it splits between robot and camera, rotation about the
    optical axis, depth) inflate ``Q`` on average, to second order by the factor
    ``E = 1 + tr(Var Phi) / q``, ``Phi_kl = tr(W dV_k W dV_l)`` (Kackar & Harville 1984;
    Kenward & Roger 1997 for Wald tests), of which ``nu / (nu - 2)`` is the level's part; the
    rest is the scale ``lam = E (nu - 2) / nu`` (at least 1).  With one variance component,
    ``nu = 6 N - p`` and ``lam = 1 - 4 / nu^2``, i.e. the exact F test.  Every variance
    component counts, also one estimated at zero (its true value may not be).
    """
    n_new = len(J)
    if n_new > DOF_MAX_STATIONS:
        pick = np.random.default_rng(0).choice(n_new, DOF_MAX_STATIONS, replace=False)
        S, J, Mk = S[pick], J[pick], Mk[:, pick]
        n_new = DOF_MAX_STATIONS
    from scipy.linalg import block_diag

    Jd = J.reshape(6 * n_new, -1)
    Jk = Jd[:, keep]
    V = block_diag(*S) + Jk @ m.cov[np.ix_(keep, keep)] @ Jk.T
    W = np.linalg.inv(V)
    q = 6 * n_new
    if target_moved:
        L = Jd[:, 6:12]
        WL = W @ L
        W = W - WL @ np.linalg.solve(L.T @ WL, WL.T)
        q -= 6
    dSig = (m.Hinv[None] @ m.A @ m.Hinv[None])[:, keep][:, :, keep]
    WdV = np.stack([W @ (block_diag(*Mk[k]) + Jk @ dSig[k] @ Jk.T) for k in range(len(Mk))])
    g = np.trace(WdV, axis1=1, axis2=2)
    Phi = np.einsum("kab,lba->kl", WdV, WdV)
    var_theta = 2.0 * np.linalg.pinv(m.F_test if m.F_test is not None else m.F)
    vg = float(g @ var_theta @ g)
    nu = 2.0 * q * q / vg if vg > 0 else float("inf")
    E = 1.0 + float(np.sum(var_theta * Phi)) / q
    lam = max(1.0, E * (nu - 2.0) / nu) if np.isfinite(nu) and nu > 2 else max(1.0, E)
    return float(nu), float(lam)


# ------------------------------------------------------------------------------ simulated null




def _floored(theta: np.ndarray, unit_rot: np.ndarray) -> np.ndarray:
    """Components ``(..., K)`` with every one at least COMPONENT_FLOOR times the largest of its
    unit (rad^2 or m^2): the weights of the small-sample statistics, which a component estimated
    near zero from few stations would otherwise make arbitrarily large."""
    out = np.array(theta, float)
    for u in (True, False):
        sel = unit_rot == u
        if sel.any():
            out[..., sel] = np.maximum(out[..., sel], COMPONENT_FLOOR * out[..., sel].max(-1, keepdims=True))
    return out


def _unit_rot(kind: str) -> np.ndarray:
    from . import refinement as _refine

    return np.array([idx[0] < 3 for _, idx in _refine._COMPONENTS[kind]])


def _simulated_calibrations(m: Model, draws: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Calibrations simulated under the model's linearization (a parametric bootstrap of the
    estimation: Halekoh & Hojsgaard 2014, sec. 3; Davison & Hinkley 1997, ch. 4): station noise
    ``e_i ~ N(0, S_i(theta_sim))`` on the calibration's Jacobians, the variance components
    re-estimated by REML as the refinement estimates them (Fisher scoring, Harville 1977 eq.
    (6.6), non-negative), the parameters by generalized least squares with those estimated
    weights.  Returns ``theta* (B, K)``, the parameter errors ``d* (B, p)`` and the inverse
    information ``H(theta*)^-1 (B, p, p)`` the simulated calibration would report.

    This is what the statistic of an estimated noise model is referred to: its exact
    distribution in the linearized Gaussian model at ``theta_sim``, including the uncertainty of
    the noise level, of the noise model's shape, and the extra variance of weighting with
    estimated variances (which the analytic ``lam F`` of :func:`_dof_noise` approximates to
    second order only; measured pass rates of both in docs/validation.md and
    ``benchmarks/bench_validate.py``).  ``seed`` makes the draws reproducible; they are kept in
    ``m.null_cache``.
    """
    from . import refinement as _refine
    from .refinement.variance import _scoring_solve      # the refinement's own non-negative solve

    key = (int(draws), int(seed))
    if key in m.null_cache:
        return m.null_cache[key]
    rng = np.random.default_rng([int(seed), 0])
    J, Mk = m.J_fit, m.Mk_fit
    n, _, p = J.shape
    K = len(Mk)
    th0 = np.asarray(m.theta_sim if m.theta_sim is not None else m.theta, float)
    Lsim = np.linalg.cholesky(np.tensordot(th0, Mk, 1))
    unit_rot = np.array([idx[0] < 3 for _, idx in _refine._COMPONENTS[m.kind]])
    floor = np.where(unit_rot, th0[unit_rot].max(), th0[~unit_rot].max() if (~unit_rot).any() else 1.0) * 1e-8
    theta_out = np.empty((draws, K))
    d_out = np.empty((draws, p))
    Hinv_out = np.empty((draws, p, p))
    Jf = J.reshape(6 * n, p)

    def fit(theta, e):
        """Weights, weighted Jacobians, inverse information and GLS parameter errors."""
        W = np.linalg.inv(np.einsum("bk,knij->bnij", theta, Mk))
        WJ = W @ J[None]                                                   # (B, n, 6, p)
        Hinv = np.linalg.inv(Jf.T[None] @ WJ.reshape(len(e), 6 * n, p))
        d = (Hinv @ (np.swapaxes(WJ.reshape(len(e), 6 * n, p), 1, 2) @ e.reshape(len(e), 6 * n, 1)))[..., 0]
        return W, WJ, Hinv, d

    step = max(1, NULL_BLOCK // n)
    for a in range(0, draws, step):
        b = min(draws, a + step)
        B = b - a
        e = np.einsum("nij,bnj->bni", Lsim, rng.standard_normal((B, n, 6)))
        theta = np.broadcast_to(th0, (B, K)).copy()
        live = np.ones(B, bool)
        for _ in range(NULL_REML_ITERATIONS):
            idx = np.flatnonzero(live)
            if not len(idx):
                break
            th, ee, Bl = theta[idx], e[idx], len(idx)
            W, WJ, Hinv, d = fit(th, ee)
            res = ee - np.einsum("nap,bp->bna", J, d)
            Wr = (W @ res[..., None])[..., 0]
            g = np.einsum("bni,knij,bnj->bk", Wr, Mk, Wr)
            # F_kl = tr(Pi M_k Pi M_l) per draw, expanded per station as in _reml_terms
            PM = (W[:, None] @ Mk[None]).reshape(Bl, K, -1)                # (B, K, n 36)
            PMt = np.swapaxes(W[:, None] @ Mk[None], -1, -2).reshape(Bl, K, -1)
            F = PM @ np.swapaxes(PMt, 1, 2)
            Vv = Mk[None] @ WJ[:, None]                                    # (B, K, n, 6, p)
            A = np.swapaxes(WJ.reshape(Bl, 1, 6 * n, p), -1, -2) @ Vv.reshape(Bl, K, 6 * n, p)
            T2 = (W[:, None] @ Vv).reshape(Bl, K, -1) @ np.swapaxes((Vv @ Hinv[:, None, None]).reshape(Bl, K, -1), 1, 2)
            HA = Hinv[:, None] @ A
            F = F - T2 - np.swapaxes(T2, 1, 2) + np.einsum("bkpq,blqp->bkl", HA, HA)
            ok = np.isfinite(F).all((1, 2)) & np.isfinite(g).all(1)
            new = th.copy()
            # the scoring step with the components that would go below their floor held at it
            # (an active set, grown until every free component is above its floor: the
            # non-negative solution of _reml_step in all but rare cases, which get it exactly);
            # a draw whose step breaks down keeps its components
            held = np.zeros((Bl, K), bool)
            solved = np.zeros(Bl, bool)
            with np.errstate(all="ignore"):
                dsc = np.sqrt(np.clip(np.diagonal(F, axis1=1, axis2=2), 1e-300, None))
                Fs = np.where(ok[:, None, None], F / (dsc[:, :, None] * dsc[:, None, :]), np.eye(K))
                gs = np.where(ok[:, None], g / dsc, 0.0)
            fl = floor * dsc                                               # floors in the scaled unknowns
            for _ in range(K):
                both = held[:, :, None] | held[:, None, :]
                Am = np.where(both, np.eye(K), Fs) + 1e-10 * np.eye(K)
                rhs = np.where(held, fl, gs - np.einsum("bkl,bl->bk", Fs, np.where(held, fl, 0.0)))
                with np.errstate(all="ignore"):
                    try:
                        x = np.linalg.solve(Am, rhs[..., None])[..., 0]
                    except np.linalg.LinAlgError:
                        break
                fine = np.isfinite(x).all(1)
                below = (x < fl) & ~held
                done_now = ok & fine & ~below.any(1) & ~solved
                new[done_now] = np.maximum(x[done_now] / dsc[done_now], floor)
                solved |= done_now
                held |= below & fine[:, None]
                if solved[ok].all():
                    break
            for t in np.flatnonzero(ok & ~solved):
                try:
                    new[t] = _scoring_solve(F[t], g[t], floor)
                except (ValueError, np.linalg.LinAlgError):
                    pass
            new = np.clip(new, th / 100.0, th * 100.0)
            change = np.max(np.abs(new - th), axis=1) / np.maximum(th.max(1), 1e-300)
            theta[idx] = new
            live[idx] = change > 1e-4
        _, _, Hinv, d = fit(theta, e)
        theta_out[a:b], d_out[a:b], Hinv_out[a:b] = theta, d, 0.5 * (Hinv + np.swapaxes(Hinv, 1, 2))
    if m.basis is not None:                                   # the estimated directions -> all p
        d_out, Hinv_out = d_out @ m.basis.T, _full(m, Hinv_out)
    m.null_cache[key] = (theta_out, d_out, Hinv_out)
    return theta_out, d_out, Hinv_out


def _combine(theta: np.ndarray, Mk: np.ndarray) -> np.ndarray:
    """``sum_k theta_bk M_k`` ``(B, n, 6, 6)`` for components ``theta (B, K)`` and ``Mk (K, n, 6, 6)``
    (one matrix product)."""
    return (theta @ Mk.reshape(len(Mk), -1)).reshape((len(theta),) + Mk.shape[1:])


def _information_inv(m: Model, theta: np.ndarray) -> np.ndarray:
    """``H(theta)^-1`` ``(B, p, p)`` of the calibration's stations for components ``theta (B, K)``."""
    J, Mk = m.J_fit, m.Mk_fit
    n, _, p = J.shape
    W = np.linalg.inv(_combine(theta, Mk))
    H = J.reshape(6 * n, p).T[None] @ (W @ J[None]).reshape(len(W), 6 * n, p)      # sum_n J_n^T W_n J_n
    Hi = np.linalg.inv(H)
    return _full(m, 0.5 * (Hi + np.swapaxes(Hi, 1, 2)))


def _simulated_p_new(m: Model, J, Mk, r, keep, target_moved: bool, draws: int, seed: int):
    """The two new-station statistics and their p-values against the simulated null distribution.

    The statistics (:func:`_prediction_statistic`) are evaluated with ``V = blockdiag(S_j) + J
    H^-1 J^T`` at the calibration's estimated components (the plain inverse information: the
    simulation accounts for what Kenward-Roger's adjustment approximates).  Each draw simulates a
    calibration (:func:`_simulated_calibrations`: its parameter error ``d*`` and re-estimated
    components ``theta*``) and new stations ``r* = J d* + e*``, ``e* ~ N(0, S(theta_sim))``,
    and evaluates the same statistics with ``theta*``: each p-value is ``(1 + #{Q* >= Q}) / (1 +
    draws)`` (Davison & Hinkley 1997, eq. (4.11)), and the verdict's p-value is that of
    ``min(p_Q, p_T)`` against the same draws' minima (Westfall & Young 1993, ch. 2: the
    combination keeps its level whatever the dependence between the two).

    Returns ``(Q, T, p_Q, p_T, p, draws)``.
    """
    rng = np.random.default_rng([int(seed), 1])
    Jk = J[:, :, keep]
    Lz = J[:, :, 6:12] if target_moved else None
    ur = _unit_rot(m.kind)
    tf = _floored(m.theta, ur)[None]
    Sinv = np.linalg.inv(_combine(tf, Mk))
    Dk = _tested_directions(m, keep)
    Q, T, _, _, _ = _prediction_statistic(r[None], Sinv, Jk, _information_inv(m, tf)[:, keep][:, :, keep], Lz, Dk)
    Q, T = float(Q[0]), float(T[0])
    th, d, _ = _simulated_calibrations(m, draws, seed)
    th = _floored(th, ur)
    Hi = _information_inv(m, th)
    L = np.linalg.cholesky(np.tensordot(m.theta_sim, Mk, 1))
    M = len(J)
    Qs, Ts = np.empty(draws), np.empty(draws)
    step = max(1, NULL_BLOCK // M)
    for a in range(0, draws, step):
        b = min(draws, a + step)
        rs = np.einsum("map,bp->bma", J, d[a:b]) + np.einsum("mij,bmj->bmi", L, rng.standard_normal((b - a, M, 6)))
        Ss = _combine(th[a:b], Mk)
        Qs[a:b], Ts[a:b], _, _, _ = _prediction_statistic(rs, np.linalg.inv(Ss), Jk, Hi[a:b][:, keep][:, :, keep], Lz,
                                                          Dk)
    pQ, pT = float(_rank_p(np.array([Q]), Qs)[0]), float(_rank_p(np.array([T]), Ts)[0])
    n = float(draws)                                   # each draw against the other draws
    mins = np.minimum((n - np.searchsorted(np.sort(Qs), Qs, side="left")) / n,
                      (n - np.searchsorted(np.sort(Ts), Ts, side="left")) / n)
    p = float((1 + np.sum(mins <= min(pQ, pT))) / (1 + draws))
    return Q, T, pQ, pT, p, draws


def _prediction_statistic(r, Sinv, J, Sig, Lz=None, D=None, fitted: dict | None = None):
    """The two statistics of new stations, for a batch: ``r (B, M, 6)``, ``Sinv (B, M, 6, 6)``,
    ``J (M, 6, q)``, ``Sig (B, q, q)`` (Woodbury, V never formed); with ``Lz (M, 6, 6)`` both are
    minimized over a re-estimated target pose (the target moved).

    Returns ``(Q, T, A_pinv, g)``: ``Q = r^T V^-1 r`` with ``V = blockdiag(S_j) + J Sig J^T``
    (every direction of the residual), and ``T = g^T A^+ g`` with ``g = J^T V^-1 r`` and
    ``A = J^T V^-1 J`` (with Lz: ``V^-1`` replaced by ``P = V^-1 - V^-1 L (L^T V^-1 L)^-1 L^T
    V^-1``), the part of ``Q`` that a change of the calibrated parameters explains: the
    generalized least-squares test of ``r = J delta + e`` (``e ~ N(0, V)``) for ``delta = 0``,
    chi-square on ``rank(A)`` degrees of freedom and independent of ``Q - T`` under the model
    (Rao 1973, 4a.3).  A camera moved on its mount shifts the residuals along ``J``, so its whole
    non-centrality lies in ``T``'s few degrees of freedom instead of being spread over ``Q``'s
    ``6 M``.  ``A^+`` is taken on the diagonally scaled ``A`` (radians and metres mixed).  ``D
    (q, r)``: T tests the changes ``delta = D u`` only (the estimated directions when values
    were given; ``A_pinv`` is then ``D (D^T A D)^+ D^T``).  ``Sig`` may be singular (zero along
    given directions): ``K = (Sig^-1 + Hn)^-1 = L (I + L^T Hn L)^-1 L^T`` with ``L L^T = Sig``.
    With Lz, ``fitted`` (a dict) receives ``Lam = L^T V^-1 L`` and ``bz = L^T V^-1 r`` (the target
    pose's generalized least squares of :func:`validate`).
    """
    SJ = Sinv @ J[None]                                                    # (B, M, 6, q)
    Hn = np.einsum("maq,bmar->bqr", J, SJ)
    L = _sqrt_psd(Sig)
    K = L @ np.linalg.solve(np.eye(Sig.shape[-1]) + np.swapaxes(L, 1, 2) @ Hn @ L, np.swapaxes(L, 1, 2))

    def vinv(Y):                                                           # V^-1 Y, Y (B, M, 6, c)
        SY = Sinv @ Y
        t = np.einsum("maq,bmac->bqc", J, SY)
        return SY - SJ @ (K @ t)[:, None]

    Vr = vinv(r[..., None])[..., 0]
    Q = np.einsum("bma,bma->b", r, Vr)
    A = Hn - Hn @ K @ Hn                                                   # J^T V^-1 J
    g = np.einsum("maq,bma->bq", J, Vr)                                    # J^T V^-1 r
    if Lz is not None:
        U = vinv(np.broadcast_to(Lz, (len(r),) + Lz.shape))
        Lam = np.einsum("map,bmaq->bpq", Lz, U)
        bz = np.einsum("bmap,bma->bp", U, r)
        if fitted is not None:
            fitted.update(Lam=Lam, bz=bz)
        Q = Q - np.einsum("bp,bp->b", bz, np.linalg.solve(Lam, bz[..., None])[..., 0])
        Bz = np.einsum("maq,bmap->bqp", J, U)                              # J^T V^-1 L
        A = A - Bz @ np.linalg.solve(Lam, np.swapaxes(Bz, 1, 2))
        g = g - (Bz @ np.linalg.solve(Lam, bz[..., None]))[..., 0]
    if D is not None:
        A, gr = D.T @ A @ D, g @ D
    else:
        gr = g
    A = 0.5 * (A + np.swapaxes(A, 1, 2))
    dg = np.sqrt(np.clip(np.diagonal(A, axis1=1, axis2=2), 1e-300, None))
    An = A / (dg[:, :, None] * dg[:, None, :])
    A_pinv = np.linalg.pinv(An, rcond=1e-10, hermitian=True) / (dg[:, :, None] * dg[:, None, :])
    T = np.einsum("bp,bpq,bq->b", gr, A_pinv, gr)
    ev = np.linalg.eigvalsh(An)
    rank = np.sum(ev > 1e-10 * ev[:, -1:], axis=1)
    if D is not None:
        A_pinv = D @ A_pinv @ D.T
    return Q, np.clip(T, 0.0, Q), A_pinv, g, rank


def _tested_directions(m: Model, keep: np.ndarray) -> np.ndarray | None:
    """Orthonormal basis ``(q, r)`` of the estimated directions among the parameters ``keep``
    (None: all of them; with given values, :class:`Model` ``basis``)."""
    if m.basis is None:
        return None
    U, sv, _ = np.linalg.svd(m.basis[keep], full_matrices=False)
    return U[:, sv > 1e-10]


def _rank_p(stat: np.ndarray, draws: np.ndarray) -> np.ndarray:
    """P-values ``(1 + #{draws >= stat}) / (1 + n)`` of statistics against simulated draws."""
    srt = np.sort(draws)
    return (1.0 + len(srt) - np.searchsorted(srt, stat, side="left")) / (1.0 + len(srt))


def _min_p_known(Q: float, T: float, dofQ: int, dofT: int) -> tuple[float, float, float]:
    """P-values of ``Q ~ chi2(dofQ)``, ``T ~ chi2(dofT)`` and of their minimum, exactly: ``T``
    and ``R = Q - T ~ chi2(dofQ - dofT)`` are independent, so ``P(min(p_Q, p_T) > m) =
    P(T < a, T + R < b) = int_0^min(a, b) f_T(t) F_R(b - t) dt`` with ``a``, ``b`` the upper
    ``m`` quantiles (the min-P combination, Westfall & Young 1993, ch. 2)."""
    from scipy.integrate import quad

    pQ, pT = float(chi2.sf(Q, dofQ)), float(chi2.sf(T, dofT))
    m = min(pQ, pT)
    if dofQ <= dofT or m <= 0.0:
        return pQ, pT, m
    a, b = float(chi2.isf(m, dofT)), float(chi2.isf(m, dofQ))
    inside, _ = quad(lambda t: chi2.pdf(t, dofT) * chi2.cdf(b - t, dofQ - dofT), 0.0, min(a, b), limit=200)
    return pQ, pT, float(np.clip(1.0 - inside, m, min(1.0, 2.0 * m)))


# ------------------------------------------------------------------------------ leave-one-out


def cross_validate(calibration=None, *, model: Model | None = None, base_T_gripper=None, cam_T_target=None,
                   noise=None, level: float = ALPHA, draws: int = LOO_DRAWS, seed: int = 0) -> Validation:
    """Leave-one-out prediction of every calibration station from the fit without it, by the
    deletion identities at the refinement's optimum (module docstring), and the verdict.

    Give a refined ``calibration``, or a ``model`` (:func:`model_from_fit`) with the stations it
    was fitted on.  ``draws`` sets the simulated null distribution of the summed statistic
    (``seed`` makes it reproducible; the p-value's Monte Carlo error is 0.01 at 0.05 with 500 draws).
    """
    if model is None:
        if calibration is None:
            raise UsageError("cross_validate needs a calibration or a model")
        model = model_of(calibration, noise=noise)
        G, C = np.asarray(calibration.base_T_gripper, float), np.asarray(calibration.cam_T_target, float)
        idx = np.arange(len(G))
        if calibration.inliers is not None:
            idx = np.flatnonzero(np.asarray(calibration.inliers, bool))
        G, C = G[idx], C[idx]
    else:
        G, C = np.asarray(base_T_gripper, float), np.asarray(cam_T_target, float)
        idx = np.arange(len(G))
    J, Jg, Js, r = model.jacobians(G, C)
    return _leave_one_out(model, J, r, model.station_cov(Jg, Js), idx, level, draws, seed)


def _leave_one_out(m: Model, J, r, S, idx, level: float = ALPHA, draws: int = LOO_DRAWS, seed: int = 0) -> Validation:
    """:func:`cross_validate` from the stations' Jacobians ``J (N, 6, p)`` (all parameters),
    residuals ``r (N, 6)`` and noise covariances ``S (N, 6, 6)`` at the model's optimum;
    ``idx`` their 0-based numbers."""
    n = len(J)
    V = J @ m.Hinv @ np.swapaxes(J, -1, -2)
    L = np.linalg.cholesky(S)
    Li = np.linalg.inv(L)
    Vw = Li @ V @ np.swapaxes(Li, -1, -2)
    rw = (Li @ r[:, :, None])[:, :, 0]
    h, U = np.linalg.eigh(0.5 * (Vw + np.swapaxes(Vw, -1, -2)))      # leverages per station
    live = h < 1.0 - 1e-6
    u = np.einsum("nki,nk->ni", U, rw)
    denom = np.where(live, 1.0 - h, 1.0)
    D = np.sum(np.where(live, u ** 2 / denom, 0.0), axis=1)
    k = live.sum(1)
    # the leave-one-out prediction error e = S (S - V)^-1 r = L U diag(1/(1-h)) U^T L^-1 r, and its
    # covariance S (S - V)^-1 S = L U diag(1/(1-h)) U^T L^T (directions of leverage 1: not predictable)
    ew = np.einsum("nik,nk->ni", U, np.where(live, u / denom, 0.0))
    e = (L @ ew[:, :, None])[:, :, 0]
    LU = L @ U
    cov_e = (LU * np.where(live, 1.0 / denom, 0.0)[:, None, :]) @ np.swapaxes(LU, -1, -2)
    notes = []
    if m.dof is not None:
        dof = m.dof
        rss = float(np.sum(rw ** 2))              # = dof at the refinement's optimum (estimated level)
        rest = rss - D
        d2 = np.maximum(dof - k, 1)
        t = np.where(rest > 0, D * d2 / np.where(rest > 0, rest, 1.0), T_CAP)
        t = np.minimum(t, T_CAP)        # one station holding all the residual: beyond any bound
        p_st = fdist.sf(t / np.maximum(k, 1), np.maximum(k, 1), d2)
        T_obs = float(np.sum(t))
        T_sim = _loo_null(J, Li, h, U, dof, draws, seed)
        p = float((1 + np.sum(T_sim >= T_obs)) / (1 + len(T_sim)))
        test = (f"sum over the {n} stations of the leave-one-out Mahalanobis distance with the noise level "
                f"re-estimated without the station (externally studentized), against its distribution simulated "
                f"under the calibration's model ({len(T_sim)} draws)")
        stat, dofs, nu = T_obs, float(k.sum()), float(dof)
        bound_dof = max(dof - 6, 1)
        if dof < 30:
            notes.append(f"the noise was estimated from {n} stations ({dof} residual degrees of freedom): the "
                         "leave-one-out test detects gross problems (an outlier station, a noise model of the "
                         "wrong shape), not small ones")
    else:
        p_st = chi2.sf(D, np.maximum(k, 1))
        stat = float(np.sum(D))
        T_sim = _loo_null(J, Li, h, U, None, draws, seed)
        p = float((1 + np.sum(T_sim >= stat)) / (1 + len(T_sim)))
        test = (f"sum over the {n} stations of the leave-one-out Mahalanobis distance (noise given), against its "
                f"distribution simulated under the calibration's model ({len(T_sim)} draws)")
        dofs, nu, bound_dof = float(k.sum()), None, None
    br, bt = _bounds(cov_e, 0.95, bound_dof)
    rot, tr = _errors(e)
    share = np.trace((cov_e - S)[:, 3:, 3:], axis1=1, axis2=2) / np.maximum(np.trace(cov_e[:, 3:, 3:], axis1=1, axis2=2), 1e-300)
    return Validation(kind="leave_one_out", setup=m.setup, n_stations=n, rotation_deg=rot, translation_mm=tr,
                      bound_rotation_deg=br, bound_translation_mm=bt, mahalanobis2=D, p_station=p_st,
                      calibration_share=np.clip(share, 0.0, 1.0), statistic=stat, dof=dofs, dof_noise=nu, p_value=p,
                      test=test, consistent=bool(p >= level), level=level, stations=[int(i) + 1 for i in idx],
                      notes=notes)


def cross_validation_of_fit(base_T_gripper, cam_T_target, rf, *, setup: str, noise=None, stations=None,
                            level: float = ALPHA, fixed=None) -> dict:
    """The ``cross_validation`` section of a calibration from its refinement ``rf`` (a
    :class:`handeye.refinement.Refinement` on the stations given; ``noise`` the given Noise when
    the noise was given), as plain data; ``stations`` their 0-based indices in the input;
    ``fixed`` the directions the refinement held (``calibrate(dof=4)``)."""
    n = len(base_T_gripper)
    if n > LOO_MAX_STATIONS:
        return {"skipped": f"{n} stations (more than {LOO_MAX_STATIONS}); handeye.robust tests stations at that size"}
    G, C = np.asarray(base_T_gripper, float), np.asarray(cam_T_target, float)
    m, (J, r, S) = _model_from_fit(G, C, rf.X, rf.Z, setup=setup, scale=rf.scale,
                                   estimate_scale=rf.scale_std is not None, kind=rf.kind, theta=rf.theta,
                                   noise=noise if rf.kind is None else None, information_only=True, fixed=fixed)
    cv = _leave_one_out(m, J, r, S, np.arange(n) if stations is None else np.asarray(stations), level)
    return cv.to_dict()


def deferred_cross_validation(base_T_gripper, cam_T_target, rf, **kwargs):
    """:func:`cross_validation_of_fit`, computed when the result's ``cross_validation`` is first
    read (:class:`handeye.result.Deferred`), from copies of the stations and of the fit's X, Z,
    scale and noise components taken now (so that changing the arrays afterwards changes
    nothing); beyond LOO_MAX_STATIONS its note at once."""
    import types

    from .result import Deferred

    if len(base_T_gripper) > LOO_MAX_STATIONS:
        return cross_validation_of_fit(base_T_gripper, cam_T_target, rf, **kwargs)
    fit = types.SimpleNamespace(X=np.array(rf.X, float), Z=np.array(rf.Z, float), scale=rf.scale,
                                scale_std=rf.scale_std, kind=rf.kind,
                                theta=None if rf.theta is None else np.array(rf.theta, float))
    # (a given noise is kept as it is: refinement.Noise is frozen, its arrays read-only)
    kw = {k: (np.array(v) if isinstance(v, np.ndarray) else v) for k, v in kwargs.items()}
    return Deferred(cross_validation_of_fit, np.array(base_T_gripper, float), np.array(cam_T_target, float), fit, **kw)


#: The leave-one-out null's standard normal draws depend on (seed, draws, stations) only, not on the
#: data: the last LOO_Z_ENTRIES of at most LOO_Z_BYTES each are kept for repeated calibrations of
#: the same size (the draws are those a fresh generator gives, bit for bit).
LOO_Z_BYTES = 1_600_000
#: Numbers per block of the leave-one-out null's draws (bounds the memory).
LOO_BLOCK = 1_000_000
LOO_Z_ENTRIES = 4
_loo_z: dict = {}
_loo_z_lock = threading.Lock()


def _loo_normals(seed: int, draws: int, width: int) -> np.ndarray:
    """``default_rng(seed).standard_normal((draws, width))``, kept when small (read-only)."""
    key = (int(seed), int(draws), int(width))
    z = _loo_z.get(key)
    if z is None:
        z = np.random.default_rng(seed).standard_normal((draws, width))
        if z.nbytes <= LOO_Z_BYTES:
            z.flags.writeable = False
            with _loo_z_lock:                   # calibrations in several threads
                while len(_loo_z) >= LOO_Z_ENTRIES:
                    _loo_z.pop(next(iter(_loo_z)))
                _loo_z[key] = z
    return z


def _loo_null(J, Li, h, U, dof, draws, seed) -> np.ndarray:
    """Simulated null distribution of the summed leave-one-out statistic: whitened residuals
    ``w = (I - Pi) z`` of the linearized model (``Pi`` the hat matrix of the whitened Jacobian,
    ``z`` standard normal), with the stations' leverages ``h`` and directions ``U``; the noise
    level is re-estimated in every draw when ``dof`` is given (as it was from the data).

    ``w`` is never formed: with ``Pi = Q Q^T`` (``Q`` an orthonormal basis of the whitened
    Jacobian, ``Q_n`` its rows of station n), station n's rotated residual is ``U_n^T w_n = U_n^T
    z_n - (U_n^T Q_n) (Q^T z)`` and ``|w|^2 = |z|^2 - |Q^T z|^2``: per block of draws two matrix
    products, the same draws ``z`` as drawn row by row from ``default_rng(seed)``."""
    n, _, p = J.shape
    Qb, _ = np.linalg.qr((Li @ J).reshape(6 * n, p))
    draws = int(max(200, min(draws, 2e7 // max(6 * n, 1))))
    live = h < 1.0 - 1e-6
    inv_den = np.where(live, 1.0 / np.where(live, 1.0 - h, 1.0), 0.0)
    k = live.sum(1)
    Us = U * np.sqrt(inv_den)[:, None, :]                         # U_n diag(1 / (1 - h_n))^(1/2)
    QU = np.swapaxes(Qb.reshape(n, 6, p), 1, 2) @ Us              # (n, p, 6): Q_n^T U_n (scaled)
    d2 = None if dof is None else np.maximum(dof - k, 1)[None]
    out = np.empty(draws)
    step = max(1, int(LOO_BLOCK // (6 * n)))
    rng = None if draws <= step else np.random.default_rng(seed)
    for a in range(0, draws, step):                   # blocks of draws bound the memory
        b = min(draws, a + step)
        z = _loo_normals(seed, draws, 6 * n) if rng is None else rng.standard_normal((b - a, 6 * n))
        c = z @ Qb                                                               # Q^T z per draw
        u = np.swapaxes(z.reshape(b - a, n, 6), 0, 1) @ Us                   # (n, draws, 6): z_n^T U_n
        u -= c @ QU                                                              # - (Q^T z)^T Q_n^T U_n
        D = np.einsum("ntj,ntj->tn", u, u)
        if dof is None:
            out[a:b] = D.sum(1)
            continue
        rest = (np.einsum("tk,tk->t", z, z) - np.einsum("tp,tp->t", c, c))[:, None] - D
        t = np.where(rest > 0, D * d2 / np.where(rest > 0, rest, 1.0), T_CAP)
        out[a:b] = np.minimum(t, T_CAP).sum(1)
    return out


# ------------------------------------------------------------------------------ drift


def _dof_of(cal, key: str) -> float:
    """The smallest effective dof of a calibration's X (or Z) covariance (inf: noise given)."""
    if not cal.noise_estimated:
        return float("inf")
    eff = (cal.noise or {}).get("dof_effective") or {}
    vals = [v for k, v in eff.items() if k.startswith(f"{key}_") and v is not None]
    if vals:
        return float(min(vals))
    d = (cal.noise or {}).get("dof")
    return float(d) if d else float("inf")


def _pose_difference(T_old, T_new) -> np.ndarray:
    """``[Log(R_new R_old^T), t_new - t_old]`` (the covariance convention's parent frame)."""
    return np.concatenate([se3.log_so3(T_new[:3, :3] @ T_old[:3, :3].T), T_new[:3, 3] - T_old[:3, 3]])


@dataclass
class Drift:
    """Difference of X (and Z) between two calibrations against both uncertainties.

    Per transform (``"X"``, ``"Z"``): the rotation angle (deg) and translation length (mm) of
    the difference, its 95 % bounds under "nothing moved", the joint statistic ``Q =
    d^T (Sigma_old + Sigma_new)^-1 d`` on 6 dof (and rotation / translation alone on 3; fewer
    when both calibrations hold values given instead of estimated, ``calibrate(dof=4)``: the
    inverse is taken on the estimated directions), the combined effective dof of the two noise
    estimates and the p-values.
    """

    setup: str
    blocks: dict
    level: float = ALPHA

    @property
    def moved(self) -> bool:
        return not self.blocks["X"]["consistent"]

    def to_dict(self) -> dict:
        return {"what": "difference new - old of X and Z: [Log(R_new R_old^T), t_new - t_old] in each transform's "
                        "parent frame, tested against the sum of the two covariances",
                "setup": self.setup, "level": self.level, "camera_moved": bool(self.moved),
                **{k: {kk: (vv.tolist() if isinstance(vv, np.ndarray) else vv) for kk, vv in b.items()}
                   for k, b in self.blocks.items()}}

    def summary(self) -> str:
        x = self.blocks["X"]
        who = {"X": "the camera (X)", "Z": "the target (Z)"}
        lines = []
        for key in ("X", "Z"):
            b = self.blocks.get(key)
            if b is None:
                continue
            nu = "" if b["dof_noise"] is None else f" F on {b['dof_noise']:.1f} noise dof,"
            if b.get("reference") == "simulated":
                nu = f" p from its distribution simulated with the noise re-estimated ({b['draws']} draws),"
            state = "MOVED" if not b["consistent"] else "did not move detectably"
            lines.append(f"{who[key]} {state}: {b['name']} differs by {b['rotation_deg']:.4f} deg and "
                         f"{b['translation_mm']:.3f} mm; the two calibrations' uncertainties allow up to "
                         f"{b['bound_rotation_deg']:.4f} deg / {b['bound_translation_mm']:.3f} mm (95%)")
            lines.append(f"  test: Q = {b['statistic']:.4g} on {b['dof']} dof,{nu} p = {b['p_value']:.3g} "
                         f"(rotation alone p = {b['p_rotation']:.3g}, translation alone p = {b['p_translation']:.3g}); "
                         f"{_verdict_words(b['p_value'], self.level)}")
            d = b["difference"]
            lines.append(f"  difference in {b['parent_frame']} axes: rotation [deg] "
                         + " ".join(f"{v:.4f}" for v in np.degrees(d[:3]))
                         + ", translation [mm] " + " ".join(f"{v:.3f}" for v in 1000 * np.asarray(d[3:])))
            if b.get("given_directions"):
                lines.append(f"  {6 - b['dof']} direction(s) {b['given_directions']['note']}")
            if b.get("note"):
                lines.append(f"  note: {b['note']}")
        del x
        return "\n".join(lines)


def _simulated_errors(m: Model, draws: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Simulated parameter errors ``(B, p)`` and inverse informations ``(B, p, p)`` of a
    calibration (:func:`_simulated_calibrations`; a given noise: ``N(0, H^-1)``, H fixed)."""
    if m.kind is None:
        L = _sqrt_psd(m.Hinv)
        z = np.random.default_rng([int(seed), 2]).standard_normal((draws, len(L)))
        return z @ L.T, np.broadcast_to(m.Hinv, (draws,) + m.Hinv.shape)
    th, d, _ = _simulated_calibrations(m, draws, seed)
    return d, _information_inv(m, _floored(th, _unit_rot(m.kind)))


def _statistic_cov(m: Model) -> np.ndarray:
    """The parameter covariance the small-sample statistics weight with: ``H^-1`` at the
    floored components (:func:`_floored`; the given noise's ``H^-1``)."""
    if m.kind is None:
        return m.Hinv
    return _information_inv(m, _floored(m.theta, _unit_rot(m.kind))[None])[0]


def _quad(d, S):
    """``d^T S^+ d`` for batches ``d (..., q)``, ``S (..., q, q)`` symmetric positive
    semi-definite: the inverse on the directions the covariance has (a value given instead of
    estimated, ``calibrate(dof=4)``, has none), on the diagonally scaled matrix."""
    return _quad_rank(d, S)[0]


def _quad_rank(d, S):
    """``(d^T S^+ d, rank S)`` (:func:`_quad`)."""
    S = 0.5 * (S + np.swapaxes(S, -1, -2))
    dg = np.sqrt(np.diagonal(S, axis1=-2, axis2=-1).clip(0.0, None))
    live = dg > 1e-150
    sc = np.where(live, dg, 1.0)
    Sn = S / (sc[..., :, None] * sc[..., None, :])
    lam, U = np.linalg.eigh(Sn)
    keep = lam > 1e-10 * np.max(lam, axis=-1, keepdims=True)
    u = np.einsum("...ak,...a->...k", U, np.where(live, d / sc, 0.0))
    q = np.sum(np.where(keep, u ** 2 / np.where(keep, lam, 1.0), 0.0), axis=-1)
    return q, np.sum(keep, axis=-1)


#: compare() notes a calibration whose recorded covariance differs from the one rebuilt from its
#: stations by more than this factor in some direction (a clean file: within about 1.2).
COVARIANCE_DISAGREEMENT = 10.0


def _valid_covariance(C, name: str) -> np.ndarray:
    """A recorded 6x6 covariance that :func:`compare` can weigh with: finite, symmetric, positive
    semi-definite (:mod:`handeye.noise`'s check) and not all zero (that would claim an exact X)."""
    from .noise import _cov

    c = np.array(_cov(C, name), dtype=float)
    if c.shape != (6, 6):
        raise HandEyeError(f"{name} must be one 6x6 covariance, got shape {c.shape}")
    if not np.abs(c).max() > 0:
        raise HandEyeError(f"{name} is all zero: it claims an exact transform, which no fit gives; re-calibrate "
                           "with the default refinement")
    return 0.5 * (c + c.T)


def _covariance_ratio(C, H) -> float:
    """The largest factor by which standard deviations under ``C`` and ``H`` differ in some
    direction of ``H``'s range (generalized eigenvalues there; inf when ``C`` holds none along
    one of them)."""
    lam, U = np.linalg.eigh(0.5 * (H + H.T))
    keep = lam > 1e-10 * lam.max()
    if not keep.any():
        return np.inf
    W = U[:, keep] / np.sqrt(lam[keep])
    g = np.linalg.eigvalsh(W.T @ C @ W)
    if g[0] <= 0:
        return np.inf
    return float(np.sqrt(max(g[-1], 1.0 / g[0])))


def compare(old, new, *, level: float = ALPHA, draws: int = NULL_DRAWS, seed: int = 0, models=None) -> Drift:
    """Did the camera move?  The difference of X (and Z) between two refined calibrations of
    the same setup against both their covariances (module docstring).

    ``old``, ``new``: :class:`~handeye.Calibration` (or result files reloaded by
    :func:`handeye.io.load_calibration`).  The verdict on X says whether the camera moved (on
    its mount, eye-in-hand; in the cell, eye-to-hand); the one on Z whether the target did.

    When a noise was estimated and both calibrations hold their stations, the statistic ``Q =
    d^T (H_old^-1 + H_new^-1)^-1 d`` (inverse informations at the floored components,
    :func:`_floored`) is referred to its
    distribution simulated under both calibrations' models, the noise re-estimated in every
    draw (``draws``, ``seed``; :func:`_simulated_calibrations`): the F approximation with
    Welch-Satterthwaite dof passes 0.90-0.93 of consistent pairs at 6-20 stations
    (``benchmarks/bench_validate.py``), because it ignores the uncertainty of the noise model's
    shape.  Otherwise ``Q`` (with the reported covariances) is referred to ``F(6, nu)``.
    ``models``: the two calibrations' :func:`model_of` when already built (their simulated
    calibrations are kept in them, so repeated checks of one calibration simulate it once).
    """
    from .result import FRAMES, norm_bound

    if not 0 < level < 1:
        raise UsageError(f"level must be in (0, 1), got {level!r}")
    if old.setup != new.setup:
        raise HandEyeError(f"the calibrations are for different setups ({old.setup} and {new.setup}): nothing to compare")
    blocks = {}
    sims = None
    if draws > 0 and (old.noise_estimated or new.noise_estimated) and old.covariance is not None \
            and new.covariance is not None:
        if models is None:
            try:
                models = [model_of(c) for c in (old, new)]
            except HandEyeError:
                models = None              # no stations (or a given noise not recorded): the F test
        if models is not None:
            # independent draws for the two calibrations (their seeds differ)
            sims = [(_statistic_cov(mm), *_simulated_errors(mm, draws, seed + 7919 * k)) for k, mm in enumerate(models)]
    for key, cov_name in (("X", "covariance"), ("Z", "covariance_Z")):
        Co, Cn = getattr(old, cov_name), getattr(new, cov_name)
        if Co is None or Cn is None:
            if key == "X":
                which = "old" if Co is None else "new"
                raise HandEyeError(f"the {which} calibration has no covariance of X (closed form only, refine=False): "
                                 "drift cannot be judged without the uncertainty of both")
            continue
        Co, Cn = (_valid_covariance(c, f"the {which} calibration's covariance of {key}")
                  for c, which in ((Co, "old"), (Cn, "new")))
        To, Tn = getattr(old, key), getattr(new, key)
        d = _pose_difference(To, Tn)
        Sig = np.asarray(Co, float) + np.asarray(Cn, float)
        Sig = 0.5 * (Sig + Sig.T)
        (Q, k6), (Qr, k3r), (Qt, k3t) = (tuple(map(float, _quad_rank(d[sl], Sig[sl, sl])))
                                         for sl in (slice(0, 6), slice(0, 3), slice(3, 6)))
        k6, k3r, k3t = int(k6), int(k3r), int(k3t)
        if k6 == 0:
            continue
        held = None
        if k6 < 6:
            # directions both calibrations hold at given values (dof=4): not tested; their
            # difference is the difference of the given values
            lam, U = np.linalg.eigh(Sig)
            null = U[:, lam <= 1e-10 * lam.max()]
            held = float(np.linalg.norm(null.T @ d))
        nu_o, nu_n = _dof_of(old, key), _dof_of(new, key)
        w_o = float(np.trace(np.linalg.pinv(Sig, hermitian=True) @ Co)) / k6
        w_n = 1.0 - w_o
        inv = (w_o ** 2 / nu_o if np.isfinite(nu_o) else 0.0) + (w_n ** 2 / nu_n if np.isfinite(nu_n) else 0.0)
        nu = 1.0 / inv if inv > 0 else None
        test = ("Q = d^T (Sigma_old + Sigma_new)^-1 d; Q / 6 ~ F(6, nu) with nu the Welch-Satterthwaite "
                "combination of the two calibrations' effective noise dof (chi2(6) when both noises were given)")
        # the covariance the printed bounds use: the one the test weights the difference with
        bound_cov, bound_of = Sig, "the two calibrations' covariances"
        disagree = []
        if sims is not None:
            base = 0 if key == "X" else 6
            (Ho, do, Hso), (Hn, dn, Hsn) = sims
            b6 = slice(base, base + 6)
            bound_cov = 0.5 * ((Ho[b6, b6] + Hn[b6, b6]) + (Ho[b6, b6] + Hn[b6, b6]).T)
            bound_of = "the two calibrations' models rebuilt from their stations (those the test uses)"
            disagree = [w for w, C, H in (("old", Co, Ho[b6, b6]), ("new", Cn, Hn[b6, b6]))
                        if _covariance_ratio(C, H) > COVARIANCE_DISAGREEMENT]
            stats, ps = [], []
            for sl in (slice(base, base + 6), slice(base, base + 3), slice(base + 3, base + 6)):
                dd = d[sl.start - base:sl.stop - base]
                q_obs = float(_quad(dd, Ho[sl, sl] + Hn[sl, sl]))
                q_sim = _quad(do[:, sl] - dn[:, sl], Hso[:, sl, sl] + Hsn[:, sl, sl])
                stats.append(q_obs)
                ps.append(float((1 + np.sum(q_sim >= q_obs)) / (1 + len(q_sim))))
            (Q, Qr, Qt), (p, pr, pt) = stats, ps
            test = (f"Q = d^T (H_old^-1 + H_new^-1)^-1 d (the two calibrations' inverse informations) against its "
                    f"distribution simulated under both calibrations' models, the noise re-estimated in every draw "
                    f"({draws} draws)")
        elif nu is None:
            p, pr, pt = (float(chi2.sf(Q, k6)), float(chi2.sf(Qr, k3r)) if k3r else 1.0,
                         float(chi2.sf(Qt, k3t)) if k3t else 1.0)
        else:
            p, pr, pt = (float(fdist.sf(Q / k6, k6, nu)), float(fdist.sf(Qr / k3r, k3r, nu)) if k3r else 1.0,
                         float(fdist.sf(Qt / k3t, k3t, nu)) if k3t else 1.0)
        parent, child = FRAMES[old.setup][key]
        blocks[key] = {
            "name": f"{parent}_T_{child}", "parent_frame": parent,
            "difference": [float(v) for v in d],
            "difference_order": "dtheta_x, dtheta_y, dtheta_z (rad), dt_x, dt_y, dt_z (m)",
            "rotation_deg": float(np.degrees(np.linalg.norm(d[:3]))),
            "translation_mm": float(1000.0 * np.linalg.norm(d[3:])),
            "bound_rotation_deg": float(np.degrees(norm_bound(bound_cov[:3, :3], 0.95, nu))),
            "bound_translation_mm": float(1000.0 * norm_bound(bound_cov[3:, 3:], 0.95, nu)),
            "bound_covariance": bound_of,
            "statistic": Q, "statistic_rotation": Qr, "statistic_translation": Qt, "dof": k6,
            "dof_noise": None if nu is None else float(nu),
            "p_value": p, "p_rotation": pr, "p_translation": pt,
            "test": test, "reference": "simulated" if sims is not None else ("chi2" if nu is None else "F"),
            "draws": int(draws) if sims is not None else None,
            "consistent": bool(p >= level), "verdict": _verdict_words(p, level)}
        if disagree:
            many = len(disagree) > 1
            blocks[key]["note"] = (f"the covariance of {key} recorded in the {' and the '.join(disagree)} "
                                   f"calibration{'s' if many else ''} differs by more than a factor "
                                   f"{COVARIANCE_DISAGREEMENT:g} from the one {'their' if many else 'its'} own stations "
                                   "give (was a file edited?); the bound and the test use the stations' model")
        if held is not None:
            blocks[key]["given_directions"] = {
                "dof_not_tested": 6 - k6,
                "note": "held at given values by both calibrations (dof=4): not estimated, so not tested; "
                        f"the given values differ by {held:.6g} (rad or m) along them"}
    return Drift(setup=old.setup, blocks=blocks, level=level)


# ------------------------------------------------------------------------------ touch test


def camera_point_from_pixel(pixel, depth, intrinsics) -> np.ndarray:
    """Camera-frame points ``(K, 3)`` (metres) of pixels ``(K, 2)`` with depths ``(K,)`` along
    the optical axis (a depth camera's z), undistorted with the intrinsics' distortion."""
    px = np.atleast_2d(np.asarray(pixel, float))
    z = np.atleast_1d(np.asarray(depth, float))
    if px.shape[-1] != 2 or len(z) != len(px) or not (np.isfinite(px).all() and np.isfinite(z).all()):
        raise HandEyeError("pixels must be finite (u, v) pairs with one finite depth each")
    if (z <= 0).any():
        raise HandEyeError(f"depth {z[np.argmax(z <= 0)]:g} m of point {int(np.argmax(z <= 0)) + 1}: a point the "
                           "camera sees lies in front of it (depth > 0)")
    K = intrinsics.K
    if intrinsics.dist.size and np.any(intrinsics.dist):
        import cv2

        xy = cv2.undistortPoints(px.reshape(-1, 1, 2), K, intrinsics.dist).reshape(-1, 2)
    else:
        xy = np.column_stack([(px[:, 0] - K[0, 2]) / K[0, 0], (px[:, 1] - K[1, 2]) / K[1, 1]])
    return np.column_stack([xy * z[:, None], z])


@dataclass
class TouchCheck:
    """Touch test: points touched by the robot's tool tip against the same points seen by the
    camera and mapped into the base frame through the calibration."""

    setup: str
    error_mm: np.ndarray              # (K, 3) predicted - touched, base frame
    distance_mm: np.ndarray           # (K,)
    bound_mm: np.ndarray              # (K,) 95 % bound of the distance
    std_mm: np.ndarray                # (K, 3) predicted std per base axis
    calibration_share: np.ndarray     # (K,) share of the predicted variance from X's covariance
    mahalanobis2: np.ndarray
    p_point: np.ndarray
    statistic: float
    dof: int
    dof_noise: float | None
    p_value: float
    consistent: bool
    level: float = ALPHA
    notes: list = field(default_factory=list)
    predicted_m: np.ndarray | None = None

    def to_dict(self) -> dict:
        return {"what": "camera point mapped into the base frame through the calibration, minus the point the robot "
                        "touched (base frame, mm), against the predicted uncertainty",
                "setup": self.setup,
                "points": [{"point": k + 1, "error_mm": [float(v) for v in self.error_mm[k]],
                            "distance_mm": float(self.distance_mm[k]), "bound_95_mm": float(self.bound_mm[k]),
                            "std_mm": [float(v) for v in self.std_mm[k]],
                            "calibration_share": float(self.calibration_share[k]),
                            "predicted_base_m": [float(v) for v in self.predicted_m[k]],
                            "mahalanobis_squared": float(self.mahalanobis2[k]), "p_value": float(self.p_point[k])}
                           for k in range(len(self.distance_mm))],
                "test": {"statistic": float(self.statistic), "dof": int(self.dof),
                         "dof_noise": None if self.dof_noise is None else float(self.dof_noise),
                         "p_value": float(self.p_value), "level": float(self.level)},
                "consistent": bool(self.consistent), "verdict": _verdict_words(self.p_value, self.level),
                "notes": list(self.notes)}

    def summary(self) -> str:
        lines = [f"touch test: {len(self.distance_mm)} point(s), the camera's point lands "
                 + ", ".join(f"{d:.2f} mm" for d in self.distance_mm) + " from the touched one; predicted 95% bound "
                 + ", ".join(f"{b:.2f} mm" for b in self.bound_mm)]
        for k in range(len(self.distance_mm)):
            e = self.error_mm[k]
            lines.append(f"  point {k + 1}: error x y z [mm] {e[0]:.2f} {e[1]:.2f} {e[2]:.2f} (base frame), "
                         f"{self.distance_mm[k]:.2f} mm, bound {self.bound_mm[k]:.2f} mm, "
                         f"{100 * self.calibration_share[k]:.0f}% of the predicted variance from the calibration, "
                         f"p = {self.p_point[k]:.3g}")
        nu = "" if self.dof_noise is None else f", noise estimated on {self.dof_noise:.1f} dof"
        lines.append(f"  verdict: {_verdict_words(self.p_value, self.level)}; chi-square/F test of the joint "
                     f"Mahalanobis distance, Q = {self.statistic:.4g} on {self.dof} dof{nu}")
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)


def _points(v, name: str, k: int | None = None) -> np.ndarray:
    a = np.atleast_2d(np.asarray(v, dtype=float))
    if a.ndim != 2 or a.shape[1] != 3:
        raise HandEyeError(f"{name}: expected points x, y, z (shape (K, 3)), got shape {np.shape(v)}")
    if not np.isfinite(a).all():
        i = int(np.argmax(~np.isfinite(a).all(1)))
        raise HandEyeError(f"{name} point {i + 1}: not finite ({a[i].tolist()})")
    if np.abs(a).max() > 1e3:
        i = int(np.argmax(np.abs(a).max(1)))
        raise HandEyeError(f"{name} point {i + 1}: {a[i].tolist()} m is implausibly far (more than 1 km): "
                           "points are in metres (millimetres read as metres?)")
    if k is not None and len(a) != k:
        raise HandEyeError(f"{name}: {len(a)} points for {k} touched points: one of each per point")
    return a


def _point_cov(v, name: str, k: int, default=None) -> np.ndarray:
    """A 3x3 (or per-point (K, 3, 3)) covariance, or per-axis sigmas (3,) / one sigma."""
    if v is None:
        return np.zeros((k, 3, 3)) if default is None else default
    c = np.asarray(v, dtype=float)
    if c.ndim == 0 or c.shape in ((1,), (3,)):
        if (c < 0).any():
            raise HandEyeError(f"{name}: sigmas must not be negative, got {c.tolist()}")
        c = np.diag(np.broadcast_to(c, (3,)) ** 2)
    if c.shape == (3, 3):
        c = np.broadcast_to(c, (k, 3, 3))
    if c.shape != (k, 3, 3) or not np.isfinite(c).all():
        raise HandEyeError(f"{name}: expected a sigma, 3 sigmas or a 3x3 covariance (metres), got shape {np.shape(v)}")
    if (np.abs(c - np.swapaxes(c, -1, -2)) > 1e-12 + 1e-9 * np.abs(c)).any() or (np.linalg.eigvalsh(c)[:, 0] < -1e-15).any():
        raise HandEyeError(f"{name}: not a symmetric positive semi-definite covariance")
    return np.array(c)


def touch(calibration, robot_point, camera_point, *, base_T_gripper=None, camera_point_cov=None,
          robot_point_cov=None, tcp=None, touch_pose=None, noise=None, level: float = ALPHA) -> TouchCheck:
    """The integrator's check at the robot: points touched with the tool tip and seen by the camera.

    Parameters
    ----------
    calibration : Calibration
        A refined calibration (its covariance of X and its robot noise are used).
    robot_point : array_like (K, 3) or None
        The touched points in the robot base frame (metres), e.g. the tool tip's position the
        controller reports.  ``None`` with ``touch_pose`` and ``tcp``: ``touch_pose @ tcp``.
    camera_point : array_like (K, 3)
        The same points in the camera frame (metres): from a depth camera, a target corner
        (``cam_T_target @ corner``), or :func:`camera_point_from_pixel`.
    base_T_gripper : array_like (K, 4, 4)
        Eye-in-hand: the robot pose when the camera measured each point (needed); eye-to-hand:
        not used (X = base_T_cam).
    camera_point_cov, robot_point_cov : sigma, 3 sigmas, 3x3 or (K, 3, 3), metres
        Measurement noise of the camera's point (camera frame) and of the touch (base frame:
        the tip's positioning accuracy); zero when not given (the note says so).
    tcp, touch_pose : (3,), (K, 4, 4)
        The tool tip in the flange frame and the flange poses at the touches: the robot point
        is then ``touch_pose @ tcp`` and the robot's rotation noise acts on the lever ``tcp``.

    The prediction is ``p = base_T_gripper @ X @ camera_point`` (eye-in-hand) or ``X @
    camera_point`` (eye-to-hand).  Its covariance: X's covariance through ``d p = R [-(R_X
    p_cam)^, I] [dtheta, dt]`` (the result's convention), the robot's estimated pose noise at
    the observing pose (eye-in-hand) and at the touching pose, and the given point noises.
    The joint test over the K points (sharing X's error) is chi-square on 3K dof, or F with the
    effective dof of X's translation when the noise was estimated.
    """
    from .result import norm_bound

    cal = calibration
    if cal.covariance is None:
        raise HandEyeError("the calibration has no covariance of X (closed form only, refine=False): the touch test "
                         "needs the uncertainty of X")
    pc = _points(camera_point, "camera_point")
    k = len(pc)
    if robot_point is None:
        if tcp is None or touch_pose is None:
            raise UsageError("give the touched points (robot_point), or the flange poses at the touches (touch_pose) "
                             "and the tool tip in the flange frame (tcp)")
        Gt = se3.check_poses(np.asarray(touch_pose, float).reshape(-1, 4, 4), "touch_pose")
        tc = _points(tcp, "tcp")[0]
        if len(Gt) != k:
            raise HandEyeError(f"touch_pose: {len(Gt)} poses for {k} camera points")
        pr = Gt[:, :3, :3] @ tc + Gt[:, :3, 3]
    else:
        if tcp is not None or touch_pose is not None:
            raise UsageError("give either robot_point, or touch_pose and tcp, not both")
        pr = _points(robot_point, "robot_point", k)
        Gt, tc = None, None
    X = np.asarray(cal.X, float)
    RX = X[:3, :3]
    try:
        Rrobot = model_of(cal, noise=noise).robot_cov() if cal.base_T_gripper is not None else None
    except HandEyeError:
        Rrobot = None
    notes = []
    if Rrobot is None:
        Rrobot = np.zeros((6, 6))
        notes.append("the robot's pose noise is not known (the calibration holds no noise model): not included")
    if cal.setup == "eye_in_hand":
        if base_T_gripper is None:
            raise UsageError("eye-in-hand: give the robot pose at which the camera measured each point "
                             "(base_T_gripper): the camera point is mapped into the base frame through it")
        G = se3.check_poses(np.asarray(base_T_gripper, float).reshape(-1, 4, 4), "base_T_gripper")
        if len(G) == 1 and k > 1:
            G = np.broadcast_to(G, (k, 4, 4))
        if len(G) != k:
            raise HandEyeError(f"base_T_gripper: {len(G)} poses for {k} camera points")
        q = pc @ RX.T + X[:3, 3]                              # gripper frame
        pred = np.einsum("kab,kb->ka", G[:, :3, :3], q) + G[:, :3, 3]
        R_par = G[:, :3, :3]                                  # X's parent (gripper) to base
        Jr = np.zeros((k, 3, 6))                              # robot noise at the observing pose
        Jr[:, :, :3] = -R_par @ se3.skew(q)
        Jr[:, :, 3:] = np.eye(3)
        cov_robot_obs = Jr @ Rrobot @ np.swapaxes(Jr, -1, -2)
    else:
        if base_T_gripper is not None:
            raise UsageError("eye-to-hand: the camera is fixed (X = base_T_cam); no robot pose maps the camera point")
        pred = pc @ RX.T + X[:3, 3]
        R_par = np.broadcast_to(np.eye(3), (k, 3, 3))
        cov_robot_obs = np.zeros((k, 3, 3))
    Jx = np.zeros((k, 3, 6))
    Jx[:, :, :3] = -R_par @ se3.skew(pc @ RX.T)
    Jx[:, :, 3:] = R_par
    # the touch: translation noise of the robot, and its rotation noise on the tool lever
    if Gt is not None:
        Jt = np.zeros((k, 3, 6))
        Jt[:, :, :3] = -Gt[:, :3, :3] @ se3.skew(np.broadcast_to(tc, (k, 3)))
        Jt[:, :, 3:] = np.eye(3)
        cov_touch = Jt @ Rrobot @ np.swapaxes(Jt, -1, -2)
    else:
        cov_touch = np.broadcast_to(Rrobot[3:, 3:], (k, 3, 3))
    Rcam = R_par @ RX                                          # camera frame to base
    Cc = _point_cov(camera_point_cov, "camera_point_cov", k)
    Cr = _point_cov(robot_point_cov, "robot_point_cov", k)
    if camera_point_cov is None:
        notes.append("the camera's own measurement noise of the point is not included (give camera_point_cov, "
                     "e.g. a depth camera's per-axis sigmas): the bounds hold the calibration and robot parts only")
    Nk = cov_robot_obs + cov_touch + Rcam @ Cc @ np.swapaxes(Rcam, -1, -2) + Cr
    SigX = np.asarray(cal.covariance, float)
    calk = Jx @ SigX @ np.swapaxes(Jx, -1, -2)
    Vk = Nk + calk
    e = pred - pr
    from scipy.linalg import block_diag

    Jd = Jx.reshape(3 * k, 6)
    V = block_diag(*Nk) + Jd @ SigX @ Jd.T
    V = 0.5 * (V + V.T)
    try:
        Q = float(e.ravel() @ np.linalg.solve(V, e.ravel()))
        d2 = np.einsum("ka,kab,kb->k", e, np.linalg.inv(Vk), e)
    except np.linalg.LinAlgError:
        raise HandEyeError("the predicted covariance of the points is singular") from None
    nu = _dof_of(cal, "X") if cal.noise_estimated else float("inf")
    nu = None if not np.isfinite(nu) else nu
    if nu is None:
        p, p_pt = float(chi2.sf(Q, 3 * k)), chi2.sf(d2, 3)
    else:
        p, p_pt = float(fdist.sf(Q / (3 * k), 3 * k, nu)), fdist.sf(d2 / 3, 3, nu)
    return TouchCheck(setup=cal.setup, error_mm=1000 * e, distance_mm=1000 * np.linalg.norm(e, axis=1),
                      bound_mm=1000 * norm_bound(Vk, 0.95, nu), std_mm=1000 * np.sqrt(np.diagonal(Vk, axis1=1, axis2=2)),
                      calibration_share=np.trace(calk, axis1=1, axis2=2) / np.maximum(np.trace(Vk, axis1=1, axis2=2), 1e-300),
                      mahalanobis2=d2, p_point=p_pt, statistic=Q, dof=3 * k, dof_noise=nu, p_value=p,
                      consistent=bool(p >= level), level=level, notes=notes, predicted_m=pred)
