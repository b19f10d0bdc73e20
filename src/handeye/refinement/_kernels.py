"""Which implementation of the refinement's per-station arithmetic runs: numpy or compiled (numba).

The maximum-likelihood refinement (:func:`handeye.refinement.refine`) spends its time in a few
per-station computations: the model and its Jacobians (:func:`handeye.refinement.model._model`),
the residual covariances and their factors (``component_covariance``, ``_factor``), the
Gauss-Newton sums (``_weighted_sums``) and the sums of the REML terms (``_column_sums``,
``kenward_roger_sum``, all in :mod:`handeye.refinement.variance`).  Each has one numpy
implementation (vectorized over stations; the reference) and one station-by-station numba kernel
(:mod:`handeye.refinement._numba_kernels`, the same formula; the tests require agreement to
rounding).  On many stations the kernels avoid numpy's batched small-matrix products and the
``(N, 12, 12)`` temporaries.

``HANDEYE_KERNELS`` chooses:

* ``auto`` (default): numba when it is installed (``pip install "handeye[fast]"``) and the
  refinement has at least :data:`NUMBA_MIN_STATIONS` stations; numpy otherwise.  Importing numba
  costs about half a second in a fresh process, which a calibration of tens of stations does not
  pay back, so small calibrations never import it.
* ``numpy``: always numpy.
* ``numba``: always numba (an error when it is not installed).

numba is imported only when a kernel is first needed (never by ``import handeye``), and the
kernels are compiled once and cached on disk (``cache=True``).

An interrupt (Ctrl-C, SIGINT) that arrives while a kernel runs or compiles is held until the kernel
returns, then raised as usual: numba is not interrupt-safe.  A ``KeyboardInterrupt`` raised inside
numba's compiler is swallowed by its callbacks, and the compile then fails with "no compiled
object yet" (a ``RuntimeError``), or a call returns "a result with an exception set" (a
``SystemError``), or (as issue 24 reports) the interrupt is lost; held, it always reads as one.
"""

from __future__ import annotations

import importlib.util
import os

import numpy as np

from ..errors import OptionError, interrupts_held

#: Stations from which ``HANDEYE_KERNELS=auto`` uses the numba kernels (where they pay back numba's
#: import; measured in ``benchmarks/bench_large.py``).
NUMBA_MIN_STATIONS = 10000

#: The environment variable and its values.
ENV = "HANDEYE_KERNELS"
CHOICES = ("auto", "numpy", "numba")

_available: bool | None = None
_mod = None


def numba_available() -> bool:
    """Whether numba can be imported (looked up once, without importing it)."""
    global _available
    if _available is None:
        _available = importlib.util.find_spec("numba") is not None
    return _available


_parsed: tuple = (None, "auto")


def backend() -> str:
    """The value of ``HANDEYE_KERNELS`` (``auto`` when unset), read at every call (so that it can be
    changed in a running process); an :class:`~handeye.errors.OptionError` naming the accepted
    values otherwise."""
    global _parsed
    raw = os.environ.get(ENV)
    if raw != _parsed[0]:
        mode = (raw or "auto").strip().lower() or "auto"
        if mode not in CHOICES:
            raise OptionError(f"{ENV}={raw!r}: expected one of {', '.join(CHOICES)}")
        _parsed = (raw, mode)
    return _parsed[1]


def use_numba(n: int) -> bool:
    """Whether the refinement's per-station arithmetic on ``n`` stations runs in the numba kernels."""
    mode = backend()
    if mode == "numpy":
        return False
    if mode == "numba":
        if not numba_available():
            raise OptionError(f"{ENV}=numba, but numba is not installed: pip install \"handeye[fast]\" "
                              f"(or unset {ENV})")
        return True
    return n >= NUMBA_MIN_STATIONS and numba_available()


class _Held:
    """The kernels module with every kernel called with SIGINT held (:func:`handeye.errors.interrupts_held`)."""

    def __init__(self, module):
        self._module = module

    def __getattr__(self, name):
        kernel = getattr(self._module, name)

        def call(*args):
            with interrupts_held():
                return kernel(*args)

        return call


def _k():
    global _mod
    if _mod is None:
        with interrupts_held():
            from . import _numba_kernels

        _mod = _Held(_numba_kernels)
    return _mod


def _f(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=float)


def model(P, C, X, Z, s, setup, estimate_scale, out=None):
    """``(J, J_all, r)`` of :func:`handeye.refinement.model._model`; ``out``: arrays of those shapes
    to write them into (the previous iteration's, no longer needed), or None."""
    n = len(P)
    if out is None or out[0].shape != (n, 6, 13 if estimate_scale else 12):
        out = (np.empty((n, 6, 13 if estimate_scale else 12)), np.empty((n, 6, 12)), np.empty((n, 6)))
    _k().model(_f(P), _f(C), _f(X), _f(Z), float(s), setup == "eye_in_hand", *out)
    return out


def residuals(P, C, X, Z, s):
    """:func:`handeye.refinement.model._residual_vectors`."""
    return _k().residuals(_f(P), _f(C), _f(X), _f(Z), float(s))


def component_covariance(v, Jall):
    """:func:`handeye.refinement.variance.component_covariance` with ``v = theta E``."""
    return _k().component_covariance(_f(v), _f(Jall))


def factor(S):
    """:func:`handeye.refinement.variance._factor`."""
    Pinv, logdet, bad, ok = _k().factor(_f(S))
    return (Pinv, float(logdet), bad) if ok else None


def factor_components(v, Jall):
    """:func:`handeye.refinement.variance._factor_components` with ``v = theta E``."""
    Pinv, logdet, bad, ok = _k().factor_components(_f(v), _f(Jall))
    return (Pinv, float(logdet), bad) if ok else None


def weighted_sums(Pinv, J, r, w):
    """:func:`handeye.refinement.variance._weighted_sums`."""
    return _k().weighted_sums(_f(Pinv), _f(J), _f(r), _f(w))


def column_sums(Jall, J, P, w, Hinv, r=None, hb=None):
    """:func:`handeye.refinement.variance._column_sums`."""
    p = J.shape[-1]
    rr = _f(r) if r is not None else np.zeros((len(J), 6))
    hh = _f(hb) if hb is not None else np.zeros(p)
    R = np.linalg.cholesky(0.5 * (Hinv + Hinv.T))
    UU, UQ, Zc, gw, gy, UY, yY = _k().column_sums(_f(Jall), _f(J), _f(P), _f(w), R, rr, hh,
                                                   r is not None, r is not None and hb is not None)
    out = {"UU": UU, "UQ": UQ, "Zc": Zc}
    if r is not None:
        out["gw"] = gw
        if hb is not None:
            out.update(gy=gy, UY=UY, yY=yY)
    return out


def kr_sum(Jall, J, P, w, Om):
    """:func:`handeye.refinement.variance.kenward_roger_sum` with ``Omega = E^T Wt E``."""
    return _k().kr_sum(_f(Jall), _f(J), _f(P), _f(w), _f(Om))
