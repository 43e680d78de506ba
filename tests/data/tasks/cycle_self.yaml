# expected: a file that includes itself
name: cycle_self
sequence:
  - repeat:
      times: 2
      sequence:
        - include: {task: cycle_self.yaml}  # <-- error
