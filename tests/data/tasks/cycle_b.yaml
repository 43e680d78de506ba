# part of the include cycle of cycle_a.yaml
name: cycle_b
sequence:
  - include: {task: cycle_a.yaml}  # <-- error
