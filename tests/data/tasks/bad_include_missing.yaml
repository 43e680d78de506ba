# expected: the included task does not exist
name: bad_include_missing
parameters:
  w: {measure: half_foot_spacing, nominal: 0.056}
  W: 2*w
joint_groups:
  roll: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll]
sequence:
  - include: {task: no_such_task.yaml}  # <-- error
