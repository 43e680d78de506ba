# expected: the CoP target is off both shoes
name: bad_cop_outside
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
      cop: [0.2, 0]  # <-- error
      feet: {left: [0, W, 0], right: [0, 0, 0]}
