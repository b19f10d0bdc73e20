"""Results of a sensitivity study: error statistics, first-order prediction, summaries."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import diagnostics
from .noise import NoiseModel


#: Percentiles reported for the error distributions.
PERCENTILES = (50.0, 90.0, 95.0, 99.0)


_AXES = ("x", "y", "z")


def _stats(v: np.ndarray, percentiles=PERCENTILES) -> dict:
    out = {"median": float(np.median(v)), "mean": float(np.mean(v)), "max": float(np.max(v))}
    for p in percentiles:
        out[f"p{p:g}"] = float(np.percentile(v, p))
    return out


#: Bins of the error histograms written with a sensitivity study (for the report's plots).
HISTOGRAM_BINS = 30


def _histogram(v: np.ndarray, bins: int = HISTOGRAM_BINS) -> dict:
    """Counts of ``v`` in ``bins`` equal bins from 0 to its maximum (errors are >= 0)."""
    top = float(np.max(v)) if len(v) and np.max(v) > 0 else 1.0
    counts, edges = np.histogram(v, bins=bins, range=(0.0, top))
    return {"edges": edges.tolist(), "counts": counts.tolist()}


def perpendicular(v: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """The part of vectors ``v`` ``(..., 3)`` perpendicular to the unit vector ``axis``."""
    k = np.asarray(axis, float)
    return v - (v @ k)[..., None] * k


@dataclass
class Prediction:
    """First-order covariance of the error of X (module docstring), rotation in rad, translation in m.

    ``cov`` is 6x6 over ``(e_r, e_t)``; ``std_rot_deg`` and ``std_trans_mm`` are per axis of
    the parent frame of X; ``median_rot_deg`` / ``median_trans_mm`` are the medians of the
    error norms under the Gaussian with that covariance.  ``axis`` (4-DOF studies, unit vector
    in X's parent frame): the translation medians are those of the part of ``e_t`` perpendicular
    to it (the observable part; X's position along the axis is given).
    """

    cov: np.ndarray
    method: str
    n_stations: int
    n_motions: int
    axis: np.ndarray | None = None

    @property
    def std_rot_deg(self) -> np.ndarray:
        return np.degrees(np.sqrt(np.diag(self.cov)[:3]))

    @property
    def std_trans_mm(self) -> np.ndarray:
        return 1e3 * np.sqrt(np.diag(self.cov)[3:])

    def summary(self) -> str:
        """One paragraph: the predicted 1-sigma error of X per axis (deg, mm) and its median norms."""
        mr, mt = self._norm_medians()
        return (f"first-order prediction of the error of X ({self.method}, {self.n_stations} stations, "
                f"{self.n_motions} motions): std rotation [deg] " + " ".join(f"{v:.4f}" for v in self.std_rot_deg)
                + ", translation [mm] " + " ".join(f"{v:.3f}" for v in self.std_trans_mm)
                + f" (about the axes of X's parent frame); median error {mr:.4f} deg / {mt:.3f} mm; covariance "
                "order [dtheta (rad), dt (m)], R_true = Exp(dtheta) R_est")

    def _norm_medians(self) -> tuple[float, float]:
        if getattr(self, "_medians", None) is None:
            # Deterministic sample of the Gaussian: the median of |e| has no closed form.
            z = np.random.default_rng(12345).standard_normal((20000, 6))
            lam, V = np.linalg.eigh(self.cov)
            e = z @ (V * np.sqrt(np.clip(lam, 0.0, None))).T
            if self.axis is not None:
                e[:, 3:] = perpendicular(e[:, 3:], self.axis)
            self._medians = (float(np.degrees(np.median(np.linalg.norm(e[:, :3], axis=1)))),
                             float(1e3 * np.median(np.linalg.norm(e[:, 3:], axis=1))))
        return self._medians

    @property
    def median_rot_deg(self) -> float:
        return self._norm_medians()[0]

    @property
    def median_trans_mm(self) -> float:
        return self._norm_medians()[1]

    @property
    def rms_rot_deg(self) -> float:
        return float(np.degrees(np.sqrt(np.trace(self.cov[:3, :3]))))

    @property
    def rms_trans_mm(self) -> float:
        return float(1e3 * np.sqrt(np.trace(self.cov[3:, 3:])))

    def to_dict(self) -> dict:
        mr, mt = self._norm_medians()
        return {"method": self.method, "n_stations": self.n_stations, "n_motions": self.n_motions,
                "std_rot_deg": self.std_rot_deg.tolist(), "std_trans_mm": self.std_trans_mm.tolist(),
                "rms_rot_deg": self.rms_rot_deg, "rms_trans_mm": self.rms_trans_mm,
                "median_rot_deg": mr, "median_trans_mm": mt,
                **({} if self.axis is None else {"axis": self.axis.tolist(), "median_trans_mm_is":
                                                 "of the translation perpendicular to the axis"}),
                "covariance": {"order": "rot x,y,z (rad), trans x,y,z (m), parent frame of X",
                               "matrix": self.cov.tolist()}}


@dataclass
class SensitivityResult:
    """Result of :func:`sensitivity`: errors of X over the trials and their summaries.

    Attributes
    ----------
    rot_deg, trans_mm : ndarray (T,)
        Rotation (deg) and translation (mm) error of X per trial.
    rot_axis_deg, trans_axis_mm : ndarray (T, 3)
        Signed per-axis errors, parent frame of X.
    influence : list of dict
        Leave-one-out per station (sorted, worst first): median errors without the station
        and ``influence = median_without / median_with - 1`` (rotation and translation; > 0:
        the station helps, <= 0: it does not).  ``essential`` stations leave X undetermined
        when removed.
    data_influence : list of dict or None
        For recorded data: the change of X (deg, mm) when each station is left out of the
        actual measurements, largest first.
    prediction : Prediction or None
        First-order covariance for the same geometry and noise.
    dof, given
        ``dof=4`` (a robot turning about one axis, :mod:`handeye.reduced`): ``trans_mm`` is the
        error of X's translation perpendicular to the axis (``given["axis_X"]``), the observable
        part; ``trans_axis_mm`` is the whole error, whose component along the axis comes from the
        given value alone (``given["camera_z_m"]`` against the assumed X's z).
    """

    X: np.ndarray
    setup: str
    method: str
    pairing: str
    noise: NoiseModel
    n_stations: int
    n_motions: int
    trials: int
    seed: int | None
    rot_deg: np.ndarray = field(repr=False)
    trans_mm: np.ndarray = field(repr=False)
    rot_axis_deg: np.ndarray = field(repr=False)
    trans_axis_mm: np.ndarray = field(repr=False)
    diagnostics: diagnostics.MotionDiagnostics | None = None
    influence: list = field(default_factory=list)
    data_influence: list | None = None
    prediction: Prediction | None = None
    dof: int = 6
    given: dict | None = None

    @property
    def frames(self) -> tuple[str, str]:
        return ("gripper", "cam") if self.setup == "eye_in_hand" else ("base", "cam")

    def to_dict(self) -> dict:
        """Plain data: settings, error statistics (deg, mm), influence, prediction."""
        fp = self.frames[0]
        trans = ("|t_est - t_true|" if self.dof == 6 else
                 "|t_est - t_true| perpendicular to the robot's axis (the observable part; X's z is given)")
        d = {
            "handeye_sensitivity": 1,
            "setup": self.setup, "method": self.method, "pairing": self.pairing,
            "n_stations": self.n_stations, "n_motions": self.n_motions, "trials": self.trials,
            "seed": self.seed, "noise": self.noise.to_dict(),
            "error_definition": f"rotation: angle of R_est R_true^T; translation: {trans}; "
                                f"per axis in the {fp} frame (parent frame of X)",
            "rotation_deg": _stats(self.rot_deg),
            "translation_mm": _stats(self.trans_mm),
            "histogram": {"rotation_deg": _histogram(self.rot_deg), "translation_mm": _histogram(self.trans_mm)},
            "per_axis": {
                "rotation_deg": {a: {"std": float(self.rot_axis_deg[:, k].std()),
                                     "median_abs": float(np.median(np.abs(self.rot_axis_deg[:, k]))),
                                     "mean": float(self.rot_axis_deg[:, k].mean())} for k, a in enumerate(_AXES)},
                "translation_mm": {a: {"std": float(self.trans_axis_mm[:, k].std()),
                                       "median_abs": float(np.median(np.abs(self.trans_axis_mm[:, k]))),
                                       "mean": float(self.trans_axis_mm[:, k].mean())} for k, a in enumerate(_AXES)},
            },
            "station_index_base": 1,     # influence rows name their station from 1, as the summary does
            "influence": self.influence,
        }
        if self.data_influence is not None:
            d["data_influence"] = self.data_influence
        if self.dof != 6:
            d["dof"] = self.dof
            d["given"] = dict(self.given or {})
        if self.diagnostics is not None:
            d["diagnostics"] = self.diagnostics.to_dict()
        if self.prediction is not None:
            d["prediction"] = self.prediction.to_dict()
        return d

    def summary(self, n_worst: int = 3) -> str:
        """Readable multi-line summary (degrees, millimetres)."""
        r, t = _stats(self.rot_deg), _stats(self.trans_mm)
        fp = self.frames[0]
        if self.dof == 6:
            head = (f"handeye sensitivity: {self.setup.replace('_', '-')}, method {self.method}, {self.n_stations} "
                    f"stations, {self.n_motions} motions ({self.pairing} pairing), {self.trials} trials, seed {self.seed}")
        else:
            g = self.given or {}
            head = (f"handeye sensitivity: {self.setup.replace('_', '-')}, 4-axis robot (dof=4: the 4-DOF closed form "
                    f"on the absolute poses), {self.n_stations} stations, {self.trials} trials, seed {self.seed}\n"
                    f"GIVEN, not estimated: z of X's translation in the {fp} frame = {g.get('camera_z_m', float('nan')):.6f} m "
                    f"(the assumed X has {g.get('assumed_z_m', float('nan')):.6f} m); translation error: the part "
                    f"perpendicular to the robot's axis {np.round(g.get('axis_X', [np.nan] * 3), 4).tolist()}")
            if "camera_yaw_deg" in g:
                head += (f"\nGIVEN, not estimated: yaw of X's rotation (ROS rpy) = {g['camera_yaw_deg']:.6f} deg "
                         f"(the assumed X has {g.get('assumed_yaw_deg', float('nan')):.6f} deg)")
        lines = [
            head,
            "X rotation error [deg]   : median {median:.4f}  p90 {p90:.4f}  p95 {p95:.4f}  p99 {p99:.4f}  max {max:.4f}".format(**r),
            "X translation error [mm] : median {median:.4f}  p90 {p90:.4f}  p95 {p95:.4f}  p99 {p99:.4f}  max {max:.4f}".format(**t),
            f"per-axis std ({fp} frame): rotation [deg] " + " ".join(f"{a} {s:.4f}" for a, s in zip(_AXES, self.rot_axis_deg.std(0)))
            + ", translation [mm] " + " ".join(f"{a} {s:.4f}" for a, s in zip(_AXES, self.trans_axis_mm.std(0))),
        ]
        if self.prediction is not None:
            p = self.prediction
            lines.append("first-order prediction: std rotation [deg] " + " ".join(f"{a} {s:.4f}" for a, s in zip(_AXES, p.std_rot_deg))
                         + ", translation [mm] " + " ".join(f"{a} {s:.4f}" for a, s in zip(_AXES, p.std_trans_mm)))
        if self.influence:
            lines.append("least useful stations (leave-one-out; influence > 0 means the station reduces the error):")
            for row in self.influence[:n_worst]:
                if row.get("essential"):
                    lines.append(f"  station {row['station']}: essential (without it X is not determined)")
                else:
                    lines.append(f"  station {row['station']}: influence rotation {row['influence_rot']:+.1%}, "
                                 f"translation {row['influence_trans']:+.1%}")
        if self.data_influence:
            top = self.data_influence[0]
            lines.append(f"recorded data: leaving out station {top['station']} moves X the most "
                         f"({top['change_rot_deg']:.4f} deg, {top['change_trans_mm']:.3f} mm)")
        if self.diagnostics is not None:
            lines += [f"WARNING: {w}" for w in self.diagnostics.warnings]
        return "\n".join(lines)
