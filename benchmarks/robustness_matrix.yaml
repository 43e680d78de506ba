# The worlds benchmarks/robustness.py runs a task in: every condition on
# every seed (a grid, as `proprio plot` draws it: conditions by seeds).
# A condition is a name and the simulator options that make its world
# (`proprio drivers sim` lists them); `default` is the world as shipped.
#
#   python benchmarks/robustness.py --json                  # all of it (hours)
#   python benchmarks/robustness.py --json --seeds 100:105  # seeds not tuned on
#   python benchmarks/robustness.py --json --conditions default,mass_0.9
#
# The body options (joint offsets, servo gains, backlash, segment lengths,
# centre of mass) are the robot the controller has never seen; the values
# are meant to be realistic for a NAO.  A simulator without one of them
# fails those runs as unknown options, reported per run.

seeds: "0:5"

conditions:
  default: {}
  mass_0.9: {mass_scale: 0.9}
  mass_1.15: {mass_scale: 1.15}
  friction_0.7: {shoe_friction: 0.7}
  friction_1.3: {shoe_friction: 1.3}
  loadcell_noise_0.10: {loadcell_noise_n: 0.10}
  camera_noise_2: {camera_noise: 2.0}
  payload_head_0.5kg: {payload_kg: 0.5, payload_body: Head}
  payload_thigh_0.3kg: {payload_kg: 0.3, payload_body: LThigh}
  # a fixed encoder bias per leg joint, drawn with this standard deviation
  joint_offset_0.01rad: {joint_offset_std_rad: 0.01}
  # servos 20 % softer than the model's
  servo_kp_0.8: {servo_kp_scale: 0.8}
  # play in every leg joint
  backlash_0.005rad: {backlash_rad: 0.005}
  # segments 3 % longer
  link_1.03: {link_scale: 1.03}
  # the torso's centre of mass 1 cm off
  com_offset_0.01m: {com_offset_m: 0.01}
