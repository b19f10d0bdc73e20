"""Choosing k of n candidate poses (greedy + exchange) and the next best pose."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from .. import motions, se3
from ..solve import DEFAULT_METHOD
from ..errors import HandEyeError, HandEyeWarning
from ..study import as_noise, ideal_stations
from ..simulate import sees_front
from .candidates import _FLIP, convention_note, FRONT_RULE, in_bounds
from .evaluation import evaluate_plan, PlanEvaluation
from .information import (
    _lever,
    _prior,
    CRITERIA,
    design_criterion,
    estimated_parameters,
    station_information,
    x_covariance,
)


#: Most exchange passes of :func:`choose_poses`.
MAX_EXCHANGE = 200


def _pose_rows(T: np.ndarray) -> list:
    """Poses as ``[x, y, z, qx, qy, qz, qw]`` rows (metres, scalar-last quaternion)."""
    q = se3.quat_from_matrix(T[:, :3, :3])
    return [[float(v) for v in np.concatenate([t, qq])] for t, qq in zip(T[:, :3, 3], q)]


@dataclass
class PlanChoice:
    """Result of :func:`choose_poses` / :func:`next_best_pose`.

    ``n_eligible`` counts the candidates inside the bounds from which the camera sees the front
    of the target; ``n_back`` those inside the bounds that do not (never chosen).  ``warnings``
    hold convention notes (:func:`convention_note`).
    """

    indices: list
    base_T_gripper: np.ndarray = field(repr=False)
    criterion: str
    criterion_value: float
    n_candidates: int
    n_eligible: int
    n_fixed: int
    evaluation: PlanEvaluation | None = None
    exchanges: int = 0
    n_back: int = 0
    X: np.ndarray | None = field(default=None, repr=False)
    Z: np.ndarray | None = field(default=None, repr=False)
    setup: str = "eye_in_hand"
    recorded: np.ndarray | None = field(default=None, repr=False)
    warnings: list = field(default_factory=list)
    dof: int = 6
    x_std: np.ndarray | None = None    # predicted 1-sigma of X (ML, chosen set): rad x3, m x3

    def to_dict(self) -> dict:
        d = {"handeye_plan": 1, "setup": self.setup, "chosen_candidates": [int(i) for i in self.indices],
             "criterion": self.criterion, "criterion_value": float(self.criterion_value),
             "n_candidates": self.n_candidates, "n_eligible_in_bounds": self.n_eligible,
             "n_back_of_target": self.n_back, "n_recorded": self.n_fixed, "exchanges": self.exchanges,
             "target_convention": FRONT_RULE,
             "poses": {"frame": "base_T_gripper (pose of the gripper in the robot base frame), in the order chosen",
                       "units": "m", "columns": ["x", "y", "z", "qx", "qy", "qz", "qw"],
                       "chosen": _pose_rows(np.asarray(self.base_T_gripper))}}
        if self.recorded is not None and len(self.recorded):
            d["poses"]["recorded"] = _pose_rows(np.asarray(self.recorded))
        if self.X is not None and self.Z is not None:
            x, z = ("gripper_T_cam", "base_T_target") if self.setup == "eye_in_hand" else ("base_T_cam", "gripper_T_target")
            d["assumed"] = {"X": {"name": x, "matrix": np.asarray(self.X).tolist()},
                            "Z": {"name": z, "matrix": np.asarray(self.Z).tolist()}}
        if self.warnings:
            d["warnings"] = list(self.warnings)
        if self.evaluation is not None:
            d["evaluation"] = self.evaluation.to_dict()
        if self.dof != 6:
            d["dof"] = self.dof
            d["given"] = ("X's translation along the robot's rotation axis (z of X's parent frame) is given when "
                          "calibrating (calibrate(dof=4, camera_z=...)), not estimated: the plan does not determine it")
        if self.x_std is not None:
            d["predicted_std_X"] = {"rotation_deg": [float(np.degrees(v)) for v in self.x_std[:3]],
                                    "translation_mm": [float(1000 * v) for v in self.x_std[3:]],
                                    "what": "1-sigma of X's rotation (gripper/base axes) and translation from the "
                                            "maximum-likelihood information of the chosen stations" +
                                            ("; z translation given (0)" if self.dof == 4 else "")}
        return d

    def summary(self) -> str:
        what = "next pose" if self.n_fixed else "poses"
        lines = [f"handeye plan: chose {len(self.indices)} {what} of {self.n_eligible} eligible candidates "
                 f"({self.n_candidates} given), criterion {self.criterion}, {self.exchanges} exchanges: "
                 f"candidates {', '.join(str(int(i) + 1) for i in self.indices)} (counted from 1)"]
        if self.n_back:
            lines.append(f"{self.n_back} candidates inside the bounds do not see the front of the target and were "
                         f"skipped ({FRONT_RULE})")
        lines += [f"WARNING: {w}" for w in self.warnings]
        if self.x_std is not None:
            lines.append("predicted 1-sigma of X (maximum likelihood): rotation [deg] "
                         + " ".join(f"{np.degrees(v):.4f}" for v in self.x_std[:3]) + ", translation [mm] "
                         + " ".join(f"{1000 * v:.3f}" for v in self.x_std[3:])
                         + (" (z given, not estimated: dof=4)" if self.dof == 4 else ""))
        if self.evaluation is not None:
            lines += self.evaluation.summary().splitlines()
        return "\n".join(lines)


def choose_poses(
    candidates,
    k: int,
    *,
    X,
    Z,
    noise,
    setup: str = "eye_in_hand",
    bounds=None,
    recorded=None,
    criterion: str = "A",
    exchange: bool = True,
    exchange_passes: int = 2,
    method: str = DEFAULT_METHOD,
    pairing: str = "auto",
    dof: int = 6,
) -> PlanChoice:
    """Choose ``k`` of the candidate robot poses that minimize the predicted error of X.

    Greedy: start from the recorded stations (if any) and repeatedly add the candidate that
    lowers the criterion most; then exchange passes: swap a chosen and an unchosen candidate
    while that lowers the criterion (Fedorov's exchange).  Candidates outside ``bounds`` are
    never considered.

    Parameters
    ----------
    candidates : array_like (n, 4, 4)
        Candidate ``base_T_gripper`` poses (metres).
    k : int
        Number of poses to choose.
    X, Z : array_like (4, 4)
        Assumed transforms (e.g. from CAD, or a previous calibration).
    noise : NoiseModel or dict
    bounds : array_like (3, 2), optional
        Workspace bounds on the gripper position, base frame, metres.
    recorded : array_like (m, 4, 4), optional
        Robot poses already recorded; they are kept and the choice completes them.
    criterion : {"A", "D"}
    exchange_passes : int
        Solver-aware exchange passes after the ML exchange: swaps (the most promising by the
        ML criterion, plus seeded random ones) are scored with ``method``'s own first-order
        covariance (:func:`handeye.study.predict_covariances`, all swaps of a pass in one
        batch) and the best is taken while it lowers that criterion.  0 disables.
    dof : {6, 4}
        4: a robot that turns the tool about one axis only (SCARA, palletizer; candidates from
        :func:`generate_candidates` with ``dof=4``): the criterion is that of the estimated part,
        X's translation along the axis given (:func:`x_covariance`, as ``calibrate(dof=4)``
        estimates it); the 6-DOF closed-form solvers do not apply, so there are no solver-aware
        passes and the plan's :func:`evaluate_plan` is the 4-DOF one.  With ``dof=6``, candidates
        that leave a direction of X undetermined (all rotations about one axis) are refused.
        With ``dof=4`` a ``method`` or ``pairing`` of the six-axis solvers is refused.
    """
    noise = as_noise(noise)
    setup = motions.normalize_setup(setup)
    if dof == 4:
        from .. import reduced

        reduced.check_motion_options(method, pairing)      # nothing here could honour them
    if criterion not in CRITERIA:
        raise HandEyeError(f"criterion must be one of {CRITERIA}, got {criterion!r}")
    Gc, Cc = ideal_stations(candidates, X, Z, setup)
    X, Z = np.asarray(X, float), np.asarray(Z, float)
    n = len(Gc)
    inside = in_bounds(Gc, bounds) if bounds is not None else np.ones(n, bool)
    front = sees_front(Cc)
    eligible = np.flatnonzero(inside & front)
    k = int(k)
    if k < 1:
        raise HandEyeError(f"k must be >= 1, got {k}")
    notes = []
    if recorded is not None:
        note = convention_note(ideal_stations(recorded, X, Z, setup)[1], "recorded stations")
        if note:
            warnings.warn(note, HandEyeWarning, stacklevel=2)
            notes.append(note)
    if k > inside.sum():
        raise HandEyeError(f"cannot choose {k} poses: only {int(inside.sum())} of {n} candidates lie inside the bounds")
    if k > len(eligible):
        flipped = int((inside & sees_front(Cc @ _FLIP)).sum())
        hint = (f"; {flipped} would with a target z axis pointing out of the board (Z turned by 180 degrees about "
                "x): check which way your target frame's z axis points" if flipped > len(eligible) else "")
        raise HandEyeError(f"cannot choose {k} poses: only {len(eligible)} of the {int(inside.sum())} candidates "
                           f"{'inside the bounds ' if bounds is not None else ''}see the front of the target "
                           f"({FRONT_RULE}){hint}")
    keep = estimated_parameters(dof)
    Fc = station_information(Gc[eligible], Cc[eligible], X, Z, setup, noise)
    _check_determined(Fc.sum(0), keep, dof)
    if recorded is not None:
        Gr, Cr = ideal_stations(recorded, X, Z, setup)
        F0 = station_information(Gr, Cr, X, Z, setup, noise).sum(0)
        m = len(Gr)
    else:
        Gr = np.zeros((0, 4, 4))
        F0, m = np.zeros((12, 12)), 0
    F0 = F0 + _prior(Fc)
    lever = _lever(Cc[eligible])
    chosen: list[int] = []
    F = F0.copy()
    free = np.ones(len(eligible), bool)
    for _ in range(k):
        cand = np.flatnonzero(free)
        crit = design_criterion(x_covariance(F + Fc[cand], dof), criterion, lever)
        best = int(cand[int(np.argmin(crit))])
        chosen.append(best)
        free[best] = False
        F = F + Fc[best]
    swaps = 0
    if exchange and k < len(eligible):
        current = float(design_criterion(x_covariance(F, dof), criterion, lever))
        for _ in range(MAX_EXCHANGE):
            out = np.flatnonzero(free)
            ch = np.array(chosen)
            trial = F[None, None] - Fc[ch][:, None] + Fc[out][None, :]          # (k, n-k, 12, 12)
            crit = design_criterion(x_covariance(trial, dof), criterion, lever)
            a, b = np.unravel_index(int(np.argmin(crit)), crit.shape)
            if not crit[a, b] < current - 1e-9 * abs(current):
                break
            free[ch[a]], free[out[b]] = True, False
            F = F - Fc[ch[a]] + Fc[out[b]]
            chosen[a] = int(out[b])
            current = float(crit[a, b])
            swaps += 1
    if dof == 4 and exchange and exchange_passes:
        notes.append("dof=4: no solver-aware exchange passes (the closed-form solvers need six-axis motions); the "
                     "plan minimizes the maximum-likelihood criterion of the estimated part")
    if dof == 6 and exchange and exchange_passes and k < len(eligible) and m + k >= 3:
        chosen, more = _solver_exchange(chosen, free, F, Fc, Gc[eligible], Cc[eligible], Gr, X, Z, setup, noise,
                                        criterion, lever, method, pairing, int(exchange_passes))
        swaps += more
        F = F0 + Fc[np.array(chosen)].sum(0)
    idx = eligible[np.array(chosen)]
    covX = x_covariance(F, dof)
    value = float(design_criterion(covX, criterion, lever))
    G_plan = np.concatenate([Gr, Gc[idx]]) if m else Gc[idx]
    evaluation = None
    if len(G_plan) >= 3:
        evaluation = evaluate_plan(G_plan, X=X, Z=Z, noise=noise, setup=setup, method=method if dof == 6 else
                                   DEFAULT_METHOD, pairing=pairing if dof == 6 else "auto", dof=dof)
    return PlanChoice(indices=[int(i) for i in idx], base_T_gripper=Gc[idx], criterion=criterion,
                      criterion_value=value, n_candidates=n, n_eligible=len(eligible), n_fixed=m,
                      evaluation=evaluation, exchanges=swaps, n_back=int((inside & ~front).sum()), X=X, Z=Z,
                      setup=setup, recorded=Gr if m else None, warnings=notes, dof=int(dof),
                      x_std=np.sqrt(np.clip(np.diag(covX), 0.0, None)))


#: Motions solved per solver-aware exchange pass (bounds its cost).
SOLVER_EXCHANGE_MOTIONS = 400_000


def _solver_exchange(chosen, free, F, Fc, Gc, Cc, Gr, X, Z, setup, noise, kind, lever, method, pairing, passes):
    """Exchange passes scored by the solver's own first-order covariance (``exchange_passes`` of
    :func:`choose_poses`)."""
    from ..study import predict_covariances

    chosen, free = list(chosen), free.copy()
    Cr = ideal_stations(Gr, X, Z, setup)[1] if len(Gr) else np.zeros((0, 4, 4))
    n_set = len(Gr) + len(chosen)
    pairs = motions.station_pairs(n_set, pairing)
    per_set = 2 * 12 * n_set * len(pairs)
    rng = np.random.default_rng(0)
    swaps = 0

    def sets(ch):
        ch = np.asarray(ch)
        return (np.concatenate([np.broadcast_to(Gr, (len(ch),) + Gr.shape), Gc[ch]], 1),
                np.concatenate([np.broadcast_to(Cr, (len(ch),) + Cr.shape), Cc[ch]], 1))

    try:
        G0, C0 = sets([chosen])
        current = float(design_criterion(predict_covariances(G0, C0, X, pairs, setup=setup, method=method,
                                                             noise=noise), kind, lever)[0])
        for _ in range(passes):
            out = np.flatnonzero(free)
            ch = np.array(chosen)
            ml = design_criterion(x_covariance(F[None, None] - Fc[ch][:, None] + Fc[out][None, :]), kind,
                                  lever).ravel()
            q = int(min(len(ml), max(4, SOLVER_EXCHANGE_MOTIONS // per_set)))
            top = np.argsort(ml)[: (q + 1) // 2]
            rest = np.setdiff1d(np.arange(len(ml)), top)
            pick = np.concatenate([top, rng.choice(rest, min(len(rest), q - len(top)), replace=False)])
            a, b = np.unravel_index(pick, (len(ch), len(out)))
            trial = np.repeat(ch[None], len(pick), 0)
            trial[np.arange(len(pick)), a] = out[b]
            Gs, Cs = sets(trial)
            crit = design_criterion(predict_covariances(Gs, Cs, X, pairs, setup=setup, method=method,
                                                        noise=noise), kind, lever)
            best = int(np.argmin(crit))
            if not crit[best] < current * (1 - 1e-6):
                break
            free[ch[a[best]]], free[out[b[best]]] = True, False
            chosen[a[best]] = int(out[b[best]])
            F = F - Fc[ch[a[best]]] + Fc[out[b[best]]]
            current = float(crit[best])
            swaps += 1
    except HandEyeError:
        pass  # a swapped set the solver cannot handle: keep the ML choice
    return chosen, swaps


def _check_determined(F: np.ndarray, keep: np.ndarray, dof: int) -> None:
    """Refuse candidates whose information leaves an estimated direction of (X, Z) undetermined
    (all rotations about one axis: Zhuang & Roth 1991, Lemma 2; X's translation along the axis
    is then free, Ulrich & Steger 2016), naming ``dof=4`` when holding that direction would help."""
    def weakest(Fk):
        d = np.sqrt(np.clip(np.diag(Fk), 1e-300, None))
        lam = np.linalg.eigvalsh(Fk / np.outer(d, d))
        return lam[0] / max(lam[-1], 1e-300)

    if weakest(F[np.ix_(keep, keep)]) > 1e-9:
        return
    if dof == 6 and weakest(F[np.ix_(*(2 * [estimated_parameters(4)]))]) > 1e-9:
        raise HandEyeError("the candidates turn the tool about one axis only (a SCARA or 4-axis robot): they leave X's "
                           "translation along that axis undetermined (Zhuang & Roth 1991, Lemma 2); plan with dof=4 "
                           "and give that translation when calibrating (calibrate(dof=4, camera_z=...), "
                           "docs/reduced.md), or add candidates that tilt the tool")
    raise HandEyeError("the candidates do not determine X even together (their information is singular): they rotate "
                       "too little or about one axis without moving around it; widen the bounds or the rotations")


def next_best_pose(recorded, candidates, *, X, Z, noise, setup: str = "eye_in_hand", bounds=None,
                   criterion: str = "A", method: str = DEFAULT_METHOD, pairing: str = "auto",
                   dof: int = 6) -> PlanChoice:
    """The one candidate that most lowers the predicted error when added to the recorded
    stations (``recorded``: their robot poses ``(m, 4, 4)``); see :func:`choose_poses`."""
    rec = se3.check_poses(recorded, "recorded base_T_gripper")
    if rec.ndim != 3 or len(rec) < 1:
        raise HandEyeError("recorded robot poses must have shape (m, 4, 4) with m >= 1")
    return choose_poses(candidates, 1, X=X, Z=Z, noise=noise, setup=setup, bounds=bounds, recorded=rec,
                        criterion=criterion, exchange=False, method=method, pairing=pairing, dof=dof)
