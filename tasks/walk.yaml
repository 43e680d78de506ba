# proprio task: walk forward in double support (the paper's NAO experiment).
#
# On the real NAO single support overheats the legs and HipRoll cannot hold
# the load, so the paper slides the free foot forward while both feet touch
# the floor (b -> d directly), with the CoP kept on the support foot.  This
# task makes 6 footsteps: a first half step of the left foot, two full cycles
# (right, then left: each foot moves from s behind to s ahead of the other),
# and a closing half step of the right foot that ends with the feet together.
#
# Targets are in the floating base: the frame of the support foot (the foot
# on the CoP's side), roll and pitch removed; x forward, y left, z up, metres.
# Each transition says which foot is the base.  The right leg's cycle is
# searched once and the left leg's is its `mirror` (warm-started from the
# mirrored solution); later repetitions replay the first one as a warm start.
#
# `advance_m` is the planned forward advance of the midpoint between the
# shoes: s/2 for a half step, s for a full step (planned distance 5 s).
# DRAFT numbers: the lead tunes s, the CoP targets and the settings.
name: walk
description: >-
  Double-support walk: 6 footsteps of step length s, the right leg's cycle
  mirrored for the left leg, ending with the feet together.

parameters:
  w: {measure: half_foot_spacing, nominal: 0.056}   # half the shoe spacing
  W: 2*w                                            # shoe spacing
  s: 0.03                                           # step length (m), draft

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

# Mirroring swaps L* and R* joints and negates roll/yaw angles (the default
# rule, written out here for clarity).
mirror:
  left_prefix: L
  right_prefix: R
  negate: [HipRoll, AnkleRoll, ShoulderRoll, ElbowYaw, ElbowRoll, WristYaw, HeadYaw]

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
  # --- first half step: the left foot from beside the right one to s ahead
  #     (Table I, base on the right foot) -------------------------------------
  - transition:               # a -> b: CoP onto the right shoe
      name: a_b
      base: right
      joints: roll
      cop: [0, 0]
      feet: {left: [0, W, 0], right: [0, 0, 0]}
  - transition:               # b -> d: slide the left foot forward by s
      name: b_d
      base: right
      joints: pitch
      cop: [s/2, 0]           # CoP forward by s/2, still on the right shoe
      feet: {left: [s, W, 0], right: [0, 0, 0]}
      advance_m: s/2
  - transition:               # d -> e: CoP to the middle of the feet
      name: d_e
      base: right
      joints: roll
      cop: [s/2, w]
      feet: {left: [s, W, 0], right: [0, 0, 0]}

  # --- two full cycles; each foot moves from s behind to s ahead ------------
  - repeat:
      times: 2
      sequence:
        # Right foot, in the left foot's base (it starts at [-s, -W]).
        - transition:
            name: onto_left          # CoP onto the left shoe
            base: left
            joints: roll
            cop: [0, 0]
            feet: {right: [-s, -W, 0], left: [0, 0, 0]}
        - transition:
            name: right_forward      # slide the right foot from -s to +s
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
        # Left foot: the same cycle mirrored, in the right foot's base.
        - mirror: {of: onto_left, name: onto_right}
        - mirror: {of: right_forward, name: left_forward}
        - mirror: {of: centre_after_right, name: centre_after_left}

  # --- closing half step: the right foot joins the left one -----------------
  - transition:
      name: close_onto_left
      base: left
      joints: roll
      cop: [0, 0]
      feet: {right: [-s, -W, 0], left: [0, 0, 0]}
      start_from: onto_left      # same targets: replay that solution first
  - transition:
      name: close_right          # slide the right foot from -s to beside the left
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
