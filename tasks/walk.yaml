# proprio task: walk forward in double support (the paper's NAO experiment).
#
# On the real NAO single support overheats the legs and HipRoll cannot hold
# the load, so the paper slides the free foot forward while both feet touch
# the floor, with the CoP kept on the support foot.  This task makes 6
# footsteps: a first half step of the left foot, two full cycles (right, then
# left: each foot moves from s behind to s ahead of the other), and a closing
# half step of the right foot that ends with the feet together.  Each step is
# Table I's a -> b -> d -> e with b split in two: the lateral sway (the four
# roll joints coupled, one searched: `coupled`) moves the CoP onto the support
# shoe until the free shoe carries 30 % (friction still holds it), then all
# ten leg joints take the rest off where the foot stands (`*_unload`), and
# only then does the slide move it.  The foot never leaves the floor.  The
# step ends with the sway and the free leg's knee (its hip and ankle pitch
# coupled) loading that foot again.
#
# Why coupled joints: with both feet down the legs form a closed chain, and a
# probe or step of one roll joint alone strains it until the lighter shoe
# slips (searching the four rolls freely, the weight shifts ended 6-16 mm
# off).  Along the sway the chain moves without strain.
#
# Targets are in the floating base: the frame of the support foot (the foot
# on the CoP's side), roll and pitch removed; x forward, y left, z up, metres.
# Each transition says which foot is the base.  The right leg's cycle is
# searched once and the left leg's is its `mirror` (couplings mirrored too);
# later repetitions start from the first one.  Each warm-started step
# replays the stored trajectory (relative to where the robot is), then
# refines: along the sway a replayed weight shift lands within a few mm.
#
# `advance_m` is the planned forward advance of the midpoint between the
# shoes: s/2 for a half step, s for a full step (planned distance 5 s).
# STATUS (simulator, default world, seeds 0-9): the README's status and
# docs/notes/walk-tuning.md (seventeenth session, AMD machine: no fall, 212
# of 240 transitions within both 5 mm goals); `python benchmarks/walk.py
# --json --seeds 0 1 2 3 4 5 6 7 8 9` runs the same seeds.
name: walk
description: >-
  Double-support walk: 6 footsteps of step length s, the right leg's cycle
  mirrored for the left leg, ending with the feet together.

parameters:
  w: {measure: half_foot_spacing, nominal: 0.056}   # half the shoe spacing
  W: 2*w                                            # shoe spacing
  s: 0.03                                           # step length (m)
  # "CoP onto the support shoe" aims this far inside the shoe's centre (m),
  # towards the other foot: at the centre itself the other foot is unloaded
  # at the edge of NAO's roll-joint range (HipRoll ~0.38 rad) and the search
  # sits on the lift-off kink.  The paper's NAO run also chose a target
  # nearer the centre of the double-support polygon.
  d: 0.015
  # The unloads and the slides keep the shoe plates at least this far apart
  # (m; 12 mm at the start).
  gap: 0.006
  # The torso's standing tilt, as the inertial unit reports it at start: the
  # searches keep the torso upright (see `torso` below).
  tilt_roll: {measure: torso_roll, nominal: 0.0}
  tilt_pitch: {measure: torso_pitch, nominal: 0.1}

joint_groups:
  roll: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll]
  pitch: [LHipPitch, LKneePitch, LAnklePitch, RHipPitch, RKneePitch, RAnklePitch]
  # A slide moves the free foot with the pitch joints while the roll joints
  # keep it unloaded: both groups together.
  legs: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll,
         LHipPitch, LKneePitch, LAnklePitch, RHipPitch, RKneePitch, RAnklePitch]

# The robot's stand posture (the driver's named posture: StandInit on a NAO),
# feet parallel.
start_posture: stand

# Mirroring swaps L* and R* joints and negates roll/yaw angles (the default
# rule, written out here for clarity).
mirror:
  left_prefix: L
  right_prefix: R
  negate: [HipRoll, AnkleRoll, ShoulderRoll, ElbowYaw, ElbowRoll, WristYaw, HeadYaw]

defaults:
  # Torso-tilt term (IMU): with both feet down the searched joints are
  # redundant, and without it the lean drifted from step to step until the
  # robot fell.  Roll everywhere; pitch only where pitch joints are searched
  # (the slides, which set weights.torso), because roll joints cannot restore
  # a pitch that a slide has changed.
  torso: [tilt_roll, tilt_pitch]
  perturbation_rad: 0.01      # +/- probe per joint (rad)
  max_step_rad: 0.03          # no joint moves more than this per update (rad): bigger
                              # asymmetric roll steps push the loaded shoes apart
  weights:
    cop: [1.0e4, 1.0e4]
    foot: [1.0e4, 1.0e4, 1.0e4, 1.0e3, 1.0e3, 1.0e3]
    # Share of the GRF on a shoe: a CoP target alone does not unload the free
    # foot (many force splits give the same CoP), and a loaded shoe does not
    # slide.  A share error of 0.1 costs 1.5.
    load: 300.0
    # [roll, pitch], 1/rad^2: a 1 deg roll error costs 0.15.
    torso: [1.0e3, 0.0]
  # Model-based trust region on the measured residuals (issue 6): probes
  # build a linear model, then one search per trial step.
  # The model is probed by central differences (tr_probes: central, 2n
  # probes: + and - each joint).  Near a dragged or jammed shoe every forward
  # probe, whichever joint it moves, shifted the shoe the same 1-2 mm (it
  # slips into another contact state and stays there): the n forward
  # differences then all measured that shift, not the joints, and the model's
  # steps went nowhere (seed 2's first slide jammed 36 mm short).  A + and a
  # - probe shift it alike, and their difference cancels it.  Seventeenth
  # session, seeds 0-9: the first unload dragged its foot 10-13 mm on 6 of 10
  # seeds with forward probes, on 1 of 10 with central ones (17 mm; that
  # walk fell).  With the unloads' clearance below too, the foot slipped
  # 8-10 mm on 3 of 10 and stopped there, the plates 3-4 mm apart, and those
  # walks met 22-23 of their 24 goals.  The walk's table: README and notes.
  # A warm step (mirror or repetition) that starts within 12 mm of its CoP and
  # foot goals only refines with the model it inherited: one trial search per
  # step, no fresh probes (tr_warm_refine_mm).  Farther off it is searched as
  # a cold step would be.  Twelfth session (6 mm): with warm_from below, the
  # largest warm step on seeds 0-2 fell from 13-36 searches to 6.  Thirteenth
  # (10 mm, AMD machine): seed 2's mirrored unload lands 9.3 mm off; searched
  # as a cold step it took 75 searches, refined 8.  Seventeenth (12 mm, the
  # replay correction's limit below): seed 3's mirrored unload is corrected
  # to 10.3 mm off in one trial; at 10 mm it was then probed afresh (14
  # searches).
  # A replay predicted to land more than 12 mm off its goals (from where the
  # robot stands and what the replay did to its source) is first corrected
  # with the inherited model (warm_replay_correct_mm): a mirror of a step
  # solved from a dragged stance replays that stance's corrections (seed 3's
  # mirrored unload, predicted 36.7 mm off: 80 searches, 14 corrected).
  optimizer: {kind: trust_region, tr_norm: box, tr_warm_refine_mm: 12.0, tr_probes: central,
              warm_replay_correct_mm: 12.0}
  # cost 0.05 = a combined CoP + foot error of about 3 mm.  The improvement
  # rule also ends a search whose cost changes by less than 0.07 % of itself
  # (min_relative_improvement): with the load-cell noise at 3x its default, a
  # search stuck far from its goal (f ~ 12) moved by 0.01-0.1 per update,
  # more than min_improvement, and ran to max_updates; 50 updates (was 35)
  # let the slow slides finish.  At 3x noise seeds 0-4 now converge (were 2
  # of 5); at 0.1 % seed 3 fell at the default noise (eleventh session).
  convergence: {cost_threshold: 0.05, min_improvement: 0.005, min_relative_improvement: 0.0007,
                max_updates: 50}
  # A mirrored or repeated step (a warm start) is done as soon as it lands
  # within 3 mm of its CoP and foot goals and 0.02 of its load share: the
  # cost also carries the torso and posture terms, and a replayed slide that
  # began 1.6 mm off spent 110 searches lowering them (seed 0).  Cold steps
  # keep the cost rules: stopping them at the goals left the torso
  # unsettled, and the walk fell on two seeds in five.  Seeds 0-4 (seed 3
  # falls in its second footstep either way, before any warm step): the
  # most searches a warm step took fell from 110, 13, 70, 25 to 35, 8, 32,
  # 17; the totals from 602, 484, 853, 662 to 490, 460, 946, 584; 21, 22,
  # 15, 20 transitions of 24 met both 5 mm goals (were 23, 22, 16, 20).
  # (Seventh session: a warm step that needs no update now hands its
  # inherited model on; seed 4 became 680 searches, 18 of 24, max 12.)
  # A warm step also stops once an update gains less than 0.02 (cold steps:
  # 0.005): a refinement that cannot reach its goals -- a centre step whose
  # foot the slide before left 6 mm off -- gained 0.008-0.02 per update for
  # its last five updates (seed 1's centre_after_left@2: 1.462 to 1.403),
  # within the cost's scatter between neighbouring trials (+-0.02).
  # Seventeenth session, seeds 0-9: the largest warm step 4, 10, 4, 5, 7,
  # 5, 3, 127, 3, 326 (without it: 4, 12, 6, 7, 7, 5, 3, 9, 5, and seed 9
  # fell); notes.
  warm_convergence: {tolerance: {cop_mm: 3.0, foot_mm: 3.0, load: 0.02}, min_improvement: 0.02}

driver_options: {}

# The settings above were tuned at the simulator's default load-cell noise
# (0.05 N per reading, 10 readings per measurement).  Where the cells read
# noisier, each measurement averages more readings until its mean is as
# precise as 10 at 0.075 N (1.5x the default, so that the default runs read
# 10 as before: their running median spread is 0.045-0.052 N).  At 3x the
# default noise it averages 32-42.  The walk converges on seeds 0-4 at 3x
# noise with it and, on the fifteenth session's install, without it too;
# five seeds do not tell the two apart (notes, fifteenth session).
sensing: {max_loadcell_noise_n: 0.075, max_loadcell_readings: 90}

sequence:
  # --- first half step: the left foot from beside the right one to s ahead
  #     (Table I, base on the right foot) -------------------------------------
  - transition:               # a -> b: CoP onto the right shoe
      name: a_b
      base: right
      # The lateral sway: LHipRoll is searched, the other three roll joints
      # follow it (hip +1, ankle -1 on both legs), so the legs stay parallel,
      # the shoes flat, and the closed chain moves without strain.
      joints: [LHipRoll]
      coupled: &sway
        LAnkleRoll: {joint: LHipRoll, ratio: -1}
        RHipRoll: {joint: LHipRoll, ratio: 1}
        RAnkleRoll: {joint: LHipRoll, ratio: -1}
      cop: [0, d]
      feet: {left: [0, W, 0], right: [0, 0, 0]}
      # With the shoes flat, the left one still carries ~30 % when the CoP
      # reaches d inside the right shoe: the sway alone takes it no lower, and
      # friction still holds it.  The unload that follows takes the rest.
      load: {left: 0.3}
  - transition:               # b: unload the left foot where it stands
      name: b_unload
      base: right
      joints: legs
      cop: [0, d]
      feet: {left: [0, W, 0], right: [0, 0, 0]}
      # The last 10% come off with all ten leg joints: the foot slips a little
      # as it unloads, and here the pitch joints can put it back.  The slide
      # that follows is then probed with the foot already free (its probes see
      # what moves it), not while friction holds it (they would see nothing).
      load: {left: 0.0}
      # pitch joints searched: keep the pitch too.  And the plates apart, as
      # in the slides: a foot that still carries 10-30 % slips a little with
      # each probe, and on some seeds the unload dragged it 10-17 mm inwards
      # against the other shoe, and every step after it began from that
      # stance (its mirrors replay it).  The gap starts at 12 mm, so the term
      # only acts once the foot has slipped 6 mm towards the other shoe; with
      # it the foot stops 8-10 mm in where it slips (seeds 2, 3 and 8).
      weights: &unload_weights {torso: [1.0e3, 100.0], clearance: 1.0e6}
      min_shoe_gap: gap
  - transition:               # b -> d: slide the left foot forward by s
      name: b_d
      base: right
      joints: legs
      cop: [s/2, d]           # CoP forward by s/2, still on the right shoe
      feet: {left: [s, W, 0], right: [0, 0, 0]}
      load: {left: 0.0}       # the unloaded shoe slides freely
      advance_m: s/2
      # Keep the support knee near its start bend (`posture: [RKneePitch]`: its
      # start posture angle, 0.70 rad on a NAO): ten joints
      # for a few goals leave the leg height free, and without this term the
      # slides straightened both legs a little at every step (seed 1: knees
      # at ~0 after six steps), until a straight leg could no longer lengthen
      # to take its share in the centre steps.  0.1 rad off costs 0.05.
      # The free shoe's roll and pitch weigh as much as its position (1e4,
      # not 1e3: 10 mrad costs 0.5).  At 1e3 the first long trial of a slide
      # tilted the free shoe by 10-56 mrad, an edge of it touched down (4-8 %
      # of the weight), friction at that edge held it, and on seeds 6, 7 and
      # 8 the slide jammed 43-72 mm short.  And the plates keep a gap
      # (`min_shoe_gap`, the one-sided clearance term): a foot pressed
      # against the other shoe hangs on it.  Ninth session in the notes.
      weights: &slide_weights
        torso: [1.0e3, 100.0]
        posture: 10.0
        foot: [1.0e4, 1.0e4, 1.0e4, 1.0e4, 1.0e4, 1.0e3]
        clearance: 1.0e6      # 1 mm inside the gap costs 0.5
      min_shoe_gap: gap
      posture: [RKneePitch]
  - transition:               # d -> e: CoP to the middle of the feet
      name: d_e
      base: right
      # The sway, and the left knee with its hip and ankle pitch following at
      # -1/2 each (the leg lengthens or shortens, the shoe stays parallel to
      # the torso): the left leg, shortened by the unload and the slide, must
      # lengthen again to take its share.
      joints: [LHipRoll, LKneePitch]
      coupled:
        <<: *sway
        LHipPitch: {joint: LKneePitch, ratio: -0.5}
        LAnklePitch: {joint: LKneePitch, ratio: -0.5}
      cop: [s/2, w]
      feet: {left: [s, W, 0], right: [0, 0, 0]}
      load: {left: 0.5}       # loaded again, so it holds while the CoP moves

  # --- two full cycles; each foot moves from s behind to s ahead ------------
  - repeat:
      times: 2
      # Each step of the second cycle starts from the latest solution of its
      # motion or of its mirror (the first cycle's left leg, mirrored back),
      # not from the first cycle's: where the first half step left a foot off
      # its place (seeds 3 and 4), the first cycle's right leg was solved
      # from there, and replaying its path started right_forward@2 53 mm off.
      warm_from: latest
      sequence:
        # Right foot, in the left foot's base (it starts at [-s, -W]).
        - transition:
            name: onto_left          # CoP onto the left shoe
            base: left
            # The sway, plus a sagittal lean: both ankle pitches tilt the legs
            # forward or back and both hip pitches take it back out of the
            # torso (ratio -1), so the torso's pitch stays.  Along the sway
            # alone the CoP drifts about 4 mm backwards as the weight moves
            # onto the front shoe, and these shifts ended 5-7 mm off.
            joints: [LHipRoll, LAnklePitch]
            coupled: &sway_lean
              <<: *sway
              RAnklePitch: {joint: LAnklePitch, ratio: 1}
              LHipPitch: {joint: LAnklePitch, ratio: -1}
              RHipPitch: {joint: LAnklePitch, ratio: -1}
            # Table I, e->f: C_d = -[s', 0]. The CoP is s/2 behind the left shoe's
            # centre (between the feet).
            cop: [-s/2, -d]
            feet: {right: [-s, -W, 0], left: [0, 0, 0]}
            load: {right: 0.3}
            # The centre step before leaves the torso rolled by 20-35 mrad
            # (the legs end at unequal lengths), which neither DOF here can
            # undo: at the default torso weight that error outweighed the
            # CoP's, and the lean served the roll instead of the CoP.  A lower
            # torso weight and a higher CoP weight let these shifts end within
            # their 5 mm (seventh and eighth sessions in the notes).
            weights: &shift_weights {torso: [100.0, 0.0], cop: [3.0e4, 3.0e4]}
        - transition:
            name: unload_right       # unload the right foot where it stands
            base: left
            joints: legs
            # The CoP moves forward to the left shoe's centre while the rear
            # foot unloads, so the slide after it moves it s/2, not s: a
            # slide that had to move the CoP by s rolled the torso in its
            # first trials, touched the free foot down and dragged it in
            # (eighth session: no fall on ten seeds, and the payload walk
            # completes on seeds 0 and 1).
            cop: [0, -d]
            feet: {right: [-s, -W, 0], left: [0, 0, 0]}
            load: {right: 0.0}
            weights: *unload_weights   # as in b_unload
            min_shoe_gap: gap
        - transition:
            name: right_forward      # slide the right foot from -s to +s
            base: left
            joints: legs
            cop: [s/2, -d]
            feet: {right: [s, -W, 0], left: [0, 0, 0]}
            load: {right: 0.0}
            advance_m: s
            weights: *slide_weights
            min_shoe_gap: gap
            posture: [LKneePitch]   # the support knee, as in b_d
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
      # ... the latest one of this motion or its mirror (onto_right@2, mirrored),
      # not the first cycle's: a first cycle solved from a dragged stance
      # stores that stance's corrections, and replaying them here began
      # close_unload_right 11-44 mm off its foot goal (seeds 2, 3, 5, 7, 9).
      # Seeds 0-9 (sixteenth session): the two closing warm steps took 2-53
      # searches together, were 2-169 (372 in all, now 122).
      warm_from: latest
  - transition:
      name: close_unload_right
      base: left
      joints: legs
      cop: [0, -d]
      feet: {right: [-s, -W, 0], left: [0, 0, 0]}
      load: {right: 0.0}
      weights: *unload_weights
      min_shoe_gap: gap
      start_from: unload_right   # same targets: replay that solution first
      warm_from: latest          # (unload_left@2, mirrored; see close_onto_left)
  - transition:
      name: close_right          # slide the right foot from -s to beside the left
      base: left
      joints: legs
      cop: [0, -d]
      feet: {right: [0, -W, 0], left: [0, 0, 0]}
      load: {right: 0.0}
      advance_m: s/2
      # The CoP weight of the weight shifts: close_centre's sway and knee
      # cannot move the CoP forward or back, so what this slide leaves in x
      # stays (4.4-5.1 mm on seeds 0-2, and close_centre then ended 6-10 mm
      # off in y as well).
      weights: {<<: *slide_weights, cop: [3.0e4, 3.0e4]}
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
      # As in the weight shifts: at the default torso weight the torso's roll
      # (30-40 mrad here, which the sway and knee cannot undo) outweighed
      # the CoP's error.
      weights: *shift_weights
