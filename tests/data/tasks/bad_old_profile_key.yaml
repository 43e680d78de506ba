# expected: 'warm_start' in a profile is replaced by warm: {replay: ...}
name: bad_old_profile_key
parameters:
  w: {measure: half_foot_spacing, nominal: 0.056}
  W: 2*w
joint_groups:
  roll: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll]
profiles:
  sway:
    max_step_rad: 0.03
    warm_start: model  # <-- error
sequence:
  - transition:
      name: a_b
      base: right
      joints: roll
      profile: sway
      cop: [0, 0]
      feet: {left: [0, W, 0], right: [0, 0, 0]}
