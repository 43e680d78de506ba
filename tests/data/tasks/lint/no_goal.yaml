# Pitch joints searched, and only y targeted (the CoP's x weighs nothing, the
# free foot has no target).  Expected: no-goal on lean.
name: lint_no_goal
joint_groups:
  pitch: [LHipPitch, LKneePitch, LAnklePitch, RHipPitch, RKneePitch, RAnklePitch]
sequence:
  - transition:  # <-- no-goal
      name: lean
      base: right
      joints: pitch
      cop: [0, 0.015]
      feet: {right: [0, 0, 0]}
      weights: {cop: [0.0, 1.0e4]}
