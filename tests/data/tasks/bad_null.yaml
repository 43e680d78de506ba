# expected: a null setting is an error, not a silent "inherit"
name: bad_null
parameters:
  w: {measure: half_foot_spacing, nominal: 0.056}
  W: 2*w
joint_groups:
  roll: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll]
defaults:
  warm_convergence: {tolerance: {cop_mm: 3.0, foot_mm: 3.0}}
sequence:
  - transition:
      name: a_b
      base: right
      joints: roll
      cop: [0, 0]
      feet: {left: [0, W, 0], right: [0, 0, 0]}
      warm_convergence: {tolerance: {cop_mm: null}}  # <-- error
