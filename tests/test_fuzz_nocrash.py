"""No crash: random calibrations end in a result or a typed HandEyeError (issue 23).

A small fixed set of the cases of ``benchmarks/fuzz_nocrash.py`` (its simulator and its
checks: finite X, Z, covariance and noise sigmas, the summary and result dict written), shifted
by ``HANDEYE_TEST_SEED_OFFSET``, each in a worker process with a timeout; plus the seeds that
once crashed.  The full run (10,000 cases) is the benchmark's; its tally is in docs/benchmarks.md.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from conftest import shifted

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "fuzz_nocrash.py"
_spec = importlib.util.spec_from_file_location("fuzz_nocrash", _PATH)
fuzz = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fuzz)

#: Cases per run (the benchmark's seeds 10_000_000 + i, shifted by the run's seed offset).
N_CASES = 100

#: Seeds of the benchmark (unshifted) that once ended in a crash, a NaN or a hang.
ONCE_CRASHED: tuple[int, ...] = ()

#: Seconds a case may take (the slowest of the benchmark's cases take a few seconds).
TIMEOUT = 60.0


@pytest.fixture(scope="module")
def runner():
    r = fuzz.Runner(TIMEOUT)
    yield r
    r.close()


def test_the_simulated_cases_cover_every_kind_and_setup():
    cases = [fuzz.draw_case(shifted(10_000_000 + i)) for i in range(N_CASES)]
    assert {c["kind"] for c in cases} == set(fuzz.KINDS)
    assert {c["setup"] for c in cases} == {"eye_in_hand", "eye_to_hand"}
    assert min(c["n"] for c in cases) <= 5 and max(c["n"] for c in cases) >= 25


def test_random_calibrations_end_in_a_result_or_a_typed_error(runner):
    seeds = [shifted(10_000_000 + i) for i in range(N_CASES)] + list(ONCE_CRASHED)
    bad = []
    results = 0
    for s in seeds:
        out, detail = runner.run(s)
        if out not in ("result", "typed"):
            bad.append((s, out, detail))
        results += out == "result"
    assert not bad, bad
    assert results >= N_CASES // 2            # most of these cases are well posed


def test_the_checks_see_a_crash_and_a_nan(monkeypatch):
    import numpy as np

    import handeye

    case = next(c for c in map(fuzz.draw_case, range(shifted(10_000_000), shifted(10_001_000)))
                if c["kind"] == "robot6" and c["n"] >= 8)
    real = handeye.calibrate(case["G"], case["C"], setup=case["setup"])

    def raises(*a, **k):
        raise ValueError("array must not contain infs or NaNs")

    monkeypatch.setattr(handeye, "calibrate", raises)
    out, detail = fuzz.run_case(case)
    assert out == "crash" and "ValueError" in detail
    real.X = real.X.copy()
    real.X[0, 3] = np.nan
    monkeypatch.setattr(handeye, "calibrate", lambda *a, **k: real)
    assert fuzz.run_case(case)[0] == "nan"
    monkeypatch.undo()
    assert fuzz.run_case(dict(case, G=case["G"][:, :3]))[0] == "typed"      # (N, 3, 4): a PoseError
