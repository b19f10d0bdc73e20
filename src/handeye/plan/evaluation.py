"""Evaluation of a planned set of robot poses: degeneracy, predicted accuracy, advice."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from .. import diagnostics, motions
from ..solve import DEFAULT_METHOD
from ..errors import DegenerateMotionError
from ..study import _predict, as_noise, ideal_stations, Prediction, station_pairs
from ..study.batch import reduced_geometry, REDUCED_METHOD
from ..simulate import sees_front
from .candidates import convention_note, FRONT_RULE
from .information import _lever, _prior, station_information, x_covariance


#: A per-axis standard deviation this many times the best axis' is called poorly determined.
WEAK_RATIO = 3.0


#: Median motion angle (deg) below which rotations are called small (Tsai & Lenz 1989).
SMALL_MEDIAN_DEG = 20.0


#: Median camera-target distance (m) above which the target is called far.
FAR_TARGET_M = 1.0


_AXES = ("x", "y", "z")


def _axis_name(v: np.ndarray, frame: str) -> str:
    v = v / np.linalg.norm(v)
    k = int(np.argmax(np.abs(v)))
    if abs(v[k]) > np.cos(np.radians(15.0)):
        return _AXES[k]
    return f"direction {np.round(v * np.sign(v[k]), 2).tolist()}"


def _perpendicular(v: np.ndarray) -> str:
    """The frame axis most nearly perpendicular to ``v``; components within 1e-9 of the smallest
    tie, and the first of them is named (rounding must not choose between equally good answers)."""
    a = np.abs(v)
    return _AXES[int(np.flatnonzero(a <= a.min() + 1e-9)[0])]


@dataclass
class PlanEvaluation:
    """Result of :func:`evaluate_plan`.  Angles in degrees, lengths in millimetres.

    ``explanations`` are plain-language findings with what to do; ``ok`` is False when X is
    not determined (Lemma 2) or is poorly determined along some axis.
    """

    setup: str
    method: str
    n_stations: int
    n_motions: int
    degenerate: bool
    ok: bool
    explanations: list
    motion_frame: str
    diagnostics: dict | None = None
    prediction: Prediction | None = None
    bound_std_rot_deg: list | None = None
    bound_std_trans_mm: list | None = None
    dof: int = 6

    def to_dict(self) -> dict:
        d = {"handeye_plan_evaluation": 1, "setup": self.setup, "method": self.method,
             "n_stations": self.n_stations, "n_motions": self.n_motions, "degenerate": self.degenerate,
             "ok": self.ok, "explanations": list(self.explanations),
             "axes_frame": f"per-axis values are in the {self.motion_frame} frame (parent frame of X)"}
        if self.diagnostics is not None:
            d["diagnostics"] = self.diagnostics
        if self.prediction is not None:
            d["prediction"] = self.prediction.to_dict()
        if self.bound_std_rot_deg is not None:
            d["ml_bound"] = {"std_rot_deg": self.bound_std_rot_deg, "std_trans_mm": self.bound_std_trans_mm}
        if self.dof != 6:
            d["dof"] = self.dof
            d["given"] = ("X's translation along the robot's rotation axis (z of X's parent frame) is given when "
                          "calibrating (calibrate(dof=4, camera_z=...)), not estimated: its std is 0 here")
        return d

    def summary(self) -> str:
        what = (f"{self.n_motions} motions, " if self.dof == 6 else "4-axis robot (dof=4), ")
        head = (f"handeye plan: {self.n_stations} stations, {what}"
                f"{self.setup.replace('_', '-')}, method {self.method}: "
                + ("DEGENERATE" if self.degenerate else "ok" if self.ok else "weak"))
        lines = [head]
        if self.prediction is not None:
            p = self.prediction
            lines.append(f"predicted X error (first order): median rotation {p.median_rot_deg:.4f} deg, "
                         f"median translation {p.median_trans_mm:.3f} mm")
            lines.append(f"  std per axis ({self.motion_frame} frame): rotation [deg] "
                         + " ".join(f"{a} {s:.4f}" for a, s in zip(_AXES, p.std_rot_deg))
                         + ", translation [mm] " + " ".join(f"{a} {s:.3f}" for a, s in zip(_AXES, p.std_trans_mm)))
        lines += [f"- {e}" for e in self.explanations]
        return "\n".join(lines)


def evaluate_plan(
    base_T_gripper,
    *,
    X,
    Z,
    noise,
    setup: str = "eye_in_hand",
    method: str = DEFAULT_METHOD,
    pairing: str = "auto",
    dof: int = 6,
) -> PlanEvaluation:
    """Assess planned robot poses before any data are collected.

    Checks Zhuang & Roth's Lemma 2 on the motions the plan produces (with the assumed X and Z),
    predicts the accuracy of X (first-order covariance of ``method``; :func:`predict`), and
    explains weak directions in plain language, e.g. ``"all rotations are about nearly
    parallel axes (gripper z): add a rotation about x"``.

    ``dof=4`` (a robot turning the tool about one axis; :mod:`handeye.reduced`): the plan must be
    such a robot's (:func:`handeye.study.batch.reduced_geometry`), the prediction is the 4-DOF
    closed form's (``method`` and ``pairing`` keep their defaults), the bound the maximum-likelihood
    covariance ``calibrate(dof=4)`` reaches, X's z given (zero std).

    Returns
    -------
    PlanEvaluation
    """
    noise = as_noise(noise)
    setup = motions.normalize_setup(setup)
    G, C = ideal_stations(base_T_gripper, X, Z, setup)
    X, Z = np.asarray(X, float), np.asarray(Z, float)
    frame = "gripper" if setup == "eye_in_hand" else "base"
    if len(G) < 3:
        return PlanEvaluation(setup, method, len(G), max(len(G) - 1, 0), True, False,
                              [f"only {len(G)} stations: at least 3 stations (2 motions with different "
                               "rotation axes) are needed to determine X (Zhuang & Roth 1991, Theorem 1)"], frame)
    if dof != 6:
        return _evaluate_reduced(G, C, X, Z, noise, setup, method, pairing, dof, frame)
    pairs = station_pairs(G, C, pairing)
    m = motions.build(G, C, setup=setup, pairs=pairs)
    expl: list[str] = []
    back = np.flatnonzero(~sees_front(C))
    if len(back):
        expl.append(convention_note(C, "planned stations") or
                    f"at {len(back)} of {len(G)} stations (counted from 1: "
                    f"{', '.join(str(int(i) + 1) for i in back[:10])}{', ...' if len(back) > 10 else ''}) the camera "
                    f"does not see the front of the target with the assumed X and Z ({FRONT_RULE}): replace them")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            diag = diagnostics.check_motions(m, emit=False)
    except DegenerateMotionError as e:
        if e.unobservable_axis is not None and e.condition == "parallel_axes":
            ax = np.asarray(e.unobservable_axis, float)
            expl.append(f"all rotations are about nearly parallel axes ({frame} {_axis_name(ax, frame)}): "
                        f"add a rotation about {_perpendicular(ax)}. Lemma 2 (Zhuang & Roth 1991) fails: the "
                        f"rotation of X about this axis and its translation along it are not determined.")
        else:
            expl.append(f"X is not determined: {e}")
        return PlanEvaluation(setup, method, len(G), len(pairs), True, False, expl, frame)
    ax = np.asarray(diag.dominant_axis, float)
    if diag.axis_spread_deg < diagnostics.NEAR_PARALLEL_DEG:
        expl.append(f"all rotations are about nearly parallel axes ({frame} {_axis_name(ax, frame)}, spread "
                    f"{diag.axis_spread_deg:.1f} deg): add a rotation about {_perpendicular(ax)}")
    if diag.angle_median_deg < SMALL_MEDIAN_DEG:
        expl.append(f"the rotations between stations are small (median {diag.angle_median_deg:.1f} deg, largest "
                    f"{diag.angle_max_deg:.1f} deg): noise is amplified; use rotations of 30 degrees or more "
                    "between stations (Tsai & Lenz's first guideline)")
    dist = _lever(C)
    if dist > FAR_TARGET_M:
        expl.append(f"the target is far from the camera (median {dist:.2f} m): sensor rotation noise moves the "
                    "camera position by distance x angle; bring the target closer (Tsai & Lenz)")
    pred = _predict(G, C, X, pairs, setup, method, noise)
    F = station_information(G, C, X, Z, setup, noise).sum(0)
    cov = np.linalg.inv(F + _prior(F[None]))[:6, :6]
    ok = True
    for name, block, unit, scale in (("rotation", slice(0, 3), "deg", np.degrees(1.0)),
                                     ("translation", slice(3, 6), "mm", 1e3)):
        lam, vec = np.linalg.eigh(pred.cov[block, block])
        std = np.sqrt(np.clip(lam, 0, None)) * scale
        if std[-1] > WEAK_RATIO * max(std[0], 1e-300):
            ok = False
            u = vec[:, -1]
            about = "about" if name == "rotation" else "along"
            expl.append(f"the {name} of X {about} {frame} {_axis_name(u, frame)} is poorly determined "
                        f"(std {std[-1]:.3g} {unit}, {std[-1] / std[0]:.1f}x the best direction): add a "
                        f"rotation about {_perpendicular(u)}")
    if not expl:
        expl.append("the motions determine every axis of X well: large rotations about widely spread axes")
    return PlanEvaluation(
        setup, method, len(G), len(pairs), False, ok and diag.axis_spread_deg >= diagnostics.NEAR_PARALLEL_DEG,
        expl, frame, diagnostics=diag.to_dict(), prediction=pred,
        bound_std_rot_deg=np.degrees(np.sqrt(np.diag(cov)[:3])).tolist(),
        bound_std_trans_mm=(1e3 * np.sqrt(np.diag(cov)[3:])).tolist())


def _evaluate_reduced(G, C, X, Z, noise, setup, method, pairing, dof, frame) -> PlanEvaluation:
    """:func:`evaluate_plan` with ``dof=4``."""
    from .. import reduced
    from ..errors import HandEyeError
    from .information import estimated_parameters

    estimated_parameters(dof)                                        # checks dof
    reduced.check_motion_options(method, pairing)      # the plan is judged by the 4-DOF closed form
    expl: list[str] = []
    back = np.flatnonzero(~sees_front(C))
    if len(back):
        expl.append(convention_note(C, "planned stations") or
                    f"at {len(back)} of {len(G)} stations the camera does not see the front of the target with the "
                    f"assumed X and Z ({FRONT_RULE}): replace them")
    try:
        axis = reduced_geometry(G, setup)
    except DegenerateMotionError as e:
        return PlanEvaluation(setup, REDUCED_METHOD, len(G), 0, True, False, expl + [f"X is not determined: {e}"],
                              frame, dof=dof)
    except HandEyeError as e:
        return PlanEvaluation(setup, REDUCED_METHOD, len(G), 0, True, False, expl + [str(e)], frame, dof=dof)
    kX = np.asarray(axis["k_X"], float)
    F = station_information(G, C, X, Z, setup, noise).sum(0)
    cov = x_covariance(F + _prior(F[None]), dof)
    phi_deg = float(np.degrees(np.sqrt(max(kX @ cov[:3, :3] @ kX, 0.0))))
    if not phi_deg <= reduced.MAX_PHI_STD_DEG:
        expl.append("the tool turns about the robot's axis without moving around it: the translations do not fix "
                    f"the rotation of X about the axis (1 sigma {phi_deg:.3g} deg even for the maximum-likelihood "
                    "refinement); plan stations with the tool at different places around the axis (different joint "
                    "1 and 2 angles of a SCARA), at least 10 cm apart")
        return PlanEvaluation(setup, REDUCED_METHOD, len(G), 0, True, False, expl, frame, dof=dof)
    pred = _predict(G, C, X, np.zeros((0, 2), int), setup, REDUCED_METHOD, noise, camera_z=float(X[2, 3]), axis=kX)
    ok = bool(np.all(np.isfinite(pred.cov)))
    if not ok:
        expl.append("the 4-DOF closed form is not determined by these stations (its linearization is not finite): "
                    "move the tool further around the axis")
    else:
        # weak directions of the estimated part: the rotation perpendicular to the axis (from the
        # rotations) and the translation in the plane z = 0 of X's parent frame (X's z is given); the
        # rotation about the axis comes from the translations alone and is reported, not compared
        perp = np.linalg.svd(np.eye(3) - np.outer(kX, kX))[0][:, :2]
        about = float(np.degrees(np.sqrt(max(kX @ pred.cov[:3, :3] @ kX, 0.0))))
        expl.append(f"the rotation of X about the robot's axis is fixed by the translations alone (std {about:.3g} deg, "
                    "first order): the farther the tool moves around the axis, the smaller it is")
        for name, B, unit, scale in (("rotation", perp, "deg", np.degrees(1.0)),
                                     ("translation", np.eye(3)[:, :2], "mm", 1e3)):
            sl = slice(0, 3) if name == "rotation" else slice(3, 6)
            lam, vec = np.linalg.eigh(B.T @ pred.cov[sl, sl] @ B)
            std = np.sqrt(np.clip(lam, 0, None)) * scale
            if std[-1] > WEAK_RATIO * max(std[0], 1e-300):
                ok = False
                u = B @ vec[:, -1]
                what = "about" if name == "rotation" else "along"
                expl.append(f"the {name} of X {what} {frame} {_axis_name(u, frame)} is poorly determined (std "
                            f"{std[-1]:.3g} {unit}, {std[-1] / std[0]:.1f}x the best direction): turn the tool through "
                            "larger angles about the axis at stations spread around it")
    expl.append(f"X's translation along the robot's axis ({frame} z) is not determined by a 4-axis robot's data: "
                "it is given when calibrating (calibrate(dof=4, camera_z=...)); its std is 0 here")
    return PlanEvaluation(
        setup, REDUCED_METHOD, len(G), 0, False, ok, expl, frame, prediction=pred,
        bound_std_rot_deg=np.degrees(np.sqrt(np.clip(np.diag(cov)[:3], 0, None))).tolist(),
        bound_std_trans_mm=(1e3 * np.sqrt(np.clip(np.diag(cov)[3:], 0, None))).tolist(), dof=dof)
