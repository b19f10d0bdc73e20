"""Render a calibration target seen by a camera at known poses: ground truth for tests and examples.

Each output pixel is integrated from ``supersample x supersample`` rays.  A ray is the
lens-distorted pixel mapped back to a normalized direction (the inverse of the OpenCV model of
:class:`~handeye.vision.intrinsics.Intrinsics`, computed once per camera and cached), intersected
with the target plane through the inverse of the plane homography ``[r1 r2 t]``, and coloured
by the target's own procedural albedo (:meth:`Target.albedo`), so edges and tag cells are exact
to the supersampling.  Then optical blur (Gaussian, before integration), a lighting gradient
with vignetting, integration to pixels (``cv2.resize`` with area averaging), Gaussian read noise
and 8-bit quantization.  Pixel coordinates are OpenCV's: integer at pixel centres.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import se3, simulate
from ..errors import HandEyeError, UsageError
from .intrinsics import Intrinsics
from .targets import Target, _cv2, png_bytes

_RAY_CACHE: dict = {}


def _rays(intr: Intrinsics, size: tuple, ss: int) -> np.ndarray:
    """Normalized ray coordinates ``(H ss, W ss, 2)`` of the sub-pixel sample centres."""
    key = (tuple(intr.params.round(12)), tuple(size), ss)
    if key not in _RAY_CACHE:
        w, h = size
        u = (np.arange(w * ss) + 0.5) / ss - 0.5
        v = (np.arange(h * ss) + 0.5) / ss - 0.5
        uu, vv = np.meshgrid(u, v)
        _RAY_CACHE.clear()   # one camera at a time is the common case; keep memory bounded
        _RAY_CACHE[key] = intr.undistort_normalized(np.stack([uu, vv], -1)).astype(np.float64)
    return _RAY_CACHE[key]


def project_points(target: Target, intr: Intrinsics, cam_T_target: np.ndarray) -> np.ndarray:
    """True pixels ``(M, 2)`` of every target point (the ground truth of a rendered image)."""
    T = np.asarray(cam_T_target, dtype=float)
    return intr.project(target.points @ T[:3, :3].T + T[:3, 3])


def render(
    target: Target,
    intr: Intrinsics,
    cam_T_target: np.ndarray,
    *,
    size: tuple | None = None,
    supersample: int = 3,
    blur_px: float = 0.7,
    noise: float = 2.0,
    gradient: float = 0.3,
    vignetting: float = 0.2,
    black: float = 30.0,
    white: float = 220.0,
    background: float = 110.0,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """A grey ``uint8`` image ``(height, width)`` of ``target`` at ``cam_T_target``.

    Parameters
    ----------
    size : (width, height)
        Defaults to ``intr.size``.
    supersample : int
        Rays per pixel along each axis.
    blur_px : float
        Optical blur, Gaussian sigma in output pixels (0 for none).
    noise : float
        Read noise, Gaussian sigma in grey levels.
    gradient : float
        Relative brightness change across the image along a random direction.
    vignetting : float
        Relative fall-off at the image corners.
    black, white, background : float
        Grey levels of the black and white print and of the surroundings.
    rng : numpy Generator
        For the noise and the lighting direction (seeded for reproducible images).
    """
    cv2 = _cv2()
    rng = np.random.default_rng(0) if rng is None else rng
    size = tuple(size or intr.size or ())
    if len(size) != 2:
        raise UsageError("render needs an image size: pass size=(width, height) or set intr.size")
    w, h = int(size[0]), int(size[1])
    ss = int(supersample)
    T = np.asarray(cam_T_target, dtype=float)
    H = np.column_stack([T[:3, 0], T[:3, 1], T[:3, 3]])       # plane z=0 -> camera, up to depth
    Hi = np.linalg.inv(H)
    m = _rays(intr, (w, h), ss)
    q = m[..., 0, None] * Hi[:, 0] + m[..., 1, None] * Hi[:, 1] + Hi[:, 2]   # (.., 3) = [x, y, 1] / depth
    front = q[..., 2] > 1e-12
    with np.errstate(divide="ignore", invalid="ignore"):
        x, y = q[..., 0] / q[..., 2], q[..., 1] / q[..., 2]
    a = target.albedo(np.where(front, x, np.inf), np.where(front, y, np.inf))
    img = np.where(np.isnan(a), background, black + (white - black) * np.nan_to_num(a))
    if blur_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur_px * ss)
    img = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
    # lighting: a linear gradient along a random direction and a radial fall-off
    uu, vv = np.meshgrid((np.arange(w) - w / 2) / w, (np.arange(h) - h / 2) / h)
    ang = rng.uniform(0, 2 * np.pi)
    light = 1.0 + gradient * (np.cos(ang) * uu + np.sin(ang) * vv)
    light *= 1.0 - vignetting * (uu**2 + vv**2) / 0.5
    img = img * light + rng.normal(scale=noise, size=img.shape)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


@dataclass
class ImageDataset:
    """Rendered images with the truth that made them."""

    images: list                 # uint8 (H, W) arrays
    base_T_gripper: np.ndarray   # (N, 4, 4)
    cam_T_target: np.ndarray     # (N, 4, 4)
    X: np.ndarray
    Z: np.ndarray
    setup: str
    intrinsics: Intrinsics
    target: Target
    base_T_gripper_true: np.ndarray | None = None   # where the robot really was (robot error), else None
    arms: tuple | None = None                        # (nominal, true) simulate.Arm of render_arm_dataset


def visible_stations(
    rng: np.random.Generator,
    n: int,
    target: Target,
    intr: Intrinsics,
    *,
    setup: str = "eye_in_hand",
    X: np.ndarray | None = None,
    Z: np.ndarray | None = None,
    fill: tuple = (0.6, 1.0),
    cone_deg: float = 40.0,
    margin_px: float = 15.0,
) -> simulate.Stations:
    """``n`` look-at stations (:func:`handeye.simulate.stations`) at which the whole target is
    in view, at distances where the diagonal of its points spans ``fill`` of the image's
    smaller side."""
    size = intr.size
    ext = np.asarray(target.extent, dtype=float)
    centre = np.array([(ext[0] + ext[2]) / 2, (ext[1] + ext[3]) / 2, 0.0])
    span = float(np.linalg.norm(np.ptp(target.points[:, :2], axis=0)))
    f = float(np.mean(np.diag(intr.K)[:2]))
    dist = (f * span / (fill[1] * min(size)), f * span / (fill[0] * min(size)))
    # simulate's stations see the front of their frame (from -z: z points into the board, OpenCV's
    # convention, as the target's own frame does); move that frame to the middle of the board
    target_T_centre = se3.make(np.eye(3), centre)
    out_G, out_C = [], []
    st = simulate.stations(rng, 1, setup=setup, X=X, Z=Z)
    X, Zc = st.X, st.Z
    for _ in range(50):
        st = simulate.stations(rng, 4 * n, setup=setup, X=X, Z=Zc, distance=dist, cone_deg=cone_deg)
        C = st.cam_T_target @ se3.inv(target_T_centre)
        P = np.einsum("nij,mj->nmi", C[:, :3, :3], target.points) + C[:, None, :3, 3]
        uv = intr.project(P)
        ok = (P[..., 2] > 0).all(1) & (uv[..., 0] > margin_px).all(1) & (uv[..., 1] > margin_px).all(1) \
            & (uv[..., 0] < size[0] - margin_px).all(1) & (uv[..., 1] < size[1] - margin_px).all(1)
        out_G += list(st.base_T_gripper[ok])
        out_C += list(C[ok])
        if len(out_G) >= n:
            break
    if len(out_G) < n:
        raise HandEyeError(f"could not place {n} stations with the target {target.spec} in view")
    Z_target = Zc @ se3.inv(target_T_centre)
    return simulate.Stations(np.stack(out_G[:n]), np.stack(out_C[:n]), X, Z_target, st.setup)


def render_dataset(
    rng: np.random.Generator,
    n: int,
    target: Target,
    intr: Intrinsics,
    *,
    setup: str = "eye_in_hand",
    X: np.ndarray | None = None,
    Z: np.ndarray | None = None,
    **render_kw,
) -> ImageDataset:
    """Stations with the target in view and their rendered images (see :func:`render`)."""
    st = visible_stations(rng, n, target, intr, setup=setup, X=X, Z=Z)
    imgs = [render(target, intr, C, rng=rng, **render_kw) for C in st.cam_T_target]
    return ImageDataset(imgs, st.base_T_gripper, st.cam_T_target, st.X, st.Z, st.setup, intr, target)


def default_camera(size=(640, 480), *, distortion=True) -> Intrinsics:
    """A 640x480 camera with ~60 deg horizontal field of view and mild barrel distortion."""
    w, h = size
    f = 0.85 * w
    d = [-0.12, 0.05, 0.0005, -0.0003, 0.0] if distortion else []
    return Intrinsics(np.array([[f, 0, w / 2 - 0.5 + 3.2], [0, f * 1.002, h / 2 - 0.5 - 2.1], [0, 0, 1]]), d,
                      (w, h), source="handeye.vision.render.default_camera")


def write_dataset(ds: ImageDataset, directory, *, prefix: str = "img") -> dict:
    """Write a rendered dataset: ``{prefix}_NNN.png``, ``robot.csv`` (x,y,z,qx,qy,qz,qw, metres),
    ``intrinsics.yaml`` (OpenCV FileStorage) and ``truth.yaml`` (X, Z); returns their paths."""
    from ..io._yaml import dump as yaml_dump

    from ..io.atomic import Outputs, atomic_write
    from .intrinsics import write_intrinsics

    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    with Outputs() as images:               # the one atomic writer: every image or none
        for k, img in enumerate(ds.images):
            path = d / f"{prefix}_{k:03d}.png"
            images.add(path, png_bytes(img, path))
    rows = ["# base_T_gripper per image (sorted image order); metres; quaternion x, y, z, w", "x,y,z,qx,qy,qz,qw"]
    rows += [",".join(f"{v:.10f}" for v in row) for row in se3.pose_rows(ds.base_T_gripper)]
    atomic_write(d / "robot.csv", "\n".join(rows) + "\n")
    write_intrinsics(ds.intrinsics, d / "intrinsics.yaml")
    truth = {"setup": ds.setup, "target": ds.target.spec, "units": "m",
             "X": [[float(v) for v in r] for r in ds.X], "Z": [[float(v) for v in r] for r in ds.Z]}
    atomic_write(d / "truth.yaml", yaml_dump(truth, sort_keys=False))
    return {"images": str(d / f"{prefix}_*.png"), "robot": str(d / "robot.csv"),
            "intrinsics": str(d / "intrinsics.yaml"), "truth": str(d / "truth.yaml")}


def _in_view(target: Target, intr: Intrinsics, C: np.ndarray, margin_px: float) -> np.ndarray:
    """Mask ``(N,)`` of the poses at which every target point is in front and inside the image."""
    size = intr.size
    P = np.einsum("nij,mj->nmi", C[:, :3, :3], target.points) + C[:, None, :3, 3]
    uv = intr.project(P)
    return (P[..., 2] > 0).all(1) & (uv[..., 0] > margin_px).all(1) & (uv[..., 1] > margin_px).all(1) \
        & (uv[..., 0] < size[0] - margin_px).all(1) & (uv[..., 1] < size[1] - margin_px).all(1)


def render_arm_dataset(
    rng: np.random.Generator,
    n: int,
    target: Target,
    intr: Intrinsics,
    *,
    setup: str = "eye_in_hand",
    fill: tuple = (0.6, 1.0),
    cone_deg: float = 35.0,
    margin_px: float = 15.0,
    arm_kw: dict | None = None,
    **render_kw,
) -> ImageDataset:
    """Rendered images of stations recorded by an arm with kinematic error
    (:func:`handeye.simulate.arm_stations`): ``base_T_gripper`` is what the robot reports,
    ``base_T_gripper_true`` where it was; the images show the target from the true poses.
    ``arm_kw`` goes to ``arm_stations`` (e.g. ``joint_offset_deg``, ``length_mm``, ``X``)."""
    ext = np.asarray(target.extent, dtype=float)
    centre = np.array([(ext[0] + ext[2]) / 2, (ext[1] + ext[3]) / 2, 0.0])
    span = float(np.linalg.norm(np.ptp(target.points[:, :2], axis=0)))
    f = float(np.mean(np.diag(intr.K)[:2]))
    dist = (f * span / (fill[1] * min(intr.size)), f * span / (fill[0] * min(intr.size)))
    centre_T_target = se3.make(np.eye(3), -centre)      # arm_stations look at their frame's origin
    kw = dict(arm_kw or {})
    G, Gt, C = [], [], []
    st = None
    for _ in range(20):
        st = simulate.arm_stations(rng, 2 * (n - len(G)) + 2, setup=setup, distance=dist, cone_deg=cone_deg, **kw)
        kw.update(X=st.X, Z=st.Z, arm=st.arm, arm_true=st.arm_true)
        Ck = st.cam_T_target @ centre_T_target
        ok = _in_view(target, intr, Ck, margin_px)
        G += list(st.base_T_gripper[ok])
        Gt += list(st.base_T_gripper_true[ok])
        C += list(Ck[ok])
        if len(G) >= n:
            break
    if len(G) < n:
        raise HandEyeError(f"could not place {n} arm stations with the target {target.spec} in view")
    C = np.stack(C[:n])
    imgs = [render(target, intr, c, rng=rng, **render_kw) for c in C]
    return ImageDataset(imgs, np.stack(G[:n]), C, st.X, st.Z @ centre_T_target, st.setup, intr, target,
                        base_T_gripper_true=np.stack(Gt[:n]), arms=(st.arm, st.arm_true))

