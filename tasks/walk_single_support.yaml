# proprio task: walk with the foot lifted (the paper's full gait cycle, Fig. 1).
#
# a -> b shift the CoP onto the right shoe, b -> c lift the left foot by h,
# c -> d put it down s ahead, d -> e move the CoP to the middle (Table I);
# then the right foot does the same from s behind to s ahead, and the left
# foot mirrors it; a closing step brings the feet together (4 footsteps).
#
# Beware: on a real NAO long single-support holds overheat the legs and
# HipRoll saturates; the simulator should show the same tendency.  Use
# `walk` (double support) on hardware first.
#
# Targets are in the floating base of the support foot (roll and pitch
# removed); x forward, y left, z up, metres.  A foot whose target z is not
# ~0 is in the air: the CoP must then lie on the other shoe.
# `advance_m`: planned advance of the midpoint between the shoes.
# DRAFT numbers: the lead tunes s, h and the settings.
name: walk_single_support
description: >-
  Single-support walk (a -> b -> c -> d -> e with the foot lifted by h),
  mirrored for the other leg, 4 footsteps ending with the feet together.

parameters:
  w: {measure: half_foot_spacing, nominal: 0.056}   # half the shoe spacing
  W: 2*w                                            # shoe spacing
  s: 0.03                                           # step length (m), draft
  h: 0.01                                           # foot lift (m), draft

joint_groups:
  roll: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll]
  pitch: [LHipPitch, LKneePitch, LAnklePitch, RHipPitch, RKneePitch, RAnklePitch]

# NAO's StandInit leg posture (rad), feet parallel.
start_posture:
  LHipYawPitch: 0.0
  LHipRoll: 0.0
  LHipPitch: -0.45
  LKneePitch: 0.70
  LAnklePitch: -0.35
  LAnkleRoll: 0.0
  RHipRoll: 0.0
  RHipPitch: -0.45
  RKneePitch: 0.70
  RAnklePitch: -0.35
  RAnkleRoll: 0.0

defaults:
  perturbation_rad: 0.01
  max_step_rad: 0.05
  weights:
    cop: [1.0e4, 1.0e4]
    foot: [1.0e4, 1.0e4, 1.0e4, 1.0e3, 1.0e3, 1.0e3]
  optimizer: {kind: gradient_descent, step: 3.0e-4}
  convergence: {cost_threshold: 0.01, min_improvement: 1.0e-4, max_updates: 30}

driver_options: {}

sequence:
  # --- first step: the left foot, base on the right foot (Table I) ----------
  - transition:               # a -> b: CoP onto the right shoe
      name: a_b
      base: right
      joints: roll
      cop: [0, 0]
      feet: {left: [0, W, 0], right: [0, 0, 0]}
  - transition:               # b -> c: lift the left foot by h
      name: b_c
      base: right
      joints: pitch
      cop: [0, 0]
      feet: {left: [0, W, h], right: [0, 0, 0]}
  - transition:               # c -> d: put it down s ahead
      name: c_d
      base: right
      joints: pitch
      cop: [s/2, 0]
      feet: {left: [s, W, 0], right: [0, 0, 0]}
      advance_m: s/2
  - transition:               # d -> e: CoP to the middle of the feet
      name: d_e
      base: right
      joints: roll
      cop: [s/2, w]
      feet: {left: [s, W, 0], right: [0, 0, 0]}

  # --- one full cycle: right foot, then the left foot mirrored --------------
  - repeat:
      times: 1                # more cycles: raise this (mind the joint heat)
      sequence:
        - transition:
            name: onto_left          # e -> f: CoP onto the left shoe
            base: left
            joints: roll
            cop: [0, 0]
            feet: {right: [-s, -W, 0], left: [0, 0, 0]}
        - transition:
            name: lift_right         # lift the right foot by h
            base: left
            joints: pitch
            cop: [0, 0]
            feet: {right: [-s, -W, h], left: [0, 0, 0]}
        - transition:
            name: right_forward      # put it down s ahead of the left foot
            base: left
            joints: pitch
            cop: [s/2, 0]
            feet: {right: [s, -W, 0], left: [0, 0, 0]}
            advance_m: s
        - transition:
            name: centre_after_right # CoP to the middle of the feet
            base: left
            joints: roll
            cop: [s/2, -w]
            feet: {right: [s, -W, 0], left: [0, 0, 0]}
        - mirror: {of: onto_left, name: onto_right}
        - mirror: {of: lift_right, name: lift_left}
        - mirror: {of: right_forward, name: left_forward}
        - mirror: {of: centre_after_right, name: centre_after_left}

  # --- closing step: the right foot joins the left one ----------------------
  - transition:
      name: close_onto_left
      base: left
      joints: roll
      cop: [0, 0]
      feet: {right: [-s, -W, 0], left: [0, 0, 0]}
      start_from: onto_left
  - transition:
      name: close_lift_right
      base: left
      joints: pitch
      cop: [0, 0]
      feet: {right: [-s, -W, h], left: [0, 0, 0]}
      start_from: lift_right
  - transition:
      name: close_right          # put the right foot down beside the left
      base: left
      joints: pitch
      cop: [0, 0]
      feet: {right: [0, -W, 0], left: [0, 0, 0]}
      advance_m: s/2
  - transition:
      name: close_centre         # CoP back between the feet: standing again
      base: left
      joints: roll
      cop: [0, -w]
      feet: {right: [0, -W, 0], left: [0, 0, 0]}
