"""File input and output: pose files and streams in, result files and exports out."""

from .bags import parse_frames, read_bag
from .exports import FORMATS, export_text, read_export, write_export
from .poses import PoseFile, read_poses
from .results import (
           check_result,
           atomic_write,
           load_calibration,
           read_result,
           result_dict,
           write_result,
)
from .stations import LoadedStations, load_stations, write_outputs
from .trajectories import (
           Trajectory,
           interpolate,
           read_stations,
           read_trajectory,
           read_tum,
           read_visp,
           write_tum,
)

__all__ = ["PoseFile", "read_poses", "write_result", "check_result", "atomic_write", "read_result", "load_calibration",
           "result_dict", "Trajectory", "interpolate", "read_stations", "read_trajectory", "read_tum", "read_visp", "write_tum", "read_bag",
           "parse_frames", "FORMATS", "export_text", "write_export", "read_export", "LoadedStations", "load_stations",
           "write_outputs"]
