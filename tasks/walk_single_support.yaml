# proprio task: walk with the foot lifted (the paper's full gait cycle, Fig. 1).
#
# a -> b shift the CoP onto the right shoe, b -> c lift the left foot by h,
# c -> d put it down s ahead, d -> e move the CoP to the middle (Table I);
# then the right foot does the same from s behind to s ahead, and the left
# foot mirrors it; a closing step brings the feet together (4 footsteps).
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
# Settings: those that work in `walk.yaml` (trust region, load and torso
# terms, the d inset, 0.03 rad step bound), with a lift (load 0 on the
# lifted foot, z target h) in place of the slide.
# STATUS (simulator, seed 0, `python benchmarks/single_support.py --json`,
# trust region with tr_contact_refresh at its default 0.03):
# all 16 transitions and 4 steps without a fall, 0.093 m of 0.090 m planned,
# 500 searches, ~75 s.  Each lift ends on the cost threshold with the lifted
# shoe 7.8-9.7 mm up and carrying 0 N (simulator truth).  The most loaded
# motor in single support is the support leg's HipRoll: 3.1-3.4 N·m
# (0.62-0.69 of NAO's 5 N·m) in the measured postures, 3.5 N·m at most in
# a move; no motor saturates.  With `--driver-opt mass_scale=1.5` it still
# completes (484 searches), the support HipRoll at 0.92-0.96 of the limit and
# touching it in moves.  With mass_scale=1.7 the tree runs through, but every
# transition misses the 5 mm goals (0.025 m walked): in c_d the support
# AnklePitch saturates (it asks for 8.0 N·m) and the foot lands 41 mm off,
# and from d_e on the weight shifts stall.  At mass_scale 1.0 the lifts and
# steps meet the 5 mm goals; the weight shifts (a_b, onto_*, centre_*,
# close_*) end with foot errors of 5.7-14.5 mm (31.6 mm in close_centre), as
# in walk.yaml.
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
  # The torso's standing tilt from the inertial unit (see `torso` below).
  tilt_roll: {measure: torso_roll, nominal: 0.0}
  tilt_pitch: {measure: torso_pitch, nominal: 0.1}

joint_groups:
  roll: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll]
  pitch: [LHipPitch, LKneePitch, LAnklePitch, RHipPitch, RKneePitch, RAnklePitch]
  # A lift or a step moves the free foot with the pitch joints while the roll
  # joints keep the CoP on the support shoe: both groups together.
  legs: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll,
         LHipPitch, LKneePitch, LAnklePitch, RHipPitch, RKneePitch, RAnklePitch]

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

mirror:
  left_prefix: L
  right_prefix: R
  negate: [HipRoll, AnkleRoll, ShoulderRoll, ElbowYaw, ElbowRoll, WristYaw, HeadYaw]

defaults:
  # Torso roll everywhere; pitch only where pitch joints are searched (as in walk.yaml).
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

driver_options: {}

sequence:
  # --- first step: the left foot, base on the right foot (Table I) ----------
  - transition:               # a -> b: CoP onto the right shoe
      name: a_b
      base: right
      joints: roll
      cop: [0, d]
      feet: {left: [0, W, 0], right: [0, 0, 0]}
      load: {left: 0.1}       # 10%: friction holds the left shoe until the lift
  - transition:               # b -> c: lift the left foot by h
      name: b_c
      base: right
      joints: legs
      cop: [0, d]             # still on the right shoe: it carries all the weight
      feet: {left: [0, W, h], right: [0, 0, 0]}
      load: {left: 0.0}       # in the air
      weights: {torso: [1.0e3, 100.0]}
  - transition:               # c -> d: put it down s ahead
      name: c_d
      base: right
      joints: legs
      cop: [s/2, d]
      feet: {left: [s, W, 0], right: [0, 0, 0]}
      load: {left: 0.0}       # touching, not yet loaded
      advance_m: s/2
      weights: {torso: [1.0e3, 100.0]}
  - transition:               # d -> e: CoP to the middle of the feet
      name: d_e
      base: right
      joints: roll
      cop: [s/2, w]
      feet: {left: [s, W, 0], right: [0, 0, 0]}
      load: {left: 0.5}

  # --- one full cycle: right foot, then the left foot mirrored --------------
  - repeat:
      times: 1                # more cycles: raise this (mind the joint heat)
      sequence:
        - transition:
            name: onto_left          # e -> f: CoP onto the left shoe
            base: left
            joints: roll
            cop: [-s/2, -d]          # Table I: -[s', 0]; rolls cannot move it forward
            feet: {right: [-s, -W, 0], left: [0, 0, 0]}
            load: {right: 0.1}
        - transition:
            name: lift_right         # lift the right foot by h
            base: left
            joints: legs
            cop: [-s/2, -d]
            feet: {right: [-s, -W, h], left: [0, 0, 0]}
            load: {right: 0.0}
            weights: {torso: [1.0e3, 100.0]}
        - transition:
            name: right_forward      # put it down s ahead of the left foot
            base: left
            joints: legs
            cop: [s/2, -d]
            feet: {right: [s, -W, 0], left: [0, 0, 0]}
            load: {right: 0.0}
            advance_m: s
            weights: {torso: [1.0e3, 100.0]}
        - transition:
            name: centre_after_right # CoP to the middle of the feet
            base: left
            joints: roll
            cop: [s/2, -w]
            feet: {right: [s, -W, 0], left: [0, 0, 0]}
            load: {right: 0.5}
        - mirror: {of: onto_left, name: onto_right}
        - mirror: {of: lift_right, name: lift_left}
        - mirror: {of: right_forward, name: left_forward}
        - mirror: {of: centre_after_right, name: centre_after_left}

  # --- closing step: the right foot joins the left one ----------------------
  - transition:
      name: close_onto_left
      base: left
      joints: roll
      cop: [-s/2, -d]
      feet: {right: [-s, -W, 0], left: [0, 0, 0]}
      load: {right: 0.1}
      start_from: onto_left
  - transition:
      name: close_lift_right
      base: left
      joints: legs
      cop: [-s/2, -d]
      feet: {right: [-s, -W, h], left: [0, 0, 0]}
      load: {right: 0.0}
      weights: {torso: [1.0e3, 100.0]}
      start_from: lift_right
  - transition:
      name: close_right          # put the right foot down beside the left
      base: left
      joints: legs
      cop: [0, -d]
      feet: {right: [0, -W, 0], left: [0, 0, 0]}
      load: {right: 0.0}
      advance_m: s/2
      weights: {torso: [1.0e3, 100.0]}
  - transition:
      name: close_centre         # CoP back between the feet: standing again
      base: left
      joints: roll
      cop: [0, -w]
      feet: {right: [0, -W, 0], left: [0, 0, 0]}
      load: {right: 0.5}
