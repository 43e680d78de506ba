# proprio task: shift the CoP onto the right foot (the paper's a -> b).
#
# The smallest useful task: the four roll joints move the centre of pressure
# sideways from between the feet onto the centre of the right shoe, while
# both feet stay flat where they are.  It is the paper's convergence
# experiment ("within a dozen" updates of 8 searches each).
#
# Targets are in the floating base: the frame of the support foot (here the
# right shoe), roll and pitch removed; x forward, y left, z up, metres.
# Editor completion: `proprio schema > proprio-task.schema.json` and point
# your YAML language server at it.
name: shift_cop
description: >-
  Shift the CoP from between the feet onto the centre of the right shoe
  with the four roll joints (a -> b of the gait cycle).

parameters:
  # The CoP goes this far inside the right shoe's centre, towards the left
  # foot (m): at the centre the left foot unloads at the edge of the roll
  # joints' range.
  d: 0.015
  # w: half the lateral distance between the shoe centres, measured at
  # start (the feet start parallel, side by side).
  w: {measure: half_foot_spacing, nominal: 0.056}
  W: 2*w          # lateral distance between the shoe centres

joint_groups:
  roll: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll]

# The robot's stand posture (the driver's named posture: StandInit on a NAO),
# feet parallel.
start_posture: stand

defaults:
  perturbation_rad: 0.01      # +/- probe per joint (rad)
  max_step_rad: 0.03          # largest joint change per update (rad): larger asymmetric
                              # roll steps push the loaded shoes apart
  weights:
    cop: [1.0e4, 1.0e4]                                # 1/m^2: 1 cm error costs 0.5
    foot: [1.0e4, 1.0e4, 1.0e4, 1.0e3, 1.0e3, 1.0e3]   # x y z (1/m^2), roll pitch yaw (1/rad^2)
  # Trust region on the measured residuals: n probes fit a linear model, then
  # one search per trial step.  `kind: gradient_descent` is the paper's method.
  optimizer: {kind: trust_region}
  # cost 0.1: a combined CoP and foot error of about 4.5 mm.
  convergence: {cost_threshold: 0.1, min_improvement: 0.005, max_updates: 30}

# Per-driver option defaults; `--driver-opt KEY=VALUE` overrides them.
driver_options: {}

sequence:
  - transition:
      name: a_b
      base: right
      joints: roll
      cop: [0, d]                  # just inside the right shoe's centre (see d)
      feet:
        left: [0, W, 0]            # left shoe stays beside the right one, flat
        right: [0, 0, 0]
