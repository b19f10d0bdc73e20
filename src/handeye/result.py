"""The calibration result: X and Z with their frames, residuals, diagnostics and warnings."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import se3, stats
from .diagnostics import MotionDiagnostics
from .solve import SolveDiagnostics  # noqa: F401  (defined by the solving layer; importable here too)

#: (parent, child) frames of X and Z per setup.  X = parent_T_child maps child coordinates
#: into the parent frame.
FRAMES = {
    "eye_in_hand": {"X": ("gripper", "cam"), "Z": ("base", "target")},
    "eye_to_hand": {"X": ("base", "cam"), "Z": ("gripper", "target")},
}


#: How ``rpy_deg`` is defined (ROS REP 103 / URDF): fixed axes, R = Rz(yaw) Ry(pitch) Rx(roll).
RPY_CONVENTION = "roll, pitch, yaw about fixed x, y, z: R = Rz(yaw) Ry(pitch) Rx(roll) (ROS/URDF)"


def describe_pose(T: np.ndarray) -> dict:
    """Translation (m), quaternion (x, y, z, w), roll-pitch-yaw (deg, :data:`RPY_CONVENTION`) and
    axis-angle (deg) of a 4x4 transform."""
    q = se3.quat_from_matrix(T[:3, :3])
    rv = se3.rotvec_from_quat(q)
    angle = float(np.linalg.norm(rv))
    axis = (rv / angle) if angle > 0 else np.array([0.0, 0.0, 1.0])
    rpy = np.degrees(se3.rpy_from_matrix(T[:3, :3]))
    return {
        "translation_m": [float(v) for v in T[:3, 3]],
        "quaternion_xyzw": [float(v) for v in q],
        "rpy_deg": [float(v) for v in rpy],
        "rpy_convention": RPY_CONVENTION,
        "axis": [float(v) for v in axis],
        "angle_deg": float(np.degrees(angle)),
        "matrix": [[float(v) for v in row] for row in T],
    }


def norm_bound(cov3: np.ndarray, level: float = 0.95, dof: float | None = None):
    """Bound b with ``P(|e| <= b) = level`` for ``e ~ N(0, cov3)`` (3-vector).

    ``|e|^2`` is a weighted sum of chi-square(1) variables with the eigenvalues as weights; it is
    matched in mean and variance by ``a chi2(nu)`` (Satterthwaite), whose quantile is used.  With
    ``dof`` (the covariance's level estimated from residuals with that many degrees of freedom)
    the quantile is that of ``a nu F(nu, dof)``.  A stack ``(..., 3, 3)`` gives an array of bounds.
    """
    c = np.asarray(cov3, float)
    lam = np.clip(np.linalg.eigvalsh(0.5 * (c + np.swapaxes(c, -1, -2))), 0.0, None)
    s1, s2 = lam.sum(-1), (lam**2).sum(-1)
    pos = s1 > 0
    a = np.where(pos, s2 / np.where(pos, s1, 1.0), 0.0)
    nu = np.where(pos, s1**2 / np.where(pos, s2, 1.0), 1.0)
    q = stats.chi2.isf(1.0 - level, nu) if dof is None or not np.isfinite(dof) else nu * stats.f.ppf(level, nu, dof)
    out = np.where(pos, np.sqrt(a * q), 0.0)
    return float(out) if c.ndim == 2 else out


def uncertainty(T: np.ndarray, cov: np.ndarray, level: float = 0.95, dof=None) -> dict:
    """Standard deviations, per-axis intervals and error bounds of a pose with covariance
    ``cov`` ordered ``[dtheta (rad), dt (m)]``, ``R_true = Exp(dtheta) R``, ``t_true = t + dt``.

    ``dof``: when the noise level was estimated from residuals, the (effective) degrees of
    freedom of the estimated variances - one number, or ``(rotation, translation)`` for the two
    blocks (Satterthwaite degrees of freedom, :func:`handeye.refinement.satterthwaite_dof`).
    Intervals then use Student's t and bounds the F distribution instead of the normal and
    chi-square, which widens them by the uncertainty of the noise estimate itself.
    """
    dof_r, dof_t = (dof, dof) if dof is None or np.ndim(dof) == 0 else (dof[0], dof[1])
    dof_r = None if dof_r is None or not np.isfinite(dof_r) else float(dof_r)
    dof_t = None if dof_t is None or not np.isfinite(dof_t) else float(dof_t)
    z_r, z_t = stats.two_sided_z(level, dof_r), stats.two_sided_z(level, dof_t)
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    t = T[:3, 3]
    return {
        "covariance": [[float(v) for v in row] for row in cov],
        "covariance_order": "dtheta_x, dtheta_y, dtheta_z (rad), dt_x, dt_y, dt_z (m)",
        "covariance_convention": "R_true = Exp(dtheta) @ R_est, t_true = t_est + dt, both in the parent frame",
        "std_rotation_deg": [float(v) for v in np.degrees(sd[:3])],
        "std_translation_mm": [float(v) for v in 1000.0 * sd[3:]],
        "level": level,
        "interval_rotation_deg": [[float(-z_r * v), float(z_r * v)] for v in np.degrees(sd[:3])],
        "interval_translation_m": [[float(c - z_t * v), float(c + z_t * v)] for c, v in zip(t, sd[3:])],
        "bound_rotation_deg": float(np.degrees(norm_bound(cov[:3, :3], level, dof_r))),
        "bound_translation_mm": float(1000.0 * norm_bound(cov[3:, 3:], level, dof_t)),
        **({} if dof_r is None and dof_t is None else
           {"dof_rotation": dof_r, "dof_translation": dof_t,
            "quantiles": "Student t / F with these effective degrees of freedom of the estimated noise"}),
    }


#: Below this many effective degrees of freedom the summary says that the noise estimate (and so
#: the error bar) rests on few data.
FEW_DOF = 15


def noise_levels(noise: dict | None) -> dict | None:
    """Readable robot and sensor noise levels (deg, mm) with their standard errors, from the
    refinement's estimated noise model (``None`` when the noise was given)."""
    if not noise or "sigmas" not in noise:
        return None
    sig, sd = noise["sigmas"], noise.get("sigmas_std") or {}

    def level(name):
        if name not in sig:
            return None
        f = 180.0 / np.pi if "rot" in name else 1000.0
        e = sd.get(name)
        return {"value": float(sig[name] * f), "std": None if e is None else float(e * f),
                "unit": "deg" if "rot" in name else "mm"}

    robot = {k: level(k) for k in ("robot_rot", "robot_trans") if k in sig}
    sensor = {k: level(k) for k in sig if k.startswith("sensor_")}
    lumped = {k: level(k) for k in ("rot", "trans") if k in sig}
    out = {"definition": "estimated 1-sigma pose noise per station: robot (gripper-frame rotation, base-frame "
                         "translation) and camera (sensor-frame rotation and translation)",
           "robot": robot, "camera": sensor}
    if lumped:
        out["lumped"] = lumped
    if "robot_share" in noise:
        out["robot_share_of_residual_variance"] = {k: float(v) for k, v in noise["robot_share"].items()}
    return out


def _fmt_level(v: dict | None) -> str:
    if v is None:
        return "?"
    digits = 3 if v["unit"] == "deg" else 2
    if v["std"] is None:
        return f"~0 {v['unit']} (too small to resolve)"
    return f"{v['value']:.{digits}f} +- {v['std']:.{digits}f} {v['unit']}"


def noise_lines(noise: dict | None, estimated: bool | None, n_stations: int) -> list:
    """Summary lines on the noise: its estimated levels (where the error comes from) and a note
    when the estimate rests on few degrees of freedom."""
    lv = noise_levels(noise) if estimated else None
    if lv is None:
        return []
    lines = []
    r, c = lv["robot"], lv["camera"]
    if r:
        lines.append(f"estimated noise per station (1 sigma, +- its standard error): robot poses "
                     f"{_fmt_level(r.get('robot_rot'))} / {_fmt_level(r.get('robot_trans'))}")
        names = {"sensor_rot": "rotation", "sensor_rot_xy": "tilt", "sensor_rot_z": "about the optical axis",
                 "sensor_rot_x": "rot x", "sensor_rot_y": "rot y", "sensor_trans": "translation",
                 "sensor_trans_xy": "lateral", "sensor_trans_x": "x", "sensor_trans_y": "y",
                 "sensor_trans_z": "depth"}
        lines.append("  camera: " + ", ".join(f"{names.get(k, k)} {_fmt_level(v)}" for k, v in c.items()))
        share = lv.get("robot_share_of_residual_variance")
        if share:
            def who(f):
                return "mostly the robot" if f > 0.7 else "mostly the camera" if f < 0.3 else "robot and camera alike"
            lines.append(f"  the residuals come from: rotation {who(share['rotation'])} "
                         f"({100 * share['rotation']:.0f}% robot), translation {who(share['translation'])} "
                         f"({100 * share['translation']:.0f}% robot)")
    elif "lumped" in lv:
        lv_ = lv["lumped"]
        lines.append(f"estimated noise per station (robot and camera lumped; too few stations to separate "
                     f"them): {_fmt_level(lv_.get('rot'))} / {_fmt_level(lv_.get('trans'))}")
    eff = noise.get("dof_effective") or {}
    nu = min([v for k, v in eff.items() if k.startswith("X_")] or [float("inf")])
    if nu < FEW_DOF:
        lines.append(f"  NOTE: the noise estimate rests on few data (about {nu:.0f} effective degrees of freedom "
                     f"from {n_stations} stations): the 95% bounds use Student-t/F quantiles and a small-sample "
                     "covariance correction, so they are wide and themselves uncertain; record more stations "
                     "(15 or more) for tighter, more reliable bounds")
    return lines


def cross_validation_lines(cv: dict | None) -> list:
    """Summary lines of a calibration's leave-one-out cross-validation (``cross_validation``
    section, :func:`handeye.validation.cross_validate`)."""
    if not cv:
        return []
    if cv.get("skipped"):
        return [f"leave-one-out cross-validation: skipped ({cv['skipped']})"]
    r, t = cv["rotation_deg"], cv["translation_mm"]
    b = cv["predicted_bound_95"]
    lines = [f"leave-one-out: each station predicted from the others: errors rms {r['rms']:.4f} deg / {t['rms']:.3f} mm "
             f"(max {r['max']:.4f} / {t['max']:.3f}), predicted 95% bounds median {float(np.median(b['rotation_deg'])):.4f} "
             f"deg / {float(np.median(b['translation_mm'])):.3f} mm",
             f"  error bars {'believable' if cv['consistent'] else 'NOT believable'}: {cv['verdict']} "
             f"(leave-one-out test, statistic {cv['test']['statistic']:.4g})"]
    p = np.asarray(cv["p_station"], float)
    worst = [k for k in np.argsort(p)[:3] if p[k] < cv["test"]["level"]]
    if worst:
        lines.append("  predicted worse than their error bars: " + ", ".join(
            f"station {cv['stations'][k]} ({r['per_station'][k]:.4f} deg / {t['per_station'][k]:.3f} mm, "
            f"p = {p[k]:.2g})" for k in worst))
    return lines


def _rms_block(rot_deg: np.ndarray, trans_mm: np.ndarray) -> dict:
    """RMS and max of a subset of the per-station residuals."""
    return {"n_stations": int(len(rot_deg)),
            "rotation_deg": {"rms": float(np.sqrt(np.mean(rot_deg**2))), "max": float(rot_deg.max())},
            "translation_mm": {"rms": float(np.sqrt(np.mean(trans_mm**2))), "max": float(trans_mm.max())}}


SAMPLE_LAYOUT = "x, y, z, qx, qy, qz, qw (translation in metres, quaternion scalar last)"


def samples_dict(base_T_gripper: np.ndarray, cam_T_target: np.ndarray) -> dict:
    """The stations a result was solved from, so that it can be reloaded and re-solved."""
    return {"layout": SAMPLE_LAYOUT, "units": "m", "base_T_gripper": se3.pose_rows(base_T_gripper).tolist(),
            "cam_T_target": se3.pose_rows(cam_T_target).tolist()}


class Deferred:
    """A section of a result computed when it is first read: ``fn(*args, **kwargs)``, once.

    :func:`handeye.calibrate` defers its leave-one-out cross-validation this way: reading
    ``result.cross_validation`` (or the summary, the result file, the report) computes it from
    copies of what it needs taken at calibration time, so that it is the same number as computed
    at once; a calibration whose cross-validation is never read does not pay for it.
    """

    __slots__ = ("fn", "args", "kwargs")

    def __init__(self, fn, *args, **kwargs):
        self.fn, self.args, self.kwargs = fn, args, kwargs

    def __call__(self):
        return self.fn(*self.args, **self.kwargs)


class _DeferredField:
    """A dataclass field that may be given a :class:`Deferred`: evaluated on first read, then kept."""

    def __set_name__(self, owner, name):
        self.slot = "_deferred_" + name

    def __get__(self, obj, owner=None):
        if obj is None:
            return None                         # the field's default
        v = obj.__dict__.get(self.slot)
        if isinstance(v, Deferred):
            v = v()
            obj.__dict__[self.slot] = v
        return v

    def __set__(self, obj, value):
        obj.__dict__[self.slot] = value


@dataclass
class Calibration:
    """Result of :func:`handeye.calibrate`.

    Attributes
    ----------
    X : ndarray (4, 4)
        ``gripper_T_cam`` (eye-in-hand) or ``base_T_cam`` (eye-to-hand), metres.
    Z : ndarray (4, 4)
        ``base_T_target`` (eye-in-hand) or ``gripper_T_target`` (eye-to-hand), metres.
    residual_rot_deg, residual_trans_mm : ndarray (N,)
        Per station: the rotation angle (deg) and translation distance (mm) between Z and the
        station's own prediction of Z (``base_T_gripper[i] @ X @ cam_T_target[i]`` eye-in-hand).
    diagnostics : MotionDiagnostics
        Uniqueness and observability of the motion set (Zhuang & Roth 1991, Lemma 2).
    warnings : list of str
        Near-degeneracy and consistency warnings raised while solving.
    covariance : ndarray (6, 6) or None
        Covariance of X ordered ``[dtheta (rad, 3), dt (m, 3)]`` with ``R_true = Exp(dtheta) @
        R_est`` and ``t_true = t_est + dt`` in X's parent frame (refined results only).
    covariance_Z : ndarray (6, 6) or None
        The same for Z, in Z's parent frame.
    noise : dict or None
        The refinement's noise model; ``noise_estimated`` says whether its level was estimated
        from the residuals (chi^2 / dof) or given.
    refined : bool
        Whether X and Z were refined by maximum likelihood (else: the closed form alone).
    scale, scale_std : float or None
        Estimated scale of the sensor translations (``estimate_scale=True``) and its std.
    inliers : ndarray (N,) of bool or None
        Robust mode: the stations kept.  ``rejected`` lists ``{"station", "kind", "reason"}``.
    given : dict or None
        ``calibrate(dof=4)``: what was taken from the user, not estimated (``camera_z_m``, the
        frame, the robot's axis; :mod:`handeye.reduced`).  The covariance is zero along it.
    """

    X: np.ndarray
    Z: np.ndarray
    setup: str
    method: str
    pairing: str
    n_stations: int
    n_motions: int
    residual_rot_deg: np.ndarray
    residual_trans_mm: np.ndarray
    diagnostics: MotionDiagnostics
    warnings: list = field(default_factory=list)
    base_T_gripper: np.ndarray | None = field(default=None, repr=False)
    cam_T_target: np.ndarray | None = field(default=None, repr=False)
    covariance: np.ndarray | None = None
    covariance_Z: np.ndarray | None = field(default=None, repr=False)
    noise: dict | None = None
    noise_estimated: bool | None = None
    refined: bool = False
    scale: float | None = None
    scale_std: float | None = None
    inliers: np.ndarray | None = None
    rejected: list | None = None
    #: Leave-one-out cross-validation (:func:`handeye.validation.cross_validate`, plain data:
    #: per-station prediction errors and bounds, the test and its verdict), or None; computed
    #: when first read (:class:`Deferred`).
    cross_validation: dict | None = _DeferredField()
    given: dict | None = None

    #: How a refined result was refined (the summary's and the result file's wording).
    REFINEMENT = "maximum-likelihood refinement"

    @property
    def frames(self) -> dict:
        """``{"X": (parent, child), "Z": (parent, child)}`` for this setup."""
        return FRAMES[self.setup]

    def __getstate__(self):
        # pickle and copy hold the computed sections, not their deferred computation
        self.cross_validation
        return self.__dict__

    def to_dict(self) -> dict:
        """Plain-data form (what the YAML/JSON result file holds)."""
        fx, fz = self.frames["X"], self.frames["Z"]
        return {
            "handeye_result": 1,
            "conventions": {
                "transform": "parent_T_child maps child-frame coordinates into the parent frame: p_parent = T @ p_child",
                "units": {"translation": "m", "angles": "deg", "residual_translation": "mm"},
                "quaternion_order": "x, y, z, w (scalar last)",
            },
            "setup": self.setup,
            "method": self.method,
            "pairing": self.pairing,
            "n_stations": self.n_stations,
            "n_motions": self.n_motions,
            "X": {"name": f"{fx[0]}_T_{fx[1]}", "parent_frame": fx[0], "child_frame": fx[1], **describe_pose(self.X)},
            "Z": {"name": f"{fz[0]}_T_{fz[1]}", "parent_frame": fz[0], "child_frame": fz[1], **describe_pose(self.Z)},
            "residuals": {
                "definition": f"per station, the difference between {fz[0]}_T_{fz[1]} and that station's own prediction of it",
                "rotation_deg": {"rms": float(np.sqrt(np.mean(self.residual_rot_deg**2))),
                                 "max": float(self.residual_rot_deg.max()),
                                 "per_station": np.asarray(self.residual_rot_deg, dtype=float).tolist()},
                "translation_mm": {"rms": float(np.sqrt(np.mean(self.residual_trans_mm**2))),
                                   "max": float(self.residual_trans_mm.max()),
                                   "per_station": np.asarray(self.residual_trans_mm, dtype=float).tolist()},
                **({"inliers": _rms_block(self.residual_rot_deg[inl], self.residual_trans_mm[inl]),
                    "rejected": _rms_block(self.residual_rot_deg[~inl], self.residual_trans_mm[~inl])}
                   if (inl := self._inlier_mask()) is not None else {}),
            },
            "diagnostics": self.diagnostics.to_dict(),
            "warnings": list(self.warnings),
            **self._extra_dict(),
            **({"samples": samples_dict(self.base_T_gripper, self.cam_T_target)}
               if self.base_T_gripper is not None and self.cam_T_target is not None else {}),
        }

    def _inlier_mask(self):
        """The inliers as a bool array when some station was rejected, else None."""
        if self.inliers is None or np.all(self.inliers):
            return None
        return np.asarray(self.inliers, bool)

    def _extra_dict(self) -> dict:
        out = {"refined": bool(self.refined)}
        if self.covariance is not None:
            dof_x = dof_z = (self.noise or {}).get("dof") if self.noise_estimated else None
            eff = (self.noise or {}).get("dof_effective") if self.noise_estimated else None
            if eff:
                dof_x = (eff["X_rotation"], eff["X_translation"])
                dof_z = (eff["Z_rotation"], eff["Z_translation"])
            out["uncertainty"] = {
                "X": uncertainty(self.X, self.covariance, dof=dof_x),
                **({"Z": uncertainty(self.Z, self.covariance_Z, dof=dof_z)} if self.covariance_Z is not None else {}),
                "noise_model": self.noise,
                "noise_level": "estimated from the residuals" if self.noise_estimated else "given",
                **({"noise_levels": noise_levels(self.noise)} if self.noise_estimated and noise_levels(self.noise) else {}),
            }
        if self.scale is not None:
            out["sensor_scale"] = {"value": float(self.scale),
                                   "std": None if self.scale_std is None else float(self.scale_std)}
        if self.cross_validation is not None:
            out["cross_validation"] = self.cross_validation
        if self.given is not None:
            out["given"] = dict(self.given)
        if self.inliers is not None:
            out["outliers"] = {"station_index_base": 0,   # messages, summary and report number stations from 1
                               "inliers": [bool(v) for v in self.inliers],
                               "n_rejected": int((~np.asarray(self.inliers)).sum()),
                               "stations": list(self.rejected or [])}
        return out

    def summary(self) -> str:
        """A readable multi-line summary naming frames, units and quaternion order."""
        d = self.to_dict()
        how = f"{self.method} + {self.REFINEMENT}" if self.refined else f"{self.method} (closed form)"
        lines = [f"handeye: {self.setup.replace('_', '-')} calibration, method {how}, "
                 f"{self.n_stations} stations, {self.n_motions} motions ({self.pairing} pairing)"]
        if self.refined and self.REFINEMENT == Calibration.REFINEMENT:
            lines.append(f"  ({self.method} is only the starting estimate: the refinement iterates to convergence, "
                         "so the refined X does not depend on the method)")
        for key in ("X", "Z"):
            p = d[key]
            t = np.array(p["translation_m"])
            lines += [
                f"{key} = {p['name']}  (maps {p['child_frame']} coordinates into {p['parent_frame']})",
                f"  translation [m]      : {t[0]: .6f} {t[1]: .6f} {t[2]: .6f}",
                "  quaternion [x y z w] : " + " ".join(f"{v: .6f}" for v in p["quaternion_xyzw"]),
                "  roll pitch yaw [deg] : " + " ".join(f"{v: .4f}" for v in p["rpy_deg"])
                + "  (fixed axes x, y, z: R = Rz(yaw) Ry(pitch) Rx(roll))",
                f"  axis-angle           : axis {' '.join(f'{v: .4f}' for v in p['axis'])}, angle {p['angle_deg']:.4f} deg",
            ]
        r = d["residuals"]
        if self.inliers is not None and not np.all(self.inliers):
            # robust mode: the inliers' fit and the rejected stations' misfit, never mixed
            inl = np.asarray(self.inliers, bool)
            for what, m in (("inliers", inl), ("rejected", ~inl)):
                rr, tt = self.residual_rot_deg[m], self.residual_trans_mm[m]
                lines.append(f"residuals per station, {int(m.sum())} {what}: rotation rms "
                             f"{np.sqrt(np.mean(rr**2)):.4f} deg (max {rr.max():.4f}), translation rms "
                             f"{np.sqrt(np.mean(tt**2)):.3f} mm (max {tt.max():.3f})")
        else:
            lines.append(f"residuals per station: rotation rms {r['rotation_deg']['rms']:.4f} deg "
                         f"(max {r['rotation_deg']['max']:.4f}), translation rms {r['translation_mm']['rms']:.3f} mm "
                         f"(max {r['translation_mm']['max']:.3f})")
        g = self.diagnostics
        lines.append(f"motions: angles {g.angle_min_deg:.1f}..{g.angle_max_deg:.1f} deg (median {g.angle_median_deg:.1f}), "
                     f"axis spread {g.axis_spread_deg:.1f} deg, largest angle between axes {g.max_axis_angle_deg:.1f} deg")
        sc = getattr(g, "scale_check", None)
        if sc and sc.get("scale") is not None:
            sd = f" +- {sc['std']:.4f}" if sc.get("std") is not None else ""
            lines.append(f"scale check: sensor translations {sc['scale']:.4f}{sd} x the robot's "
                         f"({'consistent with 1' if sc['consistent'] else 'NOT 1: see the warning'})")
        if getattr(g, "implausible", None):
            lines.append("IMPLAUSIBLE: " + ", ".join(str(b.get("check")) for b in g.implausible)
                         + " (see the warnings)")
        lines += self._extra_summary(d)
        lines += [f"WARNING: {w}" for w in self.warnings]
        return "\n".join(lines)

    def _extra_summary(self, d: dict) -> list:
        lines = []
        if "uncertainty" in d:
            u = d["uncertainty"]
            x = u["X"]
            how = ("noise level estimated from the residuals" if self.noise_estimated
                   else "noise level as given")
            lines.append(f"uncertainty of X ({how}; refined by maximum likelihood):")
            lines.append("  std rotation [deg]      : " + " ".join(f"{v:.4f}" for v in x["std_rotation_deg"])
                         + f"   (about the {self.frames['X'][0]} x y z axes)")
            lines.append("  std translation [mm]    : " + " ".join(f"{v:.3f}" for v in x["std_translation_mm"]))
            lines.append("  95% intervals, translation [m]: "
                         + "  ".join(f"[{lo:.6f}, {hi:.6f}]" for lo, hi in x["interval_translation_m"]))
            lines.append(f"  95% bounds: rotation error <= {x['bound_rotation_deg']:.4f} deg, "
                         f"translation error <= {x['bound_translation_mm']:.3f} mm")
            lines += noise_lines(self.noise, self.noise_estimated, self.n_stations)
            lines += cross_validation_lines(self.cross_validation)
        elif not self.refined:
            lines.append("closed form only (no refinement, no covariance)")
        if self.scale is not None:
            sd = "" if self.scale_std is None else f" +- {self.scale_std:.6f} (1 sigma)"
            lines.append(f"sensor scale: {self.scale:.6f}{sd}")
        if self.given is not None:
            g = self.given
            lines.append(f"GIVEN, not estimated ({g['dof']}-axis robot): {g['what']} = {g['camera_z_m']:.6f} m "
                         f"(robot axis {' '.join(f'{v:.4f}' for v in g['axis_X'])} in the {g['frame']} frame); "
                         "its uncertainty is that of the value you gave, not included above")
            if "camera_yaw_deg" in g:
                lines.append(f"GIVEN, not estimated ({g['dof']}-axis robot): {g.get('what_yaw', 'yaw of X')} = "
                             f"{g['camera_yaw_deg']:.6f} deg; its uncertainty is that of the value you gave, not "
                             "included above")
        if self.inliers is not None:
            o = d["outliers"]
            lines.append(f"robust: {o['n_rejected']} of {self.n_stations} stations rejected")
            lines += [f"  station {r['station'] + 1}: {r['reason']}" for r in o["stations"]]
        return lines
