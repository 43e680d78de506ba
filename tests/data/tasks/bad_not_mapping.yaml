# expected: a task file is a mapping, not a list
- name: bad_not_mapping  # <-- error
