"""File input and output: pose files and streams in, result files and exports out.

The package imports lazily (PEP 562 module ``__getattr__``, as :mod:`handeye` does): the readers
and writers, and numpy and SciPy with them, are imported on first use, so that the command
line's ``--help`` can name the export formats (:data:`FORMATS`) without loading them.
"""

from __future__ import annotations

import importlib

#: The export formats of one transform (:func:`handeye.io.exports.write_export`).
FORMATS = ("yaml", "json", "ros2-static", "launch", "urdf", "xacro", "matrix", "opencv", "easy_handeye")

#: Public name -> the submodule that defines it, imported on first access.
_LAZY = {
    "parse_frames": "bags", "read_bag": "bags",
    "export_text": "exports", "read_export": "exports", "write_export": "exports",
    "PoseFile": "poses", "read_poses": "poses",
    "check_result": "results", "atomic_write": "results", "load_calibration": "results", "read_result": "results",
    "result_dict": "results", "write_result": "results",
    "LoadedStations": "stations", "load_stations": "stations", "write_outputs": "stations",
    "Trajectory": "trajectories", "interpolate": "trajectories", "read_stations": "trajectories",
    "read_trajectory": "trajectories", "read_tum": "trajectories", "read_visp": "trajectories",
    "write_tum": "trajectories",
}

__all__ = ["PoseFile", "read_poses", "write_result", "check_result", "atomic_write", "read_result", "load_calibration",
           "result_dict", "Trajectory", "interpolate", "read_stations", "read_trajectory", "read_tum", "read_visp", "write_tum", "read_bag",
           "parse_frames", "FORMATS", "export_text", "write_export", "read_export", "LoadedStations", "load_stations",
           "write_outputs"]


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    else:
        try:                                   # a submodule: handeye.io.exports, handeye.io.results, ...
            value = importlib.import_module(f".{name}", __name__)
        except ModuleNotFoundError as e:
            if e.name != f"{__name__}.{name}":
                raise
            raise AttributeError(f"module 'handeye.io' has no attribute {name!r}") from None
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
