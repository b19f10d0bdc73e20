"""handeye: robot hand-eye calibration that names its frames, units and uncertainty.

Public surface::

    calibrate(base_T_gripper, cam_T_target, *, setup=..., method=...) -> Calibration
    calibrate_rig(base_T_gripper, {camera: cam_T_target, ...}, *, setup=...) -> RigCalibration
    solve_axxb(A, B, *, method=..., return_diagnostics=False) -> X [, SolveDiagnostics]
    solve_axzb(A, B, *, method=..., return_diagnostics=False) -> (X, Z [, SolveDiagnostics])
    solvers.names(kind="axxb" | "axzb")
    Noise(robot_rot=..., sensor_trans=...)    the one pose-noise model (handeye.noise)

Every error is a :class:`HandEyeError` (a ``ValueError``); every result has ``.summary()``.

Conventions: ``docs/conventions.md``.

The package imports lazily (PEP 562 module ``__getattr__``): ``import handeye`` costs little
more than importing numpy's neighbours, and the solvers, SciPy's rotation stack and the
submodules (``handeye.se3``, ``handeye.io``, ...) are imported on first use.  This keeps
``handeye --help`` and other quick commands fast.
"""

import importlib as _importlib

from .errors import (
    AmbiguousSolutionError,
    DegenerateMotionError,
    HandEyeError,
    HandEyeWarning,
    InputFileError,
    NearDegenerateWarning,
    OptionError,
    PoseError,
    SolverError,
    UsageError,
)

__version__ = "0.1.0"

#: Public names defined in a submodule, imported on first access.
_LAZY = {
    "calibrate": "calibration", "solve_axxb": "solve", "solve_axzb": "solve",
    "Calibration": "result", "SolveDiagnostics": "solve", "sensitivity": "study", "refine": "refinement",
    "Noise": "noise", "calibrate_rig": "rig", "RigCalibration": "rig", "Observations": "rig",
    "validate": "validation", "compare": "validation", "touch": "validation",
}
#: The documented submodules a user reaches as attributes (``handeye.se3.inv``): listed by ``dir``.
_PUBLIC_SUBMODULES = ("io", "reduced", "se3", "simulate", "solvers", "vision")
#: Every submodule is reachable as an attribute without an import; only the public ones are listed.
_SUBMODULES = _PUBLIC_SUBMODULES + (
    "allpairs", "calibration", "cli", "diagnostics", "doctor", "errors", "motions", "noise", "plan", "refinement",
    "report", "result", "rig", "robust", "solve", "stats", "study", "timesync", "validation",
)

__all__ = [
    "calibrate", "solve_axxb", "solve_axzb", "sensitivity", "solvers", "Calibration", "SolveDiagnostics", "Noise",
    "validate", "compare", "touch", "calibrate_rig", "RigCalibration", "Observations",
    "HandEyeError", "PoseError", "DegenerateMotionError", "AmbiguousSolutionError", "SolverError",
    "InputFileError", "OptionError", "UsageError", "HandEyeWarning", "NearDegenerateWarning",
]


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(_importlib.import_module(f".{_LAZY[name]}", __name__), name)
    elif name in _SUBMODULES:
        value = _importlib.import_module(f".{name}", __name__)
    else:
        raise AttributeError(f"module 'handeye' has no attribute {name!r}")
    globals()[name] = value          # later accesses skip __getattr__
    return value


def __dir__():
    """The API only: the public names, the documented submodules and ``__version__`` (not the
    helpers of this module, nor every submodule, although all are reachable)."""
    return sorted(set(__all__) | set(_PUBLIC_SUBMODULES) | {"__version__"})
