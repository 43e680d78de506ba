# expected: the key 'name' twice in one mapping
name: bad_duplicate_key
sequence:
  - transition:
      name: a_b
      name: a_c  # <-- error
