# proprio task: walk, then self-calibrate the shoes where the walk ended.
#
# One tree: the single-support walk (walk_single_support.yaml: four footsteps
# ending with the feet side by side and the CoP between them), then the whole shoe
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
#
# Why the single-support walk: with the calibration's 0.3 kg on the head the
# double-support walk (walk.yaml) falls in simulation (docs/notes/
# walk-tuning.md); the lifted walk carries it.  Include walk.yaml here instead
# to compose the double-support walk (and --driver-opt payload_kg=0 for it).
name: walk_and_calibrate
description: >-
  The single-support walk, then MFSC of the shoes (CoP path, reference,
  drift, replay, fit) in the stance where the walk ended.

sequence:
  - include: {task: walk_single_support.yaml}
  - include: {task: calibrate_shoes.yaml}
