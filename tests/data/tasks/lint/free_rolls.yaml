# A sway written like shift_cop.yaml: four free rolls onto the right shoe, then
# the same mirrored onto the left shoe.  Expected: closed-chain on a_b only (the
# mirror copies a_b's joints: the fix is a_b's).
name: lint_free_rolls
parameters:
  w: {measure: half_foot_spacing, nominal: 0.056}
  W: 2*w
joint_groups:
  roll: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll]
sequence:
  - transition:  # <-- closed-chain
      name: a_b
      base: right
      joints: roll
      cop: [0, 0.015]
      feet: {left: [0, W, 0], right: [0, 0, 0]}
  - mirror: {of: a_b, name: a_c}
