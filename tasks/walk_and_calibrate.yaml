# proprio task: walk, then self-calibrate the shoes where the walk ended.
#
# One tree: the single-support walk (walk_single_support.yaml: four footsteps
# ending with the feet side by side and the CoP between them), then the whole
# shoe calibration of calibrate_shoes.yaml from that stance (CoP path,
# reference, hardware change, replay, fit).  The reference walks the base
# points of the calibration's own CoP path, not of the walk: replaying joint
# angles never brings feet back to where they were.  For the same reason the
# calibration measures the shoe spacing as its first transition (cal_start)
# begins, not at the start of the run.
#
# Everything is included as written: the walk's defaults apply to the whole
# run (the calibration's searches state their settings in its profiles), and
# the sim options of calibrate_shoes.yaml apply from the start: the payload
# is on the head from the start and the load cells drift at the hardware
# change, after the walk.  The single-support walk ends with the feet where
# it planned them, so the calibration's CoP path starts from a clean stance.
name: walk_and_calibrate
description: >-
  The single-support walk, then MFSC of the shoes (CoP path, reference,
  drift, replay, fit) in the stance where the walk ended.

sequence:
  - include: {task: walk_single_support.yaml}
  - include: {task: calibrate_shoes.yaml}
