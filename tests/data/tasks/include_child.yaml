# Included by include_parent.yaml: its values merge under the parent's.
name: include_child
parameters:
  w: {measure: half_foot_spacing, nominal: 0.056}
  W: 2*w
  s: 0.03
joint_groups:
  roll: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll]
  pitch: [LHipPitch, LKneePitch, LAnklePitch, RHipPitch, RKneePitch, RAnklePitch]
defaults:
  perturbation_rad: 0.02
  optimizer: {step: 1.0e-3, kind: armijo}
driver_options:
  sim: {realtime: false, seed: 3}
sequence:
  - transition:
      name: child_step
      base: right
      joints: pitch
      cop: [s/2, 0]
      feet: {left: [s, W, 0], right: [0, 0, 0]}
      advance_m: s/2
