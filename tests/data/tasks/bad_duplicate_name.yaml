# expected: duplicate transition name 'a_b'
name: bad_duplicate_name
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
      cop: [0, 0]
      feet: {left: [0, W, 0], right: [0, 0, 0]}
  - transition:
      name: a_b  # <-- error
      base: right
      joints: roll
      cop: [0, 0]
