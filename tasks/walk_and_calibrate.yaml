# proprio task: walk, then self-calibrate the shoes where the walk ended.
#
# One tree: the single-support walk (walk_single_support.yaml: four footsteps
# ending with the feet side by side and the CoP between them), then the whole shoe
# calibration of calibrate_shoes.yaml from that stance (CoP path, reference,
# hardware change, replay, fit).  The reference walks the base points of the
# calibration's own CoP path, not of the walk: the walk's postures moved the
# feet, and replaying joint angles never brings feet back to where they were.
# For the same reason the calibration measures the shoe spacing as its first
# transition (cal_start) begins, not at the start of the run: on seed 0 an
# earlier single-support walk ended with the shoes 124.6 mm apart, 11.7 mm
# wider than at the start, and a CoP path centred on the start spacing left
# one load cell (left shoe, front left) almost unloaded (std 0.011 N) and
# the fit refused it.  The tenth session's walk ends them 115.0 mm apart
# (112.9 mm at the start); the fit then reaches a test error of 0.038 N and
# 0.14 mm (`proprio run tasks/walk_and_calibrate.yaml`, seed 0).
#
# Everything is included as written: the walk keeps its own search settings
# (the calibration transitions state theirs per transition), and the sim
# defaults of calibrate_shoes.yaml apply to the whole run: the payload is on
# the head from the start and the load cells drift at the hardware change,
# after the walk.
#
# Why the single-support walk: it ends with the feet where it planned them,
# so the calibration's CoP path starts from a clean stance.  Composed with the
# double-support walk (walk.yaml, seed 0) the calibration did not finish: with
# earlier versions of that walk the closing centre step ended 18-25 mm off and
# the CoP path then unloaded the support foot in cal_middle (the safety check
# stopped it); with a later one the path ran, but from its stance one load
# cell (left shoe, rear left) carried an almost constant force (std 0.011 N)
# and the fit refused the data as degenerate (both before the spacing was
# measured at cal_start).
name: walk_and_calibrate
description: >-
  The single-support walk, then MFSC of the shoes (CoP path, reference,
  drift, replay, fit) in the stance where the walk ended.

sequence:
  - include: {task: walk_single_support.yaml}
  - include: {task: calibrate_shoes.yaml}
