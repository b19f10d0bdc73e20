comment: ground truth; transforms are parent_T_child, metres, row-major 4x4
target_convention: target z axis points into the board, away from the camera (OpenCV);
  the board lies on the table, its z axis pointing down
gripper_T_cam:
- - 0.825553741836
  - -0.549177869609
  - -0.12986410925
  - 0.03
- - 0.529972776968
  - 0.83355586377
  - -0.155927796262
  - -0.05
- - 0.193881084723
  - 0.059902333053
  - 0.979194482971
  - 0.11
- - 0.0
  - 0.0
  - 0.0
  - 1.0
base_T_target:
- - 1.0
  - 0.0
  - 0.0
  - 0.65
- - 0.0
  - -1.0
  - -0.0
  - 0.1
- - 0.0
  - 0.0
  - -1.0
  - 0.02
- - 0.0
  - 0.0
  - 0.0
  - 1.0
