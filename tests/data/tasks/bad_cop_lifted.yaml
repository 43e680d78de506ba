# expected: CoP between the feet while the left foot is lifted
name: bad_cop_lifted
parameters:
  w: {measure: half_foot_spacing, nominal: 0.056}
  W: 2*w
joint_groups:
  roll: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll]
sequence:
  - transition:
      name: b_c
      base: right
      joints: roll
      cop: [0, w]  # <-- error
      feet: {left: [0, W, 0.01], right: [0, 0, 0]}
