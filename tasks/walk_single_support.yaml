# proprio task: walk with the foot lifted (the paper's full gait cycle, Fig. 1).
#
# Four footsteps: a first half step of the left foot, one full cycle (the
# right foot from s behind to s ahead of the left one, then the left foot
# mirrored), and a closing half step of the right foot that ends with the
# feet together.  Each step is Table I's a -> b -> c -> d -> e, built from
# the transitions that work in walk.yaml (double support) with a lift in
# front of its slide:
#   a -> b  the lateral sway (the four roll joints coupled) moves the CoP
#           onto the support shoe until the free shoe carries 30 %;
#   b       all ten leg joints take the rest off where the foot stands;
#   b -> c  they lift it by h;
#   c -> d  they put it down s ahead (s/2 for a half step), unloaded;
#   d -> e  the sway and the free leg's knee move the CoP to the middle of
#           the feet and load that foot again.
# The lift and the placement keep the free shoe flat, the shoe plates apart
# and the support knee bent, as walk.yaml's slides do (see there for why).
#
# Beware: on a real NAO long single-support holds overheat the legs and
# HipRoll saturates; the simulator (±5 N·m per motor, NAO's limit) should
# show the same tendency.  Use `walk` (double support) on hardware first.
#
# Targets are in the floating base of the support foot (roll and pitch
# removed); x forward, y left, z up, metres.  A foot whose target z is not
# ~0 is in the air: the CoP must then lie on the other shoe.
# `advance_m`: planned advance of the midpoint between the shoes.
#
# STATUS (simulator, default world, tenth session in
# docs/notes/walk-tuning.md; `proprio run tasks/walk_single_support.yaml
# --driver-opt seed=N`, seeds 0-9): no fall; 4 footsteps and 0.092-0.097 m
# of the 0.090 m planned on nine seeds, each meeting both 5 mm goals in 19
# or 20 of 20 transitions (seed 0: 349 searches, 20 of 20, no warm step over
# 2 searches).  On seed 3 the first unload drags the foot 15 mm onto the
# other shoe's plate, as in walk.yaml, and the walk covers 0.032 m.  Torques
# (`python benchmarks/single_support.py --json`, seed 0): the support leg's
# HipRoll carries the most, at most 0.64 of NAO's 5 N·m at a measurement and
# 0.76 in a move; no motor saturates.  The lifted shoe is 8.0-9.6 mm up and
# carries 0 N.  Until the tenth session this file lifted the foot straight
# from a 10 % share with the roll joints free; on the tenth session's
# machine that walk covered 0.014 m (0 of 16 transitions within the goals).
name: walk_single_support
description: >-
  Single-support walk (a -> b -> c -> d -> e with the foot lifted by h),
  mirrored for the other leg, 4 footsteps ending with the feet together.

parameters:
  w: {measure: half_foot_spacing, nominal: 0.056}   # half the shoe spacing
  W: 2*w                                            # shoe spacing
  s: 0.03                                           # step length (m)
  h: 0.01                                           # foot lift (m)
  # "CoP onto the support shoe" aims this far inside the shoe's centre (m),
  # towards the other foot, as in walk.yaml: at the centre the roll joints
  # are at NAO's range limit (HipRoll ~0.38 rad).
  d: 0.015
  # The lift and the placement keep the shoe plates at least this far apart
  # (m; 12 mm at the start), as walk.yaml's slides do.
  gap: 0.006
  # The torso's standing tilt from the inertial unit (see `torso` below).
  tilt_roll: {measure: torso_roll, nominal: 0.0}
  tilt_pitch: {measure: torso_pitch, nominal: 0.1}

joint_groups:
  # A lift or a placement moves the free foot with the pitch joints while
  # the roll joints keep the CoP on the support shoe: both groups together.
  legs: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll,
         LHipPitch, LKneePitch, LAnklePitch, RHipPitch, RKneePitch, RAnklePitch]

# The robot's stand posture (the driver's named posture: StandInit on a NAO),
# feet parallel.
start_posture: stand

mirror:
  left_prefix: L
  right_prefix: R
  negate: [HipRoll, AnkleRoll, ShoulderRoll, ElbowYaw, ElbowRoll, WristYaw, HeadYaw]

defaults:
  # Torso roll everywhere; pitch only where pitch joints are searched (as in
  # walk.yaml).
  torso: [tilt_roll, tilt_pitch]
  perturbation_rad: 0.01      # +/- probe per joint (rad)
  max_step_rad: 0.03          # per-update step bound (rad)
  weights:
    cop: [1.0e4, 1.0e4]
    foot: [1.0e4, 1.0e4, 1.0e4, 1.0e3, 1.0e3, 1.0e3]
    load: 300.0               # share of the GRF on a shoe: 0.1 off costs 1.5
    torso: [1.0e3, 0.0]       # [roll, pitch], 1/rad^2
  optimizer: {kind: trust_region, tr_norm: box}
  convergence: {cost_threshold: 0.05, min_improvement: 0.005, max_updates: 35}
  # A mirrored or repeated step replays the stored solution and is done once
  # within 3 mm of its goals (walk.yaml says why).
  warm_convergence: {tolerance: {cop_mm: 3.0, foot_mm: 3.0, load: 0.02}}

driver_options: {}

sequence:
  # --- first half step: the left foot, base on the right foot (Table I) ----
  - transition:               # a -> b: CoP onto the right shoe
      name: a_b
      base: right
      # The lateral sway: LHipRoll is searched, the other three roll joints
      # follow it, so the legs stay parallel and the closed chain moves
      # without strain (walk.yaml).
      joints: [LHipRoll]
      coupled: &sway
        LAnkleRoll: {joint: LHipRoll, ratio: -1}
        RHipRoll: {joint: LHipRoll, ratio: 1}
        RAnkleRoll: {joint: LHipRoll, ratio: -1}
      cop: [0, d]
      feet: {left: [0, W, 0], right: [0, 0, 0]}
      load: {left: 0.3}       # as low as the sway goes with the shoes flat
  - transition:               # b: unload the left foot where it stands
      name: b_unload
      base: right
      joints: legs
      cop: [0, d]
      feet: {left: [0, W, 0], right: [0, 0, 0]}
      load: {left: 0.0}
      weights: {torso: [1.0e3, 100.0]}   # pitch joints searched: keep the pitch too
  - transition:               # b -> c: lift the left foot by h
      name: b_c
      base: right
      joints: legs
      cop: [0, d]             # still on the right shoe: it carries all the weight
      feet: {left: [0, W, h], right: [0, 0, 0]}
      load: {left: 0.0}       # in the air
      # As walk.yaml's slides: the free shoe's roll and pitch weigh as much
      # as its position, the plates keep `gap` (the one-sided clearance
      # term), and the support knee stays near its start posture bend.
      weights: &free_foot_weights
        torso: [1.0e3, 100.0]
        posture: 10.0
        foot: [1.0e4, 1.0e4, 1.0e4, 1.0e4, 1.0e4, 1.0e3]
        clearance: 1.0e6      # 1 mm inside the gap costs 0.5
      min_shoe_gap: gap
      posture: [RKneePitch]
  - transition:               # c -> d: put it down s/2 ahead
      name: c_d
      base: right
      joints: legs
      cop: [s/2, d]           # CoP forward by s/2, still on the right shoe
      feet: {left: [s, W, 0], right: [0, 0, 0]}
      load: {left: 0.0}       # touching, not yet loaded
      advance_m: s/2
      weights: *free_foot_weights
      min_shoe_gap: gap
      posture: [RKneePitch]
  - transition:               # d -> e: CoP to the middle of the feet
      name: d_e
      base: right
      # The sway, and the left knee with its hip and ankle pitch following at
      # -1/2 each: the left leg, shortened by the lift, lengthens again to
      # take its share.
      joints: [LHipRoll, LKneePitch]
      coupled:
        <<: *sway
        LHipPitch: {joint: LKneePitch, ratio: -0.5}
        LAnklePitch: {joint: LKneePitch, ratio: -0.5}
      cop: [s/2, w]
      feet: {left: [s, W, 0], right: [0, 0, 0]}
      load: {left: 0.5}

  # --- one full cycle: right foot, then the left foot mirrored --------------
  - repeat:
      times: 1                # more cycles: raise this (mind the joint heat)
      sequence:
        # Right foot, in the left foot's base (it starts at [-s, -W]).
        - transition:
            name: onto_left          # e -> f: CoP onto the left shoe
            base: left
            # The sway plus a sagittal lean (both ankle pitches, both hip
            # pitches taking it back out of the torso): Table I puts this
            # CoP s/2 behind the left shoe's centre (walk.yaml).
            joints: [LHipRoll, LAnklePitch]
            coupled: &sway_lean
              <<: *sway
              RAnklePitch: {joint: LAnklePitch, ratio: 1}
              LHipPitch: {joint: LAnklePitch, ratio: -1}
              RHipPitch: {joint: LAnklePitch, ratio: -1}
            cop: [-s/2, -d]
            feet: {right: [-s, -W, 0], left: [0, 0, 0]}
            load: {right: 0.3}
            weights: &shift_weights {torso: [100.0, 0.0], cop: [3.0e4, 3.0e4]}
        - transition:
            name: unload_right       # unload the right foot where it stands
            base: left
            joints: legs
            cop: [0, -d]             # forward to the shoe's centre as it unloads
            feet: {right: [-s, -W, 0], left: [0, 0, 0]}
            load: {right: 0.0}
            weights: {torso: [1.0e3, 100.0]}
        - transition:
            name: lift_right         # lift the right foot by h
            base: left
            joints: legs
            cop: [0, -d]
            feet: {right: [-s, -W, h], left: [0, 0, 0]}
            load: {right: 0.0}
            weights: *free_foot_weights
            min_shoe_gap: gap
            posture: [LKneePitch]
        - transition:
            name: right_forward      # put it down s ahead of the left foot
            base: left
            joints: legs
            cop: [s/2, -d]
            feet: {right: [s, -W, 0], left: [0, 0, 0]}
            load: {right: 0.0}
            advance_m: s
            weights: *free_foot_weights
            min_shoe_gap: gap
            posture: [LKneePitch]
        - transition:
            name: centre_after_right # CoP to the middle of the feet
            base: left
            joints: [LHipRoll, RKneePitch]
            coupled: &sway_right_knee
              <<: *sway
              RHipPitch: {joint: RKneePitch, ratio: -0.5}
              RAnklePitch: {joint: RKneePitch, ratio: -0.5}
            cop: [s/2, -w]
            feet: {right: [s, -W, 0], left: [0, 0, 0]}
            load: {right: 0.5}
        # Left foot: the same cycle mirrored, in the right foot's base.
        - mirror: {of: onto_left, name: onto_right}
        - mirror: {of: unload_right, name: unload_left}
        - mirror: {of: lift_right, name: lift_left}
        - mirror: {of: right_forward, name: left_forward}
        - mirror: {of: centre_after_right, name: centre_after_left}

  # --- closing half step: the right foot joins the left one -----------------
  - transition:
      name: close_onto_left
      base: left
      joints: [LHipRoll, LAnklePitch]
      coupled: *sway_lean
      cop: [-s/2, -d]
      feet: {right: [-s, -W, 0], left: [0, 0, 0]}
      load: {right: 0.3}
      weights: *shift_weights
      start_from: onto_left      # same targets: replay that solution first
  - transition:
      name: close_unload_right
      base: left
      joints: legs
      cop: [0, -d]
      feet: {right: [-s, -W, 0], left: [0, 0, 0]}
      load: {right: 0.0}
      weights: {torso: [1.0e3, 100.0]}
      start_from: unload_right
  - transition:
      name: close_lift_right
      base: left
      joints: legs
      cop: [0, -d]
      feet: {right: [-s, -W, h], left: [0, 0, 0]}
      load: {right: 0.0}
      weights: *free_foot_weights
      min_shoe_gap: gap
      posture: [LKneePitch]
      start_from: lift_right
  - transition:
      name: close_right          # put the right foot down beside the left
      base: left
      joints: legs
      cop: [0, -d]
      feet: {right: [0, -W, 0], left: [0, 0, 0]}
      load: {right: 0.0}
      advance_m: s/2
      weights: *free_foot_weights
      min_shoe_gap: gap
      posture: [LKneePitch]
  - transition:
      name: close_centre         # CoP back between the feet: standing again
      base: left
      joints: [LHipRoll, RKneePitch]
      coupled: *sway_right_knee
      cop: [0, -w]
      feet: {right: [0, -W, 0], left: [0, 0, 0]}
      load: {right: 0.5}
