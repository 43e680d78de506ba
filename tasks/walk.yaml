# proprio task: walk forward in double support (the paper's NAO experiment).
#
# Six footsteps with both feet on the floor: a first half step of the left
# foot, two full cycles (the right foot, then the left foot, each from s
# behind to s ahead of the other), and a closing half step of the right foot
# that ends with the feet together.  Each step is Table I's a -> b -> d -> e,
# the foot slid instead of lifted:
#   a -> b  the lateral sway (the four roll joints coupled, one searched)
#           moves the CoP onto the support shoe until the free shoe carries 30 %;
#   b       all ten leg joints take the rest off where the foot stands (unload);
#   b -> d  they slide the unloaded foot forward (slide);
#   d -> e  the sway and the free leg's knee move the CoP to the middle of
#           the feet and load that foot again.
# The right leg's cycle is searched once; the left leg's is its `mirror`.
# A warm-started step (a mirror, a repetition, `warm:`) replays the stored
# trajectory relative to where the robot is, then refines.
#
# Targets are in the floating base: the frame of the support foot, roll and
# pitch removed; x forward, y left, z up, metres.  `advance_m` is the planned
# forward advance of the midpoint between the shoes (5 s in all).
# `python benchmarks/walk.py --json --seeds 0 1 2` measures the walk.
name: walk
description: >-
  Double-support walk: 6 footsteps of step length s, the right leg's cycle
  mirrored for the left leg, ending with the feet together.

parameters:
  w: {measure: half_foot_spacing, nominal: 0.056}   # half the shoe spacing
  W: 2*w                                            # shoe spacing
  s: 0.03                                           # step length (m)
  # "CoP onto the support shoe" aims this far inside the shoe's centre,
  # towards the other foot (m): at the centre the other foot unloads at the
  # edge of the roll joints' range.
  d: 0.015
  # A weight shift aims twice as far inside (m): the free foot keeps about a
  # third of the weight, so friction holds it while the lean takes the CoP
  # back (lighter, a slippery shoe slides), and the unload takes the rest.
  d_shift: 2*d
  gap: 0.006      # the unloads and slides keep the shoe plates this far apart (m)
  # The torso's standing tilt from the inertial unit: the searches keep it.
  tilt_roll: {measure: torso_roll, nominal: 0.0}
  tilt_pitch: {measure: torso_pitch, nominal: 0.1}

joint_groups:
  roll: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll]
  pitch: [LHipPitch, LKneePitch, LAnklePitch, RHipPitch, RKneePitch, RAnklePitch]
  # An unload or a slide: the pitch joints move the free foot, the roll
  # joints keep it unloaded.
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
    cop: [1.0e4, 1.0e4]       # 1/m^2: 1 cm off costs 0.5
    foot: [1.0e4, 1.0e4, 1.0e4, 1.0e3, 1.0e3, 1.0e3]
    load: 300.0               # a shoe's share of the GRF 0.1 off costs 1.5
    torso: [1.0e3, 0.0]       # [roll, pitch], 1/rad^2: 1 deg of roll costs 0.15
  # Trust region on the measured residuals, probed by central differences
  # (+ and - each joint: a shoe that slips alike both ways cancels out).  A
  # warm step that starts within 12 mm of its goals only refines with the
  # model it inherited; a replay predicted to land farther off is corrected
  # with that model before it is driven.
  optimizer: {kind: trust_region, norm: box, warm_refine_mm: 12.0, probes: central,
              replay_correct_mm: 12.0}
  # A search stops as soon as it is within 3 mm of its CoP and foot goals
  # and 0.02 of its load share (going on only trades one term against
  # another, and can slip a lightly loaded foot), at cost 0.05 (a combined
  # CoP and foot error of about 3 mm), or once an update gains less than
  # 0.005 or 0.07 % of the cost.
  convergence: {tolerance: {cop_mm: 3.0, foot_mm: 3.0, load: 0.02}, cost_threshold: 0.05,
                min_improvement: 0.005, min_relative_improvement: 0.0007, max_updates: 50}
  # A warm step is done as soon as it is within 3 mm of its CoP and foot
  # goals and 0.02 of its load share, or once an update gains less than 0.02.
  warm_convergence: {tolerance: {cop_mm: 3.0, foot_mm: 3.0, load: 0.02}, min_improvement: 0.02}
  # A transition that ends off its goals is searched again, cold (fresh
  # probes): on from where it ended, then with the CoP weighed ten times
  # more.  After its last attempt the run stops there (on_miss: stop, the
  # default); --resume searches it again.
  retries:
    - {label: search on from here, restart: here}
    - {label: the CoP first, restart: here, weights: {cop: [1.0e5, 1.0e5]}}

profiles:
  # Unload a foot where it stands (ten leg joints): the torso's pitch kept
  # too, and the shoe plates at least `gap` apart (a foot pressed against
  # the other shoe hangs on it and cannot slide).
  unload:
    weights: {torso: [1.0e3, 100.0], clearance: 1.0e6}   # 1 mm inside the gap costs 0.5
    min_shoe_gap: gap
    retries:
      - {label: search on from here, restart: here}
      # the probes of ten joints drag a partly loaded foot a little each time
      - {label: in smaller probes, restart: here, perturbation_rad: 0.005, max_step_rad: 0.015}
  # Slide the unloaded foot: as an unload, with the free shoe's roll and
  # pitch weighed as its position (it stays flat) and the support knee kept
  # near its standing bend (0.1 rad off costs 0.05).
  slide:
    extends: unload
    # the steps after a slide cannot move the foot it placed: it must end
    # within 3 mm, so what loading it again adds stays within the 5 mm goal
    goals: {foot_mm: 3.0}
    weights:
      posture: 10.0
      foot: [1.0e4, 1.0e4, 1.0e4, 1.0e4, 1.0e4, 1.0e3]
    # a slide that went astray starts over from where it began
    retries:
      - {label: search on from here, restart: here}
      - {label: again from the entry, restart: entry}
  slide_on_right: {extends: slide, posture: [RKneePitch]}
  slide_on_left: {extends: slide, posture: [LKneePitch]}
  # The closing slide weighs the CoP as a shift does: the centre step after
  # it cannot move the CoP forward or back.
  closing_slide: {extends: slide_on_left, weights: {cop: [3.0e4, 3.0e4]}}
  # A weight shift with a lean: the CoP weighed above the torso's roll, which
  # the sway and the lean cannot undo; a trial that slips the free foot (the
  # sway may leave it lighter than planned) is rejected, not taken.
  shift:
    weights: {torso: [100.0, 0.0], cop: [3.0e4, 3.0e4]}
    guards: {free_slip_max_mm: 2.0}

# Where the cells read noisier than 0.075 N per reading, a measurement
# averages more readings (up to 90), as precise as 10 readings at 0.075 N.
sensing: {max_loadcell_noise_n: 0.075, max_loadcell_readings: 90}

sequence:
  # --- first half step: the left foot from beside the right one to s ahead
  #     (Table I, base on the right foot) -------------------------------------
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
      # a trial that slips the lighter free foot is rejected, not taken
      guards: {free_slip_max_mm: 2.0}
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
  - transition:               # b -> d: slide the left foot forward by s
      name: b_d
      base: right
      joints: legs
      cop: [s/2, d]           # CoP forward by s/2, still on the right shoe
      feet: {left: [s, W, 0], right: [0, 0, 0]}
      load: {left: 0.0}       # the unloaded shoe slides freely
      advance_m: s/2
      profile: slide_on_right
  - transition:               # d -> e: CoP to the middle of the feet
      name: d_e
      base: right
      # The sway, and the left knee with its hip and ankle pitch following at
      # -1/2 each: the leg lengthens again, the shoe parallel to the torso.
      # The right knee bends as much as the left one straightens, so the body
      # keeps its height (the knees would otherwise straighten step by step).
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
      load: {left: 0.5}       # loaded again, so it holds while the CoP moves

  # --- two full cycles; each foot moves from s behind to s ahead ------------
  - repeat:
      times: 2
      # each step of the second cycle starts from the latest solution of its
      # motion or of its mirror
      warm: {pick: latest}
      sequence:
        # Right foot, in the left foot's base (it starts at [-s, -W]).
        - transition:         # e -> f: CoP onto the left shoe
            name: onto_left
            base: left
            # The sway, plus a sagittal lean: both ankle pitches tilt the legs,
            # both hip pitches take it back out of the torso.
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
        - transition:         # slide the right foot from -s to +s
            name: right_forward
            base: left
            joints: legs
            cop: [s/2, -d]
            feet: {right: [s, -W, 0], left: [0, 0, 0]}
            load: {right: 0.0}
            advance_m: s
            profile: slide_on_left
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
        - mirror: {of: right_forward, name: left_forward}
        - mirror: {of: centre_after_right, name: centre_after_left}

  # --- closing half step: the right foot joins the left one -----------------
  # The first two replay the latest solution of the same motion or its mirror.
  - transition:
      name: close_onto_left
      base: left
      joints: [LHipRoll, LAnklePitch]
      coupled: *sway_lean
      cop: [-s/2, -d_shift]
      feet: {right: [-s, -W, 0], left: [0, 0, 0]}
      load: {right: 0.35, at_most: true}
      profile: shift
      warm: {from: onto_left, pick: latest}
  - transition:
      name: close_unload_right
      base: left
      joints: legs
      cop: [0, -d]
      feet: {right: [-s, -W, 0], left: [0, 0, 0]}
      load: {right: 0.0}
      profile: unload
      warm: {from: unload_right, pick: latest}
  - transition:               # slide the right foot from -s to beside the left
      name: close_right
      base: left
      joints: legs
      cop: [0, -d]
      feet: {right: [0, -W, 0], left: [0, 0, 0]}
      load: {right: 0.0}
      advance_m: s/2
      profile: closing_slide
  - transition:               # CoP back between the feet: standing again
      name: close_centre
      base: left
      joints: [LHipRoll, RKneePitch]
      coupled: *sway_right_knee
      cop: [0, -w]
      feet: {right: [0, -W, 0], left: [0, 0, 0]}
      load: {right: 0.5}
      profile: shift
