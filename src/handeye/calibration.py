"""Calibrating: :func:`calibrate` turns absolute poses into a :class:`~handeye.result.Calibration`.

The steps, each in its own module:

1. motions from the stations (:func:`handeye.motions.build`: ``A_ij``, ``B_ij`` with
   ``A X = X B``);
2. the closed form on them (:func:`handeye.solve._solve_axxb`; by default Zhuang & Roth 1991,
   eq. (13), with Lemma 2 checked and half-turns disambiguated), Z as the mean of the stations'
   predictions (:func:`handeye.motions.target_pose`);
3. Lemma 2 judged against the noise (:func:`handeye.diagnostics.planarity_test`);
4. maximum-likelihood refinement of X and Z on the absolute poses ``G_i X C_i = Z`` with the
   covariance of X (:mod:`handeye.refinement`);
5. optionally the robust loop over stations (:mod:`handeye.robust`);
6. the plausibility checks (poor fit, units, the residuals' chi-square under a given noise, the
   scale of the sensor translations: Shiu & Ahmad 1989, eq. (8) with a scale factor) and the
   per-station warnings (:func:`handeye.diagnostics.station_warnings`).

Warnings are values here: each step returns its messages, :func:`calibrate` records them in the
result and emits each once; nothing else is captured.
"""

from __future__ import annotations

import warnings

import numpy as np

from . import diagnostics, motions, se3, stats
from .errors import (
    DegenerateMotionError,
    HandEyeError,
    OptionError,
    PoseError,
)
from .motions import target_pose  # noqa: F401  (re-exported: Z from X, used by calibrate)
from .noise import as_noise
from .result import Calibration
from .solve import DEFAULT_METHOD, _solve_axxb


def _check_options(*, refine, noise, loss, robust, estimate_scale, orthonormalize, pairing, reference, seed,
                   _refine) -> None:
    """Refuse, with an :class:`~handeye.errors.OptionError` naming the option, what :func:`calibrate`
    does not know and what does not apply, as the command line does; nothing is silently ignored.

    Values: ``refine``, ``robust``, ``estimate_scale``, ``orthonormalize`` must be booleans; ``loss``
    one of the refinement's losses; ``noise`` a known model name, a dict of known keys, or a noise
    object; ``seed`` and ``reference`` non-negative integers.  Options that do not apply:
    ``loss`` and ``noise`` without the refinement (``refine=False``), ``seed`` without
    ``robust=True``, ``reference`` without ``pairing="reference"``.
    """
    import numbers

    for name, v in (("refine", refine), ("robust", robust), ("estimate_scale", estimate_scale),
                    ("orthonormalize", orthonormalize)):
        if not isinstance(v, (bool, np.bool_)):
            raise OptionError(f"{name} must be True or False, got {v!r}")
    if not isinstance(loss, str) or loss not in _refine.LOSSES:
        raise OptionError(f"loss: unknown loss {loss!r}; known losses: {', '.join(_refine.LOSSES)}")
    if isinstance(noise, str):
        if noise not in _refine.NOISE_MODELS:
            raise OptionError(f"noise: unknown noise model {noise!r}; it must be one of {', '.join(_refine.NOISE_MODELS)} "
                              "(or give the sigmas: a dict or a handeye.Noise)")
    elif isinstance(noise, dict):
        try:
            as_noise(noise)                 # the one noise model checks its own schema
        except HandEyeError as e:
            raise OptionError(f"noise: {e}") from None
    elif noise is None:
        raise OptionError("noise: None is not a noise model; leave it out for the default ('auto', estimated from the "
                          "residuals) or give the sigmas")
    for name, v in (("seed", seed), ("reference", reference)):
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Integral) or v < 0:
            raise OptionError(f"{name} must be a non-negative integer, got {v!r}")
    if not refine:
        if loss != "linear":
            raise OptionError(f"loss={loss!r} is the loss of the refinement and does not apply with refine=False (the "
                              "closed form alone): drop loss, or refine")
        if not (isinstance(noise, str) and noise == "auto"):
            raise OptionError(f"noise={noise!r} is the noise model of the refinement and does not apply with "
                              "refine=False (the closed form alone, no covariance): drop noise, or refine")
    if not robust and seed != 0:
        raise OptionError(f"seed={seed!r} seeds the sampling of the robust mode and does not apply without "
                          "robust=True: drop seed, or pass robust=True")
    if pairing != "reference" and reference != 0:
        raise OptionError(f"reference={reference!r} is the reference station of pairing='reference' and does not "
                          f"apply with pairing={pairing!r}: drop reference, or pass pairing='reference'")


#: Robot stations that all lie within these of the first one (degrees, millimetres) do not move:
#: what separates them is pose noise, not motion.
STILL_DEG, STILL_MM = 0.2, 1.0


def _check_stations_move(G: np.ndarray, qG: np.ndarray | None = None) -> None:
    """Raise when the robot stands still at every station (only noise separates the poses): the
    motions then carry no information, which the solvers would report as a singular system.
    ``qG``: the quaternions of the robot rotations, when already converted."""
    if qG is None:
        qG = se3.quat_from_matrix(G[:, :3, :3])
    ang = np.degrees(se3.quat_angle(se3.quat_multiply(se3.quat_conjugate(qG), qG[0]))).max()
    dist = 1000.0 * np.linalg.norm(G[:, :3, 3] - G[0, :3, 3], axis=-1).max()
    if ang <= STILL_DEG and dist <= STILL_MM:
        raise DegenerateMotionError(
            f"the stations do not move: all {len(G)} robot poses lie within {ang:.3g} deg and {dist:.3g} mm of "
            "the first (pose noise, not motion), so the motions determine nothing; record stations that rotate "
            "the gripper by 30 degrees or more about at least two different axes", "no_rotation")


def calibrate(
    base_T_gripper,
    cam_T_target,
    *,
    setup: str = "eye_in_hand",
    method: str = DEFAULT_METHOD,
    pairing: str = "auto",
    reference: int = 0,
    orthonormalize: bool = False,
    refine: bool = True,
    noise="auto",
    loss: str = "linear",
    robust: bool = False,
    estimate_scale: bool = False,
    seed: int = 0,
    dof: int = 6,
    camera_z: float | None = None,
    camera_yaw: float | None = None,
) -> Calibration:
    """Hand-eye calibration from absolute poses.

    By default: closed form (``method``) on the motions, then maximum-likelihood refinement of
    X and Z on the absolute poses (:mod:`handeye.refinement`) and the covariance of X.

    Parameters
    ----------
    base_T_gripper : array_like, shape (N, 4, 4)
        Robot forward kinematics per station, metres.
    cam_T_target : array_like, shape (N, 4, 4)
        Target pose seen by the camera per station, metres.
    setup : {"eye_in_hand", "eye_to_hand"}, keyword-only
        Eye-in-hand: ``X = gripper_T_cam``, ``Z = base_T_target``.  Eye-to-hand:
        ``X = base_T_cam``, ``Z = gripper_T_target``.
    method : str
        AX = XB closed form (see :func:`handeye.solvers.names`).  With ``refine=True`` (the
        default) it is only the starting estimate: the refinement iterates X, Z and the noise
        model to convergence, so the refined result does not depend on ``method``.
    pairing : {"auto", "all", "consecutive", "reference", "strided"}
        How stations are paired into motions (:mod:`handeye.motions`); the default gives a
        result independent of station order.
    reference : int
        Reference station for ``pairing="reference"``.
    orthonormalize : bool
        Opt-in repair of slightly non-orthonormal input rotations.
    refine : bool
        ``True`` (default): ML refinement and covariance; ``False``: the closed form alone.
    noise : {"auto", "diagonal", "isotropic", "auto5"}, handeye.Noise or dict
        Noise model of the refinement: estimated from the residuals by REML (``"auto"``:
        isotropic robot noise; sensor tilts, rotation about the optical axis, lateral and depth
        translation variances in the sensor frame; see :mod:`handeye.refinement`), or given as
        sigmas or 6x6 covariances (a ``Noise`` or a dict of its fields).
    loss : {"linear", "huber", "cauchy"}
        Robust loss of the refinement.
    robust : bool
        Reject outlier stations (RANSAC over stations, :mod:`handeye.robust`), then refine on
        the inliers; the result's ``inliers`` and ``rejected`` say which and why.  Below
        :data:`handeye.robust.MIN_STATIONS` stations no rejection is possible: the plain fit is
        returned, with a warning that says so.
    estimate_scale : bool
        The sensor translations are known only up to scale (structure-from-motion, visual
        odometry): estimate the scale with X (``result.scale``).
    seed : int
        Seed of the RANSAC sampling (``robust=True``).
    dof : {6, 4}
        ``4``: a robot that turns the tool about one axis only (SCARA, 4-axis palletizer;
        :mod:`handeye.reduced`).  Its data cannot determine how far X sits along that axis
        (Zhuang & Roth 1991, Lemma 2); everything else is estimated, and that one value is
        taken from ``camera_z``.  The closed form is then the 4-DOF one on the absolute poses
        (``result.method`` is ``"reduced"``): a ``method`` or ``pairing`` of the six-axis motion
        solvers is refused.
    camera_z : float
        With ``dof=4``: the z coordinate (metres) of X's translation in X's parent frame (the
        camera's height above the flange, eye-in-hand, or above the robot base, eye-to-hand),
        from CAD or a touch measurement.  The result marks it as given (``result.given``) and
        its covariance has zero variance along it.
    camera_yaw : float, optional
        With ``dof=4``, for stations whose translations do not fix X's rotation about the axis
        (the tool turns about the axis without moving around it): that rotation, given as the
        yaw (radians) of X's rotation in X's parent frame (``R_X = Rz(yaw) Ry(pitch) Rx(roll)``,
        ROS / URDF rpy; :func:`handeye.reduced.yaw`), e.g. the camera's mounting angle about the
        flange from CAD.  Held like ``camera_z`` (zero variance along it, marked as given).

    Returns
    -------
    Calibration
        X, Z, per-station residuals, diagnostics, warnings, and (refined) covariance.

    Raises
    ------
    OptionError
        An unknown option value, or an option that does not apply: ``loss`` or ``noise`` with
        ``refine=False``, ``seed`` without ``robust=True``, ``reference`` without
        ``pairing="reference"``, ``method`` or ``pairing`` with ``dof=4``.
    PoseError, DegenerateMotionError, AmbiguousSolutionError, SolverError
        Invalid poses; data that do not determine X.

    Warns
    -----
    NearDegenerateWarning
        Each message of ``result.warnings``, once.  Warnings raised elsewhere (numpy, SciPy)
        are neither captured nor recorded in the result.
    """
    from . import refinement as _refine
    from . import robust as _robust

    _check_options(refine=refine, noise=noise, loss=loss, robust=robust, estimate_scale=estimate_scale,
                   orthonormalize=orthonormalize, pairing=pairing, reference=reference, seed=seed, _refine=_refine)
    setup = motions.normalize_setup(setup)
    G = se3.check_poses(base_T_gripper, "base_T_gripper", orthonormalize=orthonormalize)
    C = se3.check_poses(cam_T_target, "cam_T_target", orthonormalize=orthonormalize)
    if G.ndim != 3 or C.ndim != 3:
        raise HandEyeError(f"absolute poses must have shape (N, 4, 4); got {G.shape} and {C.shape}")
    if len(G) != len(C):
        raise PoseError("cam_T_target", None,
                        f"{len(C)} sensor poses for {len(G)} robot poses: the counts must match")
    if len(G) < 3:
        raise DegenerateMotionError(
            f"{len(G)} stations give at most one independent motion; Zhuang & Roth 1991, Theorem 1 "
            "needs two motions with non-parallel axes: record at least 3 stations", "too_few_motions")
    # every station rotation converted to a quaternion once, here: the motions' quaternions are
    # products of these (handeye.motions), shared by every check, the solver and the diagnostics
    qG, qC = se3.quat_from_matrix(G[:, :3, :3]), se3.quat_from_matrix(C[:, :3, :3])
    _check_stations_move(G, qG)
    reduced_opts = _reduced_options(dof, camera_z, estimate_scale, camera_yaw, method, pairing)
    if reduced_opts is not None:
        method = reduced_opts["method"]          # the method actually used: the 4-DOF closed form
    noise = as_noise(noise)                 # a Noise: given, or the components to estimate
    n = len(G)
    inl = np.ones(n, bool)
    extra = {}

    def fit_on(mask):
        return _fit_stations(G, C, mask, setup, method, pairing, reference, refine, noise, loss,
                             estimate_scale, _refine, reduced_opts, quats=(qG[mask], qC[mask]))

    test = None
    robust_note = None
    if robust and n < _robust.MIN_STATIONS:
        # too few stations to tell outliers from inliers, yet enough for the plain fit: that fit,
        # said so, rather than no calibration at all
        robust_note = (f"robust=True: robust rejection needs at least {_robust.MIN_STATIONS} stations to tell "
                       f"outliers from inliers, got {n}: it was not done, every station is kept (the plain fit); "
                       "record more stations to screen them for outliers")
        robust = False
    if robust and refine:
        fit, inl, test, ok = _robust.select(fit_on, G, C, setup=setup, noise=noise, seed=seed)
        if not ok:
            robust_note = ("robust mode could not fit any subset of the stations reliably; all stations are kept "
                           "(the plain fit)")
    elif robust:
        inl = _robust.ransac(G, C, setup=setup, seed=seed)["inliers"]
        if inl.sum() < _robust.MIN_STATIONS - 1:
            raise HandEyeError(f"robust mode kept only {int(inl.sum())} of {n} stations as inliers; "
                               "the data are too inconsistent to calibrate")
        fit = fit_on(inl)
    else:
        fit = fit_on(inl)
    X, Z, s = fit["X"], fit["Z"], fit["scale"]
    Cs = C.copy()
    Cs[:, :3, 3] *= s
    if fit.get("residuals") is not None and inl.all():
        rot_res, trans_res = fit["residuals"]         # the closed form's, on these very stations
    else:
        Zi = motions.robot_poses(G, setup) @ X @ Cs
        rot_res, trans_res = se3.pose_error(Zi, Z[None])
    messages = list(fit["warnings"])
    if robust_note:
        messages.append(robust_note)
    diag = fit["diag"]
    rf = fit["rf"]
    poor = _poor_fit(rot_res[inl], trans_res[inl], Cs[inl])
    if poor:
        messages.append(poor)
        diag.implausible.append({"check": "poor_fit", "reason": poor})
    _plausibility(diag, messages, fit, G[inl], C[inl], setup,
                  noise.subset(inl), loss, estimate_scale, _refine)
    # swapped files, repeated stations, single outlier stations: fits that hide a mistake
    for check, m in diagnostics.station_warnings(G, Cs, X, setup, inliers=inl if robust else None):
        messages.append(m)
        if check in diagnostics.IMPLAUSIBLE_STATION_CHECKS:
            diag.implausible.append({"check": check, "reason": m})
    if rf is not None:
        # leave-one-out cross-validation of the fit (handeye.validation): every station predicted
        # from the others by the deletion identities, no refit
        from . import validation as _validate

        # (computed when first read, from copies taken now: handeye.result.Deferred)
        extra["cross_validation"] = _validate.deferred_cross_validation(
            G[inl], C[inl], rf, setup=setup, noise=noise.subset(inl) if noise.given else None,
            stations=np.flatnonzero(inl),
            fixed=fit["fixed"](13 if rf.scale_std is not None else 12) if fit.get("fixed") else None)
        if not rf.noise_estimated and noise.given:
            # a given noise is recorded with the result (its 6x6 covariances, when one per pose),
            # so that the result can be validated against new stations (handeye.validation)
            rf.noise.update(_validate.given_noise_record(noise))
        extra.update(covariance=rf.covariance, covariance_Z=rf.covariance_Z, noise=rf.noise,
                     noise_estimated=rf.noise_estimated, refined=True)
        if not rf.converged:
            messages.append(f"the refinement did not converge in {rf.n_iterations} iterations")
    if estimate_scale:
        extra.update(scale=s, scale_std=rf.scale_std if rf is not None else None)
    if reduced_opts is not None:
        extra.update(given=fit["given"])
    if robust:
        extra.update(inliers=inl, rejected=_robust.explain(G, C, X, Z, ~inl, inl, setup=setup, test=test, scale=s))
    messages = list(dict.fromkeys(messages))
    for m in messages:
        warnings.warn(m, diagnostics.NearDegenerateWarning, stacklevel=2)
    return Calibration(
        X=X, Z=Z, setup=setup, method=method, pairing=pairing, n_stations=n,
        n_motions=fit["n_motions"], residual_rot_deg=rot_res, residual_trans_mm=trans_res,
        diagnostics=diag, warnings=messages,
        base_T_gripper=G, cam_T_target=C, **extra,
    )


def closed_form_X(base_T_gripper, cam_T_target, setup: str = "eye_in_hand", *, method: str = DEFAULT_METHOD):
    """X by :func:`calibrate` with ``refine=False`` (the closed form), its warnings silenced: the
    solving step that :func:`handeye.timesync.synchronize` (``solve_X=``) and
    :func:`handeye.io.load_stations` are given to refine a clock offset jointly with X.

    ``functools.partial(closed_form_X, method="park_martin")`` picks another closed form.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return calibrate(base_T_gripper, cam_T_target, setup=setup, method=method, refine=False).X


#: Per-station residuals above these (rotation rms in degrees; translation rms as a fraction of
#: the camera-target distance) mean the data do not fit any rigid X: a convention mistake or
#: outliers rather than noise.
POOR_FIT_DEG, POOR_FIT_FRACTION = 1.0, 0.05


def _poor_fit(rot_deg: np.ndarray, trans_mm: np.ndarray, cam_T_target: np.ndarray) -> str | None:
    """A warning when the residuals are far beyond any plausible pose noise."""
    rr, tr = float(np.sqrt(np.mean(rot_deg**2))), float(np.sqrt(np.mean(trans_mm**2)))
    dist_mm = 1000.0 * float(np.median(np.linalg.norm(cam_T_target[:, :3, 3], axis=-1)))
    if rr <= POOR_FIT_DEG and tr <= POOR_FIT_FRACTION * dist_mm:
        return None
    return (f"the data fit poorly: per-station residuals {rr:.3g} deg / {tr:.4g} mm rms (camera-target "
            f"distance {dist_mm:.4g} mm), far beyond pose noise; check the conventions with 'handeye "
            "doctor' (inverted poses, units, setup) or reject outlier stations with robust=True")


def _reduced_options(dof, camera_z, estimate_scale, camera_yaw=None, method=DEFAULT_METHOD,
                     pairing="auto") -> dict | None:
    """Check ``dof`` / ``camera_z`` / ``camera_yaw`` (:func:`calibrate`) and, with ``dof=4``, that no
    six-axis ``method`` / ``pairing`` was asked for; ``None`` for the full problem."""
    from . import reduced
    from .errors import OptionError

    opts = reduced.check_options(dof, camera_z, camera_yaw, camera_z_why="which no data of a robot turning about one "
                                 "axis determine (from CAD or a touch measurement)")
    if opts is None:
        return None
    reduced.check_motion_options(method, pairing)
    opts["method"] = reduced.METHOD
    if estimate_scale:
        raise OptionError("estimate_scale is not available with dof=4: the 4-DOF closed form that starts the "
                          "refinement assumes metric sensor translations (the default scale check still runs)")
    return opts


def _reduced_start(Gi, Ci, setup, pairing, reference, opts):
    """The 4-DOF closed form (:mod:`handeye.reduced`) and what the refinement must hold."""
    from . import reduced

    P = motions.robot_poses(Gi, setup)
    axis = reduced.robot_axis(P)
    frame = "gripper" if setup == "eye_in_hand" else "base"
    reduced.check_axis(axis["k_X"], frame)
    reduced.check_camera_z(opts["camera_z"], P, Ci, frame)
    m = motions.build(Gi, Ci, setup=setup, pairing=pairing, reference=reference)
    A, B, pairs = m.A, m.B, m.pairs
    diag = diagnostics.check_motions(m, emit=False, single_axis=True)
    yaw = opts.get("camera_yaw")
    X, Z, info = reduced.closed_form(P, Ci, opts["camera_z"], axis, camera_yaw=yaw)
    diag.sigma_min_G = None
    given = {"dof": 4, "camera_z_m": opts["camera_z"], "frame": frame,
             "what": f"z of X's translation in the {frame} frame (the position of X along the robot's rotation axis)",
             "axis_X": np.round(axis["k_X"], 12).tolist(), "axis_Z": np.round(axis["k_Z"], 12).tolist(),
             "off_axis_rms_deg": axis["off_axis_rms_deg"]}
    if yaw is not None:
        given.update(camera_yaw_deg=float(np.degrees(yaw)),
                     what_yaw=f"yaw of X's rotation in the {frame} frame (R = Rz(yaw) Ry(pitch) Rx(roll), ROS rpy: "
                              "the rotation of X about the robot's axis)")
    return X, Z, diag, A, B, pairs, given


def _fit_stations(G, C, inl, setup, method, pairing, reference, refine, noise, loss, estimate_scale, _refine,
                  reduced_opts=None, quats=None):
    """Closed form (+ scale) (+ refinement) on the stations ``inl``.

    Nothing is emitted: the near-degeneracy warnings of the motions are returned (``"warnings"``)
    for :func:`calibrate` to record in the result and emit once; warnings from elsewhere (numpy,
    SciPy, deprecations) are not captured and reach the caller's filters unchanged."""
    Gi, Ci = G[inl], C[inl]
    if reduced_opts is not None:
        from . import reduced

        X, Z, diag, A, B, pairs, given = _reduced_start(Gi, Ci, setup, pairing, reference, reduced_opts)
        yaw = reduced_opts.get("camera_yaw")
        rf = None
        if refine:
            sub = noise.subset(inl)
            rf = _refine.refine(Gi, Ci, X, Z, setup=setup, noise=sub, loss=loss,
                                fixed=reduced.fixed_directions(12, None if yaw is None else X))
            for _ in range(3 if yaw is not None else 0):
                # the yaw is held to first order: set it exactly, then refine from there (its drift
                # is second order in the step, 1e-7 rad after the first refinement)
                if abs(np.angle(np.exp(1j * (float(reduced.yaw(rf.X[:3, :3])) - yaw)))) < 1e-12:
                    break
                X1 = reduced.hold_yaw(rf.X, np.asarray(given["axis_X"]), yaw)
                rf = _refine.refine(Gi, Ci, X1, rf.Z, setup=setup, noise=sub, loss=loss,
                                    fixed=reduced.fixed_directions(12, X1),
                                    theta0=(rf.kind, rf.theta) if rf.noise_estimated else None)
            X, Z = rf.X, rf.Z
        Xh = X if yaw is not None else None
        return {"X": X, "Z": Z, "scale": 1.0, "rf": rf, "diag": diag, "n_motions": len(A), "A": A, "B": B,
                "pairs": pairs, "given": given, "fixed": lambda p: reduced.fixed_directions(p, Xh),
                "warnings": list(dict.fromkeys(diag.warnings))}
    # the one motion representation of this fit: every rotation converted once, shared by the
    # Lemma 2 checks, the solver, the half-turn check, sigma_min(G), the planarity test and the
    # closed-form scale check
    m = motions.build(Gi, Ci, setup=setup, pairing=pairing, reference=reference, quats=quats)
    # with an unknown sensor scale, robot and sensor translations may differ by any factor
    X, diag, _ = _solve_axxb(m, None, method, validate=False, check=True, units=not estimate_scale, release=True)
    diag.sigma_min_G = diagnostics.sigma_min_G(m.explicit(), X[:3, :3])
    s = 1.0
    if estimate_scale:
        ex = m.explicit()
        t, s = _refine.solve_translation_and_scale(ex.A, ex.B, X[:3, :3])
        X = se3.make(X[:3, :3], t)
    Cs = Ci.copy()
    Cs[:, :3, 3] *= s
    Z, Zi = target_pose(Gi, Cs, X, setup)
    # Lemma 2 judged against the noise, on the closed form (before a refinement that would
    # wander along the undetermined direction): refuse when the axis spread is within the
    # noise.  Skipped when the rotations do not fit at all (a convention mistake: the
    # residuals say nothing about the noise).
    # the test reads only the residuals' sizes: their angles
    rres = se3.rotation_angle(Zi[:, :3, :3] @ Z[:3, :3].T)
    if np.degrees(np.sqrt(np.mean(rres**2))) <= POOR_FIT_DEG:
        diag.degeneracy = diagnostics.planarity_test(m.robot[:, :3, :3], Ci[:, :3, :3], rres,
                                                     quats=(m.q_robot, m.q_sensor))
        if not diag.degeneracy["determined"]:
            raise diagnostics.degenerate_error(diag.degeneracy)
    rf = None
    n_motions = len(m)
    # the per-station residuals of the closed form (se3.pose_error of these predictions), for the
    # result when it is not refined
    residuals = None if refine else (np.degrees(rres), se3.translation_error_mm(Zi[:, :3, 3], Z[:3, 3]))
    # the motions are kept for the closed-form scale check and its jackknife (the refined fit
    # needs them only with few stations); freed before the refinement otherwise: with many
    # stations their explicit (strided) stacks are a large part of the memory
    keep = m if not refine or len(Gi) < SCALE_JACKKNIFE_BELOW else None
    del m, Zi, rres, Cs
    if refine:
        sub = noise.subset(inl)
        rf = _refine.refine(Gi, Ci, X, Z, setup=setup, noise=sub, loss=loss,
                            estimate_scale=estimate_scale, scale0=s)
        X, Z, s = rf.X, rf.Z, rf.scale
    return {"X": X, "Z": Z, "scale": s, "rf": rf, "diag": diag, "n_motions": n_motions, "motions": keep,
            "residuals": residuals, "warnings": list(dict.fromkeys(diag.warnings))}


#: Residuals whose total chi-square under a *given* noise model has a p-value below this are
#: far beyond that noise.
GIVEN_NOISE_ALPHA = 1e-6


#: Below this many stations the scale check's std is the larger of the maximum-likelihood one
#: and the jackknife over stations (see :func:`_plausibility`).
SCALE_JACKKNIFE_BELOW = 10


#: Up to this many (stations x motions) entries the closed-form scale's leave-one-out sums are one
#: product with the dense incidence matrix; beyond, scattered sums (O(motions) memory).
_INCIDENCE_MAX = 200_000


def _scale_normal_equations(A, B, R_X):
    """Per-motion normal equations ``(M, 16)``, ``(M, 4)`` of :func:`_closed_form_scale`'s rows
    ``[R_A - I | u]`` (3 x 4), ``u = -R_X t_B``, right-hand side ``-t_A``: their products written
    out, ``(R_A - I)^T (R_A - I) = 2 I - R_A - R_A^T`` (orthogonal ``R_A``), without forming the rows."""
    RA, tA = A[:, :3, :3], A[:, :3, 3]
    u = B[:, :3, 3] @ -R_X.T
    Nm = np.empty((len(A), 4, 4))
    np.negative(RA, out=Nm[:, :3, :3])
    Nm[:, :3, :3] -= np.swapaxes(RA, -1, -2)
    Nm[:, [0, 1, 2], [0, 1, 2]] += 2.0
    Nm[:, :3, 3] = np.einsum("mji,mj->mi", RA, u) - u                 # (R_A - I)^T u
    Nm[:, 3, :3] = Nm[:, :3, 3]
    Nm[:, 3, 3] = np.einsum("mi,mi->m", u, u)
    Nm = Nm.reshape(-1, 16)
    bm = np.empty((len(A), 4))
    bm[:, :3] = tA - np.einsum("mji,mj->mi", RA, tA)                  # -(R_A - I)^T t_A
    bm[:, 3] = -np.einsum("mi,mi->m", u, tA)
    return Nm, bm


def _closed_form_scale(m, R_X, n, _refine) -> tuple[float, float | None]:
    """Scale of Shiu & Ahmad's translation equations (:func:`handeye.refinement.solve_translation_and_scale`)
    with a jackknife standard deviation over the stations (the all-pairs motions are correlated,
    so the least-squares formula would understate it)."""
    m = m.explicit()             # all pairs of many stations: their strided subset
    A, B, pairs = m.A, m.B, m.pairs
    # the normal equations of solve_translation_and_scale's rows, per motion, and every
    # leave-one-out fit from them at once: the sums over all motions less the sums over the
    # motions of the left-out station (one product with the station-motion incidence matrix)
    if len(A) <= motions._FEW_MOTIONS:
        # few motions: the rows formed and multiplied (fewer numpy calls, the same values to rounding)
        rows = np.concatenate([A[:, :3, :3] - np.eye(3), -(B[:, :3, 3] @ R_X.T)[:, :, None]], -1)   # (M, 3, 4)
        rowsT = np.swapaxes(rows, -1, -2)
        Nm, bm = (rowsT @ rows).reshape(-1, 16), (rowsT @ -A[:, :3, 3:])[:, :, 0]
    else:
        Nm, bm = _scale_normal_equations(A, B, R_X)
    Nt, bt = Nm.sum(0).reshape(4, 4), bm.sum(0)
    s = float(np.linalg.lstsq(Nt, bt, rcond=None)[0][3])
    if not s > 0:                # refused by the least squares on the motions, with its reason
        _, s = _refine.solve_translation_and_scale(A, B, R_X)
    if n * len(pairs) <= _INCIDENCE_MAX:
        # few stations: one product with the (stations x motions) incidence matrix
        E = np.zeros((n, len(pairs)))
        E[pairs[:, 0], np.arange(len(pairs))] = 1.0
        E[pairs[:, 1], np.arange(len(pairs))] = 1.0
        Ns, bs = (E @ Nm).reshape(n, 4, 4), E @ bm
    else:
        Ns, bs = np.zeros((n, 16)), np.zeros((n, 4))
        for col in (0, 1):
            np.add.at(Ns, pairs[:, col], Nm)
            np.add.at(bs, pairs[:, col], bm)
        Ns = Ns.reshape(n, 4, 4)
    ok = len(pairs) - np.bincount(pairs.ravel(), minlength=n) >= 2
    try:
        sol = np.linalg.solve((Nt - Ns)[ok], (bt - bs)[ok][:, :, None])[:, :, 0]
    except np.linalg.LinAlgError:
        return s, None
    loo = sol[:, 3]
    if not (loo > 0).all():
        return s, None
    if len(loo) < 3:
        return s, None
    return s, float(np.sqrt((len(loo) - 1) / len(loo) * np.sum((loo - loo.mean()) ** 2)))


def scale_verdict(s: float, sd: float | None, dof, *, noise_estimated: bool, motions=None, R_X=None,
                  n: int | None = None) -> dict:
    """The scale check of a maximum-likelihood fit with the scale free (:func:`diagnostics.scale_check`):
    the scale ``s`` (the factor of the sensor translations), its std ``sd`` and effective dof.

    With an estimated noise model and fewer than :data:`SCALE_JACKKNIFE_BELOW` stations the
    estimated noise model understates the scale's std (its z-scores had std 1.8 at 5-6
    stations); the model-free jackknife over stations (:func:`_closed_form_scale` on ``motions``,
    the stations' motions, with X's rotation ``R_X``) does not, so the std is the larger of the
    two and the check only fires when both say the scale is off.  Used by :func:`calibrate` and,
    per camera and target, by :func:`handeye.calibrate_rig`.
    """
    from . import refinement as _refine

    how = "maximum likelihood with X and Z"
    if noise_estimated and motions is not None and n < SCALE_JACKKNIFE_BELOW:
        _, sd_jk = _closed_form_scale(motions, R_X, n, _refine)
        if sd_jk is not None and (sd is None or sd_jk > sd):
            sd, dof, how = sd_jk, n - 1, how + " (std: jackknife over stations)"
    return diagnostics.scale_check(s, sd, how=how, dof=dof)


def _plausibility(diag, messages, fit, G, C, setup, noise, loss, estimate_scale, _refine) -> None:
    """The checks that make a result implausible (``diag.implausible``): the scale check, the
    residuals' chi-square against a given noise model, implausible magnitudes.  Warnings are
    appended to ``messages``."""
    dist = float(np.median(np.linalg.norm(C[:, :3, 3], axis=-1)))
    if dist > diagnostics.MAX_PLAUSIBLE_M:
        m = (f"the camera-target distances are implausible for metres (median {dist:.4g} m): the files are probably "
             "in millimetres read as metres; read them with units='mm' (robot and sensor) or give the files a 'units: mm' key")
        messages.append(m)
        diag.implausible.append({"check": "units", "reason": m})
    rf = fit["rf"]
    if rf is not None and not rf.noise_estimated:
        dof = 6 * len(G) - rf.covariance_full.shape[0] + (len(fit["fixed"](12)) if fit.get("fixed") else 0)
        p = float(stats.chi2.sf(rf.cost, dof))
        if p < GIVEN_NOISE_ALPHA:
            m = (f"the residuals are far beyond the given noise (chi-square {rf.cost:.4g} on {dof} degrees of freedom, "
                 f"p = {p:.2g}): the noise given is too small, or the data hold outliers or a convention mistake "
                 "('handeye doctor', robust=True)")
            messages.append(m)
            diag.implausible.append({"check": "residuals_beyond_noise", "reason": m})
    if estimate_scale:
        return
    try:
        if rf is not None:
            fixed = fit["fixed"](13) if fit.get("fixed") else None
            # started from the fit's own noise estimate: the same fixed point, reached in fewer steps
            rs = _refine.refine(G, C, fit["X"], fit["Z"], setup=setup,
                                noise=noise, loss=loss, estimate_scale=True, scale0=1.0, fixed=fixed,
                                theta0=(rf.kind, rf.theta) if rf.noise_estimated else None)
            # the scale's own effective dof (Satterthwaite): with few stations its std rests on
            # far fewer residuals than the total dof, and the total made 4-6 % of clean 4-6-station
            # data sets fail a 0.1 % test
            dof = rs.noise.get("dof_effective", {}).get("scale", rs.noise.get("dof")) if rs.noise_estimated else None
            diag.scale_check = scale_verdict(rs.scale, rs.scale_std, dof, noise_estimated=rs.noise_estimated,
                                             motions=None if fit.get("fixed") else fit.get("motions"),
                                             R_X=fit["X"][:3, :3], n=len(G))
        elif fit.get("fixed"):
            raise HandEyeError("the 4-DOF closed form assumes metric sensor translations (refine to check the scale)")
        else:
            s, sd = _closed_form_scale(fit["motions"], fit["X"][:3, :3], len(G), _refine)
            diag.scale_check = diagnostics.scale_check(s, sd, how="least squares on the motions, jackknife over "
                                                       "stations", dof=len(G) - 1)
    except HandEyeError as e:
        diag.scale_check = {"scale": None, "consistent": True, "method": f"not determined: {e}"}
        return
    if not diag.scale_check["consistent"]:
        messages.append(diag.scale_check["message"])
        diag.implausible.append({"check": "scale", "reason": diag.scale_check["message"]})


def estimate_X_Z(base_T_gripper, cam_T_target=None, *, X=None, Z=None, setup: str = "eye_in_hand",
                 method: str = DEFAULT_METHOD, pairing: str = "auto", dof: int = 6, camera_z=None,
                 camera_yaw=None) -> tuple:
    """X and Z for a study of planned or recorded stations (sensitivity, planning).

    The given ``X`` and ``Z`` are kept; what is missing comes from the recorded sensor poses
    ``cam_T_target``: with ``X`` given (e.g. from an easy_handeye file) Z is the target placement
    it implies (:func:`target_pose`), with neither both come from :func:`calibrate` (closed form
    ``method`` on ``pairing``, then refinement; its warnings are emitted as Python warnings;
    ``dof=4`` with ``camera_z`` (and ``camera_yaw``): ``calibrate(dof=4, ...)``, a 4-axis robot's data).

    Returns
    -------
    (X, Z) : two (4, 4) arrays, metres.
    """
    from .errors import UsageError

    if X is not None and Z is not None:
        return X, Z
    if cam_T_target is None:
        raise UsageError("give the recorded sensor poses cam_T_target to estimate X and Z, or both X and Z "
                         "(the assumed hand-eye transform and target placement)")
    G, C = np.asarray(base_T_gripper, dtype=float), np.asarray(cam_T_target, dtype=float)
    if len(G) != len(C):
        raise HandEyeError(f"base_T_gripper has {len(G)} poses but cam_T_target has {len(C)}: one robot and one "
                           "sensor pose per station are needed")
    if X is not None:           # X given: Z is the target placement it implies
        return X, target_pose(G, C, X, setup)[0]
    cal = calibrate(G, C, setup=setup, method=method, pairing=pairing,
                    **({"dof": 4, "camera_z": camera_z, "camera_yaw": camera_yaw} if dof == 4 else {}))
    return cal.X, (cal.Z if Z is None else Z)


def resolve(calibration: Calibration, base_T_gripper=None, cam_T_target=None, *, method: str | None = None,
            pairing: str | None = None, source: str = "the calibration", added: str = "the added stations",
            **options) -> Calibration:
    """Re-solve a calibration from its stored stations, with another method or more stations.

    ``calibration`` holds its stations (``base_T_gripper`` / ``cam_T_target``: a result file's
    ``samples``, :func:`handeye.io.load_calibration`).  ``base_T_gripper`` and ``cam_T_target``
    (both or neither) are stations appended to them; an added station that repeats a stored or
    another added one (:func:`handeye.diagnostics.duplicate_stations`) is refused: counted twice
    it shrinks the uncertainty without adding information.  ``method`` and ``pairing`` default to
    the calibration's own; ``options`` are :func:`calibrate`'s estimation keywords (``refine``,
    ``noise``, ``loss``, ``robust``, ``estimate_scale``, ``seed``).  ``source`` and ``added``
    name the stored and the added stations in error messages (e.g. their file names).
    """
    from . import reduced
    from .errors import UsageError

    if calibration.base_T_gripper is None or calibration.cam_T_target is None:
        raise HandEyeError(f"{source}: the result holds no samples, so it cannot be re-solved; "
                           "calibrate again with this version of handeye")
    if (base_T_gripper is None) != (cam_T_target is None):
        raise UsageError("give both base_T_gripper and cam_T_target (one pose per added station in each)")
    G, C = calibration.base_T_gripper, calibration.cam_T_target
    if base_T_gripper is not None:
        Ga, Ca = np.asarray(base_T_gripper, dtype=float), np.asarray(cam_T_target, dtype=float)
        if len(Ga) != len(Ca):
            raise HandEyeError(f"{added}: {len(Ga)} robot poses but {len(Ca)} sensor poses")
        n_old = len(G)
        G, C = np.concatenate([G, Ga]), np.concatenate([C, Ca])
        _refuse_repeated_stations(G, C, n_old, source, added)
    if method is None:
        method = calibration.method
        if method == reduced.METHOD and options.get("dof", 6) != 4:
            method = DEFAULT_METHOD              # a 4-DOF result re-solved as a six-axis one
    return calibrate(G, C, setup=calibration.setup, method=method,
                     pairing=pairing or calibration.pairing, **options)


def _refuse_repeated_stations(G, C, n_old: int, source: str, added: str) -> None:
    """Added stations (from ``n_old`` on) that repeat stored or other added ones are refused."""
    dup = diagnostics.duplicate_stations(G, C)
    dup = dup[dup[:, 0] >= n_old]
    if len(dup):
        def where(k):
            return f"station {k + 1} of {source}" if k < n_old else f"added station {k - n_old + 1}"

        listed = "; ".join(f"added station {r - n_old + 1} = {where(f)}" for r, f in dup[:5])
        raise HandEyeError(
            f"{len(dup)} of the {len(G) - n_old} stations in {added} repeat stations "
            f"already there (robot and sensor poses within {diagnostics.DUPLICATE_TOL:g}; {listed}"
            f"{'; ...' if len(dup) > 5 else ''}): counted twice they would make the uncertainty too small "
            "without adding information. Add only new stations (were these files added before?)")
