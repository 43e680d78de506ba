# expected: parameter W refers to w, defined after it
name: bad_param_order
parameters:
  W: 2*w  # <-- error
  w: 0.056
sequence:
  - transition: {name: a_b, base: right, joints: [LHipRoll], cop: [0, 0]}
