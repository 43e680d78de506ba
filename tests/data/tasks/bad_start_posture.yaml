# expected: LHipRoll 1.5 rad is outside its limits
name: bad_start_posture
parameters:
  w: {measure: half_foot_spacing, nominal: 0.056}
  W: 2*w
joint_groups:
  roll: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll]
start_posture:
  LHipPitch: -0.45
  LHipRoll: 1.5  # <-- error
sequence:
  - transition:
      name: a_b
      base: right
      joints: roll
      cop: [0, 0]
      feet: {left: [0, W, 0], right: [0, 0, 0]}
