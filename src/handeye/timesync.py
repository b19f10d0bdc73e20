"""Time alignment of continuous robot and sensor streams, and station selection.

Clock offset
    ``offset`` is defined by ``t_robot = t_sensor + offset`` for the same physical instant.
    The magnitude of the angular velocity is the same for the gripper and for a camera rigidly
    attached to it (or for the target it carries): with ``R_C(t) = R_X^T R_G(t) R_X`` (and the
    inverses of either side) ``|omega_C| = |omega_G|`` (the motions between two instants have
    equal rotation angles, Shiu & Ahmad's Lemma 4), so the two angular-speed signals are
    the same function of time, shifted by the offset, whatever X is and whichever way the poses
    are inverted.  :func:`estimate_offset` cross-correlates them (Pearson correlation over the
    overlap, every lag on a fine grid), refines the peak by a parabola and then by a continuous
    least-squares fit ``s(t) ~ a r(t + d) + b``; its uncertainty is a delete-a-block jackknife
    over contiguous blocks of the overlap.
Joint refinement with X
    :func:`refine_offset_with_X` minimizes the spread of the per-sample target predictions
    ``Z_i(d) = G(t_i + d) X C_i`` (the absolute-pose equation ``G_i X C_i = Z`` of eye-in-hand with
    every sensor sample a station) over d, for X from a first solve; :func:`synchronize` alternates it with X
    given the solving step (``solve_X``: this module does not calibrate).
Interpolation
    :func:`interpolate`: SLERP for rotations (``scipy.spatial.transform.Slerp``), linear for
    translations.
Stations
    ``"settled"``: one station per interval where the robot stood still (angular and linear
    speed below thresholds for a minimum time), so that a residual time error does not matter;
    ``"keyframes"``: samples with at least a minimum rotation or translation since the
    previous keyframe; ``"all"``: every sensor sample inside the robot's time range.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import se3
from .errors import HandEyeError, OptionError
from .motions import target_pose
from .se3 import interpolate  # noqa: F401  (re-exported: SLERP at matched times)

#: How :func:`synchronize` picks stations from the aligned streams (module docstring).
STATION_SELECTIONS = ("settled", "keyframes", "all")
#: Number of contiguous blocks of the overlap for the jackknife standard error of the offset.
JACKKNIFE_BLOCKS = 10


def _arr(stamps, poses, name):
    t = np.asarray(stamps, dtype=float)
    T = np.asarray(poses, dtype=float)
    if t.ndim != 1 or T.shape != (len(t), 4, 4):
        raise HandEyeError(f"{name}: need stamps (N,) and poses (N, 4, 4), got {t.shape} and {T.shape}")
    if len(t) < 2 or (np.diff(t) <= 0).any():
        raise HandEyeError(f"{name}: need at least 2 poses with strictly increasing stamps")
    return t, T


def speeds(stamps, poses, *, span: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Midpoint times, angular speed (rad/s) and linear speed (m/s) by finite differences.

    ``span`` (s) differences samples that far apart (at least neighbours), which averages out
    per-sample noise when thresholding speeds.
    """
    t, T = _arr(stamps, poses, "poses")
    k = max(1, int(round(span / float(np.median(np.diff(t)))))) if span > 0 else 1
    k = min(k, len(t) - 1)
    dt = t[k:] - t[:-k]
    rel = se3.inv(T[:-k]) @ T[k:]
    w = se3.rotation_angle(rel[:, :3, :3]) / dt
    v = np.linalg.norm(T[k:, :3, 3] - T[:-k, :3, 3], axis=1) / dt
    return 0.5 * (t[k:] + t[:-k]), w, v


def _speed_signal(stamps, poses, span: float, name: str):
    """Angular speed over ``span`` with the samples that straddle a dropout removed, and the
    largest distance (s) from a grid point to a speed sample for the point to count as covered."""
    t = np.asarray(stamps, dtype=float)
    tm, w, _ = speeds(stamps, poses, span=span)
    dt = float(np.median(np.diff(t)))
    k = min(max(1, int(round(span / dt))), len(t) - 1)
    ok = (t[k:] - t[:-k]) <= 1.5 * k * dt
    if ok.sum() < 3:
        raise HandEyeError(f"{name} stream: fewer than 3 speed samples without a gap; the stream has too many dropouts")
    return tm[ok], w[ok], dt


def _covered(g: np.ndarray, tm: np.ndarray, tol: float) -> np.ndarray:
    """Grid points within ``tol`` of a sample time."""
    i = np.clip(np.searchsorted(tm, g), 1, len(tm) - 1)
    return np.minimum(np.abs(g - tm[i - 1]), np.abs(tm[i] - g)) <= tol


def _masked_gauss(x: np.ndarray, mask: np.ndarray, sigma_samples: float) -> np.ndarray:
    """Gaussian smoothing that uses only the covered samples (normalized convolution), so values
    interpolated across a dropout do not leak into its edges."""
    m = mask.astype(float)
    num, den = _gauss(np.where(mask, x, 0.0), sigma_samples), _gauss(m, sigma_samples)
    return np.where(den > 1e-9, num / np.where(den > 1e-9, den, 1.0), 0.0)


def _gauss(x: np.ndarray, sigma_samples: float) -> np.ndarray:
    from scipy.ndimage import gaussian_filter1d

    return gaussian_filter1d(x, sigma_samples, mode="nearest") if sigma_samples > 0 else x


#: Points of the cross-correlation curve kept with an offset estimate (``OffsetEstimate.curve``).
CURVE_POINTS = 400


@dataclass
class OffsetEstimate:
    """Clock offset ``t_robot = t_sensor + offset`` (seconds) and its standard error."""

    offset: float
    std: float
    correlation: float
    grid_step: float
    method: str = "angular-speed cross-correlation"
    overlap_s: float = 0.0
    #: The cross-correlation against the offset searched, ``(offsets_s, correlation)``, at most
    #: :data:`CURVE_POINTS` points (the report's clock-offset plot); None for a given offset.
    curve: tuple | None = None

    def summary(self) -> str:
        """One line: the offset (ms) with its standard error, its definition and how it was found."""
        if self.method == "given":
            return f"clock offset {1e3 * self.offset:.3f} ms (given, t_robot = t_sensor + offset)"
        return (f"clock offset {1e3 * self.offset:.3f} ms +- {1e3 * self.std:.3f} ms (1 sigma, block jackknife), "
                f"t_robot = t_sensor + offset; {self.method}, correlation {self.correlation:.3f} over "
                f"{self.overlap_s:.1f} s, grid step {1e3 * self.grid_step:.3g} ms")

    def to_dict(self) -> dict:
        out = {"offset_s": self.offset, "offset_std_s": self.std, "correlation": self.correlation,
               "grid_step_s": self.grid_step, "method": self.method, "overlap_s": self.overlap_s,
               "definition": "t_robot = t_sensor + offset"}
        if self.curve is not None:
            out["correlation_curve"] = {"offset_s": [float(v) for v in self.curve[0]],
                                        "correlation": [float(v) for v in self.curve[1]]}
        return out


def _no_overlap(robot_span, sensor_span, max_offset):
    return HandEyeError(
        f"no time overlap: robot stamps span {robot_span[0]:.3f}..{robot_span[1]:.3f} s, sensor stamps "
        f"span {sensor_span[0]:.3f}..{sensor_span[1]:.3f} s, even with a clock offset of up to "
        f"+-{max_offset:g} s; are both streams from the same recording, and both stamps in seconds?")


def _seconds(v, name: str, *, nonneg: bool = False) -> float:
    """A time in seconds given as an option: a finite number (non-negative with ``nonneg``)."""
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise OptionError(f"{name}={v!r}: expected a number of seconds") from None
    if not np.isfinite(x) or (nonneg and x < 0):
        raise OptionError(f"{name}={x:g}: expected a finite{' non-negative' if nonneg else ''} number of seconds"
                          + (" (the largest clock offset searched, either way)" if name == "max_offset" else ""))
    return x


def estimate_offset(robot_stamps, robot_poses, sensor_stamps, sensor_poses, *, max_offset: float = 1.0,
                    grid_step: float | None = None, min_overlap: float = 2.0,
                    smoothing: float | None = None, diff_span: float | None = None) -> OffsetEstimate:
    """Clock offset between a robot and a sensor stream from their angular speeds (no X needed).

    Parameters
    ----------
    robot_stamps, robot_poses : (N,), (N, 4, 4)
        ``base_T_gripper`` stream on the robot clock.
    sensor_stamps, sensor_poses : (K,), (K, 4, 4)
        ``cam_T_target`` stream on the sensor clock.
    max_offset : float
        Largest offset searched, seconds.
    grid_step : float or None
        Resampling step; default a quarter of the finer stream's median period.
    min_overlap : float
        Minimum overlap (s) of the two streams for a lag to be considered.
    smoothing : float or None
        Standard deviation (s) of the Gaussian applied to both speed signals alike (so it
        does not shift the peak); default one period of the coarser stream.
    diff_span : float or None
        Time span (s) over which poses are differenced into speeds, the same on both streams;
        default three periods of the coarser stream.

    Raises
    ------
    HandEyeError
        No overlap in time, or no rotation in the streams to correlate.
    """
    max_offset = _seconds(max_offset, "max_offset", nonneg=True)
    dr, ds = float(np.median(np.diff(robot_stamps))), float(np.median(np.diff(sensor_stamps)))
    # differencing over the same time span on both streams (a boxcar on both) keeps per-sample
    # noise from being rectified into |omega| as it would be by neighbour differences
    span = diff_span if diff_span is not None else 3.0 * max(dr, ds)
    tr, wr, cov_r = _speed_signal(robot_stamps, robot_poses, span, "robot")
    ts, ws, cov_s = _speed_signal(sensor_stamps, sensor_poses, span, "sensor")
    rspan, sspan = (float(robot_stamps[0]), float(robot_stamps[-1])), (float(sensor_stamps[0]), float(sensor_stamps[-1]))
    overlap_max = min(rspan[1], sspan[1] + max_offset) - max(rspan[0], sspan[0] - max_offset)
    if overlap_max <= 0:
        raise _no_overlap(rspan, sspan, max_offset)
    min_overlap = min(min_overlap, 0.5 * min(rspan[1] - rspan[0], sspan[1] - sspan[0]))
    if overlap_max < min_overlap:
        raise HandEyeError(f"the streams overlap by at most {overlap_max:.3f} s, less than the {min_overlap:g} s "
                           "needed to estimate a clock offset")
    h = grid_step or 0.25 * min(dr, ds)
    sigma = smoothing if smoothing is not None else max(dr, ds)   # the same for both signals
    g0 = min(rspan[0], sspan[0] - max_offset)
    n = int(np.ceil((max(rspan[1], sspan[1] + max_offset) - g0) / h)) + 1
    if n > 20_000_000:
        raise HandEyeError(f"the streams span {n * h:.0f} s at a {h:g} s grid: too long to correlate; "
                           "trim them or pass a larger grid_step")
    g = g0 + h * np.arange(n)
    mr, ms = _covered(g, tr, cov_r), _covered(g, ts, cov_s)    # dropouts (target not seen) are masked
    r_s = _masked_gauss(np.interp(g, tr, wr), mr, sigma / h)
    s_s = _masked_gauss(np.interp(g, ts, ws), ms, sigma / h)
    r, s = np.where(mr, r_s, 0.0), np.where(ms, s_s, 0.0)
    if np.ptp(wr) <= 0 or np.ptp(ws) <= 0:
        raise HandEyeError("a stream does not rotate: the angular-speed signals are constant, so the clock "
                           "offset cannot be estimated; move the robot through rotations while recording")
    from scipy.signal import correlate

    def xc(a, b):
        return correlate(a, b, mode="full", method="fft")

    fr, fs = mr.astype(float), ms.astype(float)
    lags = np.arange(-(n - 1), n) * h          # robot index = sensor index + lag
    cnt = xc(fr, fs)
    Sr, Ss = xc(r, fs), xc(fr, s)
    Srr, Sss = xc(r * r, fs), xc(fr, s * s)
    Srs = xc(r, s)
    with np.errstate(invalid="ignore", divide="ignore"):
        cov = Srs - Sr * Ss / cnt
        var = (Srr - Sr**2 / cnt) * (Sss - Ss**2 / cnt)
        rho = cov / np.sqrt(var)
    ok = (np.abs(lags) <= max_offset) & (cnt * h >= min_overlap) & (var > 0)
    if not ok.any():
        raise _no_overlap(rspan, sspan, max_offset)
    rho = np.where(ok, rho, -np.inf)
    k = int(np.argmax(rho))
    d0 = lags[k]
    if 0 < k < len(rho) - 1 and np.isfinite(rho[k - 1]) and np.isfinite(rho[k + 1]):
        den = rho[k - 1] - 2 * rho[k] + rho[k + 1]
        if den < 0:
            d0 += h * 0.5 * (rho[k - 1] - rho[k + 1]) / den

    # continuous refinement and Gauss-Newton standard error on the sensor grid points
    sel = ms & (g + d0 >= tr[0] + 2 * sigma) & (g + d0 <= tr[-1] - 2 * sigma) & (g >= ts[0] + 2 * sigma) & (g <= ts[-1] - 2 * sigma)
    if sel.sum() < 10:
        sel = ms & (g + d0 >= tr[0]) & (g + d0 <= tr[-1])
    tg, sg = g[sel], s_s[sel]

    def fit(d):
        x = np.interp(tg + d, g, r_s)
        M = np.column_stack([x, np.ones_like(x)])
        coef, *_ = np.linalg.lstsq(M, sg, rcond=None)
        return sg - M @ coef, coef

    from scipy.optimize import minimize_scalar

    res = minimize_scalar(lambda d: float(np.sum(fit(d)[0] ** 2)), bounds=(d0 - 2 * h, d0 + 2 * h),
                          method="bounded", options={"xatol": 1e-6 * h})
    d = float(res.x)
    e, (a, _) = fit(d)
    deriv = a * np.gradient(r_s, h)
    J = np.interp(tg + d, g, deriv)
    m = len(tg)
    # delete-a-block jackknife (Gauss-Newton step per deleted block): blocks of a few seconds are
    # longer than the correlation of the smoothed, differenced noise, so no noise model is needed
    blocks = np.array_split(np.arange(m), JACKKNIFE_BLOCKS)
    Je, JJ = J * e, J * J
    tot_e, tot_J = float(Je.sum()), float(JJ.sum())
    d_del = np.array([(tot_e - Je[b].sum()) / max(tot_J - JJ[b].sum(), 1e-300) for b in blocks])
    K = len(blocks)
    std = float(np.sqrt((K - 1) / K * np.sum((d_del - d_del.mean()) ** 2)))
    shown = np.flatnonzero(np.isfinite(rho))
    shown = shown[np.linspace(0, len(shown) - 1, min(len(shown), CURVE_POINTS)).round().astype(int)]
    return OffsetEstimate(d, std, float(rho[k]), h, overlap_s=float(m * h), curve=(lags[shown], rho[shown]))


def refine_offset_with_X(robot_stamps, robot_poses, sensor_stamps, sensor_poses, X, *, setup: str = "eye_in_hand",
                         offset: float = 0.0, window: float = 0.05) -> tuple[float, float]:
    """Offset minimizing the spread of ``Z_i(d) = G(t_i + d) X C_i`` for a known X.

    Eye-to-hand uses ``inv(G)``.  The cost stacks, per sensor sample, the rotation vector of
    ``Z_i Z^-1`` and the translation difference divided by the median target distance (so both
    are dimensionless), Z being the mean of the ``Z_i`` (re-estimated at every d).  Returns
    ``(offset, std)``, the standard error by a delete-a-block jackknife.
    """
    from scipy.optimize import minimize_scalar

    tr, Gr = _arr(robot_stamps, robot_poses, "robot")
    ts, Cs = _arr(sensor_stamps, sensor_poses, "sensor")
    keep = (ts + offset - window >= tr[0]) & (ts + offset + window <= tr[-1])
    if keep.sum() < 3:
        raise _no_overlap((tr[0], tr[-1]), (ts[0], ts[-1]), abs(offset) + window)
    ts, Cs = ts[keep], Cs[keep]
    L = float(np.median(np.linalg.norm(Cs[:, :3, 3], axis=1))) or 1.0

    def resid(d):
        G = interpolate(tr, Gr, ts + d, name="robot")
        Z, Zi = target_pose(G, Cs, X, setup)
        E = se3.inv(Z)[None] @ Zi
        return np.concatenate([se3.log_so3(E[:, :3, :3]), E[:, :3, 3] / L], 1).ravel()

    def cost(d):
        e = resid(d)
        return float(e @ e)

    res = minimize_scalar(cost, bounds=(offset - window, offset + window), method="bounded",
                          options={"xatol": 1e-7})
    d = float(res.x)
    step = 1e-4
    J = (resid(d + step) - resid(d - step)) / (2 * step)
    e = resid(d)
    # delete-a-block jackknife over contiguous blocks of sensor samples, as in estimate_offset
    Je, JJ = (J * e).reshape(-1, 6).sum(1), (J * J).reshape(-1, 6).sum(1)
    blocks = np.array_split(np.arange(len(Je)), JACKKNIFE_BLOCKS)
    d_del = np.array([(Je.sum() - Je[b].sum()) / max(JJ.sum() - JJ[b].sum(), 1e-300) for b in blocks])
    K = len(blocks)
    return d, float(np.sqrt((K - 1) / K * np.sum((d_del - d_del.mean()) ** 2)))


def settled(stamps, poses, *, max_rot_speed_deg: float = 1.0, max_trans_speed: float = 0.005,
            min_duration: float = 0.3) -> list[tuple[float, float]]:
    """Intervals ``[(t0, t1)]`` (robot clock) where the robot stood still for ``min_duration`` s."""
    tm, w, v = speeds(stamps, poses, span=min_duration / 3)
    still = (np.degrees(w) <= max_rot_speed_deg) & (v <= max_trans_speed)
    edges = np.diff(np.concatenate([[0], still.astype(int), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    out = [(float(tm[a]), float(tm[b])) for a, b in zip(starts, ends) if tm[b] - tm[a] >= min_duration]
    return out


def keyframes(poses, *, min_angle_deg: float = 10.0, min_translation: float = 0.05) -> np.ndarray:
    """Indices of keyframes: each moves by ``min_angle_deg`` or ``min_translation`` (m) from the last.

    Greedy in time order; the search for each next keyframe is vectorized over the samples.
    """
    T = np.asarray(poses, dtype=float)
    out = [0]
    while True:
        k = out[-1]
        rel = se3.inv(T[k])[None] @ T[k + 1:]
        far = (np.degrees(se3.rotation_angle(rel[:, :3, :3])) >= min_angle_deg) | \
              (np.linalg.norm(rel[:, :3, 3], axis=1) >= min_translation)
        if not far.any():
            return np.array(out)
        out.append(k + 1 + int(np.argmax(far)))


@dataclass
class SyncResult:
    """Matched stations from two streams, on the sensor clock, and the clock offset used."""

    base_T_gripper: np.ndarray
    cam_T_target: np.ndarray
    stamps: np.ndarray                  # sensor-clock stamps of the stations
    offset: OffsetEstimate
    selection: str
    refined_with_X: bool = False
    notes: list = field(default_factory=list)

    def summary(self) -> str:
        """A short text: the offset with its uncertainty, the stations picked (sensor clock, s)."""
        t = self.stamps
        lines = [f"handeye time alignment: {len(t)} {self.selection} stations (base_T_gripper interpolated at the "
                 "cam_T_target stamps; SLERP for rotations, linear for translations, metres)",
                 "  " + self.offset.summary() + (" (refined jointly with X)" if self.refined_with_X else ""),
                 f"  station stamps (sensor clock): {t[0]:.3f} .. {t[-1]:.3f} s" if len(t) else "  no stations"]
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return {**self.offset.to_dict(), "refined_with_X": self.refined_with_X, "station_selection": self.selection,
                "n_stations": int(len(self.stamps)), "station_stamps_s": [float(v) for v in self.stamps],
                "notes": list(self.notes)}


def synchronize(robot, sensor, *, setup: str = "eye_in_hand", max_offset: float = 1.0, offset: float | None = None,
                stations: str = "settled", refine_with_X: bool = False, solve_X=None,
                min_angle_deg: float = 10.0, min_translation: float = 0.05, settle_rot_deg_s: float = 1.0,
                settle_trans_m_s: float = 0.005, settle_time: float = 0.3) -> SyncResult:
    """Align a robot and a sensor stream and pick calibration stations.

    Parameters
    ----------
    robot, sensor : Trajectory
        ``base_T_gripper`` on the robot clock, ``cam_T_target`` on the sensor clock.
    offset : float or None
        A known offset (``t_robot = t_sensor + offset``); None estimates it.
    stations : {"settled", "keyframes", "all"}
    refine_with_X : bool
        After a first solve, refine the offset with X (:func:`refine_offset_with_X`), then
        re-select stations (twice).
    solve_X : callable, needed with ``refine_with_X``
        The solving step ``solve_X(base_T_gripper, cam_T_target, setup) -> X`` (4x4), e.g.
        :func:`handeye.calibration.closed_form_X`; time alignment does not calibrate itself.

    Raises
    ------
    HandEyeError
        No overlap, no rotation, or fewer than 3 stations found.
    OptionError
        ``refine_with_X`` without ``solve_X`` (or ``solve_X`` without ``refine_with_X``); an
        option that does not apply: ``min_angle_deg``/``min_translation`` without
        ``stations="keyframes"``, ``settle_*`` without ``stations="settled"``, ``max_offset``
        with a given ``offset``.
    """
    if stations not in STATION_SELECTIONS:
        raise OptionError(f"stations must be one of {', '.join(map(repr, STATION_SELECTIONS))}, got {stations!r}")
    if refine_with_X and solve_X is None:
        raise OptionError("refine_with_X needs solve_X, the solving step solve_X(base_T_gripper, cam_T_target, setup) "
                          "-> X, e.g. handeye.calibration.closed_form_X: time alignment does not calibrate itself")
    if solve_X is not None and not refine_with_X:
        raise OptionError("solve_X is used only to refine the offset jointly with X: pass refine_with_X=True, or drop it")
    max_offset = _seconds(max_offset, "max_offset", nonneg=True)
    if offset is not None:
        offset = _seconds(offset, "offset")
    # options that do not apply to the selection asked for are refused, not ignored
    stray = [f"{k}={v!r}" for k, v, default, applies in (
        ("min_angle_deg", min_angle_deg, 10.0, stations == "keyframes"),
        ("min_translation", min_translation, 0.05, stations == "keyframes"),
        ("settle_rot_deg_s", settle_rot_deg_s, 1.0, stations == "settled"),
        ("settle_trans_m_s", settle_trans_m_s, 0.005, stations == "settled"),
        ("settle_time", settle_time, 0.3, stations == "settled"),
        ("max_offset", max_offset, 1.0, offset is None)) if v != default and not applies]
    if stray:
        raise OptionError(f"{', '.join(stray)} do(es) not apply with stations={stations!r}"
                          + (" and a given offset (max_offset bounds the search of an estimated one)"
                             if offset is not None else "")
                          + ": min_angle_deg and min_translation go with 'keyframes', settle_* with 'settled'")
    if offset is None:
        est = estimate_offset(robot.stamps, robot.poses, sensor.stamps, sensor.poses, max_offset=max_offset)
    else:
        est = OffsetEstimate(float(offset), 0.0, float("nan"), 0.0, method="given")
    notes = []

    def select(off):
        inside = (sensor.stamps + off >= robot.stamps[0]) & (sensor.stamps + off <= robot.stamps[-1])
        if inside.sum() == 0:
            raise _no_overlap(robot.span, sensor.span, abs(off))
        idx = np.flatnonzero(inside)
        if stations == "settled":
            iv = settled(robot.stamps, robot.poses, max_rot_speed_deg=settle_rot_deg_s,
                         max_trans_speed=settle_trans_m_s, min_duration=settle_time)
            ts = sensor.stamps[idx] + off
            pick = []
            for a, b in iv:
                inner = np.flatnonzero((ts >= a) & (ts <= b))
                if inner.size:
                    mid = 0.5 * (a + b)
                    pick.append(idx[inner[np.argmin(np.abs(ts[inner] - mid))]])
            idx = np.array(pick, dtype=int)
        elif stations == "keyframes":
            G = interpolate(robot.stamps, robot.poses, sensor.stamps[idx] + off, name="robot")
            idx = idx[keyframes(G, min_angle_deg=min_angle_deg, min_translation=min_translation)]
        if len(idx) < 3:
            raise HandEyeError(f"only {len(idx)} {stations} stations found in the overlap of the streams; need "
                               "at least 3 (for 'settled', the robot must stop for "
                               f"{settle_time:g} s; try stations='keyframes')")
        G = interpolate(robot.stamps, robot.poses, sensor.stamps[idx] + off, name="robot")
        return idx, G

    idx, G = select(est.offset)
    refined = False
    if refine_with_X:
        how = est.method + ", refined jointly with X"
        for _ in range(2):
            X = se3.check_poses(solve_X(G, sensor.poses[idx], setup), "X returned by solve_X")
            d, sd = refine_offset_with_X(robot.stamps, robot.poses, sensor.stamps, sensor.poses, X, setup=setup,
                                         offset=est.offset, window=max(5 * est.std, 4 * (est.grid_step or 0.01), 0.01))
            est = OffsetEstimate(d, sd, est.correlation, est.grid_step,
                                 method=how, overlap_s=est.overlap_s, curve=est.curve)
            idx, G = select(est.offset)
        refined = True
    return SyncResult(G, sensor.poses[idx].copy(), sensor.stamps[idx].copy(), est, stations, refined, notes)
