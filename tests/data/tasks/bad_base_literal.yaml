# expected: base is 'left' or 'right'
name: bad_base_literal
parameters:
  w: {measure: half_foot_spacing, nominal: 0.056}
  W: 2*w
joint_groups:
  roll: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll]
sequence:
  - transition:
      name: a_b
      base: middle  # <-- error
      joints: roll
      cop: [0, 0]
