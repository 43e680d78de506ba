# expected: a sequence item has exactly one key
name: bad_two_kinds
parameters:
  w: {measure: half_foot_spacing, nominal: 0.056}
  W: 2*w
joint_groups:
  roll: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll]
sequence:
  - transition: {name: a_b, base: right, joints: roll, cop: [0, 0]}  # <-- error
    mirror: {of: a_b, name: b_a}
