"""Convention doctor: test the commonest input mistakes against the data and say what they indicate.

Mistakes looked for: robot poses given as ``gripper_T_base`` instead of ``base_T_gripper``;
sensor poses given as ``target_T_cam`` instead of ``cam_T_target``; millimetres read as metres;
eye-in-hand confused with eye-to-hand.  The doctor never changes the input: it reports, and
the user passes ``--invert-robot``, ``--invert-sensor``, ``--robot-units``/``--sensor-units``
or ``--setup``.

What the data can and cannot tell apart
---------------------------------------
Data test (decisive).  Each interpretation is solved (:func:`handeye.calibrate`) and its
per-station rotation residuals compared: the wrong interpretations leave residuals of tens of
degrees, the right one the noise level.  (The motion angles alone cannot tell: the angle of
``R_i^T R_j`` equals that of ``R_i R_j^T`` and is unchanged by inversion and by conjugation
with X, so ``theta(A_ij) = theta(B_ij)`` (Shiu & Ahmad's Lemma 4, which Zhuang & Roth 1991
use before their eq. (1)) holds in every interpretation; the doctor uses it to test the pairing
of robot and sensor poses instead.)

Naming ambiguities (not decidable from the equations).  Inverting the robot poses gives the
same equations as switching eye-in-hand and eye-to-hand; inverting *both* sides gives the
same equations with X and Z exchanged.  Within the class that fits, the doctor therefore
ranks the four interpretations by two physical cues and says when they do not decide:

* the target is in the camera's view: the direction of the ``cam_T_target`` translation is
  within :data:`VIEW_HALF_ANGLE_DEG` of the optical (+z) axis for the stations;
* the transform mounted on the gripper (``gripper_T_cam`` eye-in-hand, ``gripper_T_target``
  eye-to-hand) is short, at most :data:`MOUNT_MAX_M`.

Units.  With X's rotation from the fitting interpretation, the translation equation of
Shiu & Ahmad, ``(R_A - I) t_X = s R_X t_B - t_A``, is solved for ``t_X`` and a scale ``s``
between sensor and robot translations: ``s`` near 1e-3 means the sensor translations are
millimetres read as metres, near 1e3 the robot's.  Both in millimetres (``s`` near 1) is
flagged from implausible magnitudes (median over :data:`MAX_PLAUSIBLE_M`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from . import se3
from .core import POOR_FIT_DEG
from .errors import DegenerateMotionError, HandEyeError
from .motions import normalize_setup, station_pairs

VIEW_HALF_ANGLE_DEG = 35.0
MOUNT_MAX_M = 0.5
MAX_PLAUSIBLE_M = 20.0
#: Median angle mismatch (deg) below which the rotation angles count as agreeing.
ANGLE_OK_DEG = 1.0


@dataclass
class Hypothesis:
    """One interpretation of the inputs, relative to the poses as given."""

    setup: str
    invert_robot: bool
    invert_sensor: bool
    angle_mismatch_deg: float = float("nan")
    rot_rms_deg: float = float("nan")
    trans_rms_mm: float = float("nan")
    in_view: float = float("nan")
    mount_m: float = float("nan")
    error: str | None = None

    def flags(self, already: tuple = (False, False)) -> str:
        """Command-line flags of this interpretation, given the inversions already applied."""
        f = [f"--setup {self.setup.replace('_', '-')}"]
        f += ["--invert-robot"] if self.invert_robot != already[0] else []
        f += ["--invert-sensor"] if self.invert_sensor != already[1] else []
        return " ".join(f)


@dataclass
class DoctorReport:
    """Findings in plain words, the interpretation the data indicate, and every hypothesis tried."""

    ok: bool
    findings: list
    recommended: Hypothesis
    hypotheses: list
    scale: float
    robot_median_m: float
    sensor_median_m: float
    unit_flags: list = field(default_factory=list)
    already: tuple = (False, False)

    def text(self) -> str:
        lines = [("OK: " if self.ok else "PROBLEM: ") + self.findings[0]] + [f"  {f}" for f in self.findings[1:]]
        lines.append("hypotheses tried (relative to the poses as given):")
        lines.append("  setup        inv-robot inv-sensor  angle-mismatch[deg]  rot-rms[deg]  trans-rms[mm]  in-view  mount[m]")
        for h in self.hypotheses:
            if h.error:
                lines.append(f"  {h.setup:12s} {h.invert_robot!s:9s} {h.invert_sensor!s:10s}  failed: {h.error}")
            else:
                lines.append(f"  {h.setup:12s} {h.invert_robot!s:9s} {h.invert_sensor!s:10s}  {h.angle_mismatch_deg:19.3f}  "
                             f"{h.rot_rms_deg:12.3f}  {h.trans_rms_mm:13.2f}  {h.in_view:7.2f}  {h.mount_m:8.3f}")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return {"ok": self.ok, "findings": list(self.findings), "recommended_flags": self.recommended.flags(self.already),
                "unit_flags": list(self.unit_flags), "sensor_to_robot_scale": self.scale,
                "robot_median_translation_m": self.robot_median_m, "sensor_median_translation_m": self.sensor_median_m,
                "hypotheses": [{k: v for k, v in h.__dict__.items() if not k.startswith("_")} for h in self.hypotheses]}


def _angles(R: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    return se3.rotation_angle(np.swapaxes(R[i], -1, -2) @ R[j])


def _in_view(C: np.ndarray) -> float:
    t = C[:, :3, 3]
    n = np.linalg.norm(t, axis=1)
    cosang = np.where(n > 0, t[:, 2] / np.where(n > 0, n, 1.0), -1.0)
    return float(np.mean(cosang >= np.cos(np.radians(VIEW_HALF_ANGLE_DEG))))


def _scale(A, B, R_X) -> float:
    """Least-squares ``s`` in ``(R_A - I) t_X - s R_X t_B = -t_A`` (Shiu & Ahmad's translation equation)."""
    M = A.shape[0]
    lhs = np.concatenate([A[:, :3, :3] - np.eye(3), -(R_X @ B[:, :3, 3, None])], axis=2).reshape(3 * M, 4)
    sol, *_ = np.linalg.lstsq(lhs, -A[:, :3, 3].reshape(-1), rcond=None)
    return float(sol[3])


def diagnose(base_T_gripper, cam_T_target, *, setup: str = "eye_in_hand", method: str = "zhuang_roth",
             inverted_robot: bool = False, inverted_sensor: bool = False) -> DoctorReport:
    """Try the alternative conventions against the data; report what the data indicate.

    Parameters
    ----------
    base_T_gripper, cam_T_target : (N, 4, 4)
        The poses as the user would pass them to :func:`handeye.calibrate` (after any
        inversion the user already asked for), in metres as read.
    setup : the setup the user gave.
    """
    from .core import calibrate
    from .motions import motions_from_poses

    setup = normalize_setup(setup)
    already = (bool(inverted_robot), bool(inverted_sensor))
    G = se3.check_poses(base_T_gripper, "base_T_gripper")
    C = se3.check_poses(cam_T_target, "cam_T_target")
    if len(G) != len(C) or len(G) < 3:
        raise HandEyeError(f"the doctor needs at least 3 stations with one robot and one sensor pose each "
                           f"(got {len(G)} and {len(C)})")
    pairs = station_pairs(len(G), "auto")
    i, j = pairs[:, 0], pairs[:, 1]
    # theta(R_i^T R_j) = theta(R_i R_j^T) and theta is invariant under inversion and conjugation, so
    # this check is the same for every interpretation: it tests the pairing, not the convention.
    mismatch = float(np.degrees(np.median(np.abs(_angles(G[:, :3, :3], i, j) - _angles(C[:, :3, :3], i, j)))))
    other = "eye_to_hand" if setup == "eye_in_hand" else "eye_in_hand"
    combos = [(s, ir, isn) for s in (setup, other) for ir in (False, True) for isn in (False, True)]

    def solve_all(Gs, Cs):
        out = []
        for s, ir, isn in combos:
            h = Hypothesis(s, ir, isn, angle_mismatch_deg=mismatch)
            Ch = se3.inv(Cs) if isn else Cs
            h.in_view = _in_view(Ch)
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    cal = calibrate(se3.inv(Gs) if ir else Gs, Ch, setup=s, method=method, refine=False)
                h.rot_rms_deg = float(np.sqrt(np.mean(cal.residual_rot_deg**2)))
                h.trans_rms_mm = float(np.sqrt(np.mean(cal.residual_trans_mm**2)))
                h.mount_m = float(np.linalg.norm((cal.X if s == "eye_in_hand" else cal.Z)[:3, 3]))
                h._cal = cal
            except HandEyeError as e:
                h.error = str(e).split(";")[0][:120]
                h._exc = e
            out.append(h)
        good = [h for h in out if h.error is None]
        if isinstance(getattr(out[0], "_exc", None), DegenerateMotionError):
            raise out[0]._exc   # degenerate motions (the same in every interpretation): nothing can be judged
        if not good:
            raise HandEyeError("no interpretation of the poses could be solved: " + out[0].error)
        best = min(h.rot_rms_deg for h in good)
        return out, [h for h in good if h.rot_rms_deg <= max(3 * best, best + 0.5)]

    try:
        hyps, fitting = solve_all(G, C)
    except DegenerateMotionError as e:
        # the degeneracy (Lemma 2, judged against the noise) is the finding: no convention can fix it
        h0 = Hypothesis(setup, False, False, angle_mismatch_deg=mismatch, error=str(e)[:120])
        med = [float(np.median(np.linalg.norm(T[:, :3, 3], axis=1))) for T in (G, C)]
        return DoctorReport(False, [f"the motions do not determine X: {e}"], h0, [h0], float("nan"), med[0], med[1],
                            [], already)

    # units, with a fitting interpretation's rotation (rotations do not depend on units)
    f0 = fitting[0]
    A, B, _ = motions_from_poses(se3.inv(G) if f0.invert_robot else G, se3.inv(C) if f0.invert_sensor else C,
                                 setup=f0.setup, pairing="auto")
    s = _scale(A, B, f0._cal.X[:3, :3])
    rmed = float(np.median(np.linalg.norm(G[:, :3, 3], axis=1)))
    smed = float(np.median(np.linalg.norm(C[:, :3, 3], axis=1)))
    unit_flags, findings = [], []
    rf = sf = 1.0
    if 10 ** -3.5 < abs(s) < 10 ** -2.5:
        unit_flags.append("--sensor-units mm")
        sf = 1e-3
        findings.append(f"your sensor translations look like millimetres read as metres: they are {1 / s:.0f} times "
                        f"the robot's (median {smed:.3g} 'm' per camera pose); pass --sensor-units mm")
    elif 10 ** 2.5 < abs(s) < 10 ** 3.5:
        unit_flags.append("--robot-units mm")
        rf = 1e-3
        findings.append(f"your robot translations look like millimetres read as metres: they are {s:.0f} times "
                        f"the sensor's (median {rmed:.3g} 'm' per robot pose); pass --robot-units mm")
    elif rmed > MAX_PLAUSIBLE_M and smed > MAX_PLAUSIBLE_M:
        unit_flags.append("--units mm")
        rf = sf = 1e-3
        findings.append(f"robot and sensor translations are implausibly large for metres (medians {rmed:.3g} and "
                        f"{smed:.3g}); if the files are in millimetres, pass --units mm")
    elif not 0.5 < s < 2.0:
        findings.append(f"robot and sensor translations disagree in scale (sensor = {s:.3g} x robot): check the units "
                        "of both files")
    if rf != 1.0 or sf != 1.0:       # judge the conventions on the corrected units
        G2, C2 = G.copy(), C.copy()
        G2[:, :3, 3] *= rf
        C2[:, :3, 3] *= sf
        hyps, fitting = solve_all(G2, C2)

    def plausibility(h):
        return (h.in_view, h.mount_m <= MOUNT_MAX_M)

    fitting.sort(key=lambda h: (plausibility(h), -h.rot_rms_deg), reverse=True)
    rec = fitting[0]
    given = hyps[0]
    if mismatch > ANGLE_OK_DEG:
        findings.append(f"robot and sensor motions rotate by different angles (median mismatch {mismatch:.3g} deg), "
                        "which no inversion explains: are the stations paired in the same order, or the streams "
                        "out of sync in time?")
    conv_ok = given in fitting and plausibility(given) == plausibility(rec)
    if conv_ok:
        rec = given
        head = (f"the data agree with the conventions as given ({setup.replace('_', '-')}, base_T_gripper, cam_T_target): "
                f"robot and sensor motion angles match to {given.angle_mismatch_deg:.3g} deg (median), residuals "
                f"{given.rot_rms_deg:.3g} deg / {given.trans_rms_mm:.3g} mm rms")
    else:
        head = f"the data do not fit the conventions as given: {_advice(given, rec, setup, inverted_robot, inverted_sensor)}"
    findings.insert(len(findings) if conv_ok else 0, head)
    ties = [h for h in fitting if h is not rec and plausibility(h) == plausibility(rec)]
    if not conv_ok:
        findings.append(f"as given: angle mismatch {given.angle_mismatch_deg:.3g} deg, residuals "
                        f"{given.rot_rms_deg:.3g} deg / {given.trans_rms_mm:.3g} mm rms; with {rec.flags(already)}: "
                        f"{rec.angle_mismatch_deg:.3g} deg, {rec.rot_rms_deg:.3g} deg / {rec.trans_rms_mm:.3g} mm")
    for h in ties:
        if h is not rec:
            findings.append(f"the equations cannot tell this from {h.flags(already)} (an equivalent renaming: "
                            "check which frames your files really hold)")
    if rec.rot_rms_deg > POOR_FIT_DEG:
        findings.append(f"note: even the best interpretation leaves residuals of {rec.rot_rms_deg:.3g} deg rms, far "
                        "beyond pose noise: some stations are probably outliers (a wrong robot pose, a flipped "
                        "target detection); calibrate with --robust to find and reject them")
    if not (rec.in_view >= 0.5):
        findings.append(f"note: only {100 * rec.in_view:.0f}% of the target positions lie within {VIEW_HALF_ANGLE_DEG:g} deg "
                        "of the camera's optical (+z) axis; is the camera frame an optical frame (z forward)?")
    return DoctorReport(conv_ok and not unit_flags, findings, rec, hyps, s, rmed, smed, unit_flags, already)


def _advice(given: Hypothesis, rec: Hypothesis, setup: str, inv_r: bool, inv_s: bool) -> str:
    parts = []
    if rec.invert_sensor != given.invert_sensor:
        parts.append("your camera poses look like cam_T_target after all; drop --invert-sensor" if inv_s else
                     "your camera poses look like target_T_cam; pass --invert-sensor")
    robot_flag = "drop --invert-robot" if inv_r else "pass --invert-robot"
    robot_what = "base_T_gripper after all" if inv_r else "gripper_T_base"
    if rec.setup != given.setup and rec.invert_robot == given.invert_robot:
        parts.append(f"the data fit {rec.setup.replace('_', '-')}, not {setup.replace('_', '-')}; pass "
                     f"--setup {rec.setup.replace('_', '-')} (or, if the setup is right, your robot poses are "
                     f"{robot_what}: {robot_flag})")
    elif rec.invert_robot != given.invert_robot and rec.setup == given.setup:
        parts.append(f"your robot poses look like {robot_what}; {robot_flag} (or, if the robot poses are "
                     f"right, the setup is {'eye-to-hand' if setup == 'eye_in_hand' else 'eye-in-hand'})")
    elif rec.setup != given.setup:
        parts.append(f"the data fit --setup {rec.setup.replace('_', '-')} with the robot poses inverted "
                     "relative to what was given")
    return "; ".join(parts) or f"the data fit {rec.flags((inv_r, inv_s))}"
