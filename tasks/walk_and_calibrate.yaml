# proprio task: walk, then self-calibrate the shoes where the walk ended.
#
# One tree: the double-support walk (walk.yaml: six footsteps ending with the
# feet side by side and the CoP between them), then the whole shoe
# calibration of calibrate_shoes.yaml from that stance (CoP path, reference,
# hardware change, replay, fit).  The reference walks the base points of the
# calibration's own CoP path, not of the walk: the walk's postures moved the
# feet, and replaying joint angles never brings feet back to where they were.
#
# Everything is included as written: the walk keeps its own search settings
# (the calibration transitions state theirs per transition), and the sim
# defaults of calibrate_shoes.yaml apply to the whole run: the payload is on
# the head from the start and the load cells drift at the hardware change,
# after the walk.
name: walk_and_calibrate
description: >-
  The double-support walk, then MFSC of the shoes (CoP path, reference,
  drift, replay, fit) in the stance where the walk ended.

sequence:
  - include: {task: walk.yaml}
  - include: {task: calibrate_shoes.yaml}
