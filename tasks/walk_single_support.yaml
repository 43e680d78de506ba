# proprio task: walk with the foot lifted (the paper's full gait cycle, Fig. 1).
#
# Four footsteps: a first half step of the left foot, one full cycle (the
# right foot from s behind to s ahead of the left one, then the left foot
# mirrored), and a closing half step of the right foot that ends with the
# feet together.  Each step is Table I's a -> b -> c -> d -> e:
#   a -> b  the lateral sway (the four roll joints coupled, one searched)
#           moves the CoP onto the support shoe until the free shoe carries 30 %;
#   b       all ten leg joints take the rest off where the foot stands (unload);
#   b -> c  they lift it by h (free_foot);
#   c -> d  they put it down s ahead (s/2 for a half step), unloaded (free_foot);
#   d -> e  the sway and the free leg's knee move the CoP to the middle of
#           the feet and load that foot again.
#
# Beware: on a real NAO long single-support holds overheat the legs and
# HipRoll saturates.  Use `walk` (double support) on hardware first;
# `python benchmarks/single_support.py --json` reports the joint torques.
#
# Targets are in the floating base of the support foot (roll and pitch
# removed); x forward, y left, z up, metres.  A foot whose target z is not
# ~0 is in the air: the CoP must then lie on the other shoe.
# `advance_m`: planned advance of the midpoint between the shoes.
name: walk_single_support
description: >-
  Single-support walk (a -> b -> c -> d -> e with the foot lifted by h),
  mirrored for the other leg, 4 footsteps ending with the feet together.

parameters:
  w: {measure: half_foot_spacing, nominal: 0.056}   # half the shoe spacing
  W: 2*w                                            # shoe spacing
  s: 0.03                                           # step length (m)
  h: 0.01                                           # foot lift (m)
  # "CoP onto the support shoe" aims this far inside the shoe's centre,
  # towards the other foot (m): at the centre the roll joints are at the
  # edge of their range.
  d: 0.015
  # A weight shift aims twice as far inside (m): the free foot keeps about a
  # third of the weight, so friction holds it while the lean takes the CoP
  # back (lighter, a slippery shoe slides), and the unload takes the rest.
  d_shift: 2*d
  gap: 0.006      # the lift and the placement keep the shoe plates this far apart (m)
  # The torso's standing tilt from the inertial unit: the searches keep it.
  tilt_roll: {measure: torso_roll, nominal: 0.0}
  tilt_pitch: {measure: torso_pitch, nominal: 0.1}

joint_groups:
  # An unload, a lift or a placement: the pitch joints move the free foot,
  # the roll joints keep the CoP on the support shoe.
  legs: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll,
         LHipPitch, LKneePitch, LAnklePitch, RHipPitch, RKneePitch, RAnklePitch]

# The robot's stand posture (the driver's named posture: StandInit on a NAO),
# feet parallel.
start_posture: stand

# Mirroring swaps L* and R* joints and negates roll/yaw angles (the default rule).
mirror:
  left_prefix: L
  right_prefix: R
  negate: [HipRoll, AnkleRoll, ShoulderRoll, ElbowYaw, ElbowRoll, WristYaw, HeadYaw]

defaults:
  # Keep the torso at its standing tilt (inertial unit): the roll everywhere,
  # the pitch where pitch joints are searched (the profiles weigh it).
  torso: [tilt_roll, tilt_pitch]
  perturbation_rad: 0.01      # +/- probe per joint (rad)
  max_step_rad: 0.03          # largest joint change per update (rad)
  weights:
    cop: [1.0e4, 1.0e4]
    foot: [1.0e4, 1.0e4, 1.0e4, 1.0e3, 1.0e3, 1.0e3]
    load: 300.0               # a shoe's share of the GRF 0.1 off costs 1.5
    torso: [1.0e3, 0.0]       # [roll, pitch], 1/rad^2
  # Trust region on the measured residuals, probed by central differences
  # (+ and - each joint: a shoe that slips alike both ways cancels out).
  optimizer: {kind: trust_region, norm: box, probes: central}
  convergence: {cost_threshold: 0.05, min_improvement: 0.005, max_updates: 35}
  # A warm step (a mirror, a repetition, `warm:`) replays the stored solution
  # and is done once within 3 mm of its goals.
  warm_convergence: {tolerance: {cop_mm: 3.0, foot_mm: 3.0, load: 0.02}}
  # A transition that ends off its goals is searched again, cold (fresh
  # probes): on from where it ended, then with the CoP weighed ten times
  # more.  After its last attempt the run stops there (on_miss: stop, the
  # default); --resume searches it again.
  retries:
    - {label: search on from here, restart: here}
    - {label: the CoP first, restart: here, weights: {cop: [1.0e5, 1.0e5]}}

profiles:
  # Unload a foot where it stands (ten leg joints): the torso's pitch kept
  # too, and the shoe plates at least `gap` apart (a partly loaded foot the
  # probes drag inwards stops there instead of pressing on the other shoe).
  unload:
    weights: {torso: [1.0e3, 100.0], clearance: 1.0e6}   # 1 mm inside the gap costs 0.5
    min_shoe_gap: gap
    retries:
      - {label: search on from here, restart: here}
      # the probes of ten joints drag a partly loaded foot a little each time
      - {label: in smaller probes, restart: here, perturbation_rad: 0.005, max_step_rad: 0.015}
  # Lift or place the free foot: as an unload, with its roll and pitch
  # weighed as its position (it stays flat) and the support knee near its
  # standing bend.
  free_foot:
    extends: unload
    weights:
      posture: 10.0
      foot: [1.0e4, 1.0e4, 1.0e4, 1.0e4, 1.0e4, 1.0e3]
    # a lift or a placement that went astray starts over from where it began
    retries:
      - {label: search on from here, restart: here}
      - {label: again from the entry, restart: entry}
  free_foot_on_right: {extends: free_foot, posture: [RKneePitch]}
  free_foot_on_left: {extends: free_foot, posture: [LKneePitch]}
  # A weight shift with a lean: the CoP weighed above the torso's roll.
  shift:
    weights: {torso: [100.0, 0.0], cop: [3.0e4, 3.0e4]}

sequence:
  # --- first half step: the left foot, base on the right foot (Table I) ----
  - transition:               # a -> b: CoP onto the right shoe
      name: a_b
      base: right
      # The lateral sway: LHipRoll searched, the other rolls follow it, so the
      # legs stay parallel and the closed chain of both legs moves freely.
      joints: [LHipRoll]
      coupled: &sway
        LAnkleRoll: {joint: LHipRoll, ratio: -1}
        RHipRoll: {joint: LHipRoll, ratio: 1}
        RAnkleRoll: {joint: LHipRoll, ratio: -1}
      cop: [0, d]
      feet: {left: [0, W, 0], right: [0, 0, 0]}
      # at most 30 % on the free shoe, as low as the sway goes with the shoes
      # flat: a robot that sways further at the CoP target leaves it lighter
      load: {left: 0.3, at_most: true}
      # Encoder offsets leave the legs of the coupled sway a little apart, so
      # the free shoe stays heavier: a miss is searched again with the ankle
      # rolls apart from the hip rolls (each pair still moves together).
      retries:
        - label: the ankle rolls apart
          restart: here
          joints: [LHipRoll, LAnkleRoll]
          coupled:
            RHipRoll: {joint: LHipRoll, ratio: 1}
            RAnkleRoll: {joint: LAnkleRoll, ratio: 1}
        - {label: the CoP first, restart: here, weights: {cop: [1.0e5, 1.0e5]}}
  - transition:               # b: unload the left foot where it stands
      name: b_unload
      base: right
      joints: legs
      cop: [0, d]
      feet: {left: [0, W, 0], right: [0, 0, 0]}
      load: {left: 0.0}
      profile: unload
  - transition:               # b -> c: lift the left foot by h
      name: b_c
      base: right
      joints: legs
      cop: [0, d]             # still on the right shoe: it carries all the weight
      feet: {left: [0, W, h], right: [0, 0, 0]}
      load: {left: 0.0}       # in the air
      profile: free_foot_on_right
  - transition:               # c -> d: put it down s/2 ahead
      name: c_d
      base: right
      joints: legs
      cop: [s/2, d]           # CoP forward by s/2, still on the right shoe
      feet: {left: [s, W, 0], right: [0, 0, 0]}
      load: {left: 0.0}       # touching, not yet loaded
      advance_m: s/2
      profile: free_foot_on_right
  - transition:               # d -> e: CoP to the middle of the feet
      name: d_e
      base: right
      # The sway, and the left knee with its hip and ankle pitch following at
      # -1/2 each: the leg, shortened by the lift, lengthens again.  The right
      # knee bends as much as the left one straightens, so the body keeps its
      # height (the knees would otherwise straighten step by step).
      joints: [LHipRoll, LKneePitch]
      coupled:
        <<: *sway
        LHipPitch: {joint: LKneePitch, ratio: -0.5}
        LAnklePitch: {joint: LKneePitch, ratio: -0.5}
        RKneePitch: {joint: LKneePitch, ratio: -1}
        RHipPitch: {joint: LKneePitch, ratio: 0.5}
        RAnklePitch: {joint: LKneePitch, ratio: 0.5}
      cop: [s/2, w]
      feet: {left: [s, W, 0], right: [0, 0, 0]}
      load: {left: 0.5}

  # --- one full cycle: right foot, then the left foot mirrored --------------
  - repeat:
      times: 1                # more cycles: raise this (mind the joint heat)
      sequence:
        # Right foot, in the left foot's base (it starts at [-s, -W]).
        - transition:         # e -> f: CoP onto the left shoe
            name: onto_left
            base: left
            # The sway plus a sagittal lean (both ankle pitches, both hip
            # pitches taking it back out of the torso).
            joints: [LHipRoll, LAnklePitch]
            coupled: &sway_lean
              <<: *sway
              RAnklePitch: {joint: LAnklePitch, ratio: 1}
              LHipPitch: {joint: LAnklePitch, ratio: -1}
              RHipPitch: {joint: LAnklePitch, ratio: -1}
            cop: [-s/2, -d_shift]   # s/2 behind the left shoe's centre
            feet: {right: [-s, -W, 0], left: [0, 0, 0]}
            load: {right: 0.35, at_most: true}
            profile: shift
        - transition:         # unload the right foot where it stands
            name: unload_right
            base: left
            joints: legs
            cop: [0, -d]      # the CoP moves to the shoe's centre as it unloads
            feet: {right: [-s, -W, 0], left: [0, 0, 0]}
            load: {right: 0.0}
            profile: unload
        - transition:         # lift the right foot by h
            name: lift_right
            base: left
            joints: legs
            cop: [0, -d]
            feet: {right: [-s, -W, h], left: [0, 0, 0]}
            load: {right: 0.0}
            profile: free_foot_on_left
        - transition:         # put it down s ahead of the left foot
            name: right_forward
            base: left
            joints: legs
            cop: [s/2, -d]
            feet: {right: [s, -W, 0], left: [0, 0, 0]}
            load: {right: 0.0}
            advance_m: s
            profile: free_foot_on_left
        - transition:         # CoP to the middle of the feet
            name: centre_after_right
            base: left
            joints: [LHipRoll, RKneePitch]
            coupled: &sway_right_knee
              <<: *sway
              RHipPitch: {joint: RKneePitch, ratio: -0.5}
              RAnklePitch: {joint: RKneePitch, ratio: -0.5}
              LKneePitch: {joint: RKneePitch, ratio: -1}
              LHipPitch: {joint: RKneePitch, ratio: 0.5}
              LAnklePitch: {joint: RKneePitch, ratio: 0.5}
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
  # The first three replay the cycle's solution of the same motion.
  - transition:
      name: close_onto_left
      base: left
      joints: [LHipRoll, LAnklePitch]
      coupled: *sway_lean
      cop: [-s/2, -d_shift]
      feet: {right: [-s, -W, 0], left: [0, 0, 0]}
      load: {right: 0.35, at_most: true}
      profile: shift
      warm: {from: onto_left}
  - transition:
      name: close_unload_right
      base: left
      joints: legs
      cop: [0, -d]
      feet: {right: [-s, -W, 0], left: [0, 0, 0]}
      load: {right: 0.0}
      profile: unload
      warm: {from: unload_right}
  - transition:
      name: close_lift_right
      base: left
      joints: legs
      cop: [0, -d]
      feet: {right: [-s, -W, h], left: [0, 0, 0]}
      load: {right: 0.0}
      profile: free_foot_on_left
      warm: {from: lift_right}
  - transition:               # put the right foot down beside the left
      name: close_right
      base: left
      joints: legs
      cop: [0, -d]
      feet: {right: [0, -W, 0], left: [0, 0, 0]}
      load: {right: 0.0}
      advance_m: s/2
      profile: free_foot_on_left
  - transition:               # CoP back between the feet: standing again
      name: close_centre
      base: left
      joints: [LHipRoll, RKneePitch]
      coupled: *sway_right_knee
      cop: [0, -w]
      feet: {right: [0, -W, 0], left: [0, 0, 0]}
      load: {right: 0.5}
