"""Absolute poses -> motion pairs ``(A, B)`` with ``A @ X = X @ B``.

Eye-in-hand (``X = gripper_T_cam``)::

    A = inv(base_T_gripper[i]) @ base_T_gripper[j]
    B = cam_T_target[i] @ inv(cam_T_target[j])

Eye-to-hand (``X = base_T_cam``): the same with ``base_T_gripper`` replaced by its inverse.

Pairing strategies
------------------
``"all"``
    Every unordered pair of stations, ``N (N - 1) / 2`` motions.
``"consecutive"``
    Station ``k`` with station ``k + 1`` in the given order (a recorded trajectory).
``"reference"``
    Every station relative to one reference station.
``"strided"``
    ``4 N`` pairs ``(k, k + s)`` for four strides spread over the station set: linear cost.
``"auto"`` (default)
    ``"all"`` up to :data:`AUTO_ALL_MAX` stations, ``"strided"`` above.

Pairs are formed in the given station order; no canonical re-sorting is done, because a sort on
pose values flips when noise reorders two nearly equal keys and would make X jump for a tiny change
of the data.  The result is nevertheless independent of the station order for ``"all"`` (and so
``"auto"`` up to :data:`AUTO_ALL_MAX` stations): re-listing the stations only reverses the direction
of some motions, ``(A, B) -> (A^-1, B^-1)``, and every solver is symmetric in the direction of a
motion (the rotation equations are invariant under it; the translation least squares of
:func:`handeye.solvers.translation.solve_translation` stacks both directions).  ``"consecutive"``,
``"reference"`` and ``"strided"`` choose *which* stations are paired from the given order.

One representation
------------------
:func:`build` is the one motion builder of the library (calibrate, the robust loop, the
sensitivity study, the planner): stations ``(..., N, 4, 4)`` and index pairs ``(..., M, 2)``
give a :class:`Motions` whose quaternions, angles and axes are computed once, when first asked
for, and shared by everything that reads them (the Lemma 2 checks, the closed-form solver,
``sigma_min(G)``, the half-turn check).  :func:`robot_poses` is the one place that knows which
side of the robot pose a setup uses.
"""

from __future__ import annotations

import functools

from dataclasses import dataclass, field

import numpy as np

from . import se3
from .errors import HandEyeError, PoseError

SETUPS = ("eye_in_hand", "eye_to_hand")
PAIRINGS = ("auto", "all", "consecutive", "reference", "strided")
#: Up to this many stations the default pairing uses all pairs.
AUTO_ALL_MAX = 100


def normalize_setup(setup: str) -> str:
    """Accept ``eye_in_hand``/``eye-in-hand`` (and the eye-to-hand forms); reject the rest."""
    s = str(setup).replace("-", "_").lower()
    if s not in SETUPS:
        raise HandEyeError(f"setup must be 'eye_in_hand' or 'eye_to_hand', got {setup!r}")
    return s


def station_pairs(n: int, pairing: str = "auto", *, reference: int = 0, order=None) -> np.ndarray:
    """Index pairs ``(P, 2)`` of stations for a pairing strategy (see module docstring).

    ``order`` (optional) relabels the stations: pairs are formed on ``order[k]``.
    """
    if pairing not in PAIRINGS:
        raise HandEyeError(f"pairing must be one of {PAIRINGS}, got {pairing!r}")
    if n < 2:
        raise HandEyeError(f"need at least 2 stations to form a motion, got {n}")
    if pairing == "consecutive":
        return np.stack([np.arange(n - 1), np.arange(1, n)], 1)
    if pairing == "reference":
        if not -n <= reference < n:
            raise HandEyeError(f"reference station {reference} is out of range for {n} stations")
        r = reference % n
        others = np.delete(np.arange(n), r)
        return np.stack([np.full(n - 1, r), others], 1)
    order = np.arange(n) if order is None else np.asarray(order)
    if pairing == "auto":
        pairing = "all" if n <= AUTO_ALL_MAX else "strided"
    if pairing == "all":
        i, j = np.triu_indices(n, 1)
    else:  # strided: strides spread over the given order, each pair taken once
        i, j = _strided_pairs(n)
    return np.stack([order[i], order[j]], 1)


def _strided_strides(n: int) -> list[int]:
    """The four (or fewer) strides of the ``"strided"`` pairing of ``n`` stations, all in ``[1, n // 2]``."""
    return sorted({max(1, n // d) for d in (2, 3, 5, 7)} | {1})[:4]


def _strided_pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The unordered pairs ``{k, (k + s) mod n}`` over the strides ``s`` of :func:`_strided_strides`,
    each once, as ``(lo, hi)`` sorted lexicographically (what ``np.unique`` of ``lo * n + hi``
    gives), formed without a sort.

    With ``1 <= s <= n / 2`` the pair of ``k`` and stride ``s`` is ``(a, a + s)`` with
    ``a = k`` when ``k + s < n``, else ``(a, a + n - s)`` with ``a = k + s - n < s``.  So the
    partners of ``a`` are ``a + s`` (``a + s < n``) and ``a + n - s`` (``a < s``); since
    ``s <= n - s`` they ascend as ``a + s`` for ascending ``s`` then ``a + n - s`` for descending
    ``s``.  Two strides give the same pair only for ``s = n - s`` (``2 s = n``), where both forms
    coincide and one is kept.
    """
    s = np.asarray(_strided_strides(n))
    a = np.arange(n)[:, None]
    s_desc = s[::-1]
    hi = np.concatenate([a + s, a + n - s_desc], 1)                      # (n, 2 len(s)), rows ascending
    keep = np.concatenate([a + s < n, (a < s_desc) & (2 * s_desc != n)], 1)
    lo = np.broadcast_to(a, hi.shape)
    return lo[keep], hi[keep]


@functools.lru_cache(maxsize=AUTO_ALL_MAX)
def _cached_all_pairs(n: int) -> np.ndarray:
    return _frozen(station_pairs(n, "all"))


def _all_pairs(n: int) -> np.ndarray:
    """``station_pairs(n, "all")``, read-only; kept for the sizes of ``pairing="auto"``'s all pairs
    (formed once per size, not once per calibration)."""
    return _cached_all_pairs(n) if n <= AUTO_ALL_MAX else _frozen(station_pairs(n, "all"))


def robot_poses(base_T_gripper, setup: str, *, inverse: bool = False) -> np.ndarray:
    """The robot-side pose ``P_i`` of each station in ``P_i @ X @ cam_T_target[i] = Z``.

    Eye-in-hand (``X = gripper_T_cam``, ``Z = base_T_target``): ``P = base_T_gripper``;
    eye-to-hand (``X = base_T_cam``, ``Z = gripper_T_target``): ``P = gripper_T_base``, the
    inverse.  The robot motions are ``A = P_i^-1 P_j``.  ``inverse=True`` returns ``P^-1`` (the
    poses inverted for eye-in-hand, as given for eye-to-hand) without inverting twice.  The map is
    an involution: ``robot_poses(robot_poses(G, s), s) == G``.
    """
    flip = (normalize_setup(setup) == "eye_to_hand") != bool(inverse)
    return se3.inv(base_T_gripper) if flip else np.asarray(base_T_gripper, dtype=float)


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)       # shared by every reader: none may change it in place
    return a


def _vnorm(q: np.ndarray) -> np.ndarray:
    """Norms of the vector parts of quaternions ``(..., 4)``."""
    v = q[..., :3]
    return np.sqrt(np.einsum("...i,...i->...", v, v))


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.sqrt(np.einsum("...i,...i->...", v, v))[..., None]
    return v / np.where(n > 0, n, np.inf)


#: The rotation quantities of :class:`Motions`: name -> how it is computed (from the others).
def _motion_quaternions(m, robot: bool) -> np.ndarray:
    """Canonical (``w >= 0``) quaternions of the robot (``A``) or sensor (``B``) motions.

    Motions of stations: products of the station quaternions, each station rotation converted
    once (``a_ij = p_i^* p_j`` for ``A = P_i^-1 P_j``, ``b_ij = c_i c_j^*`` for ``B = C_i C_j^-1``;
    docs/allpairs.md), no motion matrix formed or converted.  Motions given as stacks: their
    matrices converted (:func:`handeye.se3.quat_from_matrix`).
    """
    pairs = m.pairs if m.robot is not None else None
    if pairs is None:
        return se3.quat_from_matrix((m.A if robot else m.B)[..., :3, :3])
    i, j = pairs[..., 0], pairs[..., 1]
    q = m.q_robot if robot else m.q_sensor
    # p_i^* p_j and c_i c_j^*: one Hamilton product of the gathered (M, 4) quaternions (no (M, 4, 4)
    # product matrix gathered)
    left = se3.quat_conjugate(q) if robot else q
    right = q if robot else se3.quat_conjugate(q)
    if i.size <= _FEW_MOTIONS:
        # few motions: the product as one matrix per station, L(p_i^*) p_j, L(c_i) c_j^* (fewer calls)
        L = (q @ (_CONJ_LEFT if robot else _LEFT)).reshape(q.shape[:-1] + (4, 4))
        out = (L[..., i, :, :] @ right[..., j, :, None])[..., 0]
    else:
        out = se3.quat_multiply(left[..., i, :], right[..., j, :])
    out *= np.where(out[..., 3:] < 0, -1.0, 1.0)
    return out


#: Up to this many motions the motion products take the forms with fewer numpy calls; beyond, the
#: forms that gather less memory (the same values to rounding: tests/test_closed_form_sums.py).
_FEW_MOTIONS = 4096


def _product_maps() -> tuple[np.ndarray, np.ndarray]:
    """``W`` (4, 16) with ``(q @ W).reshape(4, 4) = L`` such that ``L p = q^* p`` (robot motions) and
    ``L p = q p`` (sensor motions), Hamilton products of scalar-last quaternions."""
    E = np.eye(4)
    out = []
    for conj in (True, False):
        W = np.zeros((4, 4, 4))          # [m, k, n]: (q p)_k = sum_mn q_m p_n W[m, k, n]
        for a in range(4):
            for b in range(4):
                W[a, :, b] = se3.quat_multiply(se3.quat_conjugate(E[a]) if conj else E[a], E[b])
        out.append(W.reshape(4, 16))
    return out[0], out[1]


_CONJ_LEFT, _LEFT = _product_maps()


_ROTATION_QUANTITIES = {
    "qa": lambda m: _motion_quaternions(m, True),
    "qb": lambda m: _motion_quaternions(m, False),
    "angle_a": lambda m: 2.0 * np.arctan2(_vnorm(m.qa), m.qa[..., 3]),
    "angle_b": lambda m: 2.0 * np.arctan2(_vnorm(m.qb), m.qb[..., 3]),
    "axis_a": lambda m: _unit(m.qa[..., :3]),
    "axis_b": lambda m: _unit(m.qb[..., :3]),
}
_STATION_QUANTITIES = {
    "q_robot": lambda m: None if m.robot is None else se3.quat_from_matrix(m.robot[..., :3, :3]),
    "q_sensor": lambda m: None if m.sensor is None else se3.quat_from_matrix(m.sensor[..., :3, :3]),
}


def _cached(name: str, compute, doc: str) -> property:
    def get(self):
        cache = self._cache
        if name not in cache:
            v = compute(self)
            cache[name] = None if v is None else _frozen(v)
        return cache[name]

    return property(get, doc=doc)


def _motion_stacks(m) -> tuple[np.ndarray, np.ndarray]:
    """``A = P_i^-1 P_j`` and ``B = C_i C_j^-1`` of the stations of ``m`` (one inverse per station)."""
    pairs = m.pairs
    i, j = pairs[..., 0], pairs[..., 1]
    P, C = m.robot, m.sensor
    return _products(se3.inv(P), i, P, j), _products(C, i, se3.inv(C), j)


def _products(L: np.ndarray, i: np.ndarray, R: np.ndarray, j: np.ndarray) -> np.ndarray:
    """``L[i] @ R[j]`` for rigid transforms: the rotation and translation parts of the stations made
    contiguous once (N of them), then gathered and multiplied as 3 x 3 stacks (no (M, 4, 4) copies of
    the factors, no fancy indexing of strided views)."""
    if i.size <= _FEW_MOTIONS:     # few motions: one 4 x 4 product (fewer calls, the same values to rounding)
        return L[..., i, :, :] @ R[..., j, :, :]
    RL = np.ascontiguousarray(L[..., :3, :3])[..., i, :, :]
    out = np.empty(RL.shape[:-2] + (4, 4))
    out[..., :3, :3] = RL @ np.ascontiguousarray(R[..., :3, :3])[..., j, :, :]
    t = (RL @ np.ascontiguousarray(R[..., :3, 3])[..., j, :, None])[..., 0]
    t += np.ascontiguousarray(L[..., :3, 3])[..., i, :]
    out[..., :3, 3] = t
    out[..., 3, :3] = 0.0
    out[..., 3, 3] = 1.0
    return out


def _stack(which: int):
    def get(self):
        given = self._A if which == 0 else self._B
        if given is not None:
            return given
        formed = self._formed
        if "A" not in formed:
            formed["A"], formed["B"] = _motion_stacks(self)
        return formed["A" if which == 0 else "B"]

    return property(get, doc=("Robot" if which == 0 else "Sensor") + " motions (..., M, 4, 4), formed on first use.")


@dataclass(frozen=True, eq=False)
class Motions:
    """Motion pairs ``A @ X = X @ B`` with their rotations' quaternions, angles and axes.

    ``A`` and ``B`` are ``(..., M, 4, 4)`` (a leading batch of problems is allowed).  Built by
    :func:`build` from stations, it also holds the station poses it came from (``robot`` is
    :func:`robot_poses`, ``sensor`` is ``cam_T_target``, both ``(..., N, 4, 4)``) and the station
    index ``pairs`` ``(..., M, 2)`` of each motion (``A = robot[i]^-1 robot[j]``, ``B = sensor[i]
    sensor[j]^-1``).  Built from motions alone (``Motions(A, B)``), those are None.

    Built from stations, the motion stacks ``A``, ``B`` (and, for all pairs, ``pairs``) are formed
    only when first read: a solver with an all-pairs station form (``all_pairs`` True: every
    unordered pair of the stations, :mod:`handeye.allpairs`) never needs the ``N (N - 1) / 2``
    motions.

    The rotation quantities are computed from the matrices on first use, then kept (read-only)
    and shared with the motions derived by :meth:`scaled`: quaternions ``qa``, ``qb``
    ``(..., M, 4)`` scalar-last with ``w >= 0`` (:func:`handeye.se3.quat_from_matrix`), angles
    ``angle_a``, ``angle_b`` in ``[0, pi]`` (``2 atan2(|v|, w)``), unit axes ``axis_a``,
    ``axis_b`` (zero for a motion that does not rotate), and the station quaternions
    ``q_robot``, ``q_sensor`` ``(..., N, 4)`` (None without stations).
    """

    _A: np.ndarray | None
    _B: np.ndarray | None
    _pairs: np.ndarray | None = None
    robot: np.ndarray | None = None
    sensor: np.ndarray | None = None
    setup: str | None = None
    all_pairs: bool = field(default=False, kw_only=True)
    _cache: dict = field(default_factory=dict, repr=False, kw_only=True)
    _formed: dict = field(default_factory=dict, repr=False, kw_only=True)   # this instance's own A, B, pairs
    _sums: dict = field(default_factory=dict, repr=False, kw_only=True)     # this instance's station sums

    A = _stack(0)
    B = _stack(1)
    qa = _cached("qa", _ROTATION_QUANTITIES["qa"], "Quaternions of the robot motions (x, y, z, w), w >= 0.")
    qb = _cached("qb", _ROTATION_QUANTITIES["qb"], "Quaternions of the sensor motions (x, y, z, w), w >= 0.")
    angle_a = _cached("angle_a", _ROTATION_QUANTITIES["angle_a"], "Rotation angles of A (rad, [0, pi]).")
    angle_b = _cached("angle_b", _ROTATION_QUANTITIES["angle_b"], "Rotation angles of B (rad, [0, pi]).")
    axis_a = _cached("axis_a", _ROTATION_QUANTITIES["axis_a"], "Unit rotation axes of A (0 without rotation).")
    axis_b = _cached("axis_b", _ROTATION_QUANTITIES["axis_b"], "Unit rotation axes of B (0 without rotation).")
    q_robot = _cached("q_robot", _STATION_QUANTITIES["q_robot"], "Quaternions of the robot-side station poses.")
    q_sensor = _cached("q_sensor", _STATION_QUANTITIES["q_sensor"], "Quaternions of the sensor station poses.")

    @property
    def pairs(self) -> np.ndarray | None:
        """Station indices ``(..., M, 2)`` of the motions (None for motions given as stacks)."""
        if self._pairs is None and self.all_pairs:
            if "pairs" not in self._formed:
                self._formed["pairs"] = _all_pairs(self.n_stations)
            return self._formed["pairs"]
        return self._pairs

    @property
    def n_stations(self) -> int | None:
        return None if self.robot is None else self.robot.shape[-3]

    def __len__(self) -> int:
        return self.n_motions

    @property
    def n_motions(self) -> int:
        if self.all_pairs:
            n = self.n_stations
            return n * (n - 1) // 2
        if self._A is not None:
            return self._A.shape[-3]
        return self._pairs.shape[-2]

    def translation_sums(self) -> tuple[np.ndarray, np.ndarray]:
        """``sum |t_A|^2`` and ``sum |t_B|^2`` over all pairs of the stations
        (:func:`handeye.allpairs.motion_translation_sums`; ``all_pairs`` only), computed once per
        instance (a scaled copy has its own: they depend on the translations)."""
        if "translation" not in self._sums:
            from . import allpairs

            self._sums["translation"] = allpairs.motion_translation_sums(self.robot, self.sensor)
        return self._sums["translation"]

    @property
    def quats(self) -> tuple[np.ndarray, np.ndarray]:
        """``(qa, qb)``: what a solver takes as ``quats=`` instead of converting the matrices."""
        return self.qa, self.qb

    def scaled(self, s, *, release: bool = False) -> "Motions":
        """The motions (and stations) with translations multiplied by ``s`` (a scalar or one per
        problem, of the batch shape).  The rotations are the same, so their quantities are shared
        both ways: computed on either, they are computed for both.  Motions not yet formed from
        the stations are formed, when read, from the scaled stations.

        ``release``: the stacks this instance formed from its stations are handed to the scaled
        copy and scaled in place instead of copied (they are formed again, with the same values,
        if this instance is read again): one set of motion stacks in memory, not two."""
        s = np.asarray(s, dtype=float)

        def scale(T, own=False):
            if T is None:
                return None
            out = T if own else np.array(T, dtype=float)
            t = out[..., :3, 3]
            t *= s.reshape(s.shape + (1,) * (t.ndim - s.ndim))
            return out

        # stacks given or already formed are scaled; the others are formed, when read, from the
        # scaled stations
        own = release and self._A is None and "A" in self._formed
        if own:
            A, B = self._formed.pop("A"), self._formed.pop("B")
        else:
            A = self._A if self._A is not None else self._formed.get("A")
            B = self._B if self._B is not None else self._formed.get("B")
        return Motions(scale(A, own), scale(B, own), self._pairs, scale(self.robot), scale(self.sensor), self.setup,
                       all_pairs=self.all_pairs, _cache=self._cache)

    def take(self, keep) -> "Motions":
        """The motions ``keep`` (an index or mask over the last motion axis), with the rotation
        quantities already computed; the stations are kept."""
        cache = {k: v for k, v in self._cache.items() if k in _STATION_QUANTITIES}
        for k in _ROTATION_QUANTITIES:
            if k in self._cache:
                v = self._cache[k]
                cache[k] = _frozen(v[..., keep, :] if v.ndim == self.A.ndim - 1 else v[..., keep])
        return Motions(self.A[..., keep, :, :], self.B[..., keep, :, :],
                       None if self.pairs is None else self.pairs[..., keep, :], self.robot, self.sensor,
                       self.setup, _cache=cache)

    def explicit(self, max_stations: int = None) -> "Motions":
        """Motions whose stacks may be formed: these, or for all pairs of more than
        ``max_stations`` (default :data:`AUTO_ALL_MAX`) stations the linear-size ``"strided"``
        subset of them (for the per-motion diagnostics: angles, axes, their medians and extremes),
        sharing the station quaternions."""
        max_stations = AUTO_ALL_MAX if max_stations is None else max_stations
        if not self.all_pairs or self.n_stations <= max_stations:
            return self
        cache = {k: v for k, v in self._cache.items() if k in _STATION_QUANTITIES}
        return Motions(None, None, station_pairs(self.n_stations, "strided"), self.robot, self.sensor, self.setup,
                       _cache=cache)


def as_motions(A, B=None) -> Motions:
    """``A`` if it is a :class:`Motions`, else ``Motions(A, B)`` of float arrays (not validated)."""
    if isinstance(A, Motions):
        if B is not None:
            raise HandEyeError("give either a Motions or the motion stacks A and B, not both")
        return A
    if B is None:
        raise HandEyeError("the sensor motions B are missing")
    return Motions(np.asarray(A, dtype=float), np.asarray(B, dtype=float))


def build(G, C, *, setup: str, pairing: str = "auto", reference: int = 0, pairs=None, quats=None) -> Motions:
    """The motion builder: stations -> :class:`Motions` (no validation: for poses already checked).

    Parameters
    ----------
    G, C : ndarray, shape (..., N, 4, 4)
        ``base_T_gripper`` and ``cam_T_target`` of N stations (any leading batch, e.g. trials).
    setup : {"eye_in_hand", "eye_to_hand"}
    pairing, reference
        As in :func:`station_pairs` (used when ``pairs`` is not given).
    pairs : ndarray, shape (..., M, 2), optional
        Station indices ``(i, j)`` of each motion.  A leading batch of pairs broadcasts against
        the stations: stations ``(*S, N, 4, 4)`` and pairs ``(*P, M, 2)`` give motions
        ``(*S, *P, M, 4, 4)`` (e.g. the leave-one-out subsets of every trial).

    Returns
    -------
    Motions
        ``A = P_i^-1 P_j`` with ``P`` = :func:`robot_poses` and ``B = C_i C_j^-1``, one inverse
        per station (not per motion), formed when first read; ``all_pairs`` is True when the
        pairs are every unordered pair in :func:`station_pairs` order (``"all"``, ``"auto"`` up to
        :data:`AUTO_ALL_MAX` stations, or those pairs given).
    quats : (q_G, q_C), optional
        The canonical quaternions (:func:`handeye.se3.quat_from_matrix`) of the rotations of ``G``
        and ``C`` when the caller has them (:func:`handeye.calibrate` converts each station
        rotation once): the station quaternions are then not converted again (eye-to-hand, the
        robot-side ones are the conjugates, the rotations of the inverted poses).
    """
    setup = normalize_setup(setup)
    G = np.asarray(G, dtype=float)
    C = np.asarray(C, dtype=float)
    n = G.shape[-3]
    cache = {}
    if quats is not None:
        qG, qC = (np.asarray(q, dtype=float) for q in quats)
        cache = {"q_robot": _frozen(se3.quat_conjugate(qG) if setup == "eye_to_hand" else qG.copy()),
                 "q_sensor": _frozen(qC.copy())}
    if pairs is None:
        if pairing not in PAIRINGS:
            raise HandEyeError(f"pairing must be one of {PAIRINGS}, got {pairing!r}")
        if pairing == "all" or (pairing == "auto" and n <= AUTO_ALL_MAX):
            if n < 2:
                raise HandEyeError(f"need at least 2 stations to form a motion, got {n}")
            return Motions(None, None, None, robot_poses(G, setup), C, setup, all_pairs=True, _cache=cache)
        pairs = station_pairs(n, pairing, reference=reference)
    pairs = np.asarray(pairs)
    all_pairs = pairs.ndim == 2 and len(pairs) == n * (n - 1) // 2 and np.array_equal(pairs, station_pairs(n, "all"))
    return Motions(None, None, None if all_pairs else pairs, robot_poses(G, setup), C, setup, all_pairs=all_pairs,
                   _cache=cache)


def motions_from_poses(
    base_T_gripper,
    cam_T_target,
    *,
    setup: str = "eye_in_hand",
    pairing: str = "auto",
    reference: int = 0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Motion pairs from absolute poses, validated here (:func:`build` on checked poses).

    Parameters
    ----------
    base_T_gripper, cam_T_target : ndarray, shape (N, 4, 4)
        Robot and sensor poses of the same N stations, in metres.
    setup : {"eye_in_hand", "eye_to_hand"}
    pairing : {"auto", "all", "consecutive", "reference", "strided"}
    reference : int
        Reference station for ``pairing="reference"``.

    Returns
    -------
    A, B : ndarray, shape (M, 4, 4)
        Robot and sensor motions with ``A @ X = X @ B``.
    pairs : ndarray, shape (M, 2)
        Station indices ``(i, j)`` of each motion.
    """
    G = se3.check_poses(base_T_gripper, "base_T_gripper")
    C = se3.check_poses(cam_T_target, "cam_T_target")
    if G.ndim != 3 or C.ndim != 3:
        raise HandEyeError("absolute poses must have shape (N, 4, 4)")
    if len(G) != len(C):
        raise PoseError(
            "cam_T_target", None,
            f"{len(C)} sensor poses for {len(G)} robot poses: the counts must match, one pair per station",
        )
    m = build(G, C, setup=setup, pairing=pairing, reference=reference)
    return m.A, m.B, m.pairs


def target_pose(base_T_gripper: np.ndarray, cam_T_target: np.ndarray, X: np.ndarray, setup: str):
    """Per-station predictions of Z and their mean.

    Eye-in-hand: ``Z_i = base_T_gripper[i] @ X @ cam_T_target[i]`` (base_T_target);
    eye-to-hand: ``Z_i = inv(base_T_gripper[i]) @ X @ cam_T_target[i]`` (gripper_T_target).
    The mean rotation is the chordal L2 mean (``Rotation.mean``: the quaternion maximizing
    ``sum (q . q_i)^2``), computed as the nearest rotation to the sum of the matrices, which
    maximizes ``tr(R^T sum R_i) = sum (4 (q . q_i)^2 - 1)``: the same rotation, with one 3x3 SVD
    instead of N conversions.  Translations are averaged.
    """
    Zi = robot_poses(base_T_gripper, setup) @ X @ cam_T_target
    R = se3.nearest_rotation(Zi[:, :3, :3].sum(axis=0))
    return se3.make(R, Zi[:, :3, 3].mean(axis=0)), Zi
