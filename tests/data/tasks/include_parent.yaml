# Includes a shipped task by name and a file by relative path, overriding s.
name: include_parent
parameters:
  s: 0.05            # overrides the child's s: the child's targets use it
  half: s/2          # may use included parameters
defaults:
  optimizer: {kind: armijo, step: 2.0e-3}   # overrides the child's step (the same kind)
driver_options:
  sim: {seed: 7}
sequence:
  - include: {task: shift_cop}
  - include: {task: include_child.yaml}
  - mirror: {of: child_step, name: child_step_mirrored}
