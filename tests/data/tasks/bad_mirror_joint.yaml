# expected: the mirror rule maps LHipRoll to a joint the robot lacks
name: bad_mirror_joint
mirror: {left_prefix: L, right_prefix: X}
sequence:
  - transition: {name: a_b, base: right, joints: [LHipRoll], cop: [0, 0]}
  - mirror:
      of: a_b  # <-- error
      name: b_a
