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

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from . import se3, stats
from .errors import DegenerateMotionError, NearDegenerateWarning
from .motions import Motions, as_motions, robot_poses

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


def axis_scatter(R) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (ascending) and eigenvectors of ``W = sum sin^2(theta/2) k k^T``.

    ``R``: rotations ``(..., M, 3, 3)``, or :class:`handeye.motions.Motions` (its robot
    quaternions are used, not converted again).
    """
    v = (R.qa if isinstance(R, Motions) else se3.quat_from_matrix(R))[..., :3]
    W = np.einsum("...mi,...mj->...ij", v, v)
    return np.linalg.eigh(W)


def check_motions_batch(motions: Motions) -> None:
    """Vectorized Lemma 2 check over a batch of motion sets ``(T, M, 4, 4)``; raises naming the
    first trial that fails (no rotation, or all motion axes parallel)."""
    lam, _ = axis_scatter(motions)
    spread = 2.0 * np.arctan(np.sqrt(np.clip(lam[..., 1], 0, None) / np.where(lam[..., 2] > 0, lam[..., 2], 1.0)))
    bad = (lam[..., 2] <= 0) | (spread < PARALLEL_EPS)
    if bad.any():
        idx = np.unravel_index(int(np.argmax(bad.ravel())), bad.shape)
        raise DegenerateMotionError(
            f"trial {tuple(int(i) for i in idx)}: Zhuang & Roth 1991, Lemma 2 fails (no rotation, or "
            "all motion axes parallel); X is not unique", "parallel_axes")


def check_motions(A, B=None, *, emit: bool = True, units: bool = True, single_axis: bool = False) -> MotionDiagnostics:
    """Check Lemma 2 on one motion set ``(M, 4, 4)`` and measure how close it is to degenerate.

    ``single_axis=True`` (a robot with fewer than six axes, :mod:`handeye.reduced`): parallel
    axes are expected, so they are neither refused nor warned about.

    ``A``: a :class:`handeye.motions.Motions` (``B`` omitted), whose quaternions and angles are
    then shared with the solver, or the robot motions with ``B`` the sensor motions.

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
    m = as_motions(A, B)
    M = m.n_motions
    if M < 1:
        raise DegenerateMotionError("no motions given", "too_few_motions")
    qa, ta, tb = m.qa, m.angle_a, m.angle_b
    rotating = ta > ROTATION_EPS
    if not rotating.any():
        raise DegenerateMotionError(
            f"none of the {M} robot motions rotates (largest angle {np.degrees(ta.max()):.3g} deg): "
            "pure translations leave the rotation of X undetermined; add motions that rotate the "
            "gripper about at least two different axes", "no_rotation")
    lam, vec = np.linalg.eigh(np.einsum("mi,mj->ij", qa[:, :3], qa[:, :3]))
    axis = vec[:, -1] * np.sign(vec[np.argmax(np.abs(vec[:, -1])), -1])
    # components at rounding level are zero (motions exactly about a frame axis): the motion
    # quaternions are products of station quaternions, whose rounding leaves ~1e-17 where the axis
    # has none, and "perpendicular to the axis" should not depend on it
    axis = np.where(np.abs(axis) < 1e-12, 0.0, axis)
    spread = 2.0 * np.arctan(np.sqrt(max(lam[1], 0.0) / lam[2]))
    if M < 2 or rotating.sum() < 2 or (spread < PARALLEL_EPS and not single_axis):
        what = (f"only {M} motion" if M < 2 else
                f"only {int(rotating.sum())} of {M} motions rotate" if rotating.sum() < 2 else
                f"all {int(rotating.sum())} rotating motions turn about parallel axes")
        raise DegenerateMotionError(
            f"Zhuang & Roth 1991, Lemma 2 fails: {what} (axis {np.round(axis, 4).tolist()} in the "
            "robot motion frame). The rotation of X about this axis and the translation of X along "
            "it are not determined by the data (planar or SCARA-like motion). Add a station that "
            "rotates the gripper about an axis clearly different from it (ideally perpendicular, "
            "by 30 degrees or more). A robot that can only turn about this axis (SCARA, 4-axis palletizer): "
            "calibrate with dof=4 and X's z given (docs/reduced.md).", "parallel_axes" if M >= 2 and rotating.sum() >= 2 else "too_few_motions",
            unobservable_axis=axis)
    mismatch = np.abs(ta - tb)
    order = np.argsort(-ta)
    by_angle = ta[order]                                   # descending: max, median, min from one sort
    t_max, t_min = float(by_angle[0]), float(by_angle[-1])
    h = M // 2
    t_median = float(by_angle[h]) if M % 2 else float((by_angle[h] + by_angle[h - 1]) / 2.0)
    top = order[:MAX_AXIS_PAIRS_MOTIONS]
    # axes of small rotations are noise-dominated: only clearly rotating motions count
    top = top[ta[top] >= min(math.radians(SMALL_ROTATION_DEG), 0.25 * t_max)]
    k = m.axis_a[top]
    max_axis_angle = math.degrees(math.acos(min(max(float(np.abs(k @ k.T).min()), 0.0), 1.0)))
    if m.all_pairs:
        # all pairs of stations: the motion sums from station sums (docs/allpairs.md), no motion formed
        from . import allpairs

        scatter = allpairs.rotation_scatter(m.robot) / M
        sa, sb = m.translation_sums()
        la, lb = float(np.sqrt(sa / M)), float(np.sqrt(sb / M))
    else:
        # sum (R_A - I)^T (R_A - I) = 2 M I - S - S^T with S = sum R_A (rotations are orthogonal)
        S = m.A[..., :3, :3].sum(axis=0)
        scatter = 2.0 * np.eye(3) - (S + S.T) / M
        la, lb = (float(np.sqrt(np.mean(np.einsum("mi,mi->m", T[:, :3, 3], T[:, :3, 3])))) for T in (m.A, m.B))
    obs = math.sqrt(max(float(np.linalg.eigvalsh(scatter)[0]), 0.0))
    diag = MotionDiagnostics(
        n_motions=int(M), n_rotating=int(rotating.sum()),
        angle_min_deg=math.degrees(t_min), angle_median_deg=math.degrees(t_median),
        angle_max_deg=math.degrees(t_max), axis_spread_deg=math.degrees(float(spread)),
        max_axis_angle_deg=float(max_axis_angle),
        dominant_axis=axis.tolist(),
        angle_mismatch_median_deg=math.degrees(median(mismatch)),
        angle_mismatch_max_deg=math.degrees(float(mismatch.max())),
        translation_observability=float(obs),
    )
    if diag.axis_spread_deg < NEAR_PARALLEL_DEG and not single_axis:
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


def sigma_min_G(motions: Motions, R_X: np.ndarray, *args) -> float:
    """Smallest singular value of Zhuang & Roth's G (eq. (20a)) per sqrt(motion), signs from R_X.

    ``sigma_min_G(motions, R_X)``, or ``sigma_min_G(A, B, R_X)`` on motion stacks.
    """
    if not isinstance(motions, Motions):
        motions, R_X = as_motions(motions, R_X), args[0]
    qa, qb = motions.qa[..., :3], motions.qb[..., :3]
    keep = (np.einsum("mi,mi->m", qa, qa) > 1e-18) & (np.einsum("mi,mi->m", qb, qb) > 1e-18)   # |v| > 1e-9
    if not keep.any():
        return 0.0
    kA, kB = (motions.axis_a, motions.axis_b) if keep.all() else (motions.axis_a[keep], motions.axis_b[keep])
    kB = kB * np.sign(np.einsum("mi,mi->m", kA, kB @ R_X.T) + 1e-300)[:, None]
    # G^T G = sum_m Omega(v_m)^T Omega(v_m) = sum_m (|v_m|^2 I - v_m v_m^T), v = kA + kB
    v = kA + kB
    lam = np.linalg.eigvalsh(np.einsum("mi,mi->", v, v) * np.eye(3) - v.T @ v)
    return float(np.sqrt(max(lam[0], 0.0) / len(v)))


def _off_axis(R: np.ndarray, side: str, q: np.ndarray | None = None) -> tuple[float, np.ndarray]:
    """``Q = 4 (l_2 + l_3)`` of the quaternion-vector scatter of station rotations about their
    chordal mean, and the dominant axis.

    ``side="right"``: rotations ``Rbar^T R_i`` (robot side, motions ``R_i^T R_j``); ``"left"``:
    ``R_i Rbar^T`` (sensor side, motions ``R_i R_j^T``).  If every motion turns about one axis k,
    these rotations all turn about k and their quaternion vectors ``sin(theta/2) k`` lie on one
    line; a rotation noise ``Exp(e)`` moves the vector by ``e/2`` off that line whatever the
    angle (to first order), so ``Q`` is the sum of squared off-axis noise: about
    ``sigma^2 chi^2(2 N - 4)`` (2 N off-axis coordinates less 2 for the mean and 2 for the axis).
    ``q``: the stations' quaternions (scalar last), when already computed (the matrices are then
    not converted again).

    Everything follows from the 4 x 4 moment ``M = sum q_i q_i^T`` (sign-free): the chordal mean
    ``m`` is its top eigenvector (``Rotation.mean``), and the vector parts of ``m^* q_i`` (right)
    or ``q_i m^*`` (left) are ``L q_i`` for a fixed 3 x 4 ``L``, so their scatter is ``L M L^T``.
    """
    q = se3.quat_from_matrix(R) if q is None else np.asarray(q, dtype=float)
    Q, axis = _off_axes(q[None], (side,))
    return float(Q[0]), axis[0]


def _off_axes(q: np.ndarray, sides) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_off_axis` of several station sets at once: ``q`` ``(S, N, 4)``, one side per set."""
    M = np.swapaxes(q, -1, -2) @ q
    m = np.linalg.eigh(M)[1][..., -1]                                          # (S, 4)
    mv, mw = m[:, :3], m[:, 3]
    # vec(m^* q) = (mw I - [mv]x) qv - qw mv;  vec(q m^*) = (mw I + [mv]x) qv - qw mv
    sign = np.array([-1.0 if side == "right" else 1.0 for side in sides])
    L = np.empty((len(sides), 3, 4))
    L[:, :, :3] = mw[:, None, None] * np.eye(3) + sign[:, None, None] * se3.skew(mv)
    L[:, :, 3] = -mv
    lam, vec = np.linalg.eigh(L @ M @ np.swapaxes(L, -1, -2))
    lam = np.maximum(lam, 0.0)
    return 4.0 * (lam[:, 0] + lam[:, 1]), vec[:, :, -1]


def planarity_test(robot_R: np.ndarray, sensor_R: np.ndarray, rot_residuals: np.ndarray, *,
                   alpha: float = DEGENERACY_ALPHA, quats: tuple | None = None) -> dict:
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
    rot_residuals : (N, 3) or (N,)
        Rotation residual vectors (rad) of the fitted X, Z, or their norms (only the sum of their
        squares is read).
    quats : (q_robot, q_sensor), optional
        The station quaternions ``(N, 4)`` of ``robot_R`` and ``sensor_R`` when already computed
        (:attr:`handeye.motions.Motions.q_robot`, ``q_sensor``).

    Returns
    -------
    dict
        ``determined``, ``statistic`` (``min Q / sigma^2``), ``threshold``, ``p_value``, ``dof``,
        ``off_axis_rms_deg`` (rms off-axis tilt of the station rotations, the smaller side),
        ``noise_explains_deg`` (what noise alone gives), ``noise_rot_deg`` (sigma), ``axis``
        (the common axis in the robot motion frame).
    """
    n = len(robot_R)
    df, dres = 2 * n - 4, 3 * n - 6
    q_robot, q_sensor = (None, None) if quats is None else quats
    q_robot = se3.quat_from_matrix(robot_R) if q_robot is None else q_robot
    q_sensor = se3.quat_from_matrix(sensor_R) if q_sensor is None else q_sensor
    (qa, qb), (axis, _) = _off_axes(np.stack([q_robot, q_sensor]), ("right", "left"))
    s2 = float(np.sum(rot_residuals**2)) / dres
    axis = axis * np.sign(axis[np.argmax(np.abs(axis))])
    q = float(min(qa, qb))
    if df <= 0 or dres <= 0:
        return {"determined": True, "statistic": None, "threshold": None, "p_value": None, "dof": [df, dres],
                "axis": axis.tolist()}
    if s2 <= 0:
        stat, p = (float("inf"), 0.0) if q > 0 else (0.0, 1.0)
    else:
        stat = q / s2
        p = float(stats.f.sf(stat / df, df, dres))
    thr = float(df * stats.f.ppf(1.0 - alpha, df, dres))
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
        "about a perpendicular axis). A robot that can only turn about this axis (SCARA, 4-axis palletizer): "
        "calibrate with dof=4 and X's z given (docs/reduced.md).", "parallel_axes", unobservable_axis=axis)


def scale_check(factor: float, factor_std: float | None, *, how: str, dof: int | None = None) -> dict:
    """The sensor-to-robot translation scale with its uncertainty, judged against 1.

    ``factor`` is the factor the sensor translations must be multiplied by to fit the robot's
    (the ``s`` of :func:`handeye.refinement.refine` and
    :func:`handeye.refinement.solve_translation_and_scale`); the reported ``scale`` is its inverse,
    how much longer the sensor's translations are than the robot's (first-order std).

    ``consistent`` is False when ``|s - 1|`` exceeds both :data:`SCALE_TOLERANCE` and ``z``
    standard deviations, ``z`` the two-sided ``1 - SCALE_ALPHA`` quantile of the normal (or of
    Student's t with ``dof`` degrees of freedom when the std rests on an estimated noise level);
    ``message`` then names the likely causes.
    """
    finite_dof = dof is not None and np.isfinite(dof)
    z = stats.two_sided_z(1.0 - SCALE_ALPHA, max(float(dof), 1.0) if finite_dof else None)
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


# ---- station-level checks of a solved calibration: plausible mistakes that still fit ----------
# (swapped robot and sensor files, stations counted twice, a single outlier station; issue 11)

#: The target counts as in the camera's view when the ``cam_T_target`` translation is within
#: this angle (degrees) of the optical (+z) axis (also the doctor's cue).
VIEW_HALF_ANGLE_DEG = 35.0
#: Stations whose robot and sensor poses agree to this (metres, and rotation-matrix entries)
#: count as the same station recorded twice.
DUPLICATE_TOL = 1e-6
#: A station is an outlier when its residual, predicted by X and Z fitted to the other stations,
#: exceeds this many times the median of the others' leave-one-out residuals (rotation;
#: translation), and the floors below.  Measured on 1500 clean data sets (8 to 40 stations,
#: isotropic or depth-dominated sensor noise, both setups): the largest ratio was 3.6 for
#: rotation and 12.2 for translation (its tail is heavier: the lever arms, hence the noise,
#: differ from station to station), with tails falling by a decade per 0.2 and per 4.4.
STATION_OUTLIER_FACTOR_ROT, STATION_OUTLIER_FACTOR_TRANS = 8.0, 25.0
#: Residuals below these (degrees, millimetres) are never called outliers, whatever the ratio.
STATION_OUTLIER_MIN_DEG, STATION_OUTLIER_MIN_MM = 0.1, 1.0
#: Above this many stations the leverage of one station (about 6 / N) is negligible and the
#: leave-one-out correction is skipped.
LOO_MAX_STATIONS = 5000
#: The outlier check needs this many stations (the median of fewer is too unsteady a scale).
STATION_OUTLIER_MIN_STATIONS = 8


def in_view_fraction(cam_T_target: np.ndarray) -> float:
    """Fraction of poses whose translation lies within :data:`VIEW_HALF_ANGLE_DEG` of +z."""
    t = np.asarray(cam_T_target)[:, :3, 3]
    n = np.linalg.norm(t, axis=1)
    cosang = np.where(n > 0, t[:, 2] / np.where(n > 0, n, 1.0), -1.0)
    return float(np.mean(cosang >= np.cos(np.radians(VIEW_HALF_ANGLE_DEG))))


#: Odd random weights of the row hash of :func:`duplicate_stations` (fixed: drawn once).
_HASH_WEIGHTS = np.random.default_rng(12345).integers(1, 2**62, size=24, dtype=np.int64) | 1


def duplicate_stations(G: np.ndarray, C: np.ndarray, tol: float = DUPLICATE_TOL) -> np.ndarray:
    """Stations that repeat an earlier one: ``(K, 2)`` index pairs ``(repeat, first)``.

    Robot and sensor poses both agree to ``tol`` (rounded on a grid of ``tol``).  The rounded
    rows are hashed to one integer, sorted (O(N log N)), and hash matches verified on the rows.
    """
    n = len(G)
    keys = np.round(np.concatenate([G[:, :3, :].reshape(n, 12), C[:, :3, :].reshape(n, 12)], axis=1) / tol)
    keys = np.clip(keys, -2.0**62, 2.0**62).astype(np.int64)
    weights = _HASH_WEIGHTS
    with np.errstate(over="ignore"):
        h = (keys * weights).sum(axis=1)                  # wraps around: a hash of the row
    order = np.argsort(h, kind="stable")
    hs = h[order]
    starts = np.r_[True, hs[1:] != hs[:-1]]
    first = order[np.maximum.accumulate(np.where(starts, np.arange(n), 0))]   # first index of each run
    repeat = order[~starts]
    first = first[~starts]
    same = (keys[repeat] == keys[first]).all(axis=1)       # a hash collision is not a repeat
    out = np.stack([repeat[same], first[same]], axis=1)
    return out[np.argsort(out[:, 0], kind="stable")]


def median(x) -> float:
    """``np.median`` of a 1-D array, the same number (the middle of the sorted values, or the mean of
    the two middle ones), without ``np.median``'s per-call overhead (about 20 us: the diagnostics
    take a dozen medians of tens of values per calibration)."""
    s = np.sort(np.asarray(x, dtype=float).ravel())
    k = len(s) // 2
    if not len(s):
        return float("nan")
    return float(s[k]) if len(s) % 2 else float((s[k - 1] + s[k]) / 2.0)


def _pinv_psd(A: np.ndarray) -> np.ndarray:
    """Pseudo-inverse of a small symmetric positive semi-definite matrix from its eigendecomposition
    (the singular values are the eigenvalues): ``np.linalg.pinv``'s cutoff (``1e-15`` times the
    largest), with one ``eigh`` instead of an SVD and its checks."""
    w, V = np.linalg.eigh(A)
    big = np.abs(w) > 1e-15 * np.abs(w).max(axis=-1, keepdims=True)
    return (V * np.where(big, 1.0 / np.where(big, w, 1.0), 0.0)[..., None, :]) @ np.swapaxes(V, -1, -2)


def _leave_one_out(J: np.ndarray | None, r: np.ndarray, P: np.ndarray | None = None) -> np.ndarray:
    """Norms of the leave-one-out residuals ``(I - H_ii)^+ r_i`` of a linear least squares with
    per-station Jacobian blocks ``J`` ``(..., N, 3, p)`` and residuals ``r`` ``(..., N, 3)`` (a leading
    axis: several least squares at once), for every station
    at once (the PRESS identity: deleting station i changes the fit by a rank-3 downdate, so its
    prediction error is ``(I - H_ii)^-1 r_i`` with ``H_ii = J_i (J^T J)^+ J_i^T``; Cook & Weisberg
    1982, Sec. 2.2; tested against the N explicit refits in tests/test_diagnostics.py).

    ``P``: ``(J^T J)^+`` when already computed.  Beyond :data:`LOO_MAX_STATIONS` stations (whose
    leverages are negligible) the residuals' norms.  ``(I - H_ii)`` is inverted directly where it is
    well conditioned (every station of a determined fit) and by the pseudo-inverse otherwise (a
    station with leverage 1 in some direction).
    """
    if J is None or r.shape[-2] > LOO_MAX_STATIONS:
        return np.sqrt(np.einsum("...ni,...ni->...n", r, r))
    if P is None:
        P = _pinv_psd(np.einsum("...nki,...nkj->...ij", J, J))
    H = J @ P[..., None, :, :] @ np.swapaxes(J, -1, -2)                  # (..., N, 3, 3)
    I_H = np.eye(3) - H
    # |det| >= 1e-6 bounds the condition number (eigenvalues of I - H_ii lie in [0, 1]), so the
    # direct solve equals the pseudo-inverse to ~1e-10
    if (np.abs(se3._det3(I_H)) >= 1e-6).all():
        e = np.linalg.solve(I_H, r[..., None])[..., 0]
    else:
        e = np.einsum("...nij,...nj->...ni", np.linalg.pinv(I_H), r)
    return np.sqrt(np.einsum("...ni,...ni->...n", e, e))


def _fit_absolute(Gs: np.ndarray, C: np.ndarray, X: np.ndarray, iterations: int = 4):
    """Unweighted least-squares X and Z of ``Gs_i X C_i = Z`` with leave-one-out residuals.

    Rotations by alternating chordal means from X; then ``t_Zi = R_Gi t_X + R_Gi R_X t_Ci + t_Gi``
    against ``t_Z``, linear in ``(t_X, t_Z)``.  Near the solution both residuals are linear in the
    parameters (rotation: ``omega_i + R_Ci^T a - b`` for ``R_X Exp(a)``, ``R_Z Exp(b)``), so the
    leave-one-out residuals follow exactly from the hat matrix, ``(I - H_ii)^-1 r_i`` (the PRESS
    identity of linear least squares, :func:`_leave_one_out`), for every station at once.

    Returns X, Z, and the leave-one-out residuals (rotation deg, translation mm) per station
    (beyond :data:`LOO_MAX_STATIONS` stations, whose leverages are negligible, the residuals).
    """
    RG, RC = Gs[:, :3, :3], C[:, :3, :3]
    n = len(RG)
    # sum_i RG_i RX RC_i = K vec(RX) and sum_i RG_i^T RZ RC_i^T = K^T vec(RZ) (row-major vec,
    # K = sum_i RG_i (x) RC_i^T): every iteration costs a 9x9 product, not N matrix products
    K = np.einsum("nij,nlk->ikjl", RG, RC).reshape(9, 9)
    RX = X[:3, :3]
    for _ in range(iterations):
        RZ = se3.nearest_rotation((K @ RX.ravel()).reshape(3, 3))
        RX = se3.nearest_rotation((K.T @ RZ.ravel()).reshape(3, 3))
    RZ = se3.nearest_rotation((K @ RX.ravel()).reshape(3, 3))
    RGX = RG @ RX
    omega = se3.rotvec_from_quat(se3.quat_from_matrix(RZ.T @ RGX @ RC))
    # Jacobians (N, 3, 6), both least squares stacked: rotation [R_C^T, -I], translation [R_G, -I]
    J = np.empty((2, n, 3, 6))
    J[0, :, :, :3] = np.swapaxes(RC, -1, -2)
    J[1, :, :, :3] = RG
    J[:, :, :, 3:] = -np.eye(3)
    P = _pinv_psd(np.einsum("snki,snkj->sij", J, J))
    c = np.einsum("nij,nj->ni", RGX, C[:, :3, 3]) + Gs[:, :3, 3]
    # the minimum-norm least squares (t_X, t_Z): t_X along a common rotation axis is undetermined
    # when every station turns about it (a 4-axis robot's data)
    theta = -P[1] @ np.einsum("nki,nk->i", J[1], c)
    e = J[1] @ theta + c
    rot, trans = _leave_one_out(J, np.stack([omega, e]), P)
    return se3.make(RX, theta[:3]), se3.make(RZ, theta[3:]), np.degrees(rot), 1e3 * trans


def _outlier_stations(Gs: np.ndarray, C: np.ndarray, X: np.ndarray):
    """Indices of outlier stations, their prediction errors (deg, mm) and the others' median
    leave-one-out residuals.

    Candidates are the stations whose leave-one-out residual is 3 times the median; X and Z are
    refitted without them (an outlier pulls X and so spreads its error over every station) and
    each candidate's prediction error is compared with the others' leave-one-out residuals.
    """
    n = len(Gs)
    _, _, rot, trans = _fit_absolute(Gs, C, X)
    mr, mt = median(rot), median(trans)
    score = np.maximum(rot / max(mr, 1e-300), trans / max(mt, 1e-300))
    cand = np.flatnonzero(score > 3.0)
    if len(cand) > max(1, n // 4):                        # the worst quarter at most
        cand = cand[np.argpartition(-score[cand], max(1, n // 4) - 1)[:max(1, n // 4)]]
    if not len(cand):
        return np.array([], int), rot, trans, mr, mt
    rest = np.ones(n, bool)
    rest[cand] = False
    X2, Z2, rot_rest, trans_rest = _fit_absolute(Gs[rest], C[rest], X)
    rot, trans = se3.pose_error(Gs @ X2 @ C, Z2[None])
    mr, mt = median(rot_rest), median(trans_rest)
    bad = ((rot[cand] > STATION_OUTLIER_FACTOR_ROT * mr) & (rot[cand] > STATION_OUTLIER_MIN_DEG)) | \
          ((trans[cand] > STATION_OUTLIER_FACTOR_TRANS * mt) & (trans[cand] > STATION_OUTLIER_MIN_MM))
    return np.sort(cand[bad]), rot, trans, mr, mt


def _station_list(idx) -> str:
    idx = [int(i) + 1 for i in idx]
    return ", ".join(map(str, idx[:10])) + (f" and {len(idx) - 10} more" if len(idx) > 10 else "")


#: Station checks whose finding makes the result implausible (``MotionDiagnostics.implausible``):
#: swapped files give a wrong X, repeated stations a wrong uncertainty.  An outlier station is
#: a warning (the robust mode handles it).
IMPLAUSIBLE_STATION_CHECKS = ("swapped_files", "repeated_stations")


def station_warnings(G: np.ndarray, C: np.ndarray, X: np.ndarray, setup: str, inliers=None) -> list:
    """``(check, message)`` for mistakes that a good fit hides, for validated stations and X.

    Checks ``swapped_files``, ``repeated_stations``, ``outlier_stations``:

    * robot and sensor files swapped: such data fit as exactly as the right ones (with
      ``X' = inv(Z)``, ``Z' = inv(X)`` eye-in-hand), but the "sensor" poses do not put the target
      in front of the camera while the "robot" poses do;
    * stations recorded or added twice (:func:`duplicate_stations`): the uncertainty shrinks by
      sqrt(2) per doubling for no new information;
    * single outlier stations: a leave-one-out residual far above the median (the RMS warning
      of a poor fit misses one bad station among many good ones).

    Stations are numbered from 1 in the order given.  ``inliers`` (bool mask) restricts the
    outlier check to the stations kept by the robust mode.
    """
    out = []
    n = len(G)
    view_c, view_g = in_view_fraction(C), in_view_fraction(G)
    if view_c < 0.5 and view_g >= 0.8:
        out.append(("swapped_files",
            f"the sensor poses do not look like cam_T_target (only {100 * view_c:.0f}% put the target within "
            f"{VIEW_HALF_ANGLE_DEG:g} deg of the camera's optical axis) but the robot poses do ({100 * view_g:.0f}%): "
            "are the robot and sensor files swapped? Swapped files fit as exactly as the right ones, with X "
            "replaced by inv(Z); 'handeye doctor' tells them apart"))
    dup = duplicate_stations(G, C)
    if len(dup):
        pairs = ", ".join(f"{r + 1} = {f + 1}" for r, f in dup[:8]) + (f", ... ({len(dup)} in all)" if len(dup) > 8 else "")
        out.append(("repeated_stations",
            f"{len(dup)} of {n} stations repeat an earlier station exactly (robot and sensor poses within "
            f"{DUPLICATE_TOL:g}; stations numbered from 1: {pairs}): the same data counted twice make the "
            "uncertainty too small (by sqrt(2) when every station is doubled) without adding information; "
            "remove the repeats (were the same files added twice?)"))
    keep = np.flatnonzero(np.ones(n, bool) if inliers is None else np.asarray(inliers, bool))
    if len(keep) >= STATION_OUTLIER_MIN_STATIONS:
        bad, rot, trans, mr, mt = _outlier_stations(robot_poses(G, setup)[keep], C[keep], X)
        if len(bad):
            one = len(bad) == 1
            detail = "; ".join(f"station {keep[k] + 1}: {rot[k]:.3g} deg / {trans[k]:.3g} mm" for k in bad[:5])
            out.append(("outlier_stations",
                f"{'station' if one else 'stations'} {_station_list(keep[bad])} (numbered from 1) "
                f"{'fits' if one else 'fit'} far worse than the others ({detail}, with X and Z fitted to the "
                f"others, whose median is {mr:.3g} deg / {mt:.3g} mm): probably {'an outlier' if one else 'outliers'} "
                "(a wrong robot pose, a flipped or misdetected target); calibrate with robust=True "
                f"or remove {'it' if one else 'them'}"))
    return out
