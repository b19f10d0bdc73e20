"""Registered solvers, all of one signature per problem: one registry API for both problems.

``kind="axxb"`` (default): ``A X = X B`` on motions.  A solver is ``f(A, B, *, quats=None) -> X``
taking motion stacks ``(..., M, 4, 4)`` (validated, translations non-dimensionalized by
:func:`handeye.solve_axxb`) and returning ``X`` ``(..., 4, 4)``.  ``quats``, when given, are the
canonical quaternions ``(qa, qb)`` of the rotations of A and B (:class:`handeye.motions.Motions`),
so that a solver does not convert the rotations once more; a method that works on the matrices
ignores them.  Data checks common to every method (Zhuang & Roth 1991, Lemma 2; half-turn
ambiguity; determinant) are made by :func:`handeye.solve_axxb`, not by the solvers.

``kind="axzb"``: ``A[i] X = Z B[i]`` on absolute poses (robot-world / hand-eye,
:mod:`handeye.solvers.robot_world`).  A solver is ``f(A, B) -> (X, Z)`` on pose stacks
``(..., N, 4, 4)``, called by :func:`handeye.solve_axzb`.

::

    handeye.solvers.names()                   # AX = XB methods
    handeye.solvers.names(kind="axzb")        # AX = ZB methods
    handeye.solvers.get("li", kind="axzb")    # the solver function
    @handeye.solvers.register("mine")         # add one (kind="axzb" for AX = ZB)
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Callable

from ._registry import Registry

if TYPE_CHECKING:
    import numpy as np

Solver = Callable[["np.ndarray", "np.ndarray"], "np.ndarray"]

#: The bundled solvers: name -> the module of this package that registers it.  The modules are
#: imported on first use (:meth:`Registry.get`), so that listing the names imports nothing
#: (``handeye calibrate --help``); ``tests/test_solver_registry_lazy.py`` checks the index.
BUILTIN_AXXB = {"andreff": "andreff", "chou_kamel": "chou_kamel", "daniilidis": "daniilidis", "horaud": "horaud",
                "park_martin": "park_martin", "shiu_ahmad": "shiu_ahmad", "tsai_lenz": "tsai_lenz",
                "zhuang_roth": "zhuang_roth", "zhuang_roth_tan": "zhuang_roth"}
BUILTIN_AXZB = {"shah": "robot_world", "zhuang_roth_sudhakar": "robot_world", "li": "robot_world"}
#: The registries by problem: ``"axxb"`` (A X = X B) and ``"axzb"`` (A X = Z B).
REGISTRIES = {"axxb": Registry("AX = XB", BUILTIN_AXXB), "axzb": Registry("AX = ZB", BUILTIN_AXZB)}
#: The solver modules, reachable as attributes (``handeye.solvers.zhuang_roth``) once asked for.
_MODULES = sorted(set(BUILTIN_AXXB.values()) | set(BUILTIN_AXZB.values()) | {"translation", "_rotation"})


def _registry(kind: str) -> Registry:
    try:
        return REGISTRIES[kind]
    except (KeyError, TypeError):
        from ..errors import OptionError

        raise OptionError(f"kind: unknown problem {kind!r}; known kinds: {', '.join(REGISTRIES)} "
                          "('axxb': A X = X B on motions, 'axzb': A X = Z B on absolute poses)") from None


def register(name: str, *, kind: str = "axxb") -> Callable[[Callable], Callable]:
    """Decorator registering a solver of problem ``kind`` under ``name``."""
    return _registry(kind).register(name)


def get(name: str, *, kind: str = "axxb") -> Callable:
    """The solver of problem ``kind`` registered as ``name``; the error lists the known names."""
    return _registry(kind).get(name)


def names(kind: str = "axxb") -> list[str]:
    """Names of the registered solvers of problem ``kind`` (``"axxb"`` or ``"axzb"``), sorted."""
    return _registry(kind).names()


def __getattr__(name: str):
    if name in _MODULES:
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'handeye.solvers' has no attribute {name!r}")
