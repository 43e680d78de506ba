# expected: division by zero in a CoP target
name: bad_div_zero
parameters:
  w: 0.056
  zero: w - w
sequence:
  - transition:
      name: a_b
      base: right
      joints: [LHipRoll]
      cop: [0, w/zero]  # <-- error
