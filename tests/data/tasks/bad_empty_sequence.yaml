# expected: a task with nothing to do
name: bad_empty_sequence
sequence: []  # <-- error
