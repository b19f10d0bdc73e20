"""Batched Monte Carlo of the error of X: :func:`sensitivity`."""

from __future__ import annotations

import numpy as np

from ..solve import DEFAULT_METHOD
from ..errors import DegenerateMotionError, HandEyeError
from .batch import (
    _check_geometry,
    reduced_geometry,
    REDUCED_METHOD,
    solve_batch,
    solve_reduced_batch,
    station_pairs,
    x_errors,
)
from .influence import _data_influence, _data_influence_reduced, _influence, _influence_reduced
from .noise import apply_noise, as_noise
from .prediction import _predict, _prepare
from .results import perpendicular, SensitivityResult


def sensitivity(
    base_T_gripper,
    cam_T_target=None,
    *,
    noise,
    X=None,
    Z=None,
    setup: str = "eye_in_hand",
    method: str = DEFAULT_METHOD,
    pairing: str = "auto",
    trials: int = 1000,
    seed: int | None = 0,
    influence: bool = True,
    influence_trials: int = 300,
    predict_first_order: bool = True,
    progress: bool | None = None,
    dof: int = 6,
    camera_z: float | None = None,
    camera_yaw: float | None = None,
    chunk_stations: int | None = None,
) -> SensitivityResult:
    """Monte Carlo noise sensitivity of X for a station set (Shiu & Ahmad's reply, 1991).

    Parameters
    ----------
    base_T_gripper : array_like (N, 4, 4)
        Planned or recorded robot poses, metres.
    cam_T_target : array_like (N, 4, 4), optional
        Recorded sensor poses.  Used to estimate X and Z when they are not given (with
        :func:`handeye.calibrate`) and for the leave-one-out influence on the actual data; the
        simulation itself always uses the sensor poses that X and Z predict.
    noise : NoiseModel or dict
        Pose noise (radians, metres; one or three sigmas each).
    X, Z : array_like (4, 4), optional
        Assumed ``gripper_T_cam`` and ``base_T_target`` (eye-in-hand; ``base_T_cam`` and
        ``gripper_T_target`` eye-to-hand).  Required for a plan without recorded data.
    setup, method, pairing
        As in :func:`handeye.calibrate`; ``method`` may be any registered solver.
    trials : int
        Number of Monte Carlo trials T, drawn, perturbed and solved in chunks of about
        ``chunk_stations`` trial-stations (default :data:`CHUNK_STATIONS`), so that memory does
        not grow with T; the result does not depend on the chunk size.
    seed : int or None
        Seed of ``numpy.random.default_rng``; the same seed gives the same result.
    influence : bool
        Compute the leave-one-out influence of each station (``influence_trials`` trials,
        the first ones of the same draws: common random numbers).
    predict_first_order : bool
        Also compute :func:`predict` for the same geometry.
    progress : bool or None
        Progress bar (tqdm, if installed); None shows it for long runs on a terminal.
    dof : {6, 4}
        4: a robot that turns the tool about one axis only (SCARA, 4-axis palletizer;
        :mod:`handeye.reduced`, docs/reduced.md).  Every trial is solved by the 4-DOF closed form
        ``calibrate(dof=4)`` starts from (:func:`handeye.reduced.closed_form` on the absolute
        poses, its own robot axis per trial, X's z taken from ``camera_z``); ``method`` and
        ``pairing`` keep their defaults (the 6-DOF motion solvers do not apply).  The translation
        error reported is the part perpendicular to the axis (the observable part); the part
        along it is the given value's error alone.  The stations must be a 4-axis robot's
        (rotations about one common axis within :data:`handeye.study.batch.MAX_OFF_AXIS_DEG`).
    camera_z : float, optional
        With ``dof=4``: the given z (metres) of X's translation in X's parent frame; default the
        assumed X's (an exact given value).  Required when X is estimated from recorded data.
    camera_yaw : float, optional
        With ``dof=4``: X's rotation about the axis given too, as the yaw (radians) of X's
        rotation (``calibrate(camera_yaw=...)``, for stations where the tool turns in place).
    chunk_stations : int, optional
        Trial-stations per chunk (default :data:`CHUNK_STATIONS`; rounded to a multiple of
        :data:`CHUNK_TRIAL_MULTIPLE` trials): a memory bound, not a result parameter.

    Returns
    -------
    SensitivityResult

    Raises
    ------
    HandEyeError
        Bad noise model, bad poses, or a geometry that does not determine X (Lemma 2); with
        ``dof=4`` also stations that are not a 4-axis robot's, and options that do not apply.
    """
    noise = as_noise(noise)
    trials = int(trials)
    if trials < 2:
        raise HandEyeError(f"trials must be >= 2, got {trials}")
    if _study_dof(dof, camera_z, method, pairing, X, camera_yaw) == 4:
        return _sensitivity_reduced(base_T_gripper, cam_T_target, noise=noise, X=X, Z=Z, setup=setup, trials=trials,
                                    seed=seed, influence=influence, influence_trials=influence_trials,
                                    predict_first_order=predict_first_order, progress=progress, camera_z=camera_z,
                                    camera_yaw=camera_yaw, chunk_stations=chunk_stations)
    setup, G, C, X, Z, recorded = _prepare(base_T_gripper, cam_T_target, X, Z, setup, method, pairing)
    pairs = station_pairs(G, C, pairing)
    diag = _check_geometry(G, C, pairs, setup)
    Ti = min(trials, int(influence_trials)) if influence and len(G) >= 4 else 0

    def solve(Gn, Cn):
        return x_errors(solve_batch(Gn, Cn, pairs, setup=setup, method=method, progress=False), X)

    (er, et), z0 = _chunked_trials(G, C, noise, seed, trials, Ti, solve, progress, len(pairs),
                                   "handeye sensitivity", chunk_stations)
    rot, trans = np.linalg.norm(er, axis=-1), np.linalg.norm(et, axis=-1)
    infl = []
    if Ti:
        infl = _influence(G, C, X, pairing, setup, method, z0, np.median(rot[:Ti]), np.median(trans[:Ti]))
    data_infl = None
    if recorded is not None:
        data_infl = _data_influence(G, recorded, setup, method, pairing,
                                    solve_batch(G, recorded, station_pairs(G, recorded, pairing),
                                                setup=setup, method=method, progress=False))
    pred = _predict(G, C, X, pairs, setup, method, noise) if predict_first_order else None
    return SensitivityResult(
        X=X, setup=setup, method=method, pairing=pairing, noise=noise, n_stations=len(G),
        n_motions=len(pairs), trials=trials, seed=seed, rot_deg=rot, trans_mm=trans,
        rot_axis_deg=er, trans_axis_mm=et, diagnostics=diag, influence=infl,
        data_influence=data_infl, prediction=pred)


#: Trial-stations (trials x stations) drawn, perturbed and solved at once: the noise ``(t, N, 12)``,
#: the perturbed poses ``(t, N, 4, 4)`` and their motions exist for one chunk at a time, so the
#: study's memory is bounded whatever the number of trials (about 150 MB at this size).
CHUNK_STATIONS = 250_000
#: Chunks hold a multiple of this many trials: numpy's vectorized loops (SIMD lanes of up to 8
#: doubles) then treat every trial as in one batch, so the numbers are bitwise those of one batch
#: (odd chunk sizes measured differing by 1e-13 deg).
CHUNK_TRIAL_MULTIPLE = 16


def _chunked_trials(G, C, noise, seed, trials, keep, solve, progress, work, desc, chunk_stations=None):
    """Draw, perturb and solve ``trials`` trials chunk by chunk: the outputs of ``solve(Gn, Cn)``
    (a tuple of arrays with the trials on the leading axis), concatenated, and the noise of the
    first ``keep`` trials (the influence's common random numbers).

    The noise is drawn station by station (``Noise.draw``'s ``"station"`` layout): drawing it in
    chunks gives the very numbers of one draw, and each trial is solved on its own in chunks of a
    multiple of :data:`CHUNK_TRIAL_MULTIPLE` trials, so the result does not depend on the chunk
    size (``tests/test_smalls.py``)."""
    from .batch import _progress

    N = len(G)
    chunk = int(chunk_stations or CHUNK_STATIONS) // max(N, 1)
    chunk = max(CHUNK_TRIAL_MULTIPLE, chunk - chunk % CHUNK_TRIAL_MULTIPLE)
    rng = np.random.default_rng(seed)
    out, z0 = None, np.empty((min(keep, trials), N, 12))
    bar = _progress(trials, progress, trials * work, desc)
    try:
        for s in range(0, trials, chunk):
            z = noise.draw(rng, (min(chunk, trials - s), N))          # (t, N, 12)
            if s < keep:
                z0[s:s + len(z)] = z[:keep - s]
            part = solve(*apply_noise(G, C, z))
            if out is None:
                out = tuple(np.empty((trials,) + np.shape(a)[1:], np.result_type(a)) for a in part)
            for o, a in zip(out, part):
                o[s:s + len(z)] = a
            if bar is not None:
                bar.update(len(z))
    finally:
        if bar is not None:
            bar.close()
    return out, z0


def _study_dof(dof, camera_z, method, pairing, X, camera_yaw=None) -> int:
    """Check the 4-DOF options of :func:`sensitivity` (:func:`handeye.reduced.check_options`); the dof."""
    from .. import reduced

    if reduced.check_options(dof, camera_z, camera_yaw, camera_z_why=None if X is not None else (
            "which the data do not determine (X is estimated from the recorded data)")) is None:
        return 6
    reduced.check_motion_options(method, pairing)
    return 4


def _sensitivity_reduced(base_T_gripper, cam_T_target, *, noise, X, Z, setup, trials, seed, influence,
                         influence_trials, predict_first_order, progress, camera_z,
                         camera_yaw=None, chunk_stations=None) -> SensitivityResult:
    """:func:`sensitivity` with ``dof=4``: the 4-DOF closed form on every trial."""
    from .. import reduced

    yaw = None if camera_yaw is None else float(camera_yaw)
    red = {"dof": 4, "camera_z": camera_z, **({} if yaw is None else {"camera_yaw": yaw})}
    setup, G, C, X, Z, recorded = _prepare(base_T_gripper, cam_T_target, X, Z, setup, DEFAULT_METHOD, "auto",
                                           reduced=red)
    axis = reduced_geometry(G, setup)
    kX = np.asarray(axis["k_X"], float)
    z_given = float(X[2, 3]) if camera_z is None else float(camera_z)
    Ti = min(trials, int(influence_trials)) if influence and len(G) >= 4 else 0

    def solve(Gn, Cn):
        Xs, phi = solve_reduced_batch(Gn, Cn, setup=setup, camera_z=z_given, progress=False, camera_yaw=yaw)
        return (*x_errors(Xs, X), phi)

    (er, et, phi), z0 = _chunked_trials(G, C, noise, seed, trials, Ti, solve, progress, len(G),
                                        "handeye sensitivity (4-DOF)", chunk_stations)
    if not np.median(phi) <= reduced.MAX_PHI_STD_DEG:
        raise reduced._rotation_undetermined(float(np.median(phi)))
    if not np.all(np.isfinite(phi)):
        bad = np.flatnonzero(~np.isfinite(phi))
        raise DegenerateMotionError(f"the 4-DOF closed form failed on {len(bad)} of {trials} trials (first: trial "
                                    f"{int(bad[0])}): the noise leaves the rotation about the axis undetermined; "
                                    "move the tool further around the axis or study less noise", "parallel_axes")
    rot, trans = np.linalg.norm(er, axis=-1), np.linalg.norm(perpendicular(et, kX), axis=-1)
    infl = []
    if Ti:
        infl = _influence_reduced(G, C, X, setup, z_given, z0, np.median(rot[:Ti]), np.median(trans[:Ti]), kX, yaw)
    data_infl = None
    if recorded is not None:
        X_rec, phi_rec = solve_reduced_batch(G, recorded, setup=setup, camera_z=z_given, progress=False,
                                             camera_yaw=yaw)
        if np.isfinite(phi_rec):
            data_infl = _data_influence_reduced(G, recorded, setup, z_given, X_rec, kX, yaw)
    pred = (_predict(G, C, X, np.zeros((0, 2), int), setup, REDUCED_METHOD, noise, camera_z=z_given, axis=kX,
                     camera_yaw=yaw) if predict_first_order else None)
    frame = "gripper" if setup == "eye_in_hand" else "base"
    given = {"dof": 4, "camera_z_m": z_given, "assumed_z_m": float(X[2, 3]), "frame": frame,
             "what": f"z of X's translation in the {frame} frame (the position of X along the robot's rotation axis)",
             "axis_X": np.round(kX, 12).tolist(), "axis_Z": np.round(axis["k_Z"], 12).tolist()}
    if yaw is not None:
        from ..reduced import yaw as yaw_of

        given.update(camera_yaw_deg=float(np.degrees(yaw)), assumed_yaw_deg=float(np.degrees(yaw_of(X[:3, :3]))))
    return SensitivityResult(
        X=X, setup=setup, method=REDUCED_METHOD, pairing="none (absolute poses)", noise=noise, n_stations=len(G),
        n_motions=0, trials=trials, seed=seed, rot_deg=rot, trans_mm=trans, rot_axis_deg=er, trans_axis_mm=et,
        diagnostics=None, influence=infl, data_influence=data_infl, prediction=pred, dof=4, given=given)
