"""A name -> solver table: the one mechanism behind the AX = XB and AX = ZB registries."""

from __future__ import annotations

import importlib
from typing import Callable


class Registry:
    """Solvers registered by name for one problem (``kind``, e.g. ``"AX = XB"``).

    ``builtin`` maps the names of the bundled solvers to the module (in this package) that
    registers them, so that :meth:`names` costs no import (``handeye calibrate --help`` lists the
    methods without loading numpy or SciPy); :meth:`get` imports the module on first use and
    checks that it registered the name.
    """

    def __init__(self, kind: str, builtin: dict | None = None):
        self.kind = kind
        self.builtin = dict(builtin or {})
        self._solvers: dict[str, Callable] = {}

    def register(self, name: str) -> Callable[[Callable], Callable]:
        """Decorator registering a solver under ``name``."""

        def deco(func: Callable) -> Callable:
            if name in self._solvers:
                from ..errors import OptionError

                raise OptionError(f"name: {self.kind} solver {name!r} is already registered")
            self._solvers[name] = func
            return func

        return deco

    def load(self, name: str | None = None) -> None:
        """Import the module of the bundled solver ``name`` (None: of every bundled solver)."""
        for n, module in self.builtin.items():
            if (name is None or n == name) and n not in self._solvers:
                importlib.import_module(f"{__package__}.{module}")
                if n not in self._solvers:          # the index and the module disagree: a bug
                    raise ImportError(f"handeye.solvers.{module} does not register the {self.kind} solver {n!r}")

    def get(self, name: str) -> Callable:
        """The solver registered as ``name``; the error lists the known names."""
        if isinstance(name, str) and name not in self._solvers and name in self.builtin:
            self.load(name)
        try:
            return self._solvers[name]
        except (KeyError, TypeError):
            from ..errors import OptionError

            raise OptionError(f"unknown {self.kind} method {name!r}; known methods: "
                             f"{', '.join(self.names())}") from None

    def names(self) -> list[str]:
        """Names of the registered solvers (the bundled ones whether imported yet or not), sorted."""
        return sorted(set(self._solvers) | set(self.builtin))
