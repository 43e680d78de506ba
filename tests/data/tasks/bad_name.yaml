# expected: '@' is reserved in transition names
name: bad_name
parameters:
  w: {measure: half_foot_spacing, nominal: 0.056}
  W: 2*w
joint_groups:
  roll: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll]
sequence:
  - transition:
      name: a_b@2  # <-- error
      base: right
      joints: roll
      cop: [0, 0]
