# expected: unknown joint 'LAnkleRol' (did you mean 'LAnkleRoll')
name: bad_joint
parameters:
  w: {measure: half_foot_spacing, nominal: 0.056}
  W: 2*w
joint_groups:
  roll: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll]
sequence:
  - transition:
      name: a_b
      base: right
      joints:
        - LHipRoll
        - LAnkleRol  # <-- error
      cop: [0, 0]
