# expected: malformed YAML (an unclosed flow sequence)
name: bad_yaml
sequence:
  - transition:
      name: a_b
      cop: [0, 0   # <-- error
      base: right
