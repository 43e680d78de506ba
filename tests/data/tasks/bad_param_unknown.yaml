# expected: unknown parameter 'ww' (did you mean 'w')
name: bad_param_unknown
parameters:
  w: {measure: half_foot_spacing, nominal: 0.056}
  W: 2*w
joint_groups:
  roll: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll]
sequence:
  - transition:
      name: a_b
      base: right
      joints: roll
      cop: [0, ww]  # <-- error
