# expected: a repeat's 'warm_from' is replaced by warm: {pick: ...}
name: bad_old_repeat_warm_from
parameters:
  w: {measure: half_foot_spacing, nominal: 0.056}
  W: 2*w
joint_groups:
  roll: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll]
sequence:
  - repeat:
      times: 2
      sequence:
        - repeat:
            times: 2
            warm_from: latest  # <-- error
            sequence:
              - transition:
                  name: a_b
                  base: right
                  joints: roll
                  cop: [0, 0]
                  feet: {left: [0, W, 0], right: [0, 0, 0]}
