# expected: profiles that extend each other in a cycle (unused ones too)
name: bad_profile_cycle
parameters:
  w: {measure: half_foot_spacing, nominal: 0.056}
  W: 2*w
joint_groups:
  roll: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll]
profiles:
  sway: {extends: lean, max_step_rad: 0.03}
  lean: {extends: tilt}
  tilt: {extends: sway}  # <-- error
sequence:
  - transition:
      name: a_b
      base: right
      joints: roll
      cop: [0, 0]
      feet: {left: [0, W, 0], right: [0, 0, 0]}
