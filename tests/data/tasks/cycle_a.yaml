# expected (with cycle_b.yaml): include cycle a -> b -> a
name: cycle_a
sequence:
  - include: {task: cycle_b.yaml}
