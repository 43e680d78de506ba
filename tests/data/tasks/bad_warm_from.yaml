# expected: warm.from names no earlier transition
name: bad_warm_from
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
      name: a_b_again
      base: right
      joints: roll
      cop: [0, 0]
      warm: {from: a_c}  # <-- error
