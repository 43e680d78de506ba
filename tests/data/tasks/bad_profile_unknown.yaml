# expected: the transition names no profile of the file
name: bad_profile_unknown
parameters:
  w: {measure: half_foot_spacing, nominal: 0.056}
  W: 2*w
joint_groups:
  roll: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll]
profiles:
  sway: {max_step_rad: 0.03}
sequence:
  - transition:
      name: a_b
      base: right
      joints: roll
      profile: swya  # <-- error
      cop: [0, 0]
      feet: {left: [0, W, 0], right: [0, 0, 0]}
