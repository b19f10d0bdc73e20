"""Sweeps of one parameter (Tsai & Lenz's guidelines, measured) and their station sets."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import motions, se3
from ..solve import DEFAULT_METHOD
from ..errors import DegenerateMotionError, HandEyeError
from .batch import REDUCED_METHOD
from .montecarlo import sensitivity
from .noise import as_noise, NoiseModel


#: Kinds of sweep: parameter, unit, description.
SWEEPS = {
    "noise": ("noise scale", "x", "every sigma of the noise model multiplied by the value"),
    "stations": ("stations", "", "the first n stations of one look-at station set (nested subsets)"),
    "angle": ("motion angle", "deg", "every motion rotates by the value, about widely spread axes"),
    "axes": ("angle between axes", "deg", "motions alternate between two axes separated by the value"),
    "distance": ("camera-target distance", "m", "the camera orbits the target at the value"),
}


#: Default X (gripper_T_cam) and Z (base_T_target) of the sweeps when none are given.
DEFAULT_X = se3.make(se3.rot([1.0, 2.0, 3.0], np.radians(30.0)), [0.05, -0.03, 0.10])


DEFAULT_Z = se3.make(se3.rot([1.0, 0.0, 0.0], np.pi), [0.60, 0.0, 0.0])


def spread_axes(n: int) -> np.ndarray:
    """``n`` unit axes spread evenly over the upper hemisphere (Fibonacci), ``(n, 3)``.

    A hemisphere, because anti-parallel axes count as parallel for Lemma 2.
    """
    k = np.arange(n) + 0.5
    z = 1.0 - k / n
    phi = np.pi * (3.0 - np.sqrt(5.0)) * k
    r = np.sqrt(1.0 - z**2)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], -1)


def orbit_stations(angles_rad, axes, *, distance: float = 0.5, X=None, Z=None,
                   setup: str = "eye_in_hand") -> tuple[np.ndarray, np.ndarray]:
    """Stations with controlled motions: ``(base_T_gripper, cam_T_target)``, ``(M + 1, 4, 4)``.

    Station 0 has the camera at ``distance`` on the target's normal, on its printed side (the
    target's ``-z`` side, OpenCV's convention), looking at its centre;
    station k is station 0 rotated by ``angles_rad[k-1]`` about ``axes[k-1]`` through the
    target centre (target frame).  With ``pairing="reference"`` every motion then has exactly
    the given angle, and its axis is the given axis seen from the camera of station 0.  The
    target is not required to stay in front of the camera (a numerical study of the geometry,
    as in Shiu & Ahmad's reply).
    """
    setup = motions.normalize_setup(setup)
    from ..simulate import look_at

    X = DEFAULT_X if X is None else np.asarray(X, float)
    Z = DEFAULT_Z if Z is None else np.asarray(Z, float)
    angles = np.atleast_1d(np.asarray(angles_rad, float))
    axes = np.broadcast_to(np.asarray(axes, float), angles.shape + (3,))
    # target_T_cam: the camera on the printed side of the board (target -z; z points into the board)
    P0 = look_at(np.array([[0.0, 0.0, -float(distance)]]), np.zeros((1, 3)), np.zeros(1))[0]
    P = np.concatenate([P0[None], se3.make(se3.rot(axes, angles), np.zeros(3)) @ P0])
    C = se3.inv(P)
    # P_i X C_i = Z with P_i = Z target_T_cam X^-1: the robot side, whose pose is robot_poses of it
    G = motions.robot_poses(Z @ P @ se3.inv(X), setup)
    return G, C


@dataclass
class Sweep:
    """Error of X versus one parameter (:func:`sweep`); ``rows`` hold deg / mm statistics."""

    kind: str
    values: list
    rows: list
    method: str
    pairing: str
    trials: int
    noise: NoiseModel
    n_stations: int | None

    @property
    def description(self) -> str:
        """What the sweep varies, in words (the :data:`SWEEPS` table)."""
        return SWEEPS[self.kind][2]

    @property
    def label(self) -> str:
        name, unit, _ = SWEEPS[self.kind]
        return f"{name} [{unit}]" if unit else name

    def to_dict(self) -> dict:
        return {"sweep": self.kind, "parameter": self.label, "description": SWEEPS[self.kind][2],
                "method": self.method, "pairing": self.pairing, "trials": self.trials,
                "n_stations": self.n_stations, "noise": self.noise.to_dict(), "rows": self.rows}

    def table(self) -> tuple[list, list]:
        """Header and rows for a Markdown table."""
        header = [self.label, "median rot [deg]", "p90 rot [deg]", "median trans [mm]", "p90 trans [mm]",
                  "predicted median rot [deg]", "predicted median trans [mm]"]
        out = []
        for r in self.rows:
            if r.get("degenerate"):
                out.append([r["value"], "degenerate", "-", "-", "-", "-", "-"])
            else:
                out.append([r["value"], r["median_rot_deg"], r["p90_rot_deg"], r["median_trans_mm"],
                            r["p90_trans_mm"], r["predicted_median_rot_deg"], r["predicted_median_trans_mm"]])
        return header, out

    def summary(self) -> str:
        header, rows = self.table()
        fmt = lambda v: f"{v:.4g}" if isinstance(v, float) else str(v)  # noqa: E731
        lines = [f"handeye sweep of {self.label}: {SWEEPS[self.kind][2]}; method {self.method}, "
                 f"{self.pairing} pairing, {self.trials} trials",
                 "  ".join(header)]
        lines += ["  ".join(fmt(v) for v in r) for r in rows]
        return "\n".join(lines)

    def plot(self, path) -> None:
        """Save a two-panel plot (rotation, translation error) as PNG or SVG (by extension),
        atomically (:func:`handeye.io.atomic_write`); see :func:`handeye.study.plots.sweep_plot`.

        Needs matplotlib (``pip install handeye[plot]``); imported only there.
        """
        from .plots import write_sweep_plot

        write_sweep_plot(self, path)

    def plot_bytes(self, fmt: str = "png") -> bytes:
        """The plot of :meth:`plot` as PNG or SVG bytes (to write with other outputs at once)."""
        from .plots import sweep_plot

        return sweep_plot(self, fmt)


def sweep(
    kind: str,
    values,
    *,
    noise,
    base_T_gripper=None,
    X=None,
    Z=None,
    setup: str = "eye_in_hand",
    method: str = DEFAULT_METHOD,
    pairing: str | None = None,
    trials: int = 1000,
    seed: int | None = 0,
    n_stations: int = 10,
    angle_deg: float = 60.0,
    distance: float = 0.5,
    progress: bool | None = None,
    dof: int = 6,
    camera_z: float | None = None,
    camera_yaw: float | None = None,
) -> Sweep:
    """Error of X versus one parameter, by Monte Carlo and first-order prediction.

    Parameters
    ----------
    kind : {"noise", "stations", "angle", "axes", "distance"}
        ``noise``: noise scale factor on the given (or an orbit) station set;
        ``stations``: number of stations, nested subsets of one look-at set
        (:func:`handeye.simulate.stations`) or of ``base_T_gripper``;
        ``angle``: motion rotation angle (deg, up to 180) about ``n_stations - 1`` spread axes;
        ``axes``: angle (deg) between the two axes that the motions alternate between;
        ``distance``: camera-target distance (m).  The last three use :func:`orbit_stations`
        with ``pairing="reference"`` so that each motion is exactly as described.
    values : sequence of float
    noise : NoiseModel or dict
    base_T_gripper : array_like (N, 4, 4), optional
        Station set for ``noise`` and ``stations`` sweeps.
    X, Z : array_like (4, 4), optional
        Assumed transforms (defaults :data:`DEFAULT_X`, :data:`DEFAULT_Z`).
    pairing : str, optional
        Default ``"reference"`` for the orbit sweeps, ``"auto"`` otherwise.
    angle_deg, distance, n_stations
        The fixed parameters of the orbit sweeps.
    dof, camera_z, camera_yaw
        As in :func:`sensitivity`; ``dof=4`` sweeps the noise or the station count of the given
        4-axis robot poses ``base_T_gripper`` (the orbit sweeps rotate about spread axes).
    """
    if kind not in SWEEPS:
        raise HandEyeError(f"unknown sweep {kind!r}; known sweeps: {', '.join(SWEEPS)}")
    noise = as_noise(noise)
    values = [float(v) for v in np.atleast_1d(np.asarray(values, dtype=float))]
    if not values:
        raise HandEyeError("a sweep needs at least one value")
    X = DEFAULT_X if X is None else X
    Z = DEFAULT_Z if Z is None else Z
    orbit = kind in ("angle", "axes", "distance") or (kind == "noise" and base_T_gripper is None)
    if dof == 4 and (orbit or base_T_gripper is None):
        raise HandEyeError(f"a {kind} sweep with dof=4 needs the 4-axis robot's poses (base_T_gripper) and is one of "
                           "noise, stations: the other sweeps rotate the tool about spread axes, which a 4-axis robot "
                           "cannot")
    reduced = ({"dof": 4, "camera_z": camera_z, "camera_yaw": camera_yaw} if dof == 4 else
               {"dof": dof, "camera_z": camera_z, "camera_yaw": camera_yaw})
    pairing = pairing or ("reference" if orbit else "auto")
    M = n_stations - 1
    if kind == "stations":
        if base_T_gripper is None:
            from ..simulate import stations

            G_all = stations(np.random.default_rng(seed), int(max(values)), setup=setup, X=X, Z=Z).base_T_gripper
        else:
            G_all = se3.check_poses(base_T_gripper, "base_T_gripper")
        if max(values) > len(G_all) or min(values) < 3:
            raise HandEyeError(f"station counts must lie in 3..{len(G_all)}, got {values}")
    rows = []
    for v in values:
        nz = noise
        if kind == "noise":
            nz = noise.scaled(v)
            G = base_T_gripper if base_T_gripper is not None else orbit_stations(
                np.full(M, np.radians(angle_deg)), spread_axes(M), distance=distance, X=X, Z=Z, setup=setup)[0]
        elif kind == "stations":
            G = G_all[: int(v)]
        elif kind == "angle":
            G = orbit_stations(np.full(M, np.radians(v)), spread_axes(M), distance=distance, X=X, Z=Z, setup=setup)[0]
        elif kind == "axes":
            phi = np.radians(v)
            ax = np.array([[1.0, 0.0, 0.0], [np.cos(phi), np.sin(phi), 0.0]])[np.arange(M) % 2]
            G = orbit_stations(np.full(M, np.radians(angle_deg)), ax, distance=distance, X=X, Z=Z, setup=setup)[0]
        else:
            if v <= 0:
                raise HandEyeError(f"distance must be > 0, got {v}")
            G = orbit_stations(np.full(M, np.radians(angle_deg)), spread_axes(M), distance=v, X=X, Z=Z, setup=setup)[0]
        try:
            res = sensitivity(G, noise=nz, X=X, Z=Z, setup=setup, method=method, pairing=pairing,
                              trials=trials, seed=seed, influence=False, progress=progress, **reduced)
        except DegenerateMotionError as e:
            rows.append({"value": v, "degenerate": True, "reason": str(e)})
            continue
        p = res.prediction
        mr, mt = p._norm_medians()
        rows.append({"value": v, "degenerate": False,
                     "median_rot_deg": float(np.median(res.rot_deg)), "p90_rot_deg": float(np.percentile(res.rot_deg, 90)),
                     "median_trans_mm": float(np.median(res.trans_mm)), "p90_trans_mm": float(np.percentile(res.trans_mm, 90)),
                     "predicted_median_rot_deg": mr, "predicted_median_trans_mm": mt,
                     "std_rot_deg": res.rot_axis_deg.std(0).tolist(), "std_trans_mm": res.trans_axis_mm.std(0).tolist(),
                     "predicted_std_rot_deg": p.std_rot_deg.tolist(), "predicted_std_trans_mm": p.std_trans_mm.tolist()})
    return Sweep(kind=kind, values=values, rows=rows, method=REDUCED_METHOD if dof == 4 else method,
                 pairing="none (absolute poses)" if dof == 4 else pairing, trials=int(trials),
                 noise=noise, n_stations=None if kind == "stations" else n_stations)
