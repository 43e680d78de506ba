# expected: repeat.times must be an integer
name: bad_type
parameters:
  w: {measure: half_foot_spacing, nominal: 0.056}
  W: 2*w
joint_groups:
  roll: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll]
sequence:
  - repeat:
      times: twice  # <-- error
      sequence:
      - transition:
          name: a_b
          base: right
          joints: roll
          cop: [0, 0]
          feet: {left: [0, W, 0], right: [0, 0, 0]}
