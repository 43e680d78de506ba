# expected: bad expression syntax 'w*'
name: bad_expr_syntax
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
      cop: [0, "w*"]  # <-- error
