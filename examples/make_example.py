"""Generate the bundled example dataset (deterministic; re-run to reproduce it byte for byte).

Writes ``examples/eye_in_hand/robot.csv`` (base_T_gripper), ``sensor.csv`` (cam_T_target) and
``truth.yaml`` (the X and Z that generated them).  15 look-at stations, noise 0.05 deg / 0.5 mm on
the robot and 0.1 deg / 1 mm on the camera.

The target lies on the table at z = 0.02 m in front of the robot with its z axis pointing down,
into the table (OpenCV's target convention: z into the board, away from the camera that sees its
front), so the camera looks down at it from above and every ``cam_T_target`` has a positive
``[2, 3]`` (target in front of the camera) and ``[2, 2]`` (its z axis points away from the camera).
"""

from pathlib import Path

import numpy as np
import yaml
from scipy.spatial.transform import Rotation

from handeye import se3, simulate

OUT = Path(__file__).resolve().parent / "eye_in_hand"


def write_csv(path: Path, T: np.ndarray, what: str) -> None:
    q = Rotation.from_matrix(T[:, :3, :3]).as_quat(canonical=True)
    lines = [f"# {what}; translation in metres; quaternion x, y, z, w (scalar last)", "x,y,z,qx,qy,qz,qw"]
    lines += [",".join(f"{v:.9f}" for v in np.r_[t, qq]) for t, qq in zip(T[:, :3, 3], q)]
    path.write_text("\n".join(lines) + "\n")


def main() -> None:
    rng = np.random.default_rng(20261212)
    X = se3.make(se3.rot([0.2, -0.3, 1.0], np.radians(35.0)), [0.03, -0.05, 0.11])
    Z = se3.make(se3.rot([1.0, 0.0, 0.0], np.pi), [0.65, 0.1, 0.02])
    st = simulate.stations(rng, 15, X=X, Z=Z)
    noisy = simulate.add_noise(rng, st, robot_rot=np.radians(0.05), robot_trans=0.0005,
                               sensor_rot=np.radians(0.1), sensor_trans=0.001)
    OUT.mkdir(exist_ok=True)
    write_csv(OUT / "robot.csv", noisy.base_T_gripper, "base_T_gripper per station (robot forward kinematics)")
    write_csv(OUT / "sensor.csv", noisy.cam_T_target, "cam_T_target per station (target pose seen by the camera)")
    truth = {"comment": "ground truth; transforms are parent_T_child, metres, row-major 4x4",
             "target_convention": "target z axis points into the board, away from the camera (OpenCV); "
                                  "the board lies on the table, its z axis pointing down",
             "gripper_T_cam": X.round(12).tolist(), "base_T_target": Z.round(12).tolist()}
    (OUT / "truth.yaml").write_text(yaml.safe_dump(truth, sort_keys=False))


if __name__ == "__main__":
    main()
