"""Hand-eye refinement on the reprojection error, with the robot's pose error estimated jointly.

Model
-----
Station ``i`` predicts the target pose in the camera as ``cam_T_target_i = inv(X) H_i Z``,
with ``H_i = inv(G_i)`` eye-in-hand (``X = gripper_T_cam``, ``Z = base_T_target``) and
``H_i = G_i`` eye-to-hand (``X = base_T_cam``, ``Z = gripper_T_target``), ``G_i`` the robot pose
``base_T_gripper`` - the absolute-pose equation ``A X = Z B`` of Zhuang & Roth's robot-world
problem written for the camera.

The robot's forward kinematics are *not* exact (a cobot is off by millimetres).  Each station
carries a correction ``d_i = [e_i, n_i]`` of its robot pose in the pose path's robot-noise
convention (:mod:`handeye.refinement`, :class:`handeye.Noise`): ``R_G -> R_G Exp(e_i)``
(gripper frame), ``t_G -> t_G + n_i`` (base frame), with the Gaussian prior
``e_i ~ N(0, s_r^2 I)``, ``n_i ~ N(0, s_t^2 I)`` - the pose path's isotropic robot components
``robot_rot`` and ``robot_trans``.  With independent pixel noise of variance ``s_p^2`` the
maximum a posteriori estimate of ``(X, Z, [intrinsics], d_1..d_N)`` minimizes::

    sum_points |uv_obs - uv(X, Z, G_i (+) d_i)|^2 / s_p^2 + sum_i (|e_i|^2 / s_r^2 + |n_i|^2 / s_t^2)

(a Gauss-Markov model with the corrections as pseudo-observations of zero).  Levenberg-Marquardt
(Marquardt's diagonal scaling) solves it for fixed variances.  The three variance components
``s_p^2, s_r^2, s_t^2`` are estimated from the data by Foerstner's iteration (Foerstner 1979;
Koch 1999, *Parameter Estimation and Hypothesis Testing in Linear Models*, sec. 3.6.4):
``s_k^2 <- v_k^T v_k / r_k`` with the partial redundancy ``r_k = n_k - tr(N^-1 N_k)`` of group k
(``N`` the normal matrix, ``N_k`` its part from group k), repeated until the components stop
changing.  At its fixed point this is the restricted maximum-likelihood (REML) estimate.  The
covariance of all parameters is ``N^-1``; its X block therefore includes the robot's error
(the corrections are marginalized), ordered ``[dtheta (rad), dt (m)]`` with
``R_true = Exp(dtheta) R_est``, ``t_true = t_est + dt``.  Because the levels are estimated, the
covariance carries Satterthwaite's effective degrees of freedom
``nu = 1 / sum_k (c_k^2 / r_k)``, ``c_k`` the share of component k in the (normalized) variance
of X, for Student-t intervals and F bounds.

Jacobians (left perturbations on X and Z, the robot convention above on G).  For a target point
``p``: ``q = R_Z p + t_Z``, ``w = R_H q + t_H``, ``P = R_X^T (w - t_X)``::

    dP/dtheta_X = R_X^T [w - t_X]_x      dP/dt_X = -R_X^T
    dP/dtheta_Z = -R_X^T R_H [R_Z p]_x   dP/dt_Z = R_X^T R_H
    eye-in-hand:  dP/de = R_X^T [w]_x             dP/dn = -R_X^T R_H
    eye-to-hand:  dP/de = -R_X^T R_H [q]_x         dP/dn = R_X^T

chained with the projection Jacobian of :meth:`Intrinsics.project_jacobian` (and, for the
accumulated rotation correction ``e_i``, with the right Jacobian of SO(3)).  Every residual and
Jacobian is computed for all points of all images at once.

Consistency test
----------------
Per-image PnP (6 free parameters per image) is the unconstrained model; the hand-eye fit with
exact robot poses constrains the N poses to the 12 parameters of X and Z.  Under "robot poses
exact", the extra pixel residual is pixel noise only and
``F = ((SSR_exact - SSR_pnp) / (6 N - 12)) / (SSR_pnp / (2 P - 6 N))`` follows
``F(6 N - 12, 2 P - 6 N)`` (the nested-model F test of a linear hypothesis, Koch 1999 sec. 4.2).
A small p-value says the robot side does not fit at the pixel level, i.e. robot pose error is
present (and is what the corrections estimate).  Each station's robot correction is further
tested against the robot error of the other stations, and each image's own PnP residual against
that of the other images (F tests, Bonferroni-corrected for testing N stations), which names a
single bad robot pose or a single bad image.  A robot pose is named only when its correction is
also beyond the scatter of the other stations' own corrections, coordinate by coordinate
(:func:`_scatter_test`): rendered and real images carry pose errors beyond white pixel noise,
with their own shape, which the pixel model does not predict (on the rendered example exact robot
poses drew two false "robot pose is off" warnings).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import se3
from ..refinement import ascent
from ..refinement.variance import nnls
from ..stats import f as fdist
from ..errors import HandEyeError
from ..motions import robot_poses
from .intrinsics import Intrinsics

#: Significance of the consistency tests (after the Bonferroni correction over stations).
ALPHA = 1e-3
#: An image is named as not fitting only if its own PnP RMS is also this many times the others'
#: and above IMAGE_RMS_FLOOR_PX: corner detectors have view-dependent errors of a few hundredths
#: of a pixel that are significant on clean images but harmless.
IMAGE_RMS_RATIO, IMAGE_RMS_FLOOR_PX = 2.0, 0.3
#: Smallest robot variance relative to its start: below it the component counts as zero.
ROBOT_FLOOR = 1e-12
#: An update of the noise components that raises the REML log-likelihood by less than this (a
#: likelihood ratio of 1 + 1e-6) ends the noise iteration: no ascent that matters is left.
LOGLIK_FLAT = 1e-6
ROBOT_MODELS = ("estimate", "exact")


@dataclass
class ReprojectionFit:
    """Result of :func:`refine_reprojection`.

    Attributes
    ----------
    X, Z : ndarray (4, 4)
    intrinsics : Intrinsics
        Refined if asked, else the input.
    covariance : ndarray (n, n)
        Over ``[X (dtheta, dt), Z (dtheta, dt), intrinsics...]``, robot corrections marginalized.
    cov_X, cov_Z : ndarray (6, 6)
        ``[dtheta (rad), dt (m)]`` blocks.
    sigma_px : float
        Pixel noise (px), estimated or given.
    robot_sigma : (float, float) or None
        Robot pose error per station: rotation (rad) and translation (m) sigmas, estimated or
        given; None when the robot poses were taken as exact.
    robot_corrections : ndarray (N, 6)
        Estimated correction of every robot pose ``[e (rad), n (m)]`` (module docstring).
    dof : float or None
        Effective degrees of freedom of the covariance (None: every level was given).
    variance_components : dict
        Name -> ``{"sigma", "redundancy", "estimated"}`` of the pixel and robot components.
    consistency : dict
        The robot-versus-images F test and its verdict in words (module docstring).
    station_tests, image_tests : list of dict
        Per station: robot-correction and own-PnP F tests (``p`` Bonferroni-corrected).
    residuals_px : ndarray (P, 2)
        Observed minus predicted pixels of every point (through the corrected robot poses).
    residuals_mm : ndarray (P,)
        Each pixel residual scaled to the point's depth (lateral miss in the target, mm).
    image_index : ndarray (P,)
        Which image each point came from.
    rms_px, rms_mm : ndarray (N,)
        Per image, through the corrected robot poses.
    rms_px_exact : ndarray (N,)
        Per image, through X, Z and the robot poses as given (no correction).
    pnp_rms_px : ndarray (N,)
        Per image, each image's own PnP pose at the final intrinsics.
    """

    X: np.ndarray
    Z: np.ndarray
    intrinsics: Intrinsics
    covariance: np.ndarray
    cov_X: np.ndarray
    cov_Z: np.ndarray
    sigma_px: float
    residuals_px: np.ndarray
    residuals_mm: np.ndarray
    image_index: np.ndarray
    rms_px: np.ndarray
    rms_mm: np.ndarray
    iterations: int
    converged: bool
    refined_intrinsics: bool = False
    param_names: list = field(default_factory=list)
    robot_sigma: tuple | None = None
    robot_corrections: np.ndarray | None = None
    robot_model: str = "exact"
    dof: float | None = None
    variance_components: dict = field(default_factory=dict)
    consistency: dict = field(default_factory=dict)
    station_tests: list = field(default_factory=list)
    image_tests: list = field(default_factory=list)
    rms_px_exact: np.ndarray | None = None
    pnp_rms_px: np.ndarray | None = None
    noise_iterations: int = 0

    def summary(self) -> str:
        """A short text: X (m, deg) with its 1-sigma uncertainty, the noise levels and the fit."""
        sd = np.sqrt(np.clip(np.diag(self.cov_X), 0.0, None))
        ang = float(np.degrees(np.linalg.norm(se3.log_so3(self.X[:3, :3]))))
        lines = [f"reprojection refinement of X and Z: {len(self.rms_px)} images, robot poses {self.robot_model}, "
                 f"{'converged' if self.converged else 'NOT converged'} in {self.iterations} iterations",
                 "  X translation [m]: " + " ".join(f"{v: .6f}" for v in self.X[:3, 3])
                 + f", rotation angle {ang:.4f} deg",
                 "  X std rotation [deg]: " + " ".join(f"{v:.4f}" for v in np.degrees(sd[:3]))
                 + ", translation [mm]: " + " ".join(f"{v:.3f}" for v in 1000.0 * sd[3:])
                 + " (1 sigma; covariance order [dtheta (rad), dt (m)], R_true = Exp(dtheta) R_est)",
                 f"  pixel noise {self.sigma_px:.3f} px; reprojection rms per image {np.median(self.rms_px):.3f} px "
                 f"median (max {np.max(self.rms_px):.3f}), {np.median(self.rms_mm):.3f} mm at the target"]
        if self.robot_sigma is not None:
            lines.append(f"  robot pose error per station {np.degrees(self.robot_sigma[0]):.4f} deg / "
                         f"{1000.0 * self.robot_sigma[1]:.3f} mm (1 sigma)")
        if self.consistency.get("verdict"):
            lines.append(f"  {self.consistency['verdict']}")
        return "\n".join(lines)

    @property
    def std_X(self) -> tuple[float, float]:
        """1-sigma rotation (deg) and translation (mm) magnitudes of X."""
        d = np.sqrt(np.clip(np.diag(self.cov_X), 0, None))
        return float(np.degrees(np.linalg.norm(d[:3]))), float(1e3 * np.linalg.norm(d[3:]))

    def corrected_robot_poses(self, base_T_gripper: np.ndarray) -> np.ndarray:
        """The robot poses with the estimated corrections applied."""
        G = np.asarray(base_T_gripper, float)
        if self.robot_corrections is None:
            return G.copy()
        return _correct(G, self.robot_corrections)

    def cam_T_target(self, base_T_gripper: np.ndarray, setup: str) -> np.ndarray:
        """Per-station target poses predicted by X and Z through the robot poses as given."""
        H = robot_poses(base_T_gripper, setup, inverse=True)
        return se3.inv(self.X) @ H @ self.Z

    def noise_description(self) -> dict:
        """The noise model in the pose path's form (``Calibration.noise``)."""
        comps = self.variance_components
        est = [k for k, v in comps.items() if v["estimated"]]
        robot = ("robot poses exact" if self.robot_model == "exact" else
                 "isotropic robot pose error per station (rotation in the gripper frame, translation in the base "
                 "frame), as in the pose path")
        return {"model": f"independent isotropic pixel noise; {robot}",
                "level": ("estimated from the residuals (variance components: " + ", ".join(est) + ")") if est
                else "given",
                **({"dof": float(self.dof)} if self.dof is not None else {}),
                "sigmas": {k: float(v["sigma"]) for k, v in comps.items()},
                "sigma_units": {"pixel": "px", "robot_rot": "rad", "robot_trans": "m"}}

    def to_dict(self) -> dict:
        sx = np.sqrt(np.clip(np.diag(self.cov_X), 0, None))
        sz = np.sqrt(np.clip(np.diag(self.cov_Z), 0, None))
        out = {
            "method": "reprojection (maximum a posteriori under pixel noise and robot pose error)",
            "perturbation": "R_true = Exp(dtheta) R_est, t_true = t_est + dt; order [dtheta (rad) x3, dt (m) x3]",
            "sigma_px": float(self.sigma_px),
            "robot_model": self.robot_model,
            "rms_px": float(np.sqrt(np.mean(np.sum(self.residuals_px**2, -1)))),
            "rms_mm": float(np.sqrt(np.mean(self.residuals_mm**2))),
            "station_numbering": "1-based, in the order of the images used",
            "per_image_rms_px": [float(v) for v in self.rms_px],
            "per_image_rms_mm": [float(v) for v in self.rms_mm],
            "X_std": {"rotation_rad": [float(v) for v in sx[:3]], "translation_m": [float(v) for v in sx[3:]]},
            "Z_std": {"rotation_rad": [float(v) for v in sz[:3]], "translation_m": [float(v) for v in sz[3:]]},
            "X_covariance": [[float(v) for v in r] for r in self.cov_X],
            "Z_covariance": [[float(v) for v in r] for r in self.cov_Z],
            "iterations": self.iterations,
            "noise_iterations": self.noise_iterations,
            "converged": self.converged,
            "refined_intrinsics": self.refined_intrinsics,
            "intrinsics": self.intrinsics.to_dict(),
            "variance_components": {k: {kk: (float(vv) if not isinstance(vv, bool) else vv) for kk, vv in v.items()}
                                    for k, v in self.variance_components.items()},
            "consistency": self.consistency,
        }
        if self.rms_px_exact is not None:
            out["per_image_rms_px_robot_as_given"] = [float(v) for v in self.rms_px_exact]
        if self.pnp_rms_px is not None:
            out["per_image_pnp_rms_px"] = [float(v) for v in self.pnp_rms_px]
        if self.robot_corrections is not None:
            c = self.robot_corrections
            out["robot_corrections"] = {
                "definition": "estimated correction of each robot pose: R_G -> R_G Exp(e) (gripper frame), "
                              "t_G -> t_G + n (base frame)",
                "rotation_deg": [float(v) for v in np.degrees(np.linalg.norm(c[:, :3], axis=1))],
                "translation_mm": [float(v) for v in 1e3 * np.linalg.norm(c[:, 3:], axis=1)],
            }
        if self.station_tests:
            out["station_tests"] = self.station_tests
        if self.image_tests:
            out["image_tests"] = self.image_tests
        return out


def _correct(G: np.ndarray, d: np.ndarray) -> np.ndarray:
    """``G (+) d``: ``R_G Exp(e)``, ``t_G + n`` (the robot noise convention of handeye.refinement)."""
    out = G.copy()
    out[:, :3, :3] = G[:, :3, :3] @ se3.exp_so3(d[:, :3])
    out[:, :3, 3] = G[:, :3, 3] + d[:, 3:]
    return out


def _stack(detections):
    obj = np.concatenate([d.object_points for d in detections])
    uv = np.concatenate([d.image_points for d in detections])
    idx = np.concatenate([np.full(len(d), k) for k, d in enumerate(detections)])
    return obj, uv, idx


def reprojection_jacobian(X, Z, H, intr: Intrinsics, obj, idx, *, with_intrinsics: bool = False,
                          robot: str | None = None):
    """Predicted pixels ``(P, 2)``, Jacobian ``(P, 2, 12 [+ 4 + n_dist])`` and depths ``(P,)``.

    ``H`` is ``(N, 4, 4)`` (see module docstring), ``obj`` the ``(P, 3)`` target points and
    ``idx`` the ``(P,)`` station of each.  With ``robot`` (the setup), also the Jacobian
    ``(P, 2, 6)`` of each point's pixels with respect to its station's robot pose perturbation
    ``[e, n]`` (right of ``R_G``, added to ``t_G``), returned fourth.
    """
    Rx, tx, Rz, tz = X[:3, :3], X[:3, 3], Z[:3, :3], Z[:3, 3]
    RH, tH = H[idx, :3, :3], H[idx, :3, 3]
    Rzp = obj @ Rz.T
    q = Rzp + tz
    w = np.einsum("pij,pj->pi", RH, q) + tH
    d = w - tx
    P = d @ Rx                                    # rows: R_X^T d
    uv, J_P, J_K = intr.project_jacobian(P)
    RxT = Rx.T
    A = RxT @ RH                                  # (P, 3, 3) = R_X^T R_H
    dP = np.concatenate([
        RxT @ se3.skew(d),                        # dtheta_X
        np.broadcast_to(-RxT, d.shape + (3,)),    # dt_X
        -A @ se3.skew(Rzp),                       # dtheta_Z
        A,                                        # dt_Z
    ], -1)
    J = J_P @ dP
    if with_intrinsics:
        J = np.concatenate([J, J_K], -1)
    if robot is None:
        return uv, J, P[:, 2]
    if robot == "eye_in_hand":
        dG = np.concatenate([RxT @ se3.skew(w), -A], -1)
    else:
        dG = np.concatenate([-A @ se3.skew(q), np.broadcast_to(RxT, d.shape + (3,))], -1)
    return uv, J, P[:, 2], J_P @ dG


def _pnp_residuals(obj, uv_obs, idx, intr: Intrinsics, C0: np.ndarray, iterations: int = 30):
    """Each image's own pose by Gauss-Newton on its pixels (all images at once); returns the
    poses ``(N, 4, 4)`` and pixel residuals ``(P, 2)``."""
    C = np.array(C0, float)
    n = len(C)
    for _ in range(iterations):
        Rp = np.einsum("pij,pj->pi", C[idx, :3, :3], obj)
        uv, J_P, _ = intr.project_jacobian(Rp + C[idx, :3, 3])
        J = J_P @ np.concatenate([-se3.skew(Rp), np.broadcast_to(np.eye(3), Rp.shape + (3,))], -1)
        r = uv_obs - uv
        JtJ = np.zeros((n, 6, 6))
        Jtr = np.zeros((n, 6))
        np.add.at(JtJ, idx, np.swapaxes(J, -1, -2) @ J)
        np.add.at(Jtr, idx, np.einsum("pki,pk->pi", J, r))
        step = np.linalg.solve(JtJ + 1e-12 * np.eye(6), Jtr[:, :, None])[:, :, 0]
        C[:, :3, :3] = se3.exp_so3(step[:, :3]) @ C[:, :3, :3]
        C[:, :3, 3] += step[:, 3:]
        if np.abs(step).max() < 1e-12:
            break
    Rp = np.einsum("pij,pj->pi", C[idx, :3, :3], obj)
    uv = intr.project_jacobian(Rp + C[idx, :3, 3], jacobians=False)[0]
    return C, uv_obs - uv


def _robot_prior(robot_noise, n: int):
    """The robot model: ("estimate" | "exact" | given sigmas (rot rad, trans m))."""
    from ..noise import Noise, as_noise

    if isinstance(robot_noise, dict):
        robot_noise = as_noise(robot_noise, what="robot_noise")
    if isinstance(robot_noise, Noise):
        Cg, _ = robot_noise.covariances(n)
        d = np.diagonal(Cg, axis1=1, axis2=2)
        off = Cg - d[:, :, None] * np.eye(6)
        if np.abs(off).max() > 0 or np.ptp(d[:, :3]) > 1e-15 * d.max() or np.ptp(d[:, 3:]) > 1e-15 * d.max():
            raise HandEyeError("the image path takes robot noise as one rotation and one translation sigma "
                               "(isotropic, the same for every station): give robot_rot and robot_trans")
        sr, st = float(np.sqrt(d[0, 0])), float(np.sqrt(d[0, 3]))
        if sr == 0 and st == 0:
            return "exact", None
        if sr <= 0 or st <= 0:
            raise HandEyeError("give both robot_rot and robot_trans > 0 (or none: robot poses exact)")
        return "given", (sr, st)
    if robot_noise not in ROBOT_MODELS:
        raise HandEyeError(f"robot_noise must be one of {ROBOT_MODELS} or a handeye.Noise, got {robot_noise!r}")
    return robot_noise, None


def refine_reprojection(
    base_T_gripper,
    detections,
    intrinsics: Intrinsics,
    X0,
    Z0,
    *,
    setup: str = "eye_in_hand",
    refine_intrinsics: bool = False,
    pixel_sigma: float | None = None,
    robot_noise="estimate",
    max_iterations: int = 100,
    tol: float = 1e-10,
    noise_tol: float = 1e-4,
    max_noise_iterations: int = 200,
    station_tests_on: bool = True,
) -> ReprojectionFit:
    """Refine X and Z (and optionally the intrinsics) on the pixels of every image, estimating
    the robot's pose error jointly (module docstring).

    Parameters
    ----------
    base_T_gripper : array_like (N, 4, 4)
        Robot poses of the stations whose images were accepted, metres.
    detections : sequence of N :class:`~handeye.vision.targets.Detection`
    intrinsics : Intrinsics
    X0, Z0 : array_like (4, 4)
        Initial estimate, e.g. from :func:`handeye.calibrate` on the PnP poses.
    setup : {"eye_in_hand", "eye_to_hand"}
    refine_intrinsics : bool
        Also estimate ``fx, fy, cx, cy`` and the distortion coefficients.
    pixel_sigma : float, optional
        Known pixel noise (px); estimated from the residuals if None.
    robot_noise : "estimate" (default), "exact", or a :class:`handeye.Noise` (or dict)
        ``"estimate"``: per-station robot pose corrections with isotropic rotation and
        translation variances estimated from the data; ``"exact"``: robot poses taken as exact
        (the model of plain hand-eye reprojection refinement); a ``Noise`` with ``robot_rot``
        (rad) and ``robot_trans`` (m): the robot's error is known.
    station_tests_on : bool
        Test the stations most likely to carry a gross robot pose error, each against a fit
        without it (``station_tests``); off inside those fits.

    Raises
    ------
    HandEyeError
        Mismatched inputs, or a singular problem (the motions do not determine X and Z).
    """
    G = se3.check_poses(base_T_gripper, "base_T_gripper")
    if len(G) != len(detections):
        raise HandEyeError(f"{len(G)} robot poses for {len(detections)} detections; one per station is needed")
    n = len(G)
    if n < 3:
        raise HandEyeError(f"reprojection refinement needs at least 3 stations, got {n}")
    model, given_robot = _robot_prior(robot_noise, n)
    obj, uv_obs, idx = _stack(detections)
    X, Z = np.array(X0, dtype=float), np.array(Z0, dtype=float)
    intr = intrinsics
    k_int = intr.params.size if refine_intrinsics else 0
    g = 12 + k_int                                # global parameters
    cols = g + 6 * idx[:, None] + np.arange(6)    # (P, 6) columns of each point's robot correction
    ar = np.arange(len(idx))

    def evaluate(X, Z, intr, D, with_robot):
        H = robot_poses(_correct(G, D) if D is not None else G, setup, inverse=True)
        out = reprojection_jacobian(X, Z, H, intr, obj, idx, with_intrinsics=refine_intrinsics,
                                    robot=setup if with_robot else None)
        r = uv_obs - out[0]
        if not with_robot:
            return r, out[1], out[2]
        Jr = se3.right_jacobian_so3(D[:, :3])[idx]                       # accumulated rotation corrections
        JG = np.concatenate([out[3][:, :, :3] @ Jr, out[3][:, :, 3:]], -1)
        J = np.zeros((len(idx), 2, g + 6 * n))
        J[:, :, :g] = out[1]
        for j in range(6):
            J[ar, :, cols[:, j]] = JG[:, :, j]
        return r, J, out[2]

    def lm(X, Z, intr, D, wp, wr, wt, with_robot, lam=1e-3):
        """Levenberg-Marquardt for fixed weights (1/variances); D None: robot exact."""
        prior = None
        if with_robot:
            prior = np.concatenate([np.zeros(g), np.tile(np.r_[[wr] * 3, [wt] * 3], n)])

        def cost_of(r, D):
            c = wp * float(np.sum(r * r))
            if with_robot:
                c += wr * float(np.sum(D[:, :3] ** 2)) + wt * float(np.sum(D[:, 3:] ** 2))
            return c

        r, J, depth = evaluate(X, Z, intr, D, with_robot)
        cost = cost_of(r, D)
        converged, it, rel = False, 0, np.inf
        for it in range(1, max_iterations + 1):
            Jf = J.reshape(-1, J.shape[-1])
            N = wp * (Jf.T @ Jf)
            grad = wp * (Jf.T @ r.ravel())
            if with_robot:
                N[np.diag_indices_from(N)] += prior
                grad -= prior * np.concatenate([np.zeros(g), D.ravel()])
            Dg = np.diag(N).copy()
            Dg[Dg <= 0] = 1.0
            improved = False
            for _ in range(12):
                try:
                    step = np.linalg.solve(N + lam * np.diag(Dg), grad)
                except np.linalg.LinAlgError:
                    lam *= 10
                    continue
                Xn = se3.make(se3.exp_so3(step[0:3]) @ X[:3, :3], X[:3, 3] + step[3:6])
                Zn = se3.make(se3.exp_so3(step[6:9]) @ Z[:3, :3], Z[:3, 3] + step[9:12])
                intr_n = intr.with_params(intr.params + step[12:g]) if refine_intrinsics else intr
                Dn = D + step[g:].reshape(n, 6) if with_robot else None
                rn, Jn, dn = evaluate(Xn, Zn, intr_n, Dn, with_robot)
                cn = cost_of(rn, Dn)
                if np.isfinite(cn) and cn <= cost and (dn > 0).all():
                    rel = (cost - cn) / max(cost, 1e-300)
                    X, Z, intr, D, r, J, depth, cost = Xn, Zn, intr_n, Dn, rn, Jn, dn, cn
                    lam = max(lam / 10, 1e-12)
                    improved = True
                    break
                lam *= 10
            if not improved or rel < tol or np.abs(step).max() < 1e-12:
                converged = True
                break
        return X, Z, intr, D, r, J, depth, converged, it, lam

    # 1. robot poses as given (the constrained model of the F test; also the start)
    wp0 = 1.0 / (pixel_sigma**2 if pixel_sigma else 1.0)
    X, Z, intr, _, r0, J0, depth, converged, iters, _ = lm(X, Z, intr, None, wp0, 0, 0, False)
    J0f = J0.reshape(-1, g)
    JtJ0 = J0f.T @ J0f
    s = np.sqrt(np.diag(JtJ0))
    s[s == 0] = 1.0
    cond = np.linalg.cond(JtJ0 / np.outer(s, s))
    if not np.isfinite(cond) or cond > 1e14:
        raise HandEyeError(f"the reprojection problem is singular (condition {cond:.3g}): the motions do not "
                           "determine X and Z (Zhuang & Roth 1991, Lemma 2); add stations with other rotation axes")
    ssr_exact = float(np.sum(r0 * r0))
    npx = r0.size
    cnt = np.bincount(idx, minlength=n)
    rms_exact = np.sqrt(np.bincount(idx, np.sum(r0 * r0, -1), n) / cnt)

    # 2. each image's own pose (PnP, the unconstrained model) at these intrinsics
    C0 = se3.inv(X) @ robot_poses(G, setup, inverse=True) @ Z
    _, r_pnp = _pnp_residuals(obj, uv_obs, idx, intr, C0)
    ssr_pnp_i = np.bincount(idx, np.sum(r_pnp * r_pnp, -1), n)
    dof_pnp_i = 2 * cnt - 6
    ssr_pnp, dof_pnp = float(ssr_pnp_i.sum()), int(dof_pnp_i.sum())
    s2_pnp = ssr_pnp / dof_pnp if dof_pnp > 0 else np.nan

    # 3. robot pose error: corrections with estimated (or given) variances
    comps = {}
    noise_it = 0
    D = None
    if model == "exact":
        dof_total = npx - g
        sp2 = pixel_sigma**2 if pixel_sigma else ssr_exact / max(dof_total, 1)
        r, J, Jf = r0, J0, J0f
        Nmat = JtJ0 / sp2
        comps["pixel"] = {"sigma": float(np.sqrt(sp2)), "redundancy": float(dof_total),
                          "estimated": pixel_sigma is None}
        cov = np.linalg.inv(Nmat / np.outer(s, s)) / np.outer(s, s)
        dof = float(dof_total) if pixel_sigma is None else None
        sr2 = st2 = None
    else:
        sp2 = pixel_sigma**2 if pixel_sigma else (s2_pnp if np.isfinite(s2_pnp) and s2_pnp > 0 else
                                                  ssr_exact / max(npx - g, 1))
        if given_robot is not None:
            sr2, st2 = given_robot[0] ** 2, given_robot[1] ** 2
        else:
            # start: the pose-level discrepancy of each image's own pose with the prediction,
            # split evenly over rotation and translation axes
            C_pnp, _ = _pnp_residuals(obj, uv_obs, idx, intr, C0)
            E = C_pnp @ se3.inv(C0)
            sr2 = max(float(np.mean(se3.log_so3(E[:, :3, :3]) ** 2)), 1e-12)
            dist = float(np.median(np.linalg.norm(C0[:, :3, 3], axis=1)))
            st2 = max(float(np.mean(E[:, :3, 3] ** 2)), 1e-12 * dist**2)
        floor_r, floor_t = ROBOT_FLOOR * sr2, ROBOT_FLOOR * st2
        rot_cols = (g + 6 * np.arange(n)[:, None] + np.arange(3)).ravel()
        tr_cols = rot_cols + 3
        estimated = [pixel_sigma is None, given_robot is None, given_robot is None]

        def information(J, sp2, sr2, st2):
            """Normal matrix, its inverse, partial redundancies and each component's share of
            the (normalized) variance of X."""
            Jf = J.reshape(-1, J.shape[-1])
            Npix = (Jf.T @ Jf) / sp2
            prior = np.concatenate([np.zeros(g), np.tile(np.r_[[1 / sr2] * 3, [1 / st2] * 3], n)])
            Nmat = Npix + np.diag(prior)
            sc = np.sqrt(np.diag(Nmat))
            Ninv = np.linalg.inv(Nmat / np.outer(sc, sc)) / np.outer(sc, sc)
            red = [npx - float(np.sum(Ninv * Npix)),
                   3 * n - float(np.trace(Ninv[np.ix_(rot_cols, rot_cols)])) / sr2,
                   3 * n - float(np.trace(Ninv[np.ix_(tr_cols, tr_cols)])) / st2]
            w = 1.0 / np.diag(Ninv[:6, :6])
            A = Ninv[:6]                                   # rows of X
            sh_p = float(np.sum(w[:, None] * (A @ Npix) * A)) / 6.0
            sh_r = float(np.sum(w[:, None] * A[:, rot_cols] ** 2 * prior[rot_cols])) / 6.0
            sh_t = float(np.sum(w[:, None] * A[:, tr_cols] ** 2 * prior[tr_cols])) / 6.0
            return Npix, prior, Ninv, red, [sh_p, sh_r, sh_t]

        def restricted_loglik(r, J, D, sp2, sr2, st2):
            """REML log-likelihood of the linearized mixed model (robot corrections as random
            effects), up to a constant: ``-1/2 [sum_k n_k log s_k^2 + log|C| + v' P v]`` with
            Henderson's coefficient matrix C (Harville 1977, eq. (3.4))."""
            Jf = J.reshape(-1, J.shape[-1])
            prior = np.concatenate([np.zeros(g), np.tile(np.r_[[1 / sr2] * 3, [1 / st2] * 3], n)])
            C = (Jf.T @ Jf) / sp2 + np.diag(prior)
            sc = np.sqrt(np.diag(C))
            logdet = np.linalg.slogdet(C / np.outer(sc, sc))[1] + 2 * float(np.sum(np.log(sc)))
            quad = float(np.sum(r * r)) / sp2 + float(np.sum(D[:, :3] ** 2)) / sr2 + float(np.sum(D[:, 3:] ** 2)) / st2
            return -0.5 * (npx * np.log(sp2) + 3 * n * (np.log(sr2) + np.log(st2)) + logdet + quad)

        D = np.zeros((n, 6))
        lam = 1e-3
        start = (sr2, st2)
        noise_converged = not any(estimated)
        X, Z, intr, D, r, J, depth, converged, it, lam = lm(X, Z, intr, D, 1 / sp2, 1 / sr2, 1 / st2, True, lam)
        iters += it
        loglik = restricted_loglik(r, J, D, sp2, sr2, st2)
        for noise_it in range(1, max_noise_iterations + 1):
            Npix, prior, Ninv, red, shares = information(J, sp2, sr2, st2)
            if not any(estimated):
                break
            quad = (float(np.sum(r * r)) / sp2, float(np.sum(D[:, :3] ** 2)) / sr2, float(np.sum(D[:, 3:] ** 2)) / st2)
            old = np.array([sp2, sr2, st2])

            def reml_at(theta):
                cand = lm(X, Z, intr, D, 1 / theta[0], 1 / theta[1], 1 / theta[2], True, lam)
                return restricted_loglik(cand[4], cand[5], cand[3], *theta), cand

            def proposals(held):
                # Helmert's step on the components not held.  A robot component at its floor
                # has (numerically) zero redundancy and a zero row in Helmert's matrix: solved
                # with the others it returns factors of 1e7-1e11 that depend on rounding (and
                # on the BLAS kernel), and the iteration cycles; the ascent holds it while the
                # likelihood says it would not grow (refinement.ascent, as the pose engine).
                free = [e and not h for e, h in zip(estimated, held)]
                yield (lambda: _helmert(Npix, prior, Ninv, (rot_cols, tr_cols), (npx, 3 * n, 3 * n), quad, free)
                       * old), ascent.HALVINGS

            # the monotone safeguarded REML ascent of the pose engine (refinement.ascent): steps
            # bounded to a factor 100 (the pixel variance never vanishes: an nnls step to exactly
            # zero, seen on 7 images of an exact robot, would make every weight infinite), taken
            # only if the likelihood does not fall, else halved in log-variance; a given
            # component has no floor and never moves
            floors = np.where(estimated, [0.0, floor_r, floor_t], 0.0)
            u = ascent.update(old, floors, np.array([sp2, *start]), reml_at, loglik, proposals)
            if u.stationary:
                # no ascent is left from here within rounding: a stationary point of the likelihood
                noise_converged = True
                break
            new = u.theta
            X, Z, intr, D, r, J, depth, converged, it, lam = u.evaluation
            iters += it
            gain, loglik = u.loglik - loglik, u.loglik
            if gain < LOGLIK_FLAT:
                # the likelihood is flat to within the inner fit's rounding: steps accepted within
                # rounding could cycle (a component swinging by 5e-4 with the log-likelihood
                # changing by +-2e-7, seen at numpy 2.0 / scipy 1.14), a stationary point
                sp2, sr2, st2 = (float(v) for v in new)
                noise_converged = True
                break
            # a component shrinking to zero converges only linearly; it has stopped mattering
            # once its share of the variance of X is negligible
            change = max(abs(nw / ow - 1) if sh > 1e-3 or k == 0 else 0.0
                         for k, (nw, ow, sh) in enumerate(zip(new, old, shares)))
            sp2, sr2, st2 = (float(v) for v in new)
            if change < noise_tol:
                noise_converged = True
                break
        # final information at the converged components
        X, Z, intr, D, r, J, depth, converged, it, lam = lm(X, Z, intr, D, 1 / sp2, 1 / sr2, 1 / st2, True, lam)
        iters += it
        Npix, prior, Ninv, red, shares = information(J, sp2, sr2, st2)
        # the fit is converged only if its noise components are
        converged = converged and noise_converged
        cov = Ninv[:g, :g]
        comps = {"pixel": {"sigma": float(np.sqrt(sp2)), "redundancy": red[0], "estimated": estimated[0]},
                 "robot_rot": {"sigma": float(np.sqrt(sr2)), "redundancy": red[1], "estimated": estimated[1]},
                 "robot_trans": {"sigma": float(np.sqrt(st2)), "redundancy": red[2], "estimated": estimated[2]}}
        # Satterthwaite's effective degrees of freedom of the variance of X
        # Satterthwaite's effective degrees of freedom of the variance of X: the shares c_k of the
        # components in it, and the covariance 2 H^-1 of their estimated factors (components
        # driven to zero carry no share and are left out)
        est = np.array(estimated) & (np.array(shares) > 1e-9)
        dof = None
        if est.any():
            Hm = _helmert_matrix(Npix, prior, Ninv, (rot_cols, tr_cols), (npx, 3 * n, 3 * n))[np.ix_(est, est)]
            sh = np.array(shares)[est]
            try:
                v = float(sh @ np.linalg.solve(Hm, sh))
            except np.linalg.LinAlgError:
                v = 0.0
            dof = float(min(1.0 / v, npx - g)) if v > 0 else float(npx - g)
        elif any(estimated):
            dof = float(npx - g)
    cov = 0.5 * (cov + cov.T)

    # 4. consistency: robot poses as given versus each image's own pose (nested F test)

    d1 = 6 * n - g
    F1 = ((ssr_exact - ssr_pnp) / d1) / s2_pnp if d1 > 0 and dof_pnp > 0 and s2_pnp > 0 else np.nan
    p1 = float(fdist.sf(F1, d1, dof_pnp)) if np.isfinite(F1) else np.nan
    consistency = {
        "test": "F test of 'robot poses exact': pixel residual through X, Z and the robot poses as given versus "
                "each image's own PnP pose (Koch 1999, sec. 4.2)",
        "rms_px_robot_as_given": float(np.sqrt(ssr_exact / npx)),
        "rms_px_pnp": float(np.sqrt(ssr_pnp / npx)),
        "F": float(F1) if np.isfinite(F1) else None, "dof": [int(d1), int(dof_pnp)],
        "p_value": p1 if np.isfinite(p1) else None, "alpha": ALPHA,
        "robot_fits": bool(np.isfinite(p1) and p1 >= ALPHA),
    }
    consistency["verdict"] = _verdict(consistency, model, sr2, st2)

    # 5. per station: its robot correction against the other stations' robot error, and its
    #    image's own PnP fit against the other images'
    station_tests, image_tests = [], []
    if model == "estimate" and D is not None and station_tests_on and n >= 5:
        # candidates by the grouped outlier statistic of each station's correction (Baarda's
        # data snooping for a group of observations): d_j^T Q_vv,j^+ d_j, Q_vv,j = Sigma_j - N^-1_jj
        ar_n = np.arange(n)
        Bjj = Ninv[g:, g:].reshape(n, 6, n, 6)[ar_n, :, ar_n, :]
        Sig = np.diag(np.r_[[sr2] * 3, [st2] * 3])
        Qvv = Sig[None] - Bjj
        stat = np.einsum("ni,nij,nj->n", D, np.linalg.pinv(Qvv, rcond=1e-10, hermitian=True), D)
        excluded = []
        for _ in range(min(3, n - 4)):
            cand = int(max((k for k in range(n) if k not in excluded), key=lambda k: stat[k]))
            keep = [k for k in range(n) if k not in excluded and k != cand]
            test = _leave_out_test(G, detections, keep, cand, intr, X, Z, setup, pixel_sigma, n)
            if test is None:
                break
            station_tests.append(test)
            if test["p_bonferroni"] >= ALPHA:
                break
            excluded.append(cand)
    for j in range(n):
        rest = dof_pnp - dof_pnp_i[j]
        if dof_pnp_i[j] <= 0 or rest <= 0 or ssr_pnp - ssr_pnp_i[j] <= 0:
            continue
        Fj = (ssr_pnp_i[j] / dof_pnp_i[j]) / ((ssr_pnp - ssr_pnp_i[j]) / rest)
        pj = min(1.0, n * float(fdist.sf(Fj, dof_pnp_i[j], rest)))
        image_tests.append({"station": j + 1, "F": float(Fj), "p_bonferroni": pj,
                            "pnp_rms_px": float(np.sqrt(ssr_pnp_i[j] / cnt[j])),
                            "others_pnp_rms_px": float(np.sqrt((ssr_pnp - ssr_pnp_i[j]) / (npx - 2 * cnt[j]))),
                            "fits": bool(pj >= ALPHA or np.sqrt(Fj) < IMAGE_RMS_RATIO
                                         or np.sqrt(ssr_pnp_i[j] / cnt[j]) < IMAGE_RMS_FLOOR_PX)})

    f = float(np.mean(np.diag(intr.K)[:2]))
    res_mm = 1e3 * np.linalg.norm(r, axis=-1) * depth / f
    rms_px = np.sqrt(np.bincount(idx, np.sum(r * r, -1), n) / cnt)
    rms_mm = np.sqrt(np.bincount(idx, res_mm**2, n) / cnt)
    names = [f"X.{k}" for k in ("rx", "ry", "rz", "tx", "ty", "tz")] + [f"Z.{k}" for k in ("rx", "ry", "rz", "tx", "ty", "tz")]
    if refine_intrinsics:
        names += intr.param_names
    return ReprojectionFit(
        X, Z, intr, cov, cov[:6, :6], cov[6:12, 6:12], float(np.sqrt(sp2)), r, res_mm, idx, rms_px, rms_mm,
        iters, converged, refine_intrinsics, names,
        robot_sigma=None if model == "exact" else (float(np.sqrt(sr2)), float(np.sqrt(st2))),
        robot_corrections=D, robot_model=model, dof=dof,
        variance_components=comps, consistency=consistency, station_tests=station_tests, image_tests=image_tests,
        rms_px_exact=rms_exact, pnp_rms_px=np.sqrt(ssr_pnp_i / cnt), noise_iterations=noise_it)


def _own_correction(Gj, det, X, Z, intr: Intrinsics, setup: str, d0, iterations: int = 30):
    """The robot pose correction ``[e, n]`` that makes one station's image fit X and Z best (its
    pixels alone), with the Jacobians of its pixels w.r.t. the correction and to X, Z."""
    d = np.array(d0, float).reshape(1, 6)
    idx = np.zeros(len(det), int)
    for it in range(iterations + 1):
        H = robot_poses(_correct(Gj[None], d), setup, inverse=True)
        uv, Jxz, _, Jg = reprojection_jacobian(X, Z, H, intr, det.object_points, idx, robot=setup)
        Jd = np.concatenate([Jg[:, :, :3] @ se3.right_jacobian_so3(d[:, :3])[0], Jg[:, :, 3:]], -1).reshape(-1, 6)
        r = (det.image_points - uv).ravel()
        step = np.linalg.lstsq(Jd, r, rcond=None)[0]
        if it == iterations or np.abs(step).max() < 1e-13:
            break
        d = d + step
    return d[0], Jd, Jxz.reshape(-1, 12), r


def _scatter_test(dj: np.ndarray, others: np.ndarray, n_tested: int,
                  leverage: float = 0.0) -> tuple[float, float] | None:
    """Station ``j``'s correction ``dj`` (6,) against the scatter of the other stations'
    corrections ``others`` (m, 6), all to the same fit, coordinate by coordinate (rotation in the
    gripper frame, translation in the base frame): ``F_i = dj_i^2 / mean_k(others_ki^2) ~ F(1, m)``
    (the model's corrections have mean zero), the largest of the six, Bonferroni over the six
    coordinates and ``n_tested`` stations, which holds whatever their correlation.  ``leverage``
    ``h``: the others were in the fit and ``dj`` was not, so their squares are ``1 - h`` and its
    ``1 + h`` of the variance (first order, ``h`` = fitted parameters / residual coordinates);
    ``F`` is corrected by ``(1 - h) / (1 + h)``.  ``(F, p)``, or None with fewer than 3 other
    stations or a coordinate the others never correct."""

    m = len(others)
    if m < 3:
        return None
    var = np.mean(np.asarray(others, float) ** 2, axis=0)
    if not np.all(var > 0):
        return None
    F = float(np.max(np.asarray(dj, float) ** 2 / var)) * (1.0 - leverage) / (1.0 + leverage)
    return F, min(1.0, 6 * n_tested * float(fdist.sf(F, 1, m)))


def _leave_out_test(G, detections, keep, j, intr, X, Z, setup, pixel_sigma, n_tested):
    """Station ``j``'s robot pose against a fit of the stations ``keep``: the correction its own
    image needs, normalized by the other stations' robot error, its pixel noise and the
    uncertainty of their X and Z; ``chi^2_6`` scaled, tested as ``F(6, nu)`` with ``nu`` the
    robot components' redundancy, Bonferroni-corrected for ``n_tested`` stations."""

    try:
        sub = refine_reprojection(G[keep], [detections[k] for k in keep], intr, X, Z, setup=setup,
                                  pixel_sigma=pixel_sigma, robot_noise="estimate", station_tests_on=False)
    except HandEyeError:
        return None
    dj, Jd, Jxz, r = _own_correction(G[j], detections[j], sub.X, sub.Z, intr, setup, np.zeros(6))
    JtJ = Jd.T @ Jd
    Jinv = np.linalg.pinv(JtJ, rcond=1e-12, hermitian=True)
    B = -Jinv @ Jd.T @ Jxz
    sr, st = sub.robot_sigma
    parts = [np.diag(np.r_[[sr**2] * 3, [0.0] * 3]), np.diag(np.r_[[0.0] * 3, [st**2] * 3]),
             sub.sigma_px**2 * Jinv + B @ sub.covariance[:12, :12] @ B.T]
    Ctot = sum(parts)
    T = float(dj @ np.linalg.solve(Ctot, dj))
    # Satterthwaite: the reference covariance is a sum of estimated parts, each with its dof
    comps = sub.variance_components
    reds = [comps["robot_rot"]["redundancy"], comps["robot_trans"]["redundancy"],
            sub.dof if sub.dof is not None else np.inf]
    Ci = np.linalg.inv(Ctot)
    shares = [float(np.trace(Ci @ P_)) / 6.0 for P_ in parts]
    denom = sum(sh**2 / max(rd, 1e-9) for sh, rd in zip(shares, reds))
    nu = float(min(1.0 / denom, 1e6)) if denom > 0 else 1e6
    p = min(1.0, n_tested * float(fdist.sf(T / 6.0, 6, nu)))
    # the noise the data show: the other stations' own corrections to the same fit (without j)
    others = np.array([_own_correction(G[k], detections[k], sub.X, sub.Z, intr, setup, np.zeros(6))[0]
                       for k in keep])
    scatter = _scatter_test(dj, others, n_tested, leverage=min(0.5, 12.0 / (6.0 * max(len(keep), 1))))
    # flagged only when beyond both (an intersection-union test: its level is at most ALPHA)
    p_scatter = scatter[1] if scatter is not None else 0.0
    return {"station": j + 1, "test": "leave-one-out: the correction its image needs, against the other stations' "
                                      "robot error (F(6, nu), Bonferroni), and against the scatter of their own "
                                      "corrections (the largest of six F(1, m), Bonferroni); off only if beyond both",
            "statistic": T / 6.0, "dof": [6, float(nu)], "p_bonferroni": max(p, p_scatter),
            "p_model": p, "scatter_F": None if scatter is None else scatter[0],
            "p_scatter": None if scatter is None else p_scatter, "fits": bool(max(p, p_scatter) >= ALPHA),
            "correction_deg": float(np.degrees(np.linalg.norm(dj[:3]))),
            "correction_mm": float(1e3 * np.linalg.norm(dj[3:]))}


def _helmert_matrix(Npix, prior, Ninv, robot_cols, counts) -> np.ndarray:
    """Helmert's matrix ``H_kl = delta_kl (n_k - 2 tr(N^-1 N_k)) + tr(N^-1 N_k N^-1 N_l)`` of the
    pixel, robot-rotation and robot-translation groups; ``2 H^-1`` is the covariance of the
    estimated variance factors (Koch 1999, sec. 3.6.3)."""
    M = [Ninv @ Npix]
    for cols in robot_cols:
        Mk = np.zeros_like(Ninv)
        Mk[:, cols] = Ninv[:, cols] * prior[cols]
        M.append(Mk)
    K = len(M)
    H = np.array([[float(np.sum(M[k] * M[m].T)) for m in range(K)] for k in range(K)])
    return H + np.diag(np.asarray(counts, float) - 2 * np.array([float(np.trace(Mk)) for Mk in M]))


def _helmert(Npix, prior, Ninv, robot_cols, counts, quad, estimated) -> np.ndarray:
    """One step of Helmert's variance component estimation (Koch 1999, sec. 3.6.3): variance
    factors ``f`` of the pixel, robot-rotation and robot-translation groups from
    ``sum_l [delta_kl (n_k - 2 tr(N^-1 N_k)) + tr(N^-1 N_k N^-1 N_l)] f_l = v_k^T P_k v_k``,
    solved with ``f >= 0`` (a component may be zero); factors of given components stay 1."""

    H = _helmert_matrix(Npix, prior, Ninv, robot_cols, counts)
    K = len(H)
    q = np.asarray(quad, float)
    est = np.asarray(estimated, bool)
    f = np.ones(K)
    if est.any():
        # components given are known: move their part to the right-hand side
        rhs = q[est] - H[np.ix_(est, ~est)] @ f[~est]
        A = H[np.ix_(est, est)]
        if not (np.isfinite(A).all() and np.isfinite(rhs).all()):
            # a component driven to zero made the weights infinite: the variance components of
            # these images are not identifiable (seen on leave-one-out subsets of 5-6 images)
            raise HandEyeError("the image refinement's variance components diverged (a pixel or robot noise "
                               "component collapsed to zero); give the pixel noise and the robot error, or "
                               "record more images")
        d = np.sqrt(np.clip(np.diag(A), 1e-300, None))
        f[est] = nnls(A / d[None, :], rhs)[0] / d          # refinement.variance's, robust to scipy's limit
    return f


def _verdict(c: dict, model: str, sr2, st2) -> str:
    """The consistency test in words: which side does not fit."""
    p = c["p_value"]
    ptxt = "n/a" if p is None else (f"{p:.2g}" if p >= 1e-16 else "< 1e-16")
    head = (f"reprojection through the robot poses as given: RMS {c['rms_px_robot_as_given']:.3f} px; each image "
            f"with its own pose (PnP): {c['rms_px_pnp']:.3f} px")
    if c["F"] is None:
        return head + "; too few points for the test"
    if c["robot_fits"]:
        return (head + f" (F = {c['F']:.3g}, p = {ptxt}): the robot poses fit the images within the pixel noise; "
                "no robot pose error is detected")
    robot = ""
    if model != "exact" and sr2 is not None:
        robot = (f"; robot pose error of about {np.degrees(np.sqrt(3 * sr2)):.3g} deg and "
                 f"{1e3 * np.sqrt(3 * st2):.3g} mm per station ({'estimated from the data' if model == 'estimate' else 'given'})"
                 " is modelled and included in the uncertainty of X")
    else:
        robot = "; the robot poses were taken as exact, so this error is forced into X and Z"
    return (head + f" (F = {c['F']:.3g}, p = {ptxt}): the robot poses do not fit the images at the pixel level "
            "(the images fit their own poses), so the robot side carries the error" + robot)
