"""Several cameras, one robot (and several targets): rig calibration.

K cameras on one wrist (eye-in-hand) or K fixed cameras (eye-to-hand) record at the same N
stations, and each sees one or more of T targets when it can.  One data model covers every case
(:class:`Observations`: one row per (station, camera, target) seen), and one estimate:

1. per camera, the closed form ``A X_k = Z B`` on the stations where it sees its most-seen
   target (:func:`handeye.solve_axzb`, Zhuang, Roth & Sudhakar 1994 by default), with Lemma 2
   (Zhuang & Roth 1991) checked and judged against the noise
   (:func:`handeye.diagnostics.planarity_test`): a camera that sees a target at fewer than
   :data:`MIN_STATIONS` stations or only in degenerate motions is refused by name;
2. every target's pose from the camera that sees it most (:func:`handeye.motions.target_pose`);
3. the joint maximum-likelihood refinement of every X_k and Z_t (:mod:`handeye.refinement.joint`:
   ``P_i X_k C_ikt = Z_t``, the robot noise of a station shared by all its observations) with the
   variance components estimated by REML as in the single-camera path;
4. the camera-to-camera (and target-to-target) transforms ``inv(X_a) X_b`` with their
   covariance propagated from the joint one (:func:`relative_jacobian`).

Eye-in-hand: ``X_k = gripper_T_<camera>``, ``Z_t = base_T_<target>``; eye-to-hand:
``X_k = base_T_<camera>``, ``Z_t = gripper_T_<target>``.  Covariances are ordered
``[dtheta (rad), dt (m)]`` with ``R_true = Exp(dtheta) R_est`` in the transform's parent frame
(docs/conventions.md).  The page for users is docs/rigs.md.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from . import diagnostics, motions, se3
from .errors import AmbiguousSolutionError, DegenerateMotionError, HandEyeError, OptionError, PoseError
from .result import FRAMES, describe_pose, noise_lines, uncertainty

#: Fewest stations at which a camera must see one target for its own closed form.
MIN_STATIONS = 3

#: Default names of the cameras and of a single target.
DEFAULT_TARGET = "target"


def _name(v, what: str) -> str:
    from .io.frames import check_frame_name

    if not isinstance(v, str):
        raise OptionError(f"{what}: a name must be text, got {v!r}")
    return check_frame_name(v, what)


def _check_names_off_chain(obs, setup: str, parent_frame) -> None:
    """Refuse a camera or target named like a frame of the robot's chain (X's parent, Z's
    parent): its transform would be exported as a joint from that frame to itself (``tool0 ->
    tool0``, an invalid URDF and a loop in TF)."""
    chain = {FRAMES[setup]["X"][0]: "X's parent frame", FRAMES[setup]["Z"][0]: "Z's parent frame"}
    if parent_frame:
        chain[parent_frame] = "X's parent frame"
    for kind, names in (("camera", obs.cameras), ("target", obs.targets)):
        for name in names:
            if name in chain:
                raise OptionError(f"{kind} name {name!r} is {chain[name]}: its transform would be exported as "
                                  f"{name} -> {name}, a frame as its own parent (an invalid URDF, a loop in TF); "
                                  f"name the {kind} by its own frame (e.g. {kind}_left)")


@dataclass(frozen=True, eq=False)
class Observations:
    """What every camera saw: one row per (station, camera, target) observation.

    Attributes
    ----------
    station, camera, target : ndarray (M,) of int
        Indices of the station (into the robot poses), the camera (into ``cameras``) and the
        target (into ``targets``) of each observation.
    cam_T_target : ndarray (M, 4, 4)
        The target pose that camera saw, metres.
    cameras, targets : tuple of str
        Names (ROS frame names: they name the camera and target frames in every output).
    sources : tuple of str or None
        Where each observation came from (``"left.csv line 7"``), for error messages.
    """

    station: np.ndarray
    camera: np.ndarray
    target: np.ndarray
    cam_T_target: np.ndarray
    cameras: tuple
    targets: tuple = (DEFAULT_TARGET,)
    sources: tuple | None = field(default=None, repr=False)

    def __post_init__(self):
        st, ca, ta = (np.asarray(getattr(self, f)) for f in ("station", "camera", "target"))
        m = len(st)
        for f, a, hi in (("station", st, None), ("camera", ca, len(self.cameras)), ("target", ta, len(self.targets))):
            if a.shape != (m,) or (m and (not np.issubdtype(a.dtype, np.integer) or a.min() < 0
                                          or (hi is not None and a.max() >= hi))):
                raise HandEyeError(f"observations: {f} must be {m} integer indices in [0, {hi or 'N'})")
            object.__setattr__(self, f, a.astype(np.intp))
        cams = tuple(_name(c, "camera name") for c in self.cameras)
        tgts = tuple(_name(t, "target name") for t in self.targets)
        for what, names in (("camera", cams), ("target", tgts)):
            if len(set(names)) != len(names):
                raise OptionError(f"{what} names must differ, got {list(names)}")
        if set(cams) & set(tgts):
            raise OptionError(f"a camera and a target share the name {sorted(set(cams) & set(tgts))[0]!r}")
        object.__setattr__(self, "cameras", cams)
        object.__setattr__(self, "targets", tgts)
        try:
            C = se3.check_poses(self.cam_T_target, "cam_T_target")
        except PoseError as e:
            if isinstance(e.index, int) and e.index < m:
                raise PoseError("cam_T_target", e.index, f"{self.where(e.index)}: {e.defect}") from None
            raise
        if C.shape != (m, 4, 4):
            raise HandEyeError(f"observations: cam_T_target must have shape ({m}, 4, 4), got {C.shape}")
        object.__setattr__(self, "cam_T_target", C)
        key = (self.station * len(cams) + self.camera) * len(tgts) + self.target
        uniq, first, count = np.unique(key, return_index=True, return_counts=True)
        if (count > 1).any():
            o = int(np.flatnonzero(key == uniq[np.argmax(count > 1)])[1])
            raise HandEyeError(f"{self.where(o)}: camera {cams[self.camera[o]]!r} sees target "
                               f"{tgts[self.target[o]]!r} twice at station {self.station[o]}")

    def where(self, o: int) -> str:
        """Where observation ``o`` came from, for messages."""
        if self.sources is not None:
            return str(self.sources[o])
        return f"camera {self.cameras[self.camera[o]]!r}, target {self.targets[self.target[o]]!r}, " \
               f"station {int(self.station[o])}"

    @classmethod
    def from_stacks(cls, cam_T_target: Mapping, *, orthonormalize: bool = False) -> "Observations":
        """From one ``(N, 4, 4)`` stack per camera (``{"left": C_left, ...}``, one target) or per
        (camera, target) pair (``{("left", "board_a"): C, ...}``); a station a camera did not see
        its target from is a row of NaN.  Cameras and targets keep the order of first mention."""
        if not isinstance(cam_T_target, Mapping) or not cam_T_target:
            raise HandEyeError("cam_T_target: give a mapping from camera name (or (camera, target)) to an "
                               "(N, 4, 4) stack of poses, NaN rows where the camera did not see the target")
        cams, tgts, parts, n = [], [], [], None
        for key, stack in cam_T_target.items():
            cam, tgt = (key, DEFAULT_TARGET) if isinstance(key, str) else tuple(key) if \
                isinstance(key, tuple) and len(key) == 2 else (None, None)
            if cam is None:
                raise OptionError(f"cam_T_target key {key!r}: a camera name or a (camera, target) pair")
            C = np.asarray(stack, dtype=float)
            if C.ndim != 3 or C.shape[1:] != (4, 4):
                raise HandEyeError(f"cam_T_target[{key!r}]: expected (N, 4, 4), got {C.shape}")
            if n is not None and len(C) != n:
                raise HandEyeError(f"cam_T_target[{key!r}]: {len(C)} stations, the others have {n}")
            n = len(C)
            seen = ~np.isnan(C).all(axis=(1, 2))
            full = C.copy()
            full[~seen] = np.eye(4)
            name = f"cam_T_target[{key!r}]"
            full = se3.check_poses(full, name, orthonormalize=orthonormalize)
            cams += [cam] if cam not in cams else []
            tgts += [tgt] if tgt not in tgts else []
            st = np.flatnonzero(seen)
            parts.append((st, cams.index(cam), tgts.index(tgt), full[st]))
        return cls(station=np.concatenate([p[0] for p in parts]),
                   camera=np.concatenate([np.full(len(p[0]), p[1]) for p in parts]),
                   target=np.concatenate([np.full(len(p[0]), p[2]) for p in parts]),
                   cam_T_target=np.concatenate([p[3] for p in parts]), cameras=tuple(cams), targets=tuple(tgts))

    def select(self, mask) -> "Observations":
        """The observations ``mask`` (names kept)."""
        mask = np.asarray(mask)
        return Observations(self.station[mask], self.camera[mask], self.target[mask], self.cam_T_target[mask],
                            self.cameras, self.targets,
                            None if self.sources is None else tuple(np.asarray(self.sources, object)[mask]))

    def counts(self) -> np.ndarray:
        """``(K, T)``: how many stations each camera sees each target at."""
        out = np.zeros((len(self.cameras), len(self.targets)), int)
        np.add.at(out, (self.camera, self.target), 1)
        return out


def _as_observations(cam_T_target, cameras, orthonormalize) -> Observations:
    if isinstance(cam_T_target, Observations):
        if cameras is not None:
            raise OptionError("cameras= names the stacks of a mapping or array; Observations carry their names")
        return cam_T_target
    if isinstance(cam_T_target, Mapping):
        if cameras is not None:
            raise OptionError("cameras=: the mapping's keys already name the cameras")
        return Observations.from_stacks(cam_T_target, orthonormalize=orthonormalize)
    C = np.asarray(cam_T_target, dtype=float)
    if C.ndim != 4 or C.shape[2:] != (4, 4):
        raise HandEyeError(f"cam_T_target: expected a mapping camera -> (N, 4, 4), Observations, or a (K, N, 4, 4) "
                           f"array; got shape {C.shape}")
    names = [f"cam{k}" for k in range(len(C))] if cameras is None else list(cameras)
    if len(names) != len(C):
        raise OptionError(f"cameras: {len(names)} names for {len(C)} cameras")
    return Observations.from_stacks(dict(zip(names, C)), orthonormalize=orthonormalize)


def relative_jacobian(Ta: np.ndarray, Tb: np.ndarray) -> np.ndarray:
    """``(6, 12)`` Jacobian of ``Y = inv(Ta) Tb`` with respect to ``[dtheta_a, dt_a, dtheta_b, dt_b]``.

    With ``R <- Exp(dtheta) R``, ``t <- t + dt`` on both inputs and on ``Y`` (in Y's parent frame,
    the frame of ``a``): ``dtheta_Y = R_a^T (dtheta_b - dtheta_a)``,
    ``dt_Y = R_a^T (dt_b - dt_a) + R_a^T [t_b - t_a]x dtheta_a``.
    """
    Rt = Ta[:3, :3].T
    J = np.zeros((6, 12))
    J[:3, 0:3], J[:3, 6:9] = -Rt, Rt
    J[3:, 0:3] = Rt @ se3.skew(Tb[:3, 3] - Ta[:3, 3])
    J[3:, 3:6], J[3:, 9:12] = -Rt, Rt
    return J


@dataclass
class RigCalibration:
    """Result of :func:`calibrate_rig`.

    ``X[name]`` / ``Z[name]`` are the per-camera hand-eye transforms and per-target poses (frames in
    :attr:`frames`); ``covariance`` is the joint ``(6K + 6T)`` covariance in the order
    ``[X of cameras..., Z of targets...]``, each block ``[dtheta, dt]``; :meth:`relative` gives any
    camera-to-camera or target-to-target transform with its covariance.
    """

    setup: str
    cameras: tuple
    targets: tuple
    X: dict
    Z: dict
    covariance: np.ndarray
    dof: dict                                 # per name: (rotation, translation) effective dof
    noise: dict
    noise_estimated: bool
    n_stations: int
    observations: Observations
    base_T_gripper: np.ndarray = field(repr=False, default=None)
    residual_rot_deg: np.ndarray = field(repr=False, default=None)     # (M,) per observation
    residual_trans_mm: np.ndarray = field(repr=False, default=None)
    initial: dict = field(default_factory=dict, repr=False)          # closed forms: {"X": {...}, "Z": {...}}
    converged: bool = True
    n_iterations: int = 0
    warnings: list = field(default_factory=list)
    parent_frame: str | None = None           # X's parent frame name (e.g. tool0), else the role name
    #: Failed plausibility checks, per camera: ``{"check", "camera", "reason"}`` (poor fit, units).
    implausible: list = field(default_factory=list)
    dof_terms: tuple | None = field(default=None, repr=False)     # for the dof of derived transforms
    #: With ``estimate_scale``: the sensor scale of every (camera, target) pair, ``{(camera, target): s}``
    #: (its translations times ``s`` are metric), and its standard deviation.
    scale: dict | None = None
    scale_std: dict | None = None
    scale_dof: dict | None = None             # the effective dof of each scale's variance (Satterthwaite)
    #: The scale check of every (camera, target) pair (without ``estimate_scale``): a list of
    #: :func:`handeye.diagnostics.scale_check` dicts with ``camera`` and ``target``.
    scale_check: list = field(default_factory=list)
    #: The joint covariance including the scales (``estimate_scale``), for derived dof.
    covariance_full: np.ndarray | None = field(default=None, repr=False)
    #: ``robust=True``: the observations rejected, ``{"camera", "target", "station", "kind",
    #: "reason", "source"}`` (``station`` 0-based into the robot poses; ``observations`` holds the
    #: kept ones), else None.
    rejected: list | None = None
    _derived: dict = field(default_factory=dict, repr=False)

    def _index(self, name: str) -> tuple[str, int]:
        if name in self.cameras:
            return "X", self.cameras.index(name)
        if name in self.targets:
            return "Z", len(self.cameras) + self.targets.index(name)
        raise OptionError(f"{name!r} is neither a camera ({', '.join(self.cameras)}) nor a target "
                          f"({', '.join(self.targets)})")

    def frames(self, name: str) -> tuple[str, str]:
        """``(parent, child)`` frames of a camera's X or a target's Z."""
        which, _ = self._index(name)
        parent = FRAMES[self.setup][which][0]
        if which == "X" and self.parent_frame:
            parent = self.parent_frame
        return parent, name

    def covariance_of(self, name: str) -> np.ndarray:
        """6x6 covariance of camera ``name``'s X or target ``name``'s Z, ``[dtheta, dt]``."""
        _, b = self._index(name)
        return self.covariance[6 * b:6 * b + 6, 6 * b:6 * b + 6]

    def relative(self, a: str, b: str) -> tuple[np.ndarray, np.ndarray, tuple]:
        """``a_T_b`` between two cameras (or two targets), its 6x6 covariance ``[dtheta, dt]`` in
        frame ``a``, and the effective dof ``(rotation, translation)`` of its variance."""
        from .refinement.joint import derived_dof

        (wa, ia), (wb, ib) = self._index(a), self._index(b)
        if wa != wb or a == b:
            raise OptionError(f"relative({a!r}, {b!r}): give two different cameras or two different targets")
        Ta, Tb = (self.X if wa == "X" else self.Z)[a], (self.X if wa == "X" else self.Z)[b]
        full = self.covariance if self.covariance_full is None else self.covariance_full
        L = np.zeros((6, full.shape[0]))
        Jr = relative_jacobian(Ta, Tb)
        L[:, 6 * ia:6 * ia + 6], L[:, 6 * ib:6 * ib + 6] = Jr[:, :6], Jr[:, 6:]
        cov = L @ full @ L.T
        key = (a, b)
        if key not in self._derived:
            self._derived[key] = tuple(derived_dof(L[h:h + 3], full, self.dof_terms) for h in (0, 3))
        return se3.inv(Ta) @ Tb, 0.5 * (cov + cov.T), self._derived[key]

    def scale_of(self, camera: str, target: str | None = None) -> tuple[float, float]:
        """The estimated sensor scale of ``camera`` seeing ``target`` (default: the one target it
        sees) and its standard deviation (``estimate_scale=True``)."""
        if self.scale is None:
            raise OptionError("the scales were not estimated (calibrate_rig(..., estimate_scale=True)); the scale "
                              "check of every camera is in .scale_check")
        keys = [k for k in self.scale if k[0] == camera and (target is None or k[1] == target)]
        if len(keys) != 1:
            seen = [k[1] for k in self.scale if k[0] == camera]
            raise OptionError(f"scale_of({camera!r}, {target!r}): camera {camera!r} sees "
                              f"{', '.join(map(repr, seen)) or 'no target'}; name one target")
        return self.scale[keys[0]], self.scale_std[keys[0]]

    def stations_of(self, camera: str) -> np.ndarray:
        """The stations at which ``camera`` saw any target."""
        k = self.cameras.index(camera)
        return np.unique(self.observations.station[self.observations.camera == k])

    def summary(self) -> str:
        """Every camera's X, every target's Z and the camera-to-camera transforms, with 95 % bounds."""
        obs = self.observations
        lines = [f"rig calibration ({self.setup.replace('_', '-')}): {len(self.cameras)} camera(s), "
                 f"{len(self.targets)} target(s), {self.n_stations} stations, {len(obs.station)} observations; joint "
                 f"maximum-likelihood refinement {'converged' if self.converged else 'NOT converged'} in "
                 f"{self.n_iterations} iterations"]

        def pose_line(label, T, cov, dof):
            u = uncertainty(T, cov, 0.95, dof)
            d = describe_pose(T)
            return (f"  {label}: t = [{', '.join(f'{v:.5f}' for v in d['translation_m'])}] m, q (x, y, z, w) = "
                    f"[{', '.join(f'{v:.5f}' for v in d['quaternion_xyzw'])}]; 95 % bound "
                    f"{u['bound_rotation_deg']:.3f} deg, {u['bound_translation_mm']:.2f} mm")

        for k, cam in enumerate(self.cameras):
            p, c = self.frames(cam)
            m = obs.camera == k
            rr = np.sqrt(np.mean(self.residual_rot_deg[m] ** 2))
            tr = np.sqrt(np.mean(self.residual_trans_mm[m] ** 2))
            lines.append(pose_line(f"camera {cam}: {p}_T_{c}", self.X[cam], self.covariance_of(cam), self.dof[cam]))
            lines.append(f"    seen at {len(self.stations_of(cam))} stations; residuals {rr:.3f} deg / {tr:.3f} mm rms")
        for t in self.targets:
            p, c = self.frames(t)
            lines.append(pose_line(f"target {t}: {p}_T_{c}", self.Z[t], self.covariance_of(t), self.dof[t]))
        for names in (self.cameras, self.targets):
            for b in names[1:]:
                T, cov, dof = self.relative(names[0], b)
                lines.append(pose_line(f"{names[0]}_T_{b}", T, cov, dof))
        for (cam, tgt), v in (self.scale or {}).items():
            lines.append(f"  sensor scale of camera {cam}" + (f" (target {tgt})" if len(self.targets) > 1 else "")
                         + f": {v:.6f} +- {self.scale_std[(cam, tgt)]:.6f} (1 sigma; its translations times this "
                         "are metric)")
        lines.append("  (bounds: 95 % of the rotation angle / translation distance error; covariances "
                     "[dtheta, dt], R_true = Exp(dtheta) R_est, in the parent frame)")
        lines += ["  " + s for s in noise_lines(self.noise, self.noise_estimated, self.n_stations)]
        if not self.noise_estimated:
            lines.append("  noise: given")
        if self.rejected is not None:
            lines.append(f"  robust: {len(self.rejected)} observation(s) rejected")
            lines += [f"    camera {r['camera']}" + (f" (target {r['target']})" if len(self.targets) > 1 else "")
                      + f", station {r['station'] + 1}: {r['reason']}" for r in self.rejected]
        lines += [f"  warning: {w}" for w in self.warnings]
        return "\n".join(lines)


def _closed_form(P, obs: Observations, k: int, method: str) -> tuple:
    """Closed-form X_k (and Z of its most-seen target) on the stations where camera k sees it."""
    from .solve import solve_axzb

    name = obs.cameras[k]
    counts = obs.counts()[k]
    t = int(np.argmax(counts))
    if counts[t] < MIN_STATIONS:
        seen = ", ".join(f"{obs.targets[j]!r} at {c}" for j, c in enumerate(counts) if c) or "no target at all"
        raise DegenerateMotionError(
            f"camera {name!r} sees no target at {MIN_STATIONS} or more stations ({seen}): its hand-eye transform "
            f"cannot be estimated; record stations where {name!r} sees the target, or leave the camera out",
            "too_few_motions")
    o = np.flatnonzero((obs.camera == k) & (obs.target == t))
    Pk, Ck = P[obs.station[o]], obs.cam_T_target[o]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", diagnostics.NearDegenerateWarning)
        try:
            X, Z = solve_axzb(Pk, se3.inv(Ck), method=method)
        except (DegenerateMotionError, AmbiguousSolutionError) as e:
            e.args = (f"camera {name!r} (target {obs.targets[t]!r}, {len(o)} stations): {e}",)
            raise
    notes = [f"camera {name!r}: {w.message}" for w in caught if issubclass(w.category, diagnostics.NearDegenerateWarning)]
    Zi = Pk @ X @ Ck
    rvec = se3.log_so3(Zi[:, :3, :3] @ Z[:3, :3].T)
    if len(o) > MIN_STATIONS and np.degrees(np.sqrt(np.mean(np.sum(rvec**2, -1)))) <= 1.0:
        test = diagnostics.planarity_test(Pk[:, :3, :3], Ck[:, :3, :3], rvec)
        if not test["determined"]:
            e = diagnostics.degenerate_error(test)
            e.args = (f"camera {name!r} (target {obs.targets[t]!r}, {len(o)} stations): {e}",)
            raise e
    return X, Z, t, notes


def _plausibility(obs: Observations, rot_deg: np.ndarray, trans_mm: np.ndarray) -> list:
    """The single-camera plausibility checks per camera (:func:`handeye.calibration._poor_fit`:
    residuals far beyond any pose noise; camera-target distances implausible for metres)."""
    from .calibration import _poor_fit

    out = []
    for k, name in enumerate(obs.cameras):
        m = obs.camera == k
        dist = float(np.median(np.linalg.norm(obs.cam_T_target[m, :3, 3], axis=-1)))
        if dist > diagnostics.MAX_PLAUSIBLE_M:
            out.append({"check": "units", "camera": name,
                        "reason": f"camera {name!r}: the camera-target distances are implausible for metres (median "
                                  f"{dist:.4g} m): its file is probably in millimetres read as metres"})
        poor = _poor_fit(rot_deg[m], trans_mm[m], obs.cam_T_target[m])
        if poor:
            out.append({"check": "poor_fit", "camera": name, "reason": f"camera {name!r}: {poor}"})
    return out


def _camera_component(name: str, cameras: tuple) -> str:
    """``sensor_rot[1]`` -> ``sensor_rot[right]``."""
    if name.endswith("]") and "[" in name:
        base, k = name[:-1].split("[", 1)
        return f"{base}[{cameras[int(k)]}]"
    return name


def calibrate_rig(base_T_gripper, cam_T_target, *, setup: str = "eye_in_hand", cameras=None, noise="auto",
                  per_camera_noise: bool = False, method: str | None = None, orthonormalize: bool = False,
                  parent_frame: str | None = None, estimate_scale: bool = False, robust: bool = False,
                  seed: int = 0) -> RigCalibration:
    """Calibrate several cameras (and targets) recorded at the same robot stations, jointly.

    Parameters
    ----------
    base_T_gripper : array_like (N, 4, 4)
        Robot forward kinematics per station, metres.
    cam_T_target : Observations, mapping or array
        What the cameras saw: :class:`Observations`; or ``{camera: (N, 4, 4)}`` (one target) or
        ``{(camera, target): (N, 4, 4)}`` with NaN rows where a camera did not see the target; or
        a ``(K, N, 4, 4)`` array (every camera at every station; names from ``cameras``).
    setup : {"eye_in_hand", "eye_to_hand"}
        Eye-in-hand: ``X_k = gripper_T_<camera>``, ``Z_t = base_T_<target>``; eye-to-hand:
        ``X_k = base_T_<camera>``, ``Z_t = gripper_T_<target>``.
    cameras : list of str, optional
        Camera names for an array input (default ``cam0``, ``cam1``...).
    noise : {"auto", "auto5", "diagonal", "isotropic"}, Noise or dict
        The noise model of the refinement, as in :func:`handeye.calibrate` (estimated by REML by
        default); given noise is the same for every camera.
    per_camera_noise : bool
        Estimate the sensor noise of each camera separately (cameras of different quality).
    method : str, optional
        The AX = ZB closed form that starts the refinement (``handeye.solvers.names(kind="axzb")``;
        default Zhuang, Roth & Sudhakar 1994).  The refinement iterates to convergence, so the
        result does not depend on it.
    parent_frame : str, optional
        Name of X's parent frame (e.g. ``tool0`` eye-in-hand), else ``gripper`` / ``base``.
    estimate_scale : bool
        The sensor translations are known only up to scale: estimate one scale per (camera,
        target) pair with the rest (``result.scale``, :meth:`RigCalibration.scale_of`).  Without it
        the scale check runs for every pair (``result.scale_check``): a scale that differs from 1
        beyond its uncertainty and by more than 1 % makes the result implausible, as for one camera.
    robust : bool
        Reject outlier observations first, camera by camera and target by target, with the
        single-camera robust mode (:func:`handeye.calibrate` ``robust=True``, :mod:`handeye.robust`:
        RANSAC over stations, then every station judged against a fit and a noise level from the
        others at a family-wise level of 0.1 %); the joint calibration then uses the observations
        kept.  ``result.rejected`` names each rejected observation and why (flipped target,
        mispaired, inconsistent).  A pair seen at fewer than :data:`handeye.robust.MIN_STATIONS`
        stations is kept whole (too few to tell outliers from inliers), with a warning.
    seed : int
        Seed of the robust mode's sampling.

    Raises
    ------
    DegenerateMotionError
        A camera that sees no target at :data:`MIN_STATIONS` stations, or whose stations do not
        determine its X (named in the message).
    PoseError, HandEyeError, OptionError
        Invalid poses (naming the camera and station), stations out of range, bad options.
    """
    from .noise import as_noise
    from .refinement.joint import refine_joint

    from . import solvers
    from .solve import AXZB_DEFAULT_METHOD

    setup = motions.normalize_setup(setup)
    method = AXZB_DEFAULT_METHOD if method is None else method
    if not isinstance(method, str) or method not in solvers.names(kind="axzb"):
        raise OptionError(f"method: unknown AX = ZB closed form {method!r}; known: "
                          f"{', '.join(solvers.names(kind='axzb'))}")
    for name_, v in (("per_camera_noise", per_camera_noise), ("estimate_scale", estimate_scale),
                     ("robust", robust)):
        if not isinstance(v, (bool, np.bool_)):
            raise OptionError(f"{name_} must be True or False, got {v!r}")
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise OptionError(f"seed must be a non-negative integer, got {seed!r}")
    if not robust and seed != 0:
        raise OptionError(f"seed={seed!r} seeds the sampling of the robust mode and does not apply without "
                          "robust=True: drop seed, or pass robust=True")
    if parent_frame is not None:
        _name(parent_frame, "parent_frame")
    noise = as_noise(noise)
    G = se3.check_poses(base_T_gripper, "base_T_gripper", orthonormalize=orthonormalize)
    if G.ndim != 3:
        raise HandEyeError(f"base_T_gripper must have shape (N, 4, 4), got {G.shape}")
    obs = _as_observations(cam_T_target, cameras, orthonormalize)
    _check_names_off_chain(obs, setup, parent_frame)
    n = len(G)
    if len(obs.station) and obs.station.max() >= n:
        o = int(np.argmax(obs.station))
        raise PoseError("cam_T_target", o, f"{obs.where(o)}: station {int(obs.station[o])} but only {n} robot poses")
    used = np.zeros(n, bool)
    used[obs.station] = True
    if not used.any():
        raise HandEyeError("no camera saw any target")
    notes, rejected = [], None
    if robust:
        obs, rejected, rnotes = _robust_observations(G, obs, setup, noise, int(seed))
        notes += rnotes
    P = motions.robot_poses(G, setup)
    K, T = len(obs.cameras), len(obs.targets)
    X0 = np.zeros((K, 4, 4))
    main = np.zeros(K, int)
    for k in range(K):
        X0[k], _, main[k], nk = _closed_form(P, obs, k, method)
        notes += nk
    key = obs.camera * T + obs.target
    pairs = np.unique(key)
    scale0 = None
    if estimate_scale:
        scale0 = _scale_start(G, obs, X0, main, pairs, setup)
    Z0 = _initial_Z(G, obs, X0, _scaled(obs, key, pairs, scale0), setup)
    args = (P, obs.cam_T_target, obs.station, obs.camera, obs.target)
    rf = refine_joint(*args, X0, Z0, setup=setup, noise=noise, per_camera=bool(per_camera_noise),
                      estimate_scale=bool(estimate_scale), scale0=scale0)
    for key_ in ("sigmas", "sigmas_std"):        # per-camera components named by camera, not index
        if key_ in rf.noise:
            rf.noise[key_] = {_camera_component(k, obs.cameras): v for k, v in rf.noise[key_].items()}
    if not rf.converged:
        notes.append(f"the joint refinement did not converge in {rf.n_iterations} iterations")
    Cs = _scaled(obs, key, pairs, rf.scale)
    Zi = P[obs.station] @ rf.X[obs.camera] @ Cs
    rot, trans = se3.pose_error(Zi, rf.Z[obs.target])
    implausible = _plausibility(obs, rot, trans)
    notes += [b["reason"] for b in implausible]
    checks = [] if estimate_scale else _scale_checks(args, rf, G, obs, X0, main, pairs, setup, noise,
                                                     per_camera_noise, from_fit=not implausible)
    for c in checks:
        if not c["consistent"]:
            implausible.append({"check": "scale", "camera": c["camera"], "reason": c["message"]})
            notes.append(c["message"])
    notes += _shared_target_notes(checks, obs)
    dof = {c: tuple(rf.dof_effective["X"][k]) for k, c in enumerate(obs.cameras)}
    dof.update({t: tuple(rf.dof_effective["Z"][j]) for j, t in enumerate(obs.targets)})
    q = 6 * (K + T)
    scale = scale_std = scale_dof = None
    if estimate_scale:
        names = [(obs.cameras[k], obs.targets[t]) for k, t in rf.scale_pairs]
        scale = {nm: float(v) for nm, v in zip(names, rf.scale)}
        scale_std = {nm: float(np.sqrt(rf.covariance[q + j, q + j])) for j, nm in enumerate(names)}
        scale_dof = {nm: float(v) for nm, v in zip(names, rf.dof_scale)}
    for m in notes:
        warnings.warn(m, diagnostics.NearDegenerateWarning, stacklevel=2)
    return RigCalibration(
        setup=setup, cameras=obs.cameras, targets=obs.targets,
        X={c: rf.X[k] for k, c in enumerate(obs.cameras)}, Z={t: rf.Z[j] for j, t in enumerate(obs.targets)},
        covariance=rf.covariance[:q, :q], dof=dof, noise=rf.noise, noise_estimated=rf.noise_estimated, n_stations=n,
        observations=obs, base_T_gripper=G, residual_rot_deg=rot, residual_trans_mm=trans,
        initial={"X": {c: X0[k] for k, c in enumerate(obs.cameras)}, "Z": {t: Z0[j] for j, t in enumerate(obs.targets)}},
        converged=rf.converged, n_iterations=rf.n_iterations, warnings=list(dict.fromkeys(notes)),
        parent_frame=parent_frame, dof_terms=rf.dof_terms, implausible=implausible,
        scale=scale, scale_std=scale_std, scale_dof=scale_dof, scale_check=checks, rejected=rejected,
        covariance_full=rf.covariance if estimate_scale else None)


def _robust_observations(G, obs: Observations, setup, noise, seed) -> tuple:
    """The single-camera robust mode on every (camera, target) pair's stations
    (:func:`handeye.calibrate` with ``robust=True``: :func:`handeye.robust.select` and
    :func:`handeye.robust.explain`): the observations it keeps, the rejected ones with their
    reasons, and warnings."""
    from . import robust as _robust
    from .calibration import calibrate

    keep = np.ones(len(obs.station), bool)
    rejected, notes = [], []
    for k, cam in enumerate(obs.cameras):
        for t, tgt in enumerate(obs.targets):
            o = np.flatnonzero((obs.camera == k) & (obs.target == t))
            if len(o) == 0:
                continue
            if len(o) < _robust.MIN_STATIONS:
                notes.append(f"robust: camera {cam!r} sees target {tgt!r} at {len(o)} stations, fewer than the "
                             f"{_robust.MIN_STATIONS} needed to tell outliers from inliers: all kept")
                continue
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                try:
                    cal = calibrate(G[obs.station[o]], obs.cam_T_target[o], setup=setup, robust=True, seed=seed,
                                    noise=noise)
                except HandEyeError as e:
                    e.args = (f"robust mode, camera {cam!r} (target {tgt!r}, {len(o)} stations): {e}",)
                    raise
            bad = ~np.asarray(cal.inliers, bool)
            keep[o[bad]] = False
            for r in cal.rejected or []:
                i = o[int(r["station"])]
                rejected.append({"camera": cam, "target": tgt, "station": int(obs.station[i]), "kind": r["kind"],
                                 "reason": r["reason"], "source": obs.where(int(i))})
    return obs.select(keep), rejected, notes


def _initial_Z(G, obs: Observations, X0, C, setup) -> np.ndarray:
    """Every target's pose from the camera that sees it most (:func:`handeye.motions.target_pose`),
    ``C`` the observations' poses (scaled when the scales are estimated)."""
    Z0 = np.zeros((len(obs.targets), 4, 4))
    counts = obs.counts()
    for t in range(len(obs.targets)):
        k = int(np.argmax(counts[:, t]))
        if counts[k, t] == 0:
            raise HandEyeError(f"target {obs.targets[t]!r} is seen by no camera")
        o = np.flatnonzero((obs.camera == k) & (obs.target == t))
        Z0[t] = motions.target_pose(G[obs.station[o]], C[o], X0[k], setup)[0]
    return Z0


def _scaled(obs: Observations, key, pairs, scale) -> np.ndarray:
    """The observations' poses with the translations of each (camera, target) pair times its scale."""
    if scale is None:
        return obs.cam_T_target
    C = obs.cam_T_target.copy()
    C[:, :3, 3] *= np.asarray(scale)[np.searchsorted(pairs, key)][:, None]
    return C


def _scale_start(G, obs: Observations, X0, main, pairs, setup) -> np.ndarray:
    """Starting scales (``estimate_scale``): per (camera, target) pair with 3 or more stations, the
    scale of Shiu & Ahmad's translation equations on its motions
    (:func:`handeye.refinement.solve_translation_and_scale`, as the single-camera path starts),
    else that of the camera's most-seen target; the camera's X translation from its most-seen
    target's equations (the closed form's assumed metric sensor translations)."""
    from .refinement import solve_translation_and_scale

    T = len(obs.targets)
    out = np.ones(len(pairs))
    for j, kt in enumerate(pairs):
        k, t = divmod(int(kt), T)
        o = np.flatnonzero((obs.camera == k) & (obs.target == t))
        if len(o) < MIN_STATIONS:
            continue
        m = motions.build(G[obs.station[o]], obs.cam_T_target[o], setup=setup).explicit()
        try:
            tX, out[j] = solve_translation_and_scale(m.A, m.B, X0[k][:3, :3])
        except DegenerateMotionError as e:
            e.args = (f"camera {obs.cameras[k]!r} (target {obs.targets[t]!r}): {e}",)
            raise
        if t == main[k]:
            X0[k] = se3.make(X0[k][:3, :3], tX)
    for j, kt in enumerate(pairs):
        k, t = divmod(int(kt), T)
        if not np.flatnonzero((obs.camera == k) & (obs.target == t)).size >= MIN_STATIONS:
            out[j] = out[int(np.searchsorted(pairs, k * T + main[k]))]
    return out


def _scale_checks(args, rf, G, obs: Observations, X0, main, pairs, setup, noise, per_camera_noise,
                  from_fit: bool = True) -> list:
    """The single-camera scale check (:func:`handeye.calibration.scale_verdict`: the maximum-likelihood
    scale with X and Z, the jackknife guard under 10 stations, :func:`handeye.diagnostics.scale_check`'s
    thresholds) for every (camera, target) pair: the joint model refitted with one scale per pair
    free, started from the fit and its noise estimate, as for one camera; when the fit is already
    implausible (poor fit, units), from the closed forms with their scales (:func:`_scale_start`:
    a camera whose file is in millimetres is then found at scale 1000 rather than lost)."""
    from .calibration import SCALE_JACKKNIFE_BELOW, scale_verdict
    from .refinement.joint import refine_joint

    K, T = len(obs.cameras), len(obs.targets)
    key = obs.camera * T + obs.target
    try:
        if from_fit:
            X1, Z1, s0 = rf.X, rf.Z, None
        else:
            X1 = X0.copy()
            s0 = _scale_start(G, obs, X1, main, pairs, setup)
            Z1 = _initial_Z(G, obs, X1, _scaled(obs, key, pairs, s0), setup)
        rs = refine_joint(*args, X1, Z1, setup=setup, noise=noise, per_camera=bool(per_camera_noise),
                          estimate_scale=True, scale0=s0, theta0=(rf.kind, rf.theta) if rf.noise_estimated else None)
    except HandEyeError as e:
        return [{"camera": c, "target": None, "scale": None, "consistent": True,
                 "method": f"not determined: {e}"} for c in obs.cameras]
    q = 6 * (K + T)
    out = []
    for j, (k, t) in enumerate(rs.scale_pairs):
        o = np.flatnonzero((obs.camera == k) & (obs.target == t))
        n = len(o)
        mo = None
        if rs.noise_estimated and MIN_STATIONS < n < SCALE_JACKKNIFE_BELOW:
            mo = motions.build(G[obs.station[o]], obs.cam_T_target[o], setup=setup)
        dof = rs.dof_scale[j] if rs.noise_estimated else None
        try:
            v = scale_verdict(float(rs.scale[j]), float(np.sqrt(rs.covariance[q + j, q + j])), dof,
                              noise_estimated=rs.noise_estimated, motions=mo, R_X=rf.X[k][:3, :3], n=n)
        except HandEyeError as e:
            v = {"scale": None, "consistent": True, "method": f"not determined: {e}"}
        cam, tgt = obs.cameras[k], obs.targets[t]
        v = {"camera": cam, "target": tgt, "n_stations": n, **v}
        if "message" in v:
            v["message"] = f"camera {cam!r}" + (f" (target {tgt!r})" if T > 1 else "") + ": " + v["message"]
        out.append(v)
    return out


def _shared_target_notes(checks: list, obs: Observations) -> list:
    """A target whose every camera (two or more) fails the scale check the same way: its size is
    the likely cause (a camera's and a target's share of a pair's scale are not separable; that
    all cameras agree points at what they share)."""
    notes = []
    for tgt in obs.targets:
        cs = [c for c in checks if c["target"] == tgt and c.get("scale") is not None]
        if len(cs) >= 2 and all(not c["consistent"] for c in cs) and len({c["scale"] > 1 for c in cs}) == 1:
            cams = ", ".join(c["camera"] for c in cs)
            scales = ", ".join(f"{c['scale']:.4f}" for c in cs)
            notes.append(f"every camera that sees target {tgt!r} ({cams}) finds its translations "
                         f"{'longer' if cs[0]['scale'] > 1 else 'shorter'} than the robot's (scales {scales}): "
                         "the target's square or tag size is the likely cause, not one camera's intrinsics")
    return notes
