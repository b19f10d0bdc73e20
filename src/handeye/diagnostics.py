"""Uniqueness and observability of X from a set of motions (Zhuang & Roth 1991, Lemma 2).

Lemma 2 / Theorem 1: ``A X = X B`` has a unique solution iff at least two motions have non-zero
rotation angles and non-parallel (nor anti-parallel) rotation axes.  Here the condition is
measured rather than only tested, so that nearly degenerate data can be flagged:

``axis_spread_deg``
    From the sign-free axis scatter ``W = sum_i sin^2(theta_i/2) k_i k_i^T`` (robot side):
    ``2 atan(sqrt(l2 / l1))`` with ``l1 >= l2`` its two largest eigenvalues.  For two equally
    large rotations this is exactly the angle between their axes; it is 0 iff Lemma 2 fails.
``max_axis_angle_deg``
    Largest angle between two robot motion axes, sign-free (in [0, 90] degrees: parallel and
    anti-parallel axes are equally degenerate), over the :data:`MAX_AXIS_PAIRS_MOTIONS` motions
    with the largest rotations, among those rotating at least 5 degrees (or a quarter of the
    largest rotation, if smaller): the axes of small rotations are dominated by noise.
``sigma_min_G``
    Smallest singular value of Zhuang & Roth's ``G`` (eq. (20a), unit axes), divided by
    ``sqrt(M)``; ``rank(G) = 3`` is the condition of Lemma 2's proof.  Needs X's rotation to
    align axis signs, so it is computed after solving.
``translation_observability``
    Square root of the smallest eigenvalue of ``sum (R_A - I)^T (R_A - I) / M``: how well the
    stacked translation system of Shiu & Ahmad determines ``t_X``; 0 along a common axis.

Judged against the noise (set by :func:`handeye.calibrate` after the fit):

``degeneracy`` (:func:`planarity_test`)
    Whether the spread of the rotation axes is more than the pose noise explains.  An axis
    spread of a few hundredths of a degree is noise, not information: if the spread is within
    what the noise explains, the data are refused (:class:`DegenerateMotionError`).
``scale_check`` (:func:`scale_check`)
    The sensor-to-robot translation scale estimated alongside X, with its uncertainty; a scale
    that differs from 1 beyond its uncertainty and by more than :data:`SCALE_TOLERANCE` means a
    target printed or measured at the wrong size, a wrong focal length, or wrong robot units.
``implausible``
    The checks the result fails (``{"check", "reason"}``): residuals far beyond the noise, the
    scale check, implausible magnitudes.  The CLI exits with status 3 and withholds its exports.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from . import se3
from .errors import DegenerateMotionError, NearDegenerateWarning

#: A motion with a smaller rotation angle (radians) counts as not rotating.
ROTATION_EPS = 1e-7
#: Axes closer than this to parallel (radians) violate Lemma 2.
PARALLEL_EPS = 1e-6
#: Below this axis spread (degrees) the result is flagged as nearly degenerate.
NEAR_PARALLEL_DEG = 10.0
#: If no motion rotates more than this (degrees) the result is flagged.
SMALL_ROTATION_DEG = 5.0
#: The largest-axis-angle diagnostic looks at this many of the largest rotations.
MAX_AXIS_PAIRS_MOTIONS = 64
#: Median |theta_A - theta_B| above this (degrees) suggests mispaired or inverted poses.
ANGLE_MISMATCH_DEG = 2.0
#: Robot and sensor motion translations differing in median size by more than this factor
#: suggest that one side is in millimetres and the other in metres.
UNIT_RATIO = 30.0
#: Significance level of the degeneracy test: the axis spread counts as information only if pure
#: noise would produce it with probability below this.
DEGENERACY_ALPHA = 1e-3
#: The scale check warns when the sensor-to-robot scale differs from 1 by more than this
#: (relative) and beyond its two-sided ``1 - SCALE_ALPHA`` interval (normal, or Student's t when
#: its standard deviation rests on an estimated noise level).
SCALE_TOLERANCE = 0.01
SCALE_ALPHA = 1e-3
#: A median camera-target distance above this (metres) is implausible: millimetres read as metres.
MAX_PLAUSIBLE_M = 20.0


@dataclass
class MotionDiagnostics:
    """How well a set of motions determines X.  Angles in degrees."""

    n_motions: int
    n_rotating: int
    angle_min_deg: float
    angle_median_deg: float
    angle_max_deg: float
    axis_spread_deg: float
    max_axis_angle_deg: float
    dominant_axis: list
    angle_mismatch_median_deg: float
    angle_mismatch_max_deg: float
    translation_observability: float
    sigma_min_G: float | None = None
    warnings: list = field(default_factory=list)
    degeneracy: dict | None = None
    scale_check: dict | None = None
    implausible: list = field(default_factory=list)

    def to_dict(self) -> dict:
        return {k: (float(v) if isinstance(v, (np.floating, float)) else v) for k, v in self.__dict__.items()}


def axis_scatter(R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (ascending) and eigenvectors of ``W = sum sin^2(theta/2) k k^T``."""
    v = se3.quat_from_matrix(R)[..., :3]
    W = np.einsum("...mi,...mj->...ij", v, v)
    return np.linalg.eigh(W)


def check_motions(A: np.ndarray, B: np.ndarray, *, emit: bool = True, units: bool = True) -> MotionDiagnostics:
    """Check Lemma 2 on one motion set ``(M, 4, 4)`` and measure how close it is to degenerate.

    Raises
    ------
    DegenerateMotionError
        Fewer than two motions, no rotating motion, or all rotation axes parallel (the message
        names the common axis, says that the rotation about it and the translation along it
        are undetermined, and what motion to add).

    Warns
    -----
    NearDegenerateWarning
        Axis spread below :data:`NEAR_PARALLEL_DEG`, all rotations below
        :data:`SMALL_ROTATION_DEG`, robot/sensor angles that do not match, or (``units=True``)
        robot and sensor translations whose sizes differ by more than :data:`UNIT_RATIO`.
    """
    M = A.shape[-3]
    if M < 1:
        raise DegenerateMotionError("no motions given", "too_few_motions")
    qa, qb = se3.quat_from_matrix(A[..., :3, :3]), se3.quat_from_matrix(B[..., :3, :3])
    ta = 2.0 * np.arctan2(np.linalg.norm(qa[:, :3], axis=-1), qa[:, 3])
    tb = 2.0 * np.arctan2(np.linalg.norm(qb[:, :3], axis=-1), qb[:, 3])
    rotating = ta > ROTATION_EPS
    if not rotating.any():
        raise DegenerateMotionError(
            f"none of the {M} robot motions rotates (largest angle {np.degrees(ta.max()):.3g} deg): "
            "pure translations leave the rotation of X undetermined; add motions that rotate the "
            "gripper about at least two different axes", "no_rotation")
    lam, vec = np.linalg.eigh(np.einsum("mi,mj->ij", qa[:, :3], qa[:, :3]))
    axis = vec[:, -1] * np.sign(vec[np.argmax(np.abs(vec[:, -1])), -1])
    spread = 2.0 * np.arctan(np.sqrt(max(lam[1], 0.0) / lam[2]))
    if M < 2 or rotating.sum() < 2 or spread < PARALLEL_EPS:
        what = (f"only {M} motion" if M < 2 else
                f"only {int(rotating.sum())} of {M} motions rotate" if rotating.sum() < 2 else
                f"all {int(rotating.sum())} rotating motions turn about parallel axes")
        raise DegenerateMotionError(
            f"Zhuang & Roth 1991, Lemma 2 fails: {what} (axis {np.round(axis, 4).tolist()} in the "
            "robot motion frame). The rotation of X about this axis and the translation of X along "
            "it are not determined by the data (planar or SCARA-like motion). Add a station that "
            "rotates the gripper about an axis clearly different from it (ideally perpendicular, "
            "by 30 degrees or more).", "parallel_axes" if M >= 2 and rotating.sum() >= 2 else "too_few_motions",
            unobservable_axis=axis)
    mismatch = np.abs(ta - tb)
    top = np.argsort(-ta)[:MAX_AXIS_PAIRS_MOTIONS]
    # axes of small rotations are noise-dominated: only clearly rotating motions count
    top = top[ta[top] >= min(np.radians(SMALL_ROTATION_DEG), 0.25 * ta.max())]
    k = qa[top, :3] / np.linalg.norm(qa[top, :3], axis=-1, keepdims=True)
    max_axis_angle = np.degrees(np.arccos(np.clip(np.abs(k @ k.T).min(), 0.0, 1.0)))
    # sum (R_A - I)^T (R_A - I) = 2 M I - S - S^T with S = sum R_A (rotations are orthogonal)
    S = A[..., :3, :3].sum(axis=0)
    obs = np.sqrt(max(np.linalg.eigvalsh(2.0 * np.eye(3) - (S + S.T) / M)[0], 0.0))
    diag = MotionDiagnostics(
        n_motions=int(M), n_rotating=int(rotating.sum()),
        angle_min_deg=float(np.degrees(ta.min())), angle_median_deg=float(np.degrees(np.median(ta))),
        angle_max_deg=float(np.degrees(ta.max())), axis_spread_deg=float(np.degrees(spread)),
        max_axis_angle_deg=float(max_axis_angle),
        dominant_axis=axis.tolist(),
        angle_mismatch_median_deg=float(np.degrees(np.median(mismatch))),
        angle_mismatch_max_deg=float(np.degrees(mismatch.max())),
        translation_observability=float(obs),
    )
    if diag.axis_spread_deg < NEAR_PARALLEL_DEG:
        diag.warnings.append(
            f"nearly degenerate: the motion axes spread over only {diag.axis_spread_deg:.2g} deg "
            f"around {np.round(axis, 3).tolist()}; rotation about and translation along this axis "
            "are poorly determined; add rotations about a perpendicular axis")
    if diag.angle_max_deg < SMALL_ROTATION_DEG:
        diag.warnings.append(
            f"nearly degenerate: the largest motion rotates only {diag.angle_max_deg:.2g} deg; "
            "noise is strongly amplified; use rotations of 30 degrees or more between stations")
    if diag.angle_mismatch_median_deg > ANGLE_MISMATCH_DEG:
        diag.warnings.append(
            f"robot and sensor motions have different rotation angles (median difference "
            f"{diag.angle_mismatch_median_deg:.3g} deg, max {diag.angle_mismatch_max_deg:.3g} deg); "
            "no X can fit well: check that poses are paired station by station, that the setup is "
            "right, and that neither pose stack is inverted")
    la, lb = (float(np.sqrt(np.mean(np.einsum("mi,mi->m", T[:, :3, 3], T[:, :3, 3])))) for T in (A, B))
    if units and min(la, lb) > 0 and max(la, lb) / min(la, lb) > UNIT_RATIO:
        big, ratio = ("robot", la / lb) if la > lb else ("sensor", lb / la)
        diag.warnings.append(
            f"the {big} motions translate {ratio:.0f} times farther than the other side's (rms "
            f"{la:.4g} vs {lb:.4g} per motion, robot vs sensor): are both in the same units? "
            f"Millimetres read as metres give a factor near 1000 (pass --{big}-units mm on the CLI; "
            "'handeye doctor' checks this and the other common convention mistakes)")
    if emit:
        for w in diag.warnings:
            warnings.warn(w, NearDegenerateWarning, stacklevel=3)
    return diag


def sigma_min_G(A: np.ndarray, B: np.ndarray, R_X: np.ndarray) -> float:
    """Smallest singular value of Zhuang & Roth's G (eq. (20a)) per sqrt(motion), signs from R_X."""
    qa, qb = se3.quat_from_matrix(A[..., :3, :3]), se3.quat_from_matrix(B[..., :3, :3])
    na, nb = np.linalg.norm(qa[..., :3], axis=-1), np.linalg.norm(qb[..., :3], axis=-1)
    keep = (na > 1e-9) & (nb > 1e-9)
    if keep.sum() == 0:
        return 0.0
    kA = qa[keep, :3] / na[keep, None]
    kB = qb[keep, :3] / nb[keep, None]
    kB = kB * np.sign(np.einsum("mi,mi->m", kA, kB @ R_X.T) + 1e-300)[:, None]
    G = se3.skew(kA + kB)
    lam = np.linalg.eigvalsh(np.einsum("mki,mkj->ij", G, G))
    return float(np.sqrt(max(lam[0], 0.0) / keep.sum()))


def _off_axis(R: np.ndarray, side: str) -> tuple[float, np.ndarray]:
    """``Q = 4 (l_2 + l_3)`` of the quaternion-vector scatter of station rotations about their
    chordal mean, and the dominant axis.

    ``side="right"``: rotations ``Rbar^T R_i`` (robot side, motions ``R_i^T R_j``); ``"left"``:
    ``R_i Rbar^T`` (sensor side, motions ``R_i R_j^T``).  If every motion turns about one axis k,
    these rotations all turn about k and their quaternion vectors ``sin(theta/2) k`` lie on one
    line; a rotation noise ``Exp(e)`` moves the vector by ``e/2`` off that line whatever the
    angle (to first order), so ``Q`` is the sum of squared off-axis noise: about
    ``sigma^2 chi^2(2 N - 4)`` (2 N off-axis coordinates less 2 for the mean and 2 for the axis).
    """
    from scipy.spatial.transform import Rotation

    Rbar = Rotation.from_matrix(R).mean().as_matrix()
    Rel = Rbar.T @ R if side == "right" else R @ Rbar.T
    v = se3.quat_from_matrix(Rel)[:, :3]
    lam, vec = np.linalg.eigh(v.T @ v)
    return 4.0 * float(max(lam[0], 0.0) + max(lam[1], 0.0)), vec[:, -1]


def planarity_test(robot_R: np.ndarray, sensor_R: np.ndarray, rot_residuals: np.ndarray, *,
                   alpha: float = DEGENERACY_ALPHA) -> dict:
    """Is the spread of the rotation axes more than the noise explains?

    Zhuang & Roth 1991, Lemma 2, judged against the noise: the rotation of X about a common
    axis k is fixed only by the components of the motion axes off k, so these must be beyond
    noise.  On each side the off-axis scatter ``Q`` (:func:`_off_axis`) of the N stations is
    compared with the rotation noise of the fit: ``sigma^2 = sum |r_i|^2 / (3 N - 6)`` from the
    per-station rotation residuals ``r_i`` (robot plus sensor noise, per axis; 3 N - 6 degrees of
    freedom for the rotations of X and Z).  Under "all axes parallel", ``Q / sigma^2`` is at most
    ``(2 N - 4) F(2 N - 4, 3 N - 6)`` (each side's own noise is at most the sum).  The smaller of
    the two sides' statistics is tested (both carry the true spread; each side adds only its own
    noise), and the axes are ``determined`` only if it exceeds the ``1 - alpha`` quantile.

    Parameters
    ----------
    robot_R : (N, 3, 3)
        Robot-frame rotations ``P_i`` (motions ``A = P_i^-1 P_j``).
    sensor_R : (N, 3, 3)
        Sensor rotations ``cam_T_target`` (motions ``B = C_i C_j^-1``).
    rot_residuals : (N, 3)
        Rotation residual vectors (rad) of the fitted X, Z.

    Returns
    -------
    dict
        ``determined``, ``statistic`` (``min Q / sigma^2``), ``threshold``, ``p_value``, ``dof``,
        ``off_axis_rms_deg`` (rms off-axis tilt of the station rotations, the smaller side),
        ``noise_explains_deg`` (what noise alone gives), ``noise_rot_deg`` (sigma), ``axis``
        (the common axis in the robot motion frame).
    """
    from scipy.stats import f as fdist

    n = len(robot_R)
    df, dres = 2 * n - 4, 3 * n - 6
    qa, axis = _off_axis(robot_R, "right")
    qb, _ = _off_axis(sensor_R, "left")
    s2 = float(np.sum(rot_residuals**2)) / dres
    axis = axis * np.sign(axis[np.argmax(np.abs(axis))])
    q = min(qa, qb)
    if df <= 0 or dres <= 0:
        return {"determined": True, "statistic": None, "threshold": None, "p_value": None, "dof": [df, dres],
                "axis": axis.tolist()}
    if s2 <= 0:
        stat, p = (float("inf"), 0.0) if q > 0 else (0.0, 1.0)
    else:
        stat = q / s2
        p = float(fdist.sf(stat / df, df, dres))
    thr = float(df * fdist.isf(alpha, df, dres))
    return {"determined": bool(p < alpha), "statistic": float(stat), "threshold": thr, "p_value": p,
            "dof": [df, dres], "off_axis_rms_deg": float(np.degrees(np.sqrt(q / n))),
            "noise_explains_deg": float(np.degrees(np.sqrt(s2 * df / n))),
            "noise_rot_deg": float(np.degrees(np.sqrt(s2))), "axis": axis.tolist()}


def degenerate_error(test: dict) -> DegenerateMotionError:
    """The refusal for :func:`planarity_test` data whose axis spread is within the noise."""
    axis = np.asarray(test["axis"])
    return DegenerateMotionError(
        f"the motion axes are parallel within the noise: the station rotations leave the common axis "
        f"{np.round(axis, 4).tolist()} (robot motion frame) by {test['off_axis_rms_deg']:.3g} deg rms, "
        f"no more than the pose noise of {test['noise_rot_deg']:.3g} deg per station explains "
        f"({test['noise_explains_deg']:.3g} deg; p = {test['p_value']:.3g}, Zhuang & Roth 1991, Lemma 2 judged "
        "against the noise). The rotation of X about this axis and the translation of X along it are "
        "not determined by the data (planar or SCARA-like motion); any value would fit. Add stations that "
        "rotate the gripper about an axis clearly different from it (tilt the gripper by 30 degrees or more "
        "about a perpendicular axis).", "parallel_axes", unobservable_axis=axis)


def scale_check(factor: float, factor_std: float | None, *, how: str, dof: int | None = None) -> dict:
    """The sensor-to-robot translation scale with its uncertainty, judged against 1.

    ``factor`` is the factor the sensor translations must be multiplied by to fit the robot's
    (the ``s`` of :func:`handeye.refine.refine` and
    :func:`handeye.refine.solve_translation_and_scale`); the reported ``scale`` is its inverse,
    how much longer the sensor's translations are than the robot's (first-order std).

    ``consistent`` is False when ``|s - 1|`` exceeds both :data:`SCALE_TOLERANCE` and ``z``
    standard deviations, ``z`` the two-sided ``1 - SCALE_ALPHA`` quantile of the normal (or of
    Student's t with ``dof`` degrees of freedom when the std rests on an estimated noise level);
    ``message`` then names the likely causes.
    """
    from scipy.stats import norm, t as student

    z = float(norm.isf(SCALE_ALPHA / 2) if dof is None else student.isf(SCALE_ALPHA / 2, max(int(dof), 1)))
    scale = 1.0 / factor
    std = None if factor_std is None else float(factor_std) / factor**2
    dev = scale - 1.0
    sd = float("nan") if std is None else float(std)
    beyond = abs(dev) > SCALE_TOLERANCE and (std is None or not np.isfinite(sd) or abs(dev) > z * sd)
    out = {"scale": float(scale), "std": None if std is None else sd, "method": how,
           "tolerance": SCALE_TOLERANCE, "z": z, "consistent": not beyond}
    if beyond:
        longer = "longer" if dev > 0 else "shorter"
        sdtxt = f" (+- {100 * sd:.2g} % 1-sigma)" if std is not None and np.isfinite(sd) else ""
        out["message"] = (
            f"the sensor's translations are {100 * abs(dev):.3g} %{sdtxt} {longer} than the robot's (sensor-to-robot "
            f"scale {scale:.4f}, estimated with X; 1 expected): the target's square or tag size is probably wrong "
            "(printed boards are often scaled: measure a square), or the camera's focal length, or the robot's "
            "units; X's translation absorbs the mismatch")
    return out
