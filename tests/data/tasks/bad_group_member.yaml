# expected: a joint group lists an unknown joint
name: bad_group_member
joint_groups:
  roll:
    - LHipRoll
    - LHipRool  # <-- error
sequence:
  - transition: {name: a_b, base: right, joints: roll, cop: [0, 0]}
