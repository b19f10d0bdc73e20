"""The one home of the distributions every test and interval in handeye uses.

Chi-square, F, Student's t and the normal, with the ``sf`` / ``cdf`` / ``pdf`` / ``isf`` / ``ppf``
semantics of :mod:`scipy.stats` (support, parameter checks, nan for invalid parameters), computed
through the :mod:`scipy.special` functions scipy.stats itself calls: the same numbers
(``tests/test_stats.py`` compares them) without importing scipy.stats (0.3 s at a process's first
check) or paying its per-call overhead in the loops of the robust and validation tests.

``chi2.sf(x, df)``, ``f.sf(x, dfn, dfd)``, ``t.ppf(q, df)``, ``norm.ppf(q)`` read as in scipy.stats;
:func:`two_sided_z` is the quantile of a two-sided interval (normal, or Student's t when the
scale was estimated with ``dof`` degrees of freedom).
"""

from __future__ import annotations

import numpy as np

__all__ = ["chi2", "f", "t", "norm", "two_sided_z"]

#: Beyond this many denominator degrees of freedom F(n, d) is chi-square(n) / n and Student's t is
#: the normal, to 1e-8 relative: scipy.special's F and t quantiles lose all accuracy (and return
#: NaN on scipy 1.14) at degrees of freedom like 1e18, which an exact fit's Satterthwaite
#: degrees of freedom reach.
DF_INFINITE = 1e8


def _on_open_support(x, ok, below, above, fn):
    """scipy.stats' ``sf`` / ``cdf`` logic on ``(0, inf)``: ``below`` at ``x <= 0``, ``above`` at
    ``x = inf``, nan for nan or invalid parameters, ``fn(x)`` inside."""
    inside = (x > 0) & (x < np.inf)
    with np.errstate(invalid="ignore"):
        out = np.where(inside, fn(np.where(inside, x, 1.0)), np.where(x <= 0, below, above))
    return np.where(ok & ~np.isnan(x), out, np.nan)[()]


def _quantile(q, ok, at0, at1, fn):
    """A quantile function on ``[0, 1]``: ``at0`` / ``at1`` at the ends, nan outside or for
    invalid parameters."""
    q = np.asarray(q, float)
    with np.errstate(invalid="ignore"):
        out = np.where(q == 0, at0, np.where(q == 1, at1, fn(np.clip(q, 0.0, 1.0))))
    return np.where(ok & (q >= 0) & (q <= 1), out, np.nan)[()]


class _Chi2:
    """The chi-square distribution with ``df`` degrees of freedom (``scipy.stats.chi2``)."""

    @staticmethod
    def sf(x, df):
        from scipy.special import chdtrc

        x, df = np.asarray(x, float), np.asarray(df, float)
        return _on_open_support(x, df > 0, 1.0, 0.0, lambda v: chdtrc(df, v))

    @staticmethod
    def cdf(x, df):
        from scipy.special import chdtr

        x, df = np.asarray(x, float), np.asarray(df, float)
        return _on_open_support(x, df > 0, 0.0, 1.0, lambda v: chdtr(df, v))

    @staticmethod
    def pdf(x, df):
        from scipy.special import gammaln, xlogy

        x, df = np.asarray(x, float), np.asarray(df, float)
        xs = np.maximum(x, 0.0)
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            out = np.where(x < 0, 0.0, np.exp(xlogy(df / 2. - 1, xs) - xs / 2. - gammaln(df / 2.) - (np.log(2) * df) / 2.))
        return np.where(df > 0, out, np.nan)[()]

    @staticmethod
    def isf(q, df):
        from scipy.special import chdtri

        df = np.asarray(df, float)
        return _quantile(q, df > 0, np.inf, 0.0, lambda v: chdtri(df, v))

    @staticmethod
    def ppf(q, df):
        from scipy.special import gammaincinv

        df = np.asarray(df, float)
        return _quantile(q, df > 0, 0.0, np.inf, lambda v: 2.0 * gammaincinv(df / 2.0, v))


class _F:
    """Fisher's F distribution with ``(dfn, dfd)`` degrees of freedom (``scipy.stats.f``)."""

    @staticmethod
    def sf(x, dfn, dfd):
        from scipy.special import fdtrc

        x, dfn, dfd = np.asarray(x, float), np.asarray(dfn, float), np.asarray(dfd, float)
        out = _on_open_support(x, (dfn > 0) & (dfd > 0), 1.0, 0.0,
                               lambda v: fdtrc(dfn, np.minimum(dfd, DF_INFINITE), v))
        big = dfd > DF_INFINITE
        return np.where(big, _Chi2.sf(x * dfn, dfn), out)[()] if np.any(big) else out

    @staticmethod
    def ppf(q, dfn, dfd):
        from scipy.special import fdtri

        dfn, dfd = np.asarray(dfn, float), np.asarray(dfd, float)
        out = _quantile(q, (dfn > 0) & (dfd > 0), 0.0, np.inf,
                        lambda v: fdtri(dfn, np.minimum(dfd, DF_INFINITE), v))
        big = dfd > DF_INFINITE
        return np.where(big, _Chi2.ppf(q, dfn) / np.where(dfn > 0, dfn, 1.0), out)[()] if np.any(big) else out

    @staticmethod
    def isf(q, dfn, dfd):
        return _F.ppf(1.0 - np.asarray(q, float), dfn, dfd)


class _T:
    """Student's t distribution with ``df`` degrees of freedom (``scipy.stats.t``)."""

    @staticmethod
    def ppf(q, df):
        from scipy.special import stdtrit

        df = np.asarray(df, float)
        out = _quantile(q, df > 0, -np.inf, np.inf, lambda v: stdtrit(np.minimum(df, DF_INFINITE), v))
        big = df > DF_INFINITE
        return np.where(big, _Norm.ppf(q), out)[()] if np.any(big) else out


class _Norm:
    """The standard normal distribution (``scipy.stats.norm``)."""

    @staticmethod
    def ppf(q):
        from scipy.special import ndtri

        return _quantile(q, True, -np.inf, np.inf, ndtri)


chi2, f, t, norm = _Chi2(), _F(), _T(), _Norm()


def two_sided_z(level: float, dof=None) -> float:
    """The factor of a two-sided ``level`` interval: the normal's ``(1 + level) / 2`` quantile, or
    Student's t's with ``dof`` degrees of freedom when the scale rests on an estimated variance
    (None or infinite ``dof``: the normal)."""
    q = 0.5 + level / 2
    return float(norm.ppf(q) if dof is None or not np.isfinite(dof) else t.ppf(q, dof))
