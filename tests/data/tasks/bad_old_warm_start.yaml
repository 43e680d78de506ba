# expected: 'warm_start' (in the defaults) is replaced by warm: {replay: ...}
name: bad_old_warm_start
parameters:
  w: {measure: half_foot_spacing, nominal: 0.056}
  W: 2*w
joint_groups:
  roll: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll]
defaults:
  perturbation_rad: 0.01
  warm_start: final  # <-- error
sequence:
  - transition:
      name: a_b
      base: right
      joints: roll
      cop: [0, 0]
      feet: {left: [0, W, 0], right: [0, 0, 0]}
