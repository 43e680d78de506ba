# Sensor layout of the simulated NAO V6 rig (the sim driver builds its shoes,
# tags and camera from this file).  A real rig gets a file like this one,
# measured on the bench: cell positions from the shoe drawing, tag sizes with
# a calliper, camera intrinsics from a checkerboard calibration.
# Units: metres, radians, pixels; f = a*S + b with a in N/V, b in N.
# Shoe tags: 60 mm markers (75 mm with their white margin) on a bracket in
# front of the toes, 18 mm above the bench so a toe-down tilt of ~9 deg still
# clears it; the size keeps foot poses within ~0.6 mm (median) even with
# OpenCV's plain cornerSubPix corners at the ~0.7 m camera distance.
name: sim_nao_v6
left:
  cells:
    - {name: front_left,  position_m: [ 0.075,  0.043], a_n_per_v: 10.0, b_n: -0.2}
    - {name: front_right, position_m: [ 0.075, -0.043], a_n_per_v: 10.0, b_n: -0.2}
    - {name: rear_left,   position_m: [-0.075,  0.043], a_n_per_v: 10.0, b_n: -0.2}
    - {name: rear_right,  position_m: [-0.075, -0.043], a_n_per_v: 10.0, b_n: -0.2}
  outline_m: [[-0.085, -0.050], [0.085, -0.050], [0.085, 0.050], [-0.085, 0.050]]
  tag: {id: 1, size_m: 0.060, position_m: [0.125, 0.0, 0.018], rpy_rad: [0.0, 0.0, 0.0]}
right:
  cells:
    - {name: front_left,  position_m: [ 0.075,  0.043], a_n_per_v: 10.0, b_n: -0.2}
    - {name: front_right, position_m: [ 0.075, -0.043], a_n_per_v: 10.0, b_n: -0.2}
    - {name: rear_left,   position_m: [-0.075,  0.043], a_n_per_v: 10.0, b_n: -0.2}
    - {name: rear_right,  position_m: [-0.075, -0.043], a_n_per_v: 10.0, b_n: -0.2}
  outline_m: [[-0.085, -0.050], [0.085, -0.050], [0.085, 0.050], [-0.085, 0.050]]
  tag: {id: 2, size_m: 0.060, position_m: [0.125, 0.0, 0.018], rpy_rad: [0.0, 0.0, 0.0]}
world_tag: {id: 0, size_m: 0.080, position_m: [0.0, 0.0, 0.0], rpy_rad: [0.0, 0.0, 0.0]}
camera:
  width_px: 1280
  height_px: 960
  fx: 1158.75
  fy: 1158.75
  cx: 639.5
  cy: 479.5
  dist: [0.0, 0.0, 0.0, 0.0, 0.0]
