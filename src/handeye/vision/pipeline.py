"""From images and robot poses to a calibration: detect, PnP, initial X, reprojection refinement.

:func:`calibrate_images` is what ``handeye calibrate --images`` runs::

    images --detect--> points --PnP (IPPE)--> cam_T_target --handeye.calibrate--> X0, Z0
           --refine_reprojection--> X, Z (+ covariance, pixel and mm residuals)

Images are paired with robot poses in natural file-name order (``image-9`` before
``image-10``), which the summary prints.  Stations are numbered from 1 in that order (station k
is robot pose row k) in every message, the summary and the report.  Rejected images (target not
found - with what was found instead -, too few points, blurry, bad fit) drop their station and
are listed with the reason.  The refinement estimates the robot's pose error with X and Z
(:mod:`.refine_reprojection`) and tests the robot poses against the images.
The point order of half-turn-symmetric grids (an 8x6 chessboard) is made consistent across images
with the rotation angles of the robot motions.  Ambiguous planar poses (two IPPE solutions that
fit about equally) are settled by the robot too:
after a first calibration from the unambiguous images, each ambiguous image keeps the solution
closer to the pose that X, Z and its robot pose predict.
"""

from __future__ import annotations

import glob as _glob
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import se3
from ..calibration import calibrate
from ..errors import HandEyeError, HandEyeWarning, InputFileError
from ..motions import normalize_setup, robot_poses
from ..result import Calibration
from .intrinsics import Intrinsics, calibrate_intrinsics, load_intrinsics
from .pnp import ImageResult, Thresholds, assess_image, estimate_pose
from .refine_reprojection import ReprojectionFit, refine_reprojection
from .targets import Detection, Target, _cv2, parse_target, png_bytes


@dataclass
class VisionCalibration(Calibration):
    """A :class:`~handeye.Calibration` from images: X, Z refined on pixels, with their covariance.

    ``residual_rot_deg`` / ``residual_trans_mm`` compare the refined Z with each accepted
    station's PnP prediction of it; ``reprojection`` holds the pixel-level fit; ``stations``
    the 1-based station number (robot pose row, image order) of every accepted image.
    """

    REFINEMENT = "reprojection refinement"

    reprojection: ReprojectionFit | None = None
    images: list = field(default_factory=list)        # ImageResult per input image
    intrinsics: Intrinsics | None = None
    initial_X: np.ndarray | None = None
    target_spec: str = ""
    stations: list = field(default_factory=list)
    notes: list = field(default_factory=list)

    def to_dict(self) -> dict:
        d = super().to_dict()
        d["method"] = f"{self.method} + {self.REFINEMENT}"
        d["target"] = self.target_spec
        d["station_numbering"] = "1-based: station k is robot pose row k and the k-th image in the order used"
        d["stations"] = list(self.stations)
        if self.reprojection is not None:
            d["reprojection"] = self.reprojection.to_dict()
        d["images"] = [dict(r.to_dict(), station=k + 1) for k, r in enumerate(self.images)]
        if self.notes:
            d["notes"] = list(self.notes)
        return d

    def summary(self) -> str:
        base = super().summary().split("\n")
        warn = [ln for ln in base if ln.startswith("WARNING: ")]
        lines = [ln for ln in base if not ln.startswith("WARNING: ")]
        acc = [r for r in self.images if r.accepted]
        lines.append(f"images: {len(acc)} of {len(self.images)} used (target {self.target_spec})")
        lines.append("image order (station = robot pose row): " +
                     ", ".join(f"{k + 1} {Path(r.name).name}" for k, r in enumerate(self.images)))
        if self.intrinsics is not None:
            lines.append(f"intrinsics: {self.intrinsics.source}" +
                         (f" (RMS {self.intrinsics.rms_px:.3f} px)" if self.intrinsics.rms_px is not None else ""))
        f = self.reprojection
        if f is not None:
            lines.append(f"reprojection fit: RMS {np.sqrt(np.mean(np.sum(f.residuals_px**2, -1))):.3f} px, "
                         f"{np.sqrt(np.mean(f.residuals_mm**2)):.3f} mm at the target, pixel noise "
                         f"{f.sigma_px:.3f} px")
            if f.robot_sigma is not None:
                how = "estimated" if f.robot_model == "estimate" else "given"
                lines.append(f"robot pose error ({how}): {np.degrees(f.robot_sigma[0]):.4f} deg and "
                             f"{1e3 * f.robot_sigma[1]:.3f} mm per axis (1 sigma) per station")
            lines.append(f"robot poses vs images: {f.consistency.get('verdict', '')}")
        for note in self.notes:
            lines.append(f"note: {note}")
        for k, r in enumerate(self.images):
            if not r.accepted:
                lines.append(f"rejected station {k + 1} ({Path(r.name).name}): {r.reason}")
            for fl in r.flags:
                lines.append(f"note station {k + 1} ({Path(r.name).name}): {fl}")
        return "\n".join(lines + warn)


def _natural_key(path: str):
    """Sort key that orders digit runs by value: ``image-9`` before ``image-10``."""
    import re

    return [(0, int(t), t) if t.isdigit() else (1, 0, t.lower()) for t in re.split(r"(\d+)", str(path))]


def image_paths(pattern) -> list:
    """Files matching a glob pattern (or the files of a directory) in natural order
    (``image-9`` before ``image-10``); a list of paths is kept in its order."""
    if isinstance(pattern, (list, tuple)):
        return [str(p) for p in pattern]
    p = Path(pattern)
    if p.is_dir():
        files = sorted((str(f) for f in p.iterdir() if f.suffix.lower() in (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm")),
                       key=_natural_key)
    else:
        files = sorted(_glob.glob(str(pattern)), key=_natural_key)
    if not files:
        raise InputFileError(pattern, "no images match (quote the pattern so the shell does not expand it)")
    return files


def read_gray(path) -> np.ndarray | None:
    """The image file ``path`` in grey levels, or None when it cannot be read or decoded.

    The bytes are read by Python and decoded by OpenCV (``cv2.imdecode``): ``cv2.imread`` takes
    the name as UTF-8 and crashes the process (a segmentation fault) on a file name that is not
    valid UTF-8 (``img\\xff.png``, which Python holds with surrogate escapes).
    """
    cv2 = _cv2()
    try:
        with open(path, "rb") as f:
            data = np.frombuffer(f.read(), dtype=np.uint8)
    except (OSError, ValueError):
        return None
    if data.size == 0:
        return None
    return cv2.imdecode(data, cv2.IMREAD_GRAYSCALE)


def process_images(images, target: Target, intrinsics: Intrinsics | None, *, names=None,
                   thresholds: Thresholds | None = None, pixel_sigma: float | None = None):
    """Detect and assess every image; calibrate intrinsics from them first if none are given.

    ``images`` are file paths or grey arrays.  Returns ``(results, intrinsics, target, note)``:
    a tag target without an id is resolved to the tag seen in most images (``note`` says which).
    """
    grays, results = [], []
    names = names or _names(images)
    for name, im in zip(names, images):
        g = read_gray(im) if isinstance(im, (str, Path)) else np.asarray(im)
        grays.append(g)
    target, note = target.resolve(grays)
    sizes = {(g.shape[1], g.shape[0]) for g in grays if g is not None}
    if len(sizes) > 1:
        raise HandEyeError(f"the images have different sizes {sorted(sizes)}; one camera and resolution is expected")
    dets = [target.detect(g) if g is not None else None for g in grays]
    if intrinsics is None:
        if not sizes:
            raise HandEyeError("no readable image to calibrate intrinsics from")
        intrinsics = calibrate_intrinsics([d for d in dets if d is not None], sizes.pop())
    elif intrinsics.size is not None and sizes and intrinsics.size != next(iter(sizes)):
        raise HandEyeError(f"intrinsics are for {intrinsics.size[0]}x{intrinsics.size[1]} images but the images are "
                           f"{next(iter(sizes))[0]}x{next(iter(sizes))[1]}")
    for name, g, d in zip(names, grays, dets):
        if g is None:
            results.append(ImageResult(name, False, "cannot read image (missing, or not an image format OpenCV reads)"))
            continue
        if d is None:
            results.append(ImageResult(name, False, target.explain_miss(g), size=(g.shape[1], g.shape[0])))
            continue
        results.append(assess_image(name, g, target, intrinsics, detection=d, thresholds=thresholds,
                                    pixel_sigma=pixel_sigma))
    return results, intrinsics, target, note


def _names(images) -> list:
    """Display names: file paths, or ``image 1``, ``image 2`` ... (1-based) for arrays."""
    return [str(im) if isinstance(im, (str, Path)) else f"image {k + 1}" for k, im in enumerate(images)]


def _settle_half_turns(H, results, target: Target, intr: Intrinsics, pixel_sigma=None) -> None:
    """Make the point order of a half-turn-symmetric grid consistent across images.

    Whatever X is, a camera motion has the rotation angle of the robot motion it comes from
    (Shiu & Ahmad 1989, Lemma 4, as recalled by Zhuang & Roth 1991: ``R_A`` and ``R_B`` of
    ``A X = X B`` have the same angle): here
    ``angle(C_i C_j^-1) = angle(H_i H_j^-1)``.  The first image fixes the order; each further
    image keeps its order or its reversal (pose ``C @ F``), whichever matches those angles
    with the images already settled better.
    """
    F = target.half_turn
    if F is None or len(results) < 2:
        return
    C = np.stack([r.pose.cam_T_target for r in results])
    Hinv = se3.inv(H)
    for i in range(1, len(results)):
        a = se3.rotation_angle(H[i, :3, :3] @ Hinv[:i, :3, :3])
        Ci = np.stack([C[i], C[i] @ F])
        b = se3.rotation_angle(Ci[:, None, :3, :3] @ np.swapaxes(C[None, :i, :3, :3], -1, -2))
        cost = np.abs(b - a).sum(-1)
        if cost[1] < cost[0]:
            r = results[i]
            d = r.detection
            r.detection = Detection(d.ids, d.image_points[::-1].copy(), d.object_points)
            r.pose = estimate_pose(r.detection, intr, pixel_sigma=pixel_sigma)
            C[i] = r.pose.cam_T_target
            r.flags.append("point order reversed (half-turn symmetric target) to agree with the robot motions")


def _settle_ambiguous(G, results, setup, method, pairing, X=None, Z=None):
    """Pick, per ambiguous image, the IPPE pose closer to the prediction of a first calibration
    (or of the given X and Z)."""
    amb = [k for k, r in enumerate(results) if r.pose.ambiguous and r.pose.alternative is not None]
    sure = [k for k in range(len(results)) if k not in amb]
    if not amb or (X is None and len(sure) < 3):
        return
    if X is None:
        C = np.stack([results[k].pose.cam_T_target for k in sure])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                cal = calibrate(G[sure], C, setup=setup, method=method, pairing=pairing)
            except HandEyeError:
                return
        X, Z = cal.X, cal.Z
    H = robot_poses(G, setup, inverse=True)
    pred = se3.inv(X) @ H[amb] @ Z
    for j, k in enumerate(amb):
        p = results[k].pose
        e_best = se3.rotation_angle(pred[j, :3, :3] @ p.cam_T_target[:3, :3].T)
        e_alt = se3.rotation_angle(pred[j, :3, :3] @ p.alternative[:3, :3].T)
        if e_alt < e_best:
            p.cam_T_target, p.alternative = p.alternative, p.cam_T_target
            p.rms_px, p.alternative_rms_px = p.alternative_rms_px, p.rms_px
            results[k].flags.append("ambiguous pose settled by the robot poses: kept the second IPPE solution")
        else:
            results[k].flags.append("ambiguous pose settled by the robot poses: kept the best-fitting IPPE solution")


def calibrate_images(
    base_T_gripper,
    images,
    target,
    intrinsics=None,
    *,
    setup: str = "eye_in_hand",
    method: str = "zhuang_roth",
    pairing: str = "auto",
    refine_intrinsics: bool = False,
    thresholds: Thresholds | None = None,
    pixel_sigma: float | None = None,
    robot_noise="estimate",
    overlays=None,
) -> VisionCalibration:
    """Hand-eye calibration from images of a target and the robot poses they were taken at.

    Parameters
    ----------
    base_T_gripper : array_like (N, 4, 4)
        One robot pose per image, in the images' (natural file-name) order, metres.
    images : str, list of str, or list of arrays
        A glob pattern (``'shots/*.png'``), a directory, file paths, or grey images.
    target : str or Target
        A spec such as ``"chessboard:9x6:0.0236"`` (:func:`~handeye.vision.targets.parse_target`).
    intrinsics : str, Intrinsics or None
        A file, a ``fx,fy,cx,cy[,k1,k2,p1,p2,k3]`` spec, an :class:`Intrinsics`; None calibrates
        them from the same images (and then also refines them with X and Z).
    setup, method, pairing
        As :func:`handeye.calibrate`, which gives the initial X and Z from the PnP poses
        (``method`` is that starting estimate; the result is the reprojection refinement's).
    refine_intrinsics : bool
        Refine intrinsics jointly with X and Z.
    pixel_sigma : float, optional
        Known pixel noise (px); estimated if None.
    robot_noise : "estimate" (default), "exact" or handeye.Noise
        The robot's pose error: estimated jointly, taken as zero, or given
        (:func:`~handeye.vision.refine_reprojection.refine_reprojection`).
    overlays : str or Path, optional
        Directory to write one overlay image per input (detected points green circles,
        reprojected points red crosses, rejection reasons in red).
    """
    setup = normalize_setup(setup)
    with warnings.catch_warnings(record=True) as target_warnings:
        warnings.simplefilter("always")
        tgt = parse_target(target) if isinstance(target, str) else target
    intr = load_intrinsics(intrinsics) if isinstance(intrinsics, (str, Path)) else intrinsics
    if isinstance(images, str) or isinstance(images, Path):
        paths = image_paths(images)
        imgs, names = paths, paths
    else:
        imgs = list(images)
        names = _names(imgs)
    G = se3.check_poses(base_T_gripper, "base_T_gripper")
    if len(G) != len(imgs):
        raise HandEyeError(f"{len(G)} robot poses for {len(imgs)} images: one robot pose per image is needed, "
                           "in the images' natural file-name order (image-9 before image-10)")
    if intr is None:
        refine_intrinsics = True
    st = image_stations(G, imgs, tgt, intr, setup=setup, names=names, method=method, pairing=pairing,
                        thresholds=thresholds, pixel_sigma=pixel_sigma)
    results, intr, tgt, note, ok = st["results"], st["intrinsics"], st["target"], st["note"], st["used"]
    Gok, C = st["base_T_gripper"], st["cam_T_target"]
    used = [results[k] for k in ok]
    with warnings.catch_warnings():
        # calibrate's own warnings are init.warnings (kept below); others pass to the caller
        warnings.simplefilter("ignore", HandEyeWarning)
        init = calibrate(Gok, C, setup=setup, method=method, pairing=pairing)
    fit = refine_reprojection(Gok, [r.detection for r in used], intr, init.X, init.Z, setup=setup,
                              refine_intrinsics=refine_intrinsics, pixel_sigma=pixel_sigma, robot_noise=robot_noise)
    Zi = robot_poses(Gok, setup) @ fit.X @ C
    rot_res, trans_res = se3.pose_error(Zi, fit.Z[None])
    msgs = [str(w.message) for w in target_warnings] + list(init.warnings)
    for t in fit.station_tests + fit.image_tests:        # number the stations by robot pose row
        t["station"] = ok[t["station"] - 1] + 1
    msgs += _fit_warnings(fit, {k + 1: Path(r.name).name for k, r in enumerate(results)}, len(ok), C)
    if not fit.converged:
        msgs.append("reprojection refinement stopped at its iteration limit before converging")
    comps = fit.variance_components
    result = VisionCalibration(
        X=fit.X, Z=fit.Z, setup=setup, method=method, pairing=pairing, n_stations=len(ok),
        n_motions=init.n_motions, residual_rot_deg=rot_res, residual_trans_mm=trans_res,
        diagnostics=init.diagnostics, warnings=list(dict.fromkeys(msgs)), base_T_gripper=Gok, cam_T_target=C,
        covariance=fit.cov_X, covariance_Z=fit.cov_Z, noise=fit.noise_description(),
        noise_estimated=any(c["estimated"] for c in comps.values()), refined=True,
        reprojection=fit, images=results, intrinsics=fit.intrinsics, initial_X=init.X, target_spec=tgt.spec,
        stations=[k + 1 for k in ok], notes=[note] if note else [])
    if overlays is not None:
        write_overlays(result, imgs, overlays)
    return result


def image_stations(base_T_gripper, images, target, intrinsics, *, setup: str = "eye_in_hand", names=None,
                   method: str = "zhuang_roth", pairing: str = "auto", thresholds: Thresholds | None = None,
                   pixel_sigma: float | None = None, X=None, Z=None, min_stations: int = 3) -> dict:
    """The stations of the usable images: detection, quality checks and PnP per image
    (:func:`process_images`), the point order of half-turn symmetric grids and the ambiguous
    planar poses settled by the robot motions (or by the prediction of a given X, Z).

    ``images`` are paths or grey arrays, one per robot pose.  Returns a dict with
    ``base_T_gripper`` and ``cam_T_target`` of the used images, ``used`` (their 0-based
    indices), ``results`` (an ImageResult per image, rejected ones with their reason),
    ``intrinsics``, ``target`` and ``note``.  What :func:`calibrate_images` calibrates on, and
    what ``handeye validate --images`` predicts.
    """
    G = se3.check_poses(base_T_gripper, "base_T_gripper")
    imgs = list(images)
    if len(G) != len(imgs):
        raise HandEyeError(f"{len(G)} robot poses for {len(imgs)} images: one robot pose per image is needed, "
                           "in the images' natural file-name order (image-9 before image-10)")
    results, intr, tgt, note = process_images(imgs, target, intrinsics, names=names or _names(imgs),
                                              thresholds=thresholds, pixel_sigma=pixel_sigma)
    ok = [k for k, r in enumerate(results) if r.accepted]
    if len(ok) < min_stations:
        reasons = "; ".join(f"station {k + 1} ({Path(r.name).name}): {r.reason}"
                            for k, r in enumerate(results) if not r.accepted)[:600]
        raise HandEyeError(f"only {len(ok)} of {len(results)} images are usable, at least {min_stations} "
                           f"{'is' if min_stations == 1 else 'are'} needed ({reasons})")
    Gok = G[ok]
    used = [results[k] for k in ok]
    _settle_half_turns(robot_poses(Gok, setup, inverse=True), used, tgt, intr, pixel_sigma)
    _settle_ambiguous(Gok, used, setup, method, pairing, X=X, Z=Z)
    C = np.stack([r.pose.cam_T_target for r in used])
    return {"base_T_gripper": Gok, "cam_T_target": C, "used": ok, "results": results, "intrinsics": intr,
            "target": tgt, "note": note}


#: Robot pose error beyond these (per axis, 1 sigma) is no robot's inaccuracy but a mistake:
#: units, pose order, setup, or images not taken at their poses.
GROSS_ROBOT_DEG, GROSS_ROBOT_FRACTION = 2.0, 0.05


def _fit_warnings(fit: ReprojectionFit, names: dict, n_used: int, C) -> list:
    """Warnings from the refinement's statistical tests (stations named 1-based, with the image)."""
    msgs = []

    def who(k):
        return f"station {k} ({names[k]})"

    c = fit.consistency
    dist = float(np.median(np.linalg.norm(C[:, :3, 3], axis=1)))
    if fit.robot_sigma is not None:
        sr, st = fit.robot_sigma
        if np.degrees(sr) > GROSS_ROBOT_DEG or st > GROSS_ROBOT_FRACTION * dist:
            msgs.append(f"the robot poses and the images disagree far beyond a robot's accuracy: robot pose error "
                        f"{np.degrees(sr):.2f} deg / {1e3 * st:.1f} mm per axis would be needed (camera-target "
                        f"distance {1e3 * dist:.0f} mm); check the robot pose units, order and the setup (setup=), and that each "
                        "image was taken at its pose")
    elif not c.get("robot_fits", True):
        msgs.append("the robot poses do not fit the images at the pixel level and were taken as exact, so their error "
                    f"is forced into X and Z: {c.get('verdict', '')}")
    for t in fit.station_tests:
        if not t["fits"]:
            msgs.append(f"{who(t['station'])}: its robot pose is off by {t['correction_deg']:.3f} deg / {t['correction_mm']:.2f} mm, "
                        f"beyond the robot pose error of the other stations (F test, p = {t['p_bonferroni']:.2g} after "
                        f"testing {n_used} stations): check that robot pose, and that the image was taken there")
    for t in fit.image_tests:
        if not t["fits"]:
            msgs.append(f"{who(t['station'])}: the image fits its own pose worse than the other images (PnP RMS "
                        f"{t['pnp_rms_px']:.2f} px against {t['others_pnp_rms_px']:.2f} px, F test p = "
                        f"{t['p_bonferroni']:.2g} after testing {n_used} images): check its detection (blur, glare, "
                        "a partly hidden or bent target)")
    return msgs


#: Colours (BGR) of the drawn target axes: x red, y green, z blue (the RViz convention).
AXIS_BGR = ((0, 0, 230), (0, 170, 0), (230, 90, 0))


def draw_target_axes(vis: np.ndarray, intr, cam_T_target: np.ndarray, length: float) -> bool:
    """Draw the target frame's x, y, z axes (``length`` metres, labelled) into a BGR image in
    place; False when the origin is not in front of the camera.  The z axis points into the
    board, away from the camera (handeye's and OpenCV's target convention)."""
    cv2 = _cv2()
    T = np.asarray(cam_T_target, dtype=float)
    P = np.vstack([np.zeros(3), length * np.eye(3)]) @ T[:3, :3].T + T[:3, 3]
    if (P[:, 2] <= 1e-6).any():
        return False
    uv = intr.project(P)
    if not np.isfinite(uv).all():
        return False
    o = tuple(int(round(c * 16)) for c in uv[0])
    for k in range(3):
        tip = tuple(int(round(c * 16)) for c in uv[k + 1])
        cv2.line(vis, o, tip, AXIS_BGR[k], 2, cv2.LINE_AA, 4)
        cv2.putText(vis, "xyz"[k], (int(round(uv[k + 1][0])) + 3, int(round(uv[k + 1][1])) - 3),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.5, AXIS_BGR[k], 1, cv2.LINE_AA)
    return True


def write_overlays(result: VisionCalibration, images, directory) -> list:
    """Write an overlay per image: detected points (green circles, the first one ringed in blue),
    points reprojected through the refined X, Z and robot pose (red crosses), the target frame's
    axes at that pose (at the image's own PnP pose for a rejected image that has one;
    :func:`draw_target_axes`), and the fit or the rejection reason as text."""
    out_dir = Path(directory)
    out_dir.mkdir(parents=True, exist_ok=True)
    pred, ok, axis_length = _overlay_setup(result)
    from ..io.atomic import Outputs

    out = Outputs()                         # the one atomic writer: every overlay or none
    for k, (r, im) in enumerate(zip(result.images, images)):
        g = read_gray(im) if isinstance(im, (str, Path)) else np.asarray(im)
        if g is None:
            continue
        vis = _overlay(result, k, g, pred, ok, axis_length)
        name = Path(r.name).stem if isinstance(im, (str, Path)) else f"image_{k:03d}"
        path = out_dir / f"{name}_overlay.png"
        out.add(path, png_bytes(vis, path))
    return out.commit()


def _overlay_setup(result: VisionCalibration):
    """What every overlay of ``result`` needs: the predicted target poses, the accepted images and
    the length of the drawn target axes."""
    fit = result.reprojection
    ok = [k for k, r in enumerate(result.images) if r.accepted]
    pred = fit.cam_T_target(result.base_T_gripper, result.setup) if fit is not None else None
    pts = [r.detection.object_points for r in result.images if r.detection is not None]
    axis_length = 0.5 * float(np.ptp(np.concatenate(pts)[:, :2], axis=0).min()) if pts else 0.05
    return pred, ok, axis_length if axis_length > 0 else 0.05


def overlay_thumbnails(result: VisionCalibration, images=None, *, count: int = 4, width: int = 240) -> list:
    """Small overlays (:func:`write_overlays`' drawing, ``width`` pixels wide, JPEG) of a few images
    for the HTML report: the rejected images first, then the accepted ones that fit worst (largest
    reprojection RMS), ``count`` in all, in station order.  ``images``: the images (default: read
    from the file names the result holds).  Returns ``[{"station", "image", "caption", "jpeg"}]``
    (station counted from 1); an image that cannot be read is left out."""
    cv2 = _cv2()
    images = [r.name for r in result.images] if images is None else list(images)
    fit = result.reprojection
    pred, ok, axis_length = _overlay_setup(result)
    worst = sorted(ok, key=lambda k: -float(fit.rms_px[ok.index(k)])) if fit is not None else ok
    pick = sorted(([k for k, r in enumerate(result.images) if not r.accepted] + worst)[:count])
    out = []
    for k in pick:
        im = images[k]
        g = read_gray(im) if isinstance(im, (str, Path)) else np.asarray(im)
        if g is None:
            continue
        vis = _overlay(result, k, g, pred, ok, axis_length)
        h = max(1, int(round(vis.shape[0] * width / vis.shape[1])))
        small = cv2.resize(vis, (width, h), interpolation=cv2.INTER_AREA)
        good, buf = cv2.imencode(".jpg", small, [cv2.IMWRITE_JPEG_QUALITY, 80])
        if not good:
            continue
        r = result.images[k]
        caption = (f"reprojection RMS {fit.rms_px[ok.index(k)]:.2f} px" if r.accepted and fit is not None
                   else f"rejected: {r.reason}")
        out.append({"station": k + 1, "image": Path(str(r.name)).name, "caption": caption, "jpeg": buf.tobytes()})
    return out


def _overlay(result: VisionCalibration, k: int, g, pred, ok, axis_length):
    """The overlay of image ``k`` (grey ``g``) as a BGR image (:func:`write_overlays`)."""
    cv2 = _cv2()
    fit, r = result.reprojection, result.images[k]
    vis = cv2.cvtColor(g, cv2.COLOR_GRAY2BGR)
    if r.detection is not None:
        for u, v in r.detection.image_points:
            cv2.circle(vis, (int(round(u * 16)), int(round(v * 16))), 4 * 16, (0, 200, 0), 1, cv2.LINE_AA, 4)
        u0, v0 = r.detection.image_points[0]   # the first point shows the orientation found
        cv2.circle(vis, (int(round(u0)), int(round(v0))), 9, (255, 128, 0), 2, cv2.LINE_AA)
    if r.accepted and pred is not None:
        j = ok.index(k)
        T = pred[j]
        uv = fit.intrinsics.project(r.detection.object_points @ T[:3, :3].T + T[:3, 3])
        for u, v in uv:
            cv2.drawMarker(vis, (int(round(u)), int(round(v))), (0, 0, 255), cv2.MARKER_CROSS, 7, 1)
        draw_target_axes(vis, fit.intrinsics, T, axis_length)
        text, colour = f"reprojection RMS {fit.rms_px[j]:.2f} px ({fit.rms_mm[j]:.2f} mm)", (0, 160, 0)
    else:
        if r.pose is not None and result.intrinsics is not None:
            draw_target_axes(vis, result.intrinsics, r.pose.cam_T_target, axis_length)
        text, colour = f"rejected: {r.reason}", (0, 0, 255)
    (tw, th), _ = cv2.getTextSize(text[:90], cv2.FONT_HERSHEY_SIMPLEX, 0.5, 1)
    cv2.rectangle(vis, (4, 4), (12 + tw, 12 + th + 4), (255, 255, 255), -1)
    cv2.putText(vis, text[:90], (8, 8 + th), cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, 1, cv2.LINE_AA)
    return vis
