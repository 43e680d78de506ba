# A slide searched with all ten leg joints and no posture term, then mirrored.
# Expected: drift on the mirror item (and nothing on the slide itself).
name: lint_drift
parameters:
  w: {measure: half_foot_spacing, nominal: 0.056}
  W: 2*w
  s: 0.03
joint_groups:
  legs: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll,
         LHipPitch, LKneePitch, LAnklePitch, RHipPitch, RKneePitch, RAnklePitch]
start_posture: {LKneePitch: 0.7, RKneePitch: 0.7}
defaults:
  torso: [0.0, 0.1]
  weights: {torso: [1.0e3, 100.0], load: 300.0}
sequence:
  - transition:
      name: slide_left
      base: right
      joints: legs
      cop: [s/2, 0.015]
      feet: {left: [s, W, 0], right: [0, 0, 0]}
      load: {left: 0.0}
  - mirror: {of: slide_left, name: slide_right}  # <-- drift
