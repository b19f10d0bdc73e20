"""handeye.stats: the one home of the distributions, against scipy.stats itself."""

from __future__ import annotations

import ast
import pathlib

import numpy as np
import pytest
import scipy.stats as ss

from handeye import stats

X = np.array([-1.0, 0.0, 1e-12, 0.3, 1.0, 4.0, 37.5, 1e4, np.inf, np.nan])
Q = np.array([-0.1, 0.0, 1e-9, 0.025, 0.5, 0.95, 1.0 - 1e-9, 1.0, 1.1, np.nan])
DF = [0.5, 1.0, 3.0, 6.0, 17.5, 400.0]


@pytest.mark.parametrize("df", DF + [0.0, -1.0])
def test_chi2_is_scipys(df):
    with np.errstate(invalid="ignore"):
        for name in ("sf", "cdf", "pdf"):
            np.testing.assert_allclose(getattr(stats.chi2, name)(X, df), getattr(ss.chi2, name)(X, df), rtol=1e-12, equal_nan=True)
        for name in ("isf", "ppf"):
            np.testing.assert_allclose(getattr(stats.chi2, name)(Q, df), getattr(ss.chi2, name)(Q, df), rtol=1e-10, equal_nan=True)


@pytest.mark.parametrize("dfn", [1.0, 3.0, 6.0])
@pytest.mark.parametrize("dfd", [0.0, 2.0, 9.5, 1e3])
def test_f_is_scipys(dfn, dfd):
    with np.errstate(invalid="ignore"):
        np.testing.assert_allclose(stats.f.sf(X, dfn, dfd), ss.f.sf(X, dfn, dfd), rtol=1e-12, equal_nan=True)
        for name in ("ppf", "isf"):
            np.testing.assert_allclose(getattr(stats.f, name)(Q, dfn, dfd), getattr(ss.f, name)(Q, dfn, dfd), rtol=1e-10, equal_nan=True)


@pytest.mark.parametrize("df", DF + [0.0])
def test_t_and_normal_are_scipys(df):
    with np.errstate(invalid="ignore"):
        np.testing.assert_allclose(stats.t.ppf(Q, df), ss.t.ppf(Q, df), rtol=1e-10, equal_nan=True)
    np.testing.assert_allclose(stats.norm.ppf(Q), ss.norm.ppf(Q), rtol=1e-12, equal_nan=True)
    assert stats.two_sided_z(0.95) == pytest.approx(ss.norm.ppf(0.975), rel=1e-14)
    if df > 0:
        assert stats.two_sided_z(0.95, df) == pytest.approx(ss.t.ppf(0.975, df), rel=1e-12)
    assert stats.two_sided_z(0.95, np.inf) == stats.two_sided_z(0.95)


def test_the_distributions_live_only_in_stats():
    """One model per concept: no other module calls scipy.special's distribution functions or
    imports scipy.stats (0.3 s at import, and a second copy of the same numbers)."""
    names = {"chdtr", "chdtrc", "chdtri", "fdtr", "fdtrc", "fdtri", "stdtr", "stdtrit", "ndtr", "ndtri"}
    src = pathlib.Path(stats.__file__).parent
    offenders = []
    for path in sorted(src.rglob("*.py")):
        if path.name == "stats.py" and path.parent == src:
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module == "scipy.special":
                offenders += [f"{path.relative_to(src)}: scipy.special.{a.name}" for a in node.names if a.name in names]
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("scipy.stats"):
                offenders.append(f"{path.relative_to(src)}: from {node.module}")
            if isinstance(node, ast.Import) and any(a.name.startswith("scipy.stats") for a in node.names):
                offenders.append(f"{path.relative_to(src)}: import scipy.stats")
    assert not offenders, offenders


@pytest.mark.parametrize("dfd", [1e9, 5.3e18, np.inf])
def test_huge_degrees_of_freedom_are_the_limit_distributions(dfd):
    """An exact fit's Satterthwaite degrees of freedom reach 1e18, where scipy.special's F and t
    lose all accuracy (NaN on scipy 1.14): the limits, chi-square / n and the normal, instead."""
    q = np.array([0.025, 0.5, 0.95])
    for dfn in (1.0, 3.0, 6.0):
        np.testing.assert_allclose(stats.f.ppf(q, dfn, dfd), ss.chi2.ppf(q, dfn) / dfn, rtol=1e-7)
        np.testing.assert_allclose(stats.f.sf(np.array([0.5, 2.0]), dfn, dfd), ss.chi2.sf(np.array([0.5, 2.0]) * dfn, dfn), rtol=1e-7)
    np.testing.assert_allclose(stats.t.ppf(q, dfd), ss.norm.ppf(q), rtol=1e-7)
    assert np.isfinite(stats.two_sided_z(0.95, dfd))
