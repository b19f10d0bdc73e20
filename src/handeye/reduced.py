"""Robots with fewer than six axes: SCARA, 4-axis palletizers, arms that turn the tool about one axis.

When every robot rotation is about one axis (a SCARA's joints 1, 2 and 4 are parallel, its joint
3 slides along them), Zhuang & Roth 1991's Lemma 2 fails: the rotation equations leave the
rotation of X about that axis free, and Shiu & Ahmad's translation equations
``(R_A - I) t_X = R_X t_B - t_A`` leave the component of ``t_X`` along it free (``R_A - I`` has
the axis in its null space).  The translations of the robot fix the rotation again as soon as
the tool moves off the axis (Ulrich & Steger 2016, "Hand-eye calibration of SCARA robots using
dual quaternions", Pattern Recognition and Image Analysis 26(1), sec. 3: for a SCARA everything
but the translation along the axis is determined).  What no data of such a robot determine is
one number: how far X sits along the axis.

This module solves for everything else and takes that number from the user
(``camera_z``: the z coordinate of X's translation in X's parent frame, i.e. the camera's height
above the flange from CAD (eye-in-hand), or above the robot base (eye-to-hand)):

* :func:`robot_axis` finds the common axis, ``k_X`` in X's parent frame and ``k_Z`` in Z's
  parent frame, with ``R_Pi k_X = k_Z`` for every station (``P_i`` the robot-frame pose,
  ``P_i X C_i = Z``);
* :func:`closed_form` solves the rotation up to the angle about ``k_X`` from the two axes
  (``R_X k_C = k_X``, ``k_C`` the axis of the camera motions), then that angle together with the
  translations by linear least squares on the absolute poses
  (``R_Pi (Rot(k_X, phi) R_0 t_Ci + t_X) + t_Pi = t_Z``, linear in ``cos phi``, ``sin phi``,
  ``t_X``, ``t_Z``; Rodrigues' formula), and sets the free component from ``camera_z``;
* :func:`fixed_directions` gives the refinement (:func:`handeye.refine.refine`, argument
  ``fixed``) the tangent direction it must not move (``dt_X . e_z = 0``), so that the maximum
  likelihood estimate and its covariance are those of the observable part with the given value
  held: the covariance has zero variance along the given direction, which the result marks as
  given.

The family of exact solutions is ``(Trans(d k_X) X, Trans(d k_Z) Z)`` for every ``d``:
``P_i Trans(d k_X) = Trans(d R_Pi k_X) P_i = Trans(d k_Z) P_i``.

When the tool turns about the axis without moving around it (every ``P_i`` a turn about one line
``L`` of the base frame, plus a motion along it), the rotation of X about the axis is free too:
``P_i Rot(L', d) = Rot(L, d) P_i`` (``L' = P_i^-1 L``, the same line in the gripper frame), so
``(Rot(L', d) X, Rot(L, d) Z)`` fit alike.  ``camera_yaw`` then takes that angle from the user as
the :func:`yaw` of X's rotation (ROS rpy), which :func:`closed_form` imposes, the refinement holds
to first order (:func:`fixed_directions` with ``X``) and :func:`hold_yaw` restores exactly.
"""

from __future__ import annotations

import numpy as np

from . import se3
from .errors import DegenerateMotionError, HandEyeError

#: Reduced models (``calibrate(dof=...)``): 6 is the full problem.
DOFS = (4, 6)

#: The axis must lie within this angle of X's parent z axis for ``camera_z`` to fix the
#: translation along it (``d = (camera_z - t_z) / k_z``; at 60 degrees the given value's error
#: is doubled along the axis).
MAX_AXIS_TILT_DEG = 60.0


#: The closed form refuses when the translations leave the rotation of X about the axis this
#: uncertain (1 sigma, degrees): the tool turned in place without moving around the axis, and the
#: linearized error bar of the refinement would no longer describe the error.
MAX_PHI_STD_DEG = 5.0


#: The name of the 4-DOF closed form (:func:`closed_form`): the ``method`` a 4-DOF calibration or
#: study reports (it is not one of the registered AX = XB solvers, which need six-axis motions).
METHOD = "reduced"


def check_motion_options(method, pairing) -> None:
    """Refuse, with ``dof=4``, a ``method`` or ``pairing`` of the six-axis motion solvers: the 4-DOF
    closed form solves the absolute poses, so it could not honour them.  ``method`` may be the
    default (:data:`handeye.solve.DEFAULT_METHOD`, what a caller passes when none was chosen) or
    :data:`METHOD`; ``pairing`` must be ``"auto"`` (the pairing of the motion diagnostics)."""
    from .errors import OptionError
    from .solve import DEFAULT_METHOD

    if method not in (DEFAULT_METHOD, METHOD):
        raise OptionError(f"method={method!r} does not apply with dof=4: the six-axis motion solvers cannot solve a "
                          f"4-axis robot's data (Zhuang & Roth 1991, Lemma 2 fails); the 4-DOF closed form "
                          f"(method {METHOD!r}, docs/reduced.md) is used: drop the method")
    if pairing != "auto":
        raise OptionError(f"pairing={pairing!r} does not apply with dof=4: the 4-DOF closed form solves the absolute "
                          "poses, no motions are paired: drop the pairing")


def check_options(dof, camera_z=None, camera_yaw=None, *, camera_z_why: str | None = None) -> dict | None:
    """Check the reduced-model options of :func:`handeye.calibrate` and :func:`handeye.sensitivity`:
    ``None`` for the full problem (``dof=6``), else ``{"dof": 4, "camera_z": metres or None,
    "camera_yaw": radians or None}``.  ``camera_z_why``: why ``camera_z`` is required (``None``:
    it may be omitted, the caller takes it from elsewhere)."""
    from .errors import OptionError

    if isinstance(dof, bool) or dof not in DOFS:
        raise OptionError(f"dof must be one of {DOFS} (6: the full problem; 4: a robot that turns the tool "
                          f"about one axis only, e.g. a SCARA), got {dof!r}")
    if dof == 6:
        if camera_z is not None or camera_yaw is not None:
            raise OptionError(f"{'camera_z' if camera_z is not None else 'camera_yaw'} applies only with dof=4 (a 6-axis "
                              "robot's data determine X completely)")
        return None
    yaw = None
    if camera_yaw is not None:
        try:
            yaw = float(camera_yaw)
        except (TypeError, ValueError):
            raise OptionError(f"camera_yaw must be a number of radians, got {camera_yaw!r}") from None
        if not np.isfinite(yaw) or abs(yaw) > 2 * np.pi:
            raise OptionError(f"camera_yaw must be a finite angle in radians (|yaw| <= 2 pi), got {camera_yaw!r}")
    z = None
    if camera_z is None and camera_z_why is not None:
        raise OptionError(f"dof=4 needs camera_z: the z coordinate (metres) of X's translation in X's parent frame, "
                          f"{camera_z_why}")
    if camera_z is not None:
        try:
            z = float(camera_z)
        except (TypeError, ValueError):
            raise OptionError(f"camera_z must be a number of metres, got {camera_z!r}") from None
        if not np.isfinite(z) or abs(z) > 100.0:
            raise OptionError(f"camera_z must be a finite number of metres (|z| <= 100), got {camera_z!r}")
    return {"dof": 4, "camera_z": z, "camera_yaw": yaw}


def _rotation_undetermined(phi_std_deg: float) -> DegenerateMotionError:
    how = ("the translations do not fix that rotation at all" if not np.isfinite(phi_std_deg) else
           f"the translations fix that rotation only to {phi_std_deg:.3g} deg, 1 sigma")
    return DegenerateMotionError(
        "the rotation of X about the robot's axis is not determined: the tool turns about the axis without "
        f"moving around it ({how}). Record "
        "stations with the tool at different places around the axis (different joint 1 and 2 angles of a SCARA), "
        "at least 10 cm apart, or give that angle (camera_yaw=, the yaw of X's rotation, from CAD)", "parallel_axes")


def yaw(R: np.ndarray) -> np.ndarray:
    """The yaw of rotations ``(..., 3, 3)`` (radians): ``atan2(R[1, 0], R[0, 0])``, the ``yaw`` of
    ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (ROS / URDF rpy), i.e. the angle about z of the first axis
    (the camera's x axis for X) projected on the xy plane.  ``Rot(z, d) R`` has yaw ``yaw + d``."""
    R = np.asarray(R, float)
    return np.arctan2(R[..., 1, 0], R[..., 0, 0])


def _angle_for_yaw(k: np.ndarray, R0: np.ndarray, value) -> np.ndarray:
    """The angle ``phi`` ``(...)`` with ``yaw(Rot(k, phi) R0) = value``: the first column
    ``c(phi) = Rot(k, phi) R0 e_x`` must lie in the half plane at angle ``value`` about z,
    ``n . c(phi) = 0`` (``n = (-sin v, cos v, 0)``), which Rodrigues' formula makes
    ``A + B cos phi + C sin phi = 0``; of its two roots the one with ``m . c > 0``
    (``m = (cos v, sin v, 0)``).  Raises when the camera's x axis is (nearly) along the axis."""
    v = np.asarray(value, float)
    w = R0[..., :, 0]
    kw = np.einsum("...i,...i->...", k, w)
    n = np.stack([-np.sin(v), np.cos(v), np.zeros_like(v)], -1)
    m = np.stack([np.cos(v), np.sin(v), np.zeros_like(v)], -1)
    perp, cross = w - kw[..., None] * k, np.cross(k, w)
    A = kw * np.einsum("...i,...i->...", n, k)
    B, C = np.einsum("...i,...i->...", n, perp), np.einsum("...i,...i->...", n, cross)
    rho = np.hypot(B, C)
    if np.any(rho < 1e-6) or np.any(np.abs(A) > rho):
        raise HandEyeError("camera_yaw cannot be met: the camera's x axis is (nearly) along the robot's axis, or "
                           "the axis is too far from z for that yaw; the yaw of X's rotation does not fix its rotation "
                           "about the axis")
    delta, gamma = np.arctan2(C, B), np.arccos(np.clip(-A / rho, -1.0, 1.0))
    best, score = None, None
    for phi in (delta + gamma, delta - gamma):
        c = (kw[..., None] * k + np.cos(phi)[..., None] * perp + np.sin(phi)[..., None] * cross)
        sc = np.einsum("...i,...i->...", m, c)
        best = phi if best is None else np.where(sc > score, phi, best)
        score = sc if score is None else np.maximum(sc, score)
    return best


def _mean_rotation(R: np.ndarray) -> np.ndarray:
    """Chordal L2 mean ``(..., 3, 3)`` of rotations ``(..., N, 3, 3)``: the rotation nearest (in
    the Frobenius norm) to their sum, by SVD (Hartley et al. 2013, "Rotation averaging", sec. 5.3)."""
    U, _, Vt = np.linalg.svd(R.sum(axis=-3))
    D = np.ones(U.shape[:-1])
    D[..., -1] = np.sign(np.linalg.det(U @ Vt))
    return (U * D[..., None, :]) @ Vt


def _principal(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (ascending) and principal unit eigenvector of the scatter of ``v`` ``(..., N, 3)``."""
    lam, vec = np.linalg.eigh(np.einsum("...ni,...nj->...ij", v, v))
    return lam, vec[..., :, -1]


def _vector_parts(R: np.ndarray, Rbar: np.ndarray) -> np.ndarray:
    """``sin(theta_i / 2) k_i`` of ``R_i Rbar^T`` with the scalar part made non-negative."""
    q = se3.quat_from_matrix(R @ np.swapaxes(Rbar, -1, -2)[..., None, :, :])
    return q[..., :3] * np.where(q[..., 3:4] < 0, -1.0, 1.0)


def robot_axis(P: np.ndarray) -> dict:
    """The common rotation axis of the robot-frame poses ``P`` ``(..., N, 4, 4)``.

    The rotations relative to their chordal mean ``Rbar``, ``R_Pi Rbar^T``, all turn about
    ``k_Z`` (Z's parent frame); their quaternion vector parts ``sin(theta_i / 2) k_Z`` span one
    line, found as the principal eigenvector of their scatter.  ``k_X = Rbar^T k_Z`` (X's parent
    frame).  The sign makes the largest component of ``k_Z`` positive.

    Returns ``{"k_X", "k_Z", "off_axis_rms_deg", "spread_deg"}``: the rms rotation of the stations
    off the axis (the tilt that a 4-axis robot does not have) and about it; arrays over the
    leading dimensions of ``P`` (floats for one data set).
    """
    R = np.asarray(P, float)[..., :3, :3]
    Rbar = _mean_rotation(R)
    lam, kZ = _principal(_vector_parts(R, Rbar))
    big = np.take_along_axis(kZ, np.argmax(np.abs(kZ), axis=-1)[..., None], -1)
    kZ = kZ * np.where(big < 0, -1.0, 1.0)
    n = R.shape[-3]
    out = {"k_X": np.einsum("...ji,...j->...i", Rbar, kZ), "k_Z": kZ,
           "off_axis_rms_deg": np.degrees(2.0 * np.sqrt(np.clip(lam[..., 0] + lam[..., 1], 0.0, None) / n)),
           "spread_deg": np.degrees(2.0 * np.sqrt(np.clip(lam[..., 2], 0.0, None) / n))}
    if R.ndim == 3:
        out["off_axis_rms_deg"], out["spread_deg"] = float(out["off_axis_rms_deg"]), float(out["spread_deg"])
    return out


def _signed_angles(R: np.ndarray, Rbar: np.ndarray, k: np.ndarray) -> np.ndarray:
    q = se3.quat_from_matrix(R @ np.swapaxes(Rbar, -1, -2)[..., None, :, :])
    return 2.0 * np.arctan2(np.einsum("...ni,...i->...n", q[..., :3], k), q[..., 3])


def _flipped(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether the camera's angles ``b`` equal the robot's ``a`` rather than their negatives,
    modulo 2 pi (a station half a turn from the mean sits at +-180 deg on either side)."""
    return np.cos(a - b).sum(-1) > np.cos(a + b).sum(-1)


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation ``(..., 3, 3)`` taking unit vectors ``a`` to ``b`` ``(..., 3)``
    (a half turn about an axis perpendicular to ``a`` when they are opposite)."""
    v = np.cross(a, b)
    s = np.linalg.norm(v, axis=-1)
    c = np.einsum("...i,...i->...", a, b)
    helper = np.where(np.abs(a[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    perp = np.cross(a, helper)
    axis = np.where((s < 1e-12)[..., None], perp, v)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    angle = np.where(s < 1e-12, np.where(c > 0, 0.0, np.pi), np.arctan2(s, c))
    return se3.rot(axis, angle)


#: A given ``camera_z`` farther than this many times (the robot's reach + the camera-target
#: distance) from X's parent origin is refused: no camera on (or watching) that robot sits there,
#: and it is the mark of millimetres typed as metres (85 for 0.085).
CAMERA_Z_FACTOR = 2.0


def check_camera_z(camera_z: float, P: np.ndarray, C: np.ndarray, frame: str) -> None:
    """Refuse a given ``camera_z`` (metres) implausible for the data: ``|camera_z|`` beyond
    :data:`CAMERA_Z_FACTOR` times the largest robot translation (``P``, the robot-side poses,
    whose translation norm is the flange's distance from the base either way) plus the largest
    camera-target distance (``C``).  A camera mounted on the flange, or watching the robot's work,
    is within that distance of the frame the z is measured in."""
    from .errors import OptionError

    reach = float(np.linalg.norm(P[:, :3, 3], axis=-1).max())
    dist = float(np.linalg.norm(C[:, :3, 3], axis=-1).max())
    limit = CAMERA_Z_FACTOR * (reach + dist)
    z = float(camera_z)
    if abs(z) > limit:
        raise OptionError(
            f"camera_z={z:g} (metres) is implausible for these data: the flange stays within {reach:.3g} m of the "
            f"base and the camera sees the target from at most {dist:.3g} m, so the camera cannot be {abs(z):.4g} m "
            f"along the axis from the {frame} frame's origin (at most {limit:.3g} m, {CAMERA_Z_FACTOR:g} x their sum); "
            f"camera_z is in metres: if {z:g} is millimetres, give {z / 1000:g}")


def check_axis(k_X: np.ndarray, frame: str) -> None:
    """Refuse ``camera_z`` when the axis is far from X's parent z axis."""
    tilt = float(np.degrees(np.arccos(min(abs(float(k_X[2])), 1.0))))
    if tilt > MAX_AXIS_TILT_DEG:
        raise HandEyeError(
            f"the robot's rotation axis is {tilt:.3g} deg from the z axis of the {frame} frame "
            f"(axis {np.round(k_X, 4).tolist()} in that frame): the z coordinate of X's translation does not fix "
            "its position along the axis; express the poses so that the axis is the z axis of the "
            f"{frame} frame")


def _complement(null: np.ndarray) -> np.ndarray:
    """Orthonormal basis ``(..., p, p - 1)`` of the complement of unit vectors ``null`` ``(..., p)``."""
    p = null.shape[-1]
    return np.linalg.svd(np.eye(p) - null[..., :, None] * null[..., None, :])[0][..., :, : p - 1]


def _lstsq(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Batched least squares by QR: the solution ``(..., q)`` and ``(A^T A)^-1`` ``(..., q, q)``."""
    Q, R = np.linalg.qr(A)
    x = np.linalg.solve(R, np.einsum("...mi,...m->...i", Q, b)[..., None])[..., 0]
    Ri = np.linalg.inv(R)
    return x, Ri @ np.swapaxes(Ri, -1, -2)


def closed_form(P: np.ndarray, C: np.ndarray, camera_z, axis: dict | None = None, *, check: bool = True,
                camera_yaw=None):
    """Closed-form 4-DOF solution of ``P_i X C_i = Z`` for a robot that turns about one axis.

    Parameters
    ----------
    P : ndarray (..., N, 4, 4)
        Robot-frame poses: ``base_T_gripper`` (eye-in-hand) or its inverse (eye-to-hand);
        leading dimensions are independent data sets (trials of a study).
    C : ndarray (..., N, 4, 4)
        ``cam_T_target``.
    camera_z : float or ndarray (...)
        The z coordinate (metres) of X's translation in X's parent frame (the value no data of
        such a robot determine).
    axis : dict, optional
        :func:`robot_axis` of ``P`` (computed when not given).
    check : bool
        Raise when the rotation about the axis is not determined (``phi_std_deg`` above
        :data:`MAX_PHI_STD_DEG`); batched callers pass ``False`` and read ``phi_std_deg``.
    camera_yaw : float or ndarray (...), optional
        The rotation of X about the axis given (radians): the :func:`yaw` of X's rotation
        (``R_X = Rz(yaw) Ry(pitch) Rx(roll)``), for stations whose translations do not fix it
        (the tool turns in place).  The angle is then not estimated (``phi_std_deg`` 0).

    Returns
    -------
    X, Z : ndarray (..., 4, 4)
    info : dict
        ``axis`` (:func:`robot_axis`) and ``phi_std_deg``, the least-squares standard deviation
        of the rotation about the axis from the translations.

    Raises
    ------
    DegenerateMotionError
        The translations leave the rotation about the axis undetermined (``phi_std_deg`` above
        :data:`MAX_PHI_STD_DEG`): the tool turned in place without moving around the axis.

    Notes
    -----
    Rotation: the camera motions turn about ``k_C = R_X^T k_X``, so ``R_X = Rot(k_X, phi) R_0``
    with ``R_0`` the smallest rotation taking ``k_C`` to ``k_X``; the sign of ``k_C`` is the one
    under which the camera's angles about it are the negatives of the robot's
    (``R_Ci Cbar^T = Rot(k_C, -(theta_i - thetabar))``), compared modulo 2 pi (stations half a
    turn from the mean sit at +-180 deg).  Translation: Rodrigues'
    ``Rot(k, phi) v = (k.v) k + cos(phi) (v - (k.v) k) + sin(phi) k x v`` makes the absolute-pose
    equations linear in ``u = [cos phi, sin phi, t_X, t_Z]`` (Ulrich & Steger 2016 solve the same
    reduced problem with dual quaternions); ``phi = atan2(u_1, u_0)``, then ``t_X, t_Z`` again
    with ``phi`` fixed, and the free component ``d (k_X, k_Z)`` from ``camera_z``.
    """
    P = np.asarray(P, float)
    C = np.asarray(C, float)
    axis = axis if axis is not None else robot_axis(P)
    kX, kZ = np.asarray(axis["k_X"], float), np.asarray(axis["k_Z"], float)
    RP, tP, RC, tC = P[..., :3, :3], P[..., :3, 3], C[..., :3, :3], C[..., :3, 3]
    n = P.shape[-3]
    Pbar, Cbar = _mean_rotation(RP), _mean_rotation(RC)
    _, kC = _principal(_vector_parts(RC, Cbar))
    flip = _flipped(_signed_angles(RP, Pbar, kZ), _signed_angles(RC, Cbar, kC))
    kC = kC * np.where(flip, -1.0, 1.0)[..., None]
    R0 = _rotation_between(kC, kX)
    v = np.einsum("...ij,...nj->...ni", R0, tC)
    kv = np.einsum("...ni,...i->...n", v, kX)
    lead = P.shape[:-3]
    M = np.zeros(lead + (n, 3, 8))
    M[..., 0] = (RP @ (v - kv[..., None] * kX[..., None, :])[..., None])[..., 0]
    M[..., 1] = (RP @ np.cross(kX[..., None, :], v)[..., None])[..., 0]
    M[..., 2:5] = RP
    M[..., 5:8] = -np.eye(3)
    if camera_yaw is not None:
        phi_std = np.zeros(lead)
        RX = se3.rot(kX, _angle_for_yaw(kX, R0, camera_yaw)) @ R0
    else:
        rhs = (-tP - kv[..., None] * kZ[..., None, :]).reshape(lead + (3 * n,))   # R_Pi k_X = k_Z
        A = M.reshape(lead + (3 * n, 8))
        # the free direction (t_X, t_Z) = (k_X, k_Z) is removed: solve in its complement
        Q = _complement(np.concatenate([np.zeros(lead + (2,)), kX, kZ], -1) / np.sqrt(2.0))
        y, H = _lstsq(A @ Q, rhs)
        u = np.einsum("...ij,...j->...i", Q, y)
        res = rhs - np.einsum("...mi,...i->...m", A, u)
        cs = (Q[..., :2, :] @ H @ np.swapaxes(Q[..., :2, :], -1, -2)) * (
            np.einsum("...m,...m->...", res, res) / max(3 * n - 7, 1))[..., None, None]
        rho = np.hypot(u[..., 0], u[..., 1])
        dirn = np.stack([-u[..., 1], u[..., 0]], -1) / np.where(rho > 0, rho, 1.0)[..., None]
        var = np.clip(np.einsum("...i,...ij,...j->...", dirn, cs, dirn), 0.0, None)
        phi_std = np.where(rho > 1e-12, np.degrees(np.sqrt(var) / np.where(rho > 0, rho, 1.0)), np.inf)
        if check and np.any(phi_std > MAX_PHI_STD_DEG):
            raise _rotation_undetermined(float(np.max(phi_std)))
        RX = se3.rot(kX, np.arctan2(u[..., 1], u[..., 0])) @ R0
    # translations with phi fixed, in the complement of the free direction
    B = M[..., 2:].reshape(lead + (3 * n, 6))
    rhs2 = (-tP - (RP @ np.einsum("...ij,...nj->...ni", RX, tC)[..., None])[..., 0]).reshape(lead + (3 * n,))
    Q6 = _complement(np.concatenate([kX, kZ], -1) / np.sqrt(2.0))
    w = np.einsum("...ij,...j->...i", Q6, _lstsq(B @ Q6, rhs2)[0])
    d = (np.asarray(camera_z, float) - w[..., 2]) / kX[..., 2]
    tX, tZ = w[..., :3] + d[..., None] * kX, w[..., 3:] + d[..., None] * kZ
    RZ = _mean_rotation(RP @ RX[..., None, :, :] @ RC)
    info = {"axis": axis, "phi_std_deg": float(phi_std) if P.ndim == 3 else phi_std}
    return se3.make(RX, tX), se3.make(RZ, tZ), info


def fixed_directions(p: int, X: np.ndarray | None = None) -> np.ndarray:
    """The refinement's held tangent directions ``(m, p)`` (parameters
    ``[dtheta_X, dt_X, dtheta_Z, dt_Z (, ds)]``, :func:`handeye.refine.station_jacobians`):
    ``dt_X . e_z = 0``; with ``X`` (the rotation about the axis given, ``camera_yaw``) also
    ``g . dtheta_X = 0`` with ``g = c x n`` the gradient of the :func:`yaw` of ``Exp(dtheta) R_X``
    (``c`` the first column of ``R_X``, ``n = (-sin yaw, cos yaw, 0)``, divided by the length of
    ``c`` in the xy plane): the yaw is held to first order, :func:`hold_yaw` restores it exactly."""
    F = np.zeros((1 if X is None else 2, p))
    F[0, 5] = 1.0
    if X is not None:
        c = np.asarray(X, float)[:3, 0]
        v = float(yaw(np.asarray(X, float)[:3, :3]))
        F[1, :3] = np.cross(c, [-np.sin(v), np.cos(v), 0.0]) / max(float(np.hypot(c[0], c[1])), 1e-300)
    return F


def hold_yaw(X: np.ndarray, k: np.ndarray, value: float) -> np.ndarray:
    """X turned about the axis ``k`` (X's parent frame) so that its :func:`yaw` is ``value``
    exactly (its translation kept): the refinement holds the yaw to first order only."""
    X = np.array(X, float)
    X[:3, :3] = se3.rot(k, float(_angle_for_yaw(np.asarray(k, float), X[:3, :3], value))) @ X[:3, :3]
    return X
