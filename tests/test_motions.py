"""motions: station pairings (all, consecutive, reference, strided) and station-count checks."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import seeded
import handeye
from handeye import motions, se3, simulate
from handeye.errors import DegenerateMotionError, PoseError


def test_counts_must_match():
    st = simulate.stations(seeded(0), 6)
    with pytest.raises(PoseError, match="5 sensor poses for 6 robot poses"):
        handeye.calibrate(st.base_T_gripper, st.cam_T_target[:5])


def test_too_few_stations():
    st = simulate.stations(seeded(0), 2)
    with pytest.raises(DegenerateMotionError, match="at least 3 stations"):
        handeye.calibrate(st.base_T_gripper, st.cam_T_target)


@pytest.mark.parametrize("pairing, count", [("all", 15), ("consecutive", 5), ("reference", 5), ("auto", 15)])
def test_pairings(pairing, count):
    st = simulate.stations(seeded(1), 6)
    A, B, pairs = motions.motions_from_poses(st.base_T_gripper, st.cam_T_target, pairing=pairing)
    assert len(A) == count == len(pairs)
    np.testing.assert_allclose(A @ st.X, st.X @ B, atol=1e-10)
    res = handeye.calibrate(st.base_T_gripper, st.cam_T_target, pairing=pairing)
    assert max(se3.pose_error(res.X, st.X)) < 1e-7


def test_strided_pairing_is_linear_and_order_free():
    pairs = motions.station_pairs(1000, "auto", order=np.arange(1000))
    assert 1000 <= len(pairs) <= 4000
    assert len({tuple(sorted(p)) for p in pairs.tolist()}) == len(pairs)
    st = simulate.add_noise(seeded(2), simulate.stations(seeded(3), 60),
                            sensor_rot=1e-3, sensor_trans=1e-3)
    perm = seeded(4).permutation(60)
    r1 = handeye.calibrate(st.base_T_gripper, st.cam_T_target)
    r2 = handeye.calibrate(st.base_T_gripper[perm], st.cam_T_target[perm])
    np.testing.assert_allclose(r1.X, r2.X, atol=1e-10)


def test_bad_pairing_and_setup_names():
    st = simulate.stations(seeded(1), 4)
    with pytest.raises(handeye.HandEyeError, match="pairing must be one of"):
        handeye.calibrate(st.base_T_gripper, st.cam_T_target, pairing="random")
    with pytest.raises(handeye.HandEyeError, match="setup must be"):
        handeye.calibrate(st.base_T_gripper, st.cam_T_target, setup="eye-on-hand")
    with pytest.raises(handeye.HandEyeError, match="out of range"):
        handeye.calibrate(st.base_T_gripper, st.cam_T_target, pairing="reference", reference=7)


def _strided_by_unique(n):
    """The strided pairing as first written: every (k, k + s mod n), deduplicated by np.unique."""
    strides = sorted({max(1, n // d) for d in (2, 3, 5, 7)} | {1})[:4]
    k = np.arange(n)
    i = np.concatenate([k for _ in strides])
    j = np.concatenate([(k + s) % n for s in strides])
    keep = i != j
    uniq = np.unique(np.minimum(i, j)[keep] * n + np.maximum(i, j)[keep])
    return np.stack([uniq // n, uniq % n], 1)


@pytest.mark.parametrize("n", [*range(2, 130), 140, 210, 211, 420, 1000, 1001, 2310, 4999, 5040, 99_999, 100_000])
def test_strided_dedupe_equals_unique(n):
    """The arithmetic dedupe of the strided pairs gives np.unique's pairs, in its order, for every
    small n (strides colliding, 2 s = n) and awkward large ones (multiples of 2, 3, 5, 7, primes)."""
    got = motions.station_pairs(n, "strided")
    np.testing.assert_array_equal(got, _strided_by_unique(n))
    assert got.dtype.kind == "i"


def test_strided_dedupe_relabels_by_order():
    n = 57
    order = seeded(5).permutation(n)
    np.testing.assert_array_equal(motions.station_pairs(n, "strided", order=order), order[_strided_by_unique(n)])
