# expected: unknown joint group 'rolls'
name: bad_group
parameters:
  w: {measure: half_foot_spacing, nominal: 0.056}
  W: 2*w
joint_groups:
  roll: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll]
sequence:
  - transition:
      name: a_b
      base: right
      joints: rolls  # <-- error
      cop: [0, 0]
