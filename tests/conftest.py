"""Shared test fixtures.

Layout: the tests mirror ``src/handeye``. ``test_<module>.py`` tests ``handeye.<module>``, and
``test_<module>_<aspect>.py`` one aspect of it (``test_io_poses_formats.py`` tests
``handeye.io.poses`` on vendor formats, ``test_solvers_zhuang_roth.py`` tests
``handeye.solvers.zhuang_roth``). ``test_solver_laws.py`` holds the laws every registered solver
obeys; ``test_readme.py``, ``test_roundtrip.py`` and ``test_target_convention.py`` are end-to-end
checks across modules.

``HANDEYE_TEST_SEED_OFFSET`` shifts every seed drawn through :func:`seeded`, :func:`shifted`
(integer seeds handed to the library) and the ``rng`` fixture, so CI can check that no test is
tuned to its seeds: a law must hold for any draw. Tests never call ``np.random.default_rng``
with a literal seed.
"""

from __future__ import annotations

import os
import warnings

import numpy as np
import pytest

SEED_OFFSET = int(os.environ.get("HANDEYE_TEST_SEED_OFFSET", "0"))


def seeded(seed: int) -> np.random.Generator:
    """A generator for ``seed`` shifted by the run's seed offset."""
    return np.random.default_rng(seed + SEED_OFFSET)


def shifted(seed: int) -> int:
    """``seed`` shifted by the run's seed offset, for library calls that take an integer seed."""
    return seed + SEED_OFFSET


@pytest.fixture
def rng(request) -> np.random.Generator:
    """A generator seeded from the test's name and the run's seed offset."""
    return np.random.default_rng([SEED_OFFSET, sum(map(ord, request.node.name))])


#: The rig tests' PnP-like camera noise, white robot noise (no kinematic error) and cameras.
RIG_PNP = dict(sensor_rot=float(np.radians(0.05)), sensor_trans=2e-4)
RIG_WHITE = dict(kinematic_error=False, robot_rot=float(np.radians(0.03)), robot_trans=3e-4, **RIG_PNP)
RIG_CAMS = ("a", "b", "c")


def quiet(fn, *a, **k):
    """``fn(*a, **k)`` with its warnings silenced (tests that judge results, not warnings)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fn(*a, **k)


def write_rig_csv(tmp_path, rs, cams) -> None:
    """The robot file and one file per camera (``id,x,y,z,qx,qy,qz,qw``; a camera's file lists only
    the stations it saw) of simulated rig stations ``rs`` (:func:`handeye.simulate.rig_stations`)."""
    from handeye import se3

    def rows(T):
        return np.concatenate([T[:, :3, 3], se3.quat_from_matrix(T[:, :3, :3])], 1)

    def text(ids, R):
        return "id,x,y,z,qx,qy,qz,qw\n" + "".join(
            f"s{k}," + ",".join(f"{v:.17g}" for v in r) + "\n" for k, r in zip(ids, R))

    (tmp_path / "robot.csv").write_text(text(range(len(rs.base_T_gripper)), rows(rs.base_T_gripper)))
    for c in cams:
        C = rs.cam_T_target[(c, "target")]
        seen = np.flatnonzero(~np.isnan(C).all(axis=(1, 2)))
        (tmp_path / f"{c}.csv").write_text(text(seen, rows(C[seen])))
