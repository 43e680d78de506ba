# expected: sensing.max_loadcell_noise_n must be > 0
name: bad_sensing_noise
parameters:
  w: {measure: half_foot_spacing, nominal: 0.056}
  W: 2*w
joint_groups:
  roll: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll]
sensing:
  max_loadcell_noise_n: -0.05  # <-- error
sequence:
  - transition:
      name: a_b
      base: right
      joints: roll
      cop: [0, 0]
      feet: {left: [0, W, 0], right: [0, 0, 0]}
