# expected: the base foot's target must be at the origin
name: bad_base_target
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
      feet:
        left: [0, W, 0]
        right: [0.01, 0, 0]  # <-- error
