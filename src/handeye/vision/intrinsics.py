"""Camera intrinsics: the pinhole + radial-tangential (OpenCV) model, readers, and calibration.

The model is OpenCV's (Brown-Conrady with the rational extension): for a point ``P`` in the
camera frame, ``x = X/Z, y = Y/Z, r2 = x^2 + y^2``::

    radial = (1 + k1 r2 + k2 r2^2 + k3 r2^3) / (1 + k4 r2 + k5 r2^2 + k6 r2^3)
    x_d = x radial + 2 p1 x y + p2 (r2 + 2 x^2)
    y_d = y radial + p1 (r2 + 2 y^2) + 2 p2 x y
    u = fx x_d + cx,   v = fy y_d + cy

with the distortion vector ``(k1, k2, p1, p2[, k3[, k4, k5, k6]])``; pixel coordinates have
their origin at the centre of the top-left pixel.  Projection and its Jacobians are vectorized
numpy (no OpenCV needed), so the refinement can differentiate through them.

Readers accept an OpenCV FileStorage file (YAML or JSON; ``camera_matrix``/``cameraMatrix``/``K``
and ``distortion_coefficients``/``dist_coeffs``/``D``), a ROS ``camera_info`` YAML
(``camera_matrix: {data: [...]}``, ``distortion_coefficients``, ``distortion_model: plumb_bob``),
a ViSP camera XML file (``vpXmlParserCamera``, :func:`read_visp_camera_xml`), or a plain spec
``"fx,fy,cx,cy[,k1,k2,p1,p2[,k3]]"``.  Every number is checked where it is read (finite; image
sizes non-negative integers).
"""

from __future__ import annotations

import json
import re
from dataclasses import InitVar, dataclass, field, replace
from pathlib import Path

import numpy as np

from ..errors import HandEyeError, InputFileError

#: Distortion vector lengths this model supports (OpenCV's thin-prism and tilt terms are not).
DIST_LENGTHS = (0, 4, 5, 8)
#: The largest magnitude of a radial coefficient (k1..k6) and of a tangential one (p1, p2) that
#: real lenses give; calibrated wide-angle rational models reach tens to hundreds in k3..k6,
#: tangential terms stay near 1e-3.  Beyond these the values are a mistake (1e300 in a file).
MAX_RADIAL = 1e4
MAX_TANGENTIAL = 1.0
#: With the image size known: focal lengths between ``width / MIN_FOCAL_RATIO`` (a field of view
#: near 180 degrees) and ``width * MAX_FOCAL_RATIO`` (a fraction of a degree), and the principal
#: point inside the image.
MIN_FOCAL_RATIO = 100.0
MAX_FOCAL_RATIO = 1000.0


@dataclass
class Intrinsics:
    """Pinhole camera with OpenCV radial-tangential distortion.

    Attributes
    ----------
    K : ndarray (3, 3)
        Camera matrix ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` in pixels (zero skew).
    dist : ndarray (n,)
        ``(k1, k2, p1, p2[, k3[, k4, k5, k6]])``, n in :data:`DIST_LENGTHS`.
    size : tuple (width, height) or None
        Image size in pixels, if known.
    source : str
        Where they came from (file, spec, or ``"calibrated from N images"``).
    """

    K: np.ndarray
    dist: np.ndarray = field(default_factory=lambda: np.zeros(0))
    size: tuple | None = None
    source: str = ""
    rms_px: float | None = None     # reprojection RMS when calibrated here
    #: check that the values are plausible for a real camera (bounded distortion, focal lengths
    #: and principal point that fit the image); off only for the refinement's trial steps
    plausible: InitVar[bool] = True

    def __post_init__(self, plausible=True):
        self.K = np.asarray(self.K, dtype=float).reshape(3, 3)
        self.dist = np.asarray(self.dist, dtype=float).ravel()
        where = self.source or "intrinsics"
        if not np.isfinite(self.K).all() or self.K[0, 0] <= 0 or self.K[1, 1] <= 0:
            raise HandEyeError(f"{where}: focal lengths must be positive and finite, got fx={self.K[0, 0]}, fy={self.K[1, 1]}")
        if abs(self.K[0, 1]) > 1e-9 * self.K[0, 0] or not np.allclose(self.K[2], [0, 0, 1]):
            raise HandEyeError(f"{where}: camera matrix must be [[fx,0,cx],[0,fy,cy],[0,0,1]] (zero skew), got {self.K.tolist()}")
        if self.dist.size not in DIST_LENGTHS:
            if self.dist.size > 8 and not np.any(self.dist[8:]):
                self.dist = self.dist[:8]
            else:
                raise HandEyeError(f"{where}: {self.dist.size} distortion coefficients; supported are "
                                   "4 (k1,k2,p1,p2), 5 (+k3) or 8 (+k4,k5,k6); thin-prism/tilt terms are not")
        if not np.isfinite(self.dist).all():
            raise HandEyeError(f"{where}: distortion coefficients must be finite")
        if plausible:
            self._check_plausible(where)

    def _check_plausible(self, where: str) -> None:
        for name, v in zip(self.param_names[4:], self.dist):
            lim = MAX_TANGENTIAL if name in ("p1", "p2") else MAX_RADIAL
            if abs(v) > lim:
                raise HandEyeError(f"{where}: distortion coefficient {name} = {v:.6g} is implausible (|{name}| <= {lim:g} "
                                   "for real lenses)")
        if self.size is not None:
            w, h = self.size
            for name, f, side in (("fx", self.K[0, 0], w), ("fy", self.K[1, 1], h)):
                if side and not side / MIN_FOCAL_RATIO <= f <= side * MAX_FOCAL_RATIO:
                    raise HandEyeError(f"{where}: focal length {name} = {f:.6g} px is implausible for a {w} x {h} "
                                       f"image (expected {side / MIN_FOCAL_RATIO:g} to {side * MAX_FOCAL_RATIO:g} px)")
            for name, c, side in (("cx", self.K[0, 2], w), ("cy", self.K[1, 2], h)):
                if side and not 0.0 <= c <= side:
                    raise HandEyeError(f"{where}: principal point {name} = {c:.6g} px lies outside the {w} x {h} image")

    # -- parameters as a flat vector (for refinement) ------------------------------------------
    @property
    def params(self) -> np.ndarray:
        """``[fx, fy, cx, cy, *dist]``."""
        return np.concatenate([[self.K[0, 0], self.K[1, 1], self.K[0, 2], self.K[1, 2]], self.dist])

    def with_params(self, p) -> "Intrinsics":
        """A copy with ``[fx, fy, cx, cy, *dist]`` replaced (checked as a camera matrix, not for
        plausibility: a refinement's trial step may stray, and is judged by its cost)."""
        p = np.asarray(p, dtype=float)
        K = np.array([[p[0], 0, p[2]], [0, p[1], p[3]], [0, 0, 1.0]])
        return replace(self, K=K, dist=p[4:].copy(), plausible=False)

    @property
    def param_names(self) -> list:
        return ["fx", "fy", "cx", "cy"] + ["k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"][: self.dist.size]

    def _dist8(self) -> np.ndarray:
        d = np.zeros(8)
        d[: self.dist.size] = self.dist
        return d

    # -- projection ---------------------------------------------------------------------------
    def project(self, P_cam) -> np.ndarray:
        """Pixels ``(..., 2)`` of camera-frame points ``(..., 3)`` (metres)."""
        return self.project_jacobian(P_cam, jacobians=False)[0]

    def project_jacobian(self, P_cam, *, jacobians: bool = True):
        """Project points and, optionally, differentiate.

        Returns
        -------
        uv : ndarray (..., 2)
        J_P : ndarray (..., 2, 3)
            ``d uv / d P_cam``.
        J_K : ndarray (..., 2, 4 + n)
            ``d uv / d [fx, fy, cx, cy, *dist]``.
        """
        P = np.asarray(P_cam, dtype=float)
        k1, k2, p1, p2, k3, k4, k5, k6 = self._dist8()
        fx, fy, cx, cy = self.K[0, 0], self.K[1, 1], self.K[0, 2], self.K[1, 2]
        iz = 1.0 / P[..., 2]
        x, y = P[..., 0] * iz, P[..., 1] * iz
        r2 = x * x + y * y
        a = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
        b = 1 + r2 * (k4 + r2 * (k5 + r2 * k6))
        rad = a / b
        xd = x * rad + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        yd = y * rad + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        uv = np.stack([fx * xd + cx, fy * yd + cy], -1)
        if not jacobians:
            return uv, None, None
        da = k1 + r2 * (2 * k2 + 3 * k3 * r2)
        db = k4 + r2 * (2 * k5 + 3 * k6 * r2)
        dR = (da * b - a * db) / (b * b)        # d radial / d r2
        dxd_dx = rad + 2 * x * x * dR + 2 * p1 * y + 6 * p2 * x
        dxd_dy = 2 * x * y * dR + 2 * p1 * x + 2 * p2 * y
        dyd_dx = 2 * x * y * dR + 2 * p1 * x + 2 * p2 * y
        dyd_dy = rad + 2 * y * y * dR + 6 * p1 * y + 2 * p2 * x
        zero = np.zeros_like(x)
        # d(x, y) / dP
        dn = np.stack([np.stack([iz, zero, -x * iz], -1), np.stack([zero, iz, -y * iz], -1)], -2)
        Dd = np.stack([np.stack([fx * dxd_dx, fx * dxd_dy], -1), np.stack([fy * dyd_dx, fy * dyd_dy], -1)], -2)
        J_P = Dd @ dn
        one = np.ones_like(x)
        cols_u = [xd, zero, one, zero]
        cols_v = [zero, yd, zero, one]
        r4, r6 = r2 * r2, r2 * r2 * r2
        dist_u = [fx * x * r2 / b, fx * x * r4 / b, fx * 2 * x * y, fx * (r2 + 2 * x * x), fx * x * r6 / b,
                  -fx * x * a * r2 / (b * b), -fx * x * a * r4 / (b * b), -fx * x * a * r6 / (b * b)]
        dist_v = [fy * y * r2 / b, fy * y * r4 / b, fy * (r2 + 2 * y * y), fy * 2 * x * y, fy * y * r6 / b,
                  -fy * y * a * r2 / (b * b), -fy * y * a * r4 / (b * b), -fy * y * a * r6 / (b * b)]
        n = self.dist.size
        J_K = np.stack([np.stack(cols_u + dist_u[:n], -1), np.stack(cols_v + dist_v[:n], -1)], -2)
        return uv, J_P, J_K

    def undistort_normalized(self, uv, *, iterations: int = 30) -> np.ndarray:
        """Normalized coordinates ``(..., 2)`` (``x = X/Z, y = Y/Z``) of distorted pixels.

        Fixed-point inversion of the distortion (as OpenCV's ``undistortPoints``), iterated
        to convergence for the moderate distortion of ordinary lenses.
        """
        uv = np.asarray(uv, dtype=float)
        k1, k2, p1, p2, k3, k4, k5, k6 = self._dist8()
        xd = (uv[..., 0] - self.K[0, 2]) / self.K[0, 0]
        yd = (uv[..., 1] - self.K[1, 2]) / self.K[1, 1]
        x, y = xd.copy(), yd.copy()
        if not self.dist.any():
            return np.stack([x, y], -1)
        for _ in range(iterations):
            r2 = x * x + y * y
            rad = (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
            dx = 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
            dy = p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
            x = (xd - dx) / rad
            y = (yd - dy) / rad
        return np.stack([x, y], -1)

    def to_dict(self) -> dict:
        return {"camera_matrix": [[float(v) for v in r] for r in self.K],
                "distortion_coefficients": [float(v) for v in self.dist],
                "distortion_order": "k1, k2, p1, p2, k3, k4, k5, k6 (OpenCV)",
                "image_size": list(self.size) if self.size else None,
                "source": self.source,
                **({"rms_px": float(self.rms_px)} if self.rms_px is not None else {})}


# ---------------------------------------------------------------------------------------------
# readers

_SPEC_RE = re.compile(r"^\s*[-+0-9.eE]+(\s*,\s*[-+0-9.eE]+)*\s*$")


def parse_intrinsics_spec(spec: str) -> Intrinsics:
    """``"fx,fy,cx,cy[,k1,k2,p1,p2[,k3[,k4,k5,k6]]]"`` (pixels; distortion as OpenCV)."""
    try:
        vals = [float(v) for v in spec.split(",")]
        if not np.isfinite(vals).all():
            raise ValueError
    except ValueError:
        raise HandEyeError(f"intrinsics spec {spec!r}: expected comma-separated numbers fx,fy,cx,cy[,k1,k2,p1,p2[,k3]]") from None
    if len(vals) < 4 or (len(vals) - 4) not in DIST_LENGTHS:
        raise HandEyeError(f"intrinsics spec {spec!r}: {len(vals)} numbers; expected fx,fy,cx,cy followed by "
                           "0, 4, 5 or 8 distortion coefficients")
    fx, fy, cx, cy = vals[:4]
    return Intrinsics(np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]]), vals[4:], source=f"spec {spec}")


def _opencv_yaml_load(text: str):
    """Parse OpenCV FileStorage YAML (``%YAML:1.0`` header, ``!!opencv-matrix`` tags) with PyYAML."""
    from ..io._yaml import SafeLoader, load

    class Loader(SafeLoader):      # aliases refused (handeye.io._yaml)
        pass

    def matrix(loader, node):
        return loader.construct_mapping(node, deep=True)

    Loader.add_constructor("tag:yaml.org,2002:opencv-matrix", matrix)
    Loader.add_constructor("tag:yaml.org,2002:opencv-nd-matrix", matrix)
    text = re.sub(r"^%YAML[: ]1\.0\s*\n", "", text)
    return load(text, loader=Loader)


def _matrix(value, path, key, shape=None) -> np.ndarray:
    """A matrix stored as an OpenCV/ROS mapping ``{rows, cols, data}`` or a plain (nested) list."""
    try:
        if isinstance(value, dict):
            data = value.get("data")
            arr = np.asarray(data, dtype=float)
            if "rows" in value and "cols" in value:
                arr = arr.reshape(int(value["rows"]), int(value["cols"]))
        else:
            arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise InputFileError(path, f"{key!r} is not a numeric matrix") from None
    if arr.dtype.kind not in "fiu":
        raise InputFileError(path, f"{key!r} is not a numeric matrix")
    if not np.isfinite(arr).all():
        raise InputFileError(path, f"{key!r} holds NaN or infinity (entry {int(np.argmax(~np.isfinite(arr.ravel())))})")
    if shape is not None:
        if arr.size != int(np.prod(shape)):
            raise InputFileError(path, f"{key!r} has {arr.size} numbers, expected {int(np.prod(shape))}")
        arr = arr.reshape(shape)
    return arr


def _find(d: dict, *keys):
    for k in keys:
        if k in d:
            return k, d[k]
    return None, None


def read_intrinsics(path) -> Intrinsics:
    """Read intrinsics from an OpenCV FileStorage YAML/JSON or a ROS ``camera_info`` YAML file."""
    from ..io.poses import file_state

    path = Path(path)
    state = file_state(path)
    if state == "missing":
        raise InputFileError(path, "no such intrinsics file (give a file, or a spec fx,fy,cx,cy[,k1,k2,p1,p2,k3])")
    if state != "file":
        raise InputFileError(str(path)[:200], "is a directory, expected an intrinsics file" if state == "dir" else state)
    from ..io.poses import read_text

    text = read_text(path)
    if path.suffix.lower() == ".xml" or text.lstrip().startswith("<"):
        return read_visp_camera_xml(path, text)
    try:
        from ..io._json import loads

        data = loads(text) if path.suffix.lower() == ".json" else _opencv_yaml_load(text)
    except Exception as e:
        raise InputFileError(path, f"cannot parse: {e}") from None
    if not isinstance(data, dict):
        raise InputFileError(path, "expected a mapping with a camera matrix")
    if "opencv_storage" in data and isinstance(data["opencv_storage"], dict):
        data = data["opencv_storage"]   # OpenCV XML-style nesting in JSON/YAML written by some tools
    kk, K = _find(data, "camera_matrix", "cameraMatrix", "CameraMatrix", "K", "k", "intrinsic_matrix", "M")
    if K is None:
        raise InputFileError(path, "no camera matrix found (looked for camera_matrix, cameraMatrix, K)")
    K = _matrix(K, path, kk, (3, 3))
    kd, D = _find(data, "distortion_coefficients", "dist_coeffs", "distCoeffs", "distortion_coeffs",
                  "DistortionCoefficients", "D", "d")
    D = np.zeros(0) if D is None else _matrix(D, path, kd).ravel()
    model = str(data.get("distortion_model", "plumb_bob")).lower()
    if model not in ("plumb_bob", "rational_polynomial", "radtan", "none", ""):
        raise InputFileError(path, f"distortion_model {model!r} is not supported; use plumb_bob or rational_polynomial")
    w = data.get("image_width", data.get("width"))
    h = data.get("image_height", data.get("height"))
    if (w is None or h is None) and isinstance(data.get("image_size"), (list, tuple)) and len(data["image_size"]) >= 2:
        w, h = data["image_size"][:2]
    size = _image_size(w, h, path)
    try:
        return Intrinsics(K, D, size, source=str(path))
    except HandEyeError as e:
        raise InputFileError(path, str(e).split(": ", 1)[-1]) from None


def _image_size(w, h, path) -> tuple | None:
    """``(width, height)`` as positive integers (0 x 0, as OpenCV writes for unknown, is None)."""
    if w is None or h is None:
        return None
    out = []
    for key, v in (("image_width", w), ("image_height", h)):
        if isinstance(v, str) and v.strip().isdigit():
            v = int(v.strip())
        if isinstance(v, float) and v.is_integer():
            v = int(v)
        if isinstance(v, bool) or not isinstance(v, int) or v < 0 or v > 10**6:
            raise InputFileError(path, f"{key} {v!r:.30} is not an image size in pixels (a non-negative integer)")
        out.append(v)
    return None if out == [0, 0] else tuple(out)


#: ViSP projection models (vpCameraParameters) and how they map onto this model.
VISP_MODELS = ("perspectiveProjWithoutDistortion", "perspectiveProjWithDistortion", "ProjWithKannalaBrandtDistortion")


def read_visp_camera_xml(path, text: str | None = None, *, camera: str | None = None) -> Intrinsics:
    """Intrinsics from a ViSP camera XML file (``vpXmlParserCamera``).

    ``<root><camera><name/><image_width/><image_height/><model><type/>..</model></camera></root>``.
    ``perspectiveProjWithoutDistortion`` gives ``px, py, u0, v0`` (K = [[px, 0, u0], [0, py, v0],
    [0, 0, 1]]); ``perspectiveProjWithDistortion`` adds ``kud``, the radial coefficient that maps
    undistorted to distorted points, ``u = u0 + px x (1 + kud r^2)`` (ViSP's vpCameraParameters),
    which is OpenCV's ``k1`` with the other coefficients zero (``kdu``, the inverse map, is not
    needed).  When both models are present, the one with distortion is used.  The fisheye model
    ``ProjWithKannalaBrandtDistortion`` has no radial-tangential equivalent and is refused.
    ``camera`` picks a ``<camera>`` by ``<name>`` when the file holds several.
    """
    from ..io._xml import parse_xml
    from ..io.poses import finite_number, read_text

    path = Path(path)
    text = read_text(path) if text is None else text
    root = parse_xml(text, path, "a ViSP camera file")
    cams = root.findall(".//camera") if root.tag != "camera" else [root]
    if not cams:
        raise InputFileError(path, "no <camera> element (expected ViSP's vpXmlParserCamera layout)")
    names = [(c.findtext("name") or "").strip() for c in cams]
    if camera is not None:
        cams = [c for c, nm in zip(cams, names) if nm == camera]
        if not cams:
            raise InputFileError(path, f"no <camera> named {camera!r} (the file names {', '.join(map(repr, names))})")
    if len(cams) > 1:
        which = f"named {camera!r}" if camera is not None else f"({', '.join(map(repr, names))})"
        raise InputFileError(path, f"{len(cams)} <camera> elements {which}: which camera's intrinsics are meant? "
                                   "Keep only that <camera> in the file, or pick it by name with "
                                   "handeye.vision.read_visp_camera_xml(path, camera=NAME)")
    cam = cams[0]

    def num(el, tag, where):
        txt = el.findtext(tag)
        if txt is None:
            raise InputFileError(path, f"{where}: missing <{tag}>")
        return finite_number(txt, path, f"{where}: <{tag}>")

    models = {(m.findtext("type") or "").strip(): m for m in cam.findall("model")}
    unknown = [t for t in models if t not in VISP_MODELS]
    if unknown:
        raise InputFileError(path, f"model type {unknown[0]!r} is not a ViSP projection model ({', '.join(VISP_MODELS)})")
    if "perspectiveProjWithDistortion" in models:
        m, kind = models["perspectiveProjWithDistortion"], "perspectiveProjWithDistortion"
    elif "perspectiveProjWithoutDistortion" in models:
        m, kind = models["perspectiveProjWithoutDistortion"], "perspectiveProjWithoutDistortion"
    elif models:
        raise InputFileError(path, "model ProjWithKannalaBrandtDistortion (fisheye) has no radial-tangential "
                                   "equivalent; calibrate the intrinsics from the images instead")
    else:
        raise InputFileError(path, "the <camera> has no <model>")
    where = f"model {kind}"
    px, py, u0, v0 = (num(m, t, where) for t in ("px", "py", "u0", "v0"))
    dist = [num(m, "kud", where), 0.0, 0.0, 0.0] if kind == "perspectiveProjWithDistortion" else []
    if dist and abs(dist[0]) > MAX_RADIAL:
        raise InputFileError(path, f"{where}: <kud> {dist[0]:.6g} is implausible (|kud| <= {MAX_RADIAL:g} for real "
                                   "lenses)")
    w, h = cam.findtext("image_width"), cam.findtext("image_height")
    size = _image_size(w.strip() if w else None, h.strip() if h else None, path)
    try:
        return Intrinsics(np.array([[px, 0, u0], [0, py, v0], [0, 0, 1.0]]), dist, size, source=str(path))
    except HandEyeError as e:
        raise InputFileError(path, str(e).split(": ", 1)[-1]) from None


def load_intrinsics(file_or_spec: str) -> Intrinsics:
    """A file path if it exists or looks like one, else a ``fx,fy,cx,cy,...`` spec."""
    from ..io.poses import file_state

    s = str(file_or_spec)
    if file_state(s) != "file" and _SPEC_RE.match(s):
        return parse_intrinsics_spec(s)
    return read_intrinsics(s)


def write_intrinsics(intr: Intrinsics, path) -> None:
    """Write intrinsics as an OpenCV-readable YAML (FileStorage layout) or JSON file."""
    from ..io.atomic import atomic_write

    def mat(a):
        a = np.atleast_2d(a)
        return {"rows": a.shape[0], "cols": a.shape[1], "dt": "d", "data": [float(v) for v in a.ravel()]}

    data = {"image_width": intr.size[0] if intr.size else 0, "image_height": intr.size[1] if intr.size else 0,
            "camera_matrix": mat(intr.K), "distortion_coefficients": mat(intr.dist.reshape(1, -1))}
    if Path(path).suffix.lower() == ".json":
        atomic_write(path, json.dumps(data, indent=2) + "\n")
        return
    lines = ["%YAML:1.0", "---", f"image_width: {data['image_width']}", f"image_height: {data['image_height']}"]
    for key in ("camera_matrix", "distortion_coefficients"):
        m = data[key]
        lines += [f"{key}: !!opencv-matrix", f"   rows: {m['rows']}", f"   cols: {m['cols']}", "   dt: d",
                  "   data: [" + ", ".join(repr(v) for v in m["data"]) + "]"]
    atomic_write(path, "\n".join(lines) + "\n")


# ---------------------------------------------------------------------------------------------
# calibration from the images themselves

def calibrate_intrinsics(detections, image_size, *, fix_k3: bool = True, min_images: int = 4) -> Intrinsics:
    """Calibrate intrinsics (Zhang's method, ``cv2.calibrateCamera``) from target detections.

    Parameters
    ----------
    detections : sequence of :class:`~handeye.vision.targets.Detection`
        One per accepted image, each with object points (planar target frame) and pixels.
    image_size : (width, height)
    fix_k3 : bool
        Keep ``k3 = 0`` (the usual choice for ordinary lenses; ``k3`` overfits easily).

    Raises
    ------
    HandEyeError
        Too few images or points for a calibration.
    """
    import cv2

    dets = [d for d in detections if d is not None and len(d.ids) >= 6]
    if len(dets) < min_images:
        raise HandEyeError(f"calibrating intrinsics needs at least {min_images} images with 6 or more target "
                           f"points, found {len(dets)}; give intrinsics= or more images of the target")
    obj = [d.object_points.astype(np.float32) for d in dets]
    img = [d.image_points.astype(np.float32).reshape(-1, 1, 2) for d in dets]
    flags = cv2.CALIB_FIX_K3 if fix_k3 else 0
    rms, K, dist, _, _ = cv2.calibrateCamera(obj, img, tuple(int(v) for v in image_size), None, None, flags=flags)
    if not np.isfinite(rms):
        raise HandEyeError("intrinsic calibration failed (non-finite result); check the target spec")
    return Intrinsics(K, dist.ravel()[:4] if fix_k3 else dist.ravel()[:5], tuple(int(v) for v in image_size),
                      source=f"calibrated from {len(dets)} images", rms_px=float(rms))
