# expected: every structure problem listed, in file order, each with its line
name: bad_several
defaults:
  perturbation_rad: -0.01  # <-- error 1
  max_step_rad: fast  # <-- error 2
sequence:
  - transition:
      name: a_b
      base: right
      joints: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll]
      cop: [0, 0]
      feet: {left: [0, 0.1, 0], rigth: [0, 0, 0]}  # <-- error 3
  - transition:
      name: b_a
      base: middle  # <-- error 4
      joints: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll]
      cop: [0, 0]
