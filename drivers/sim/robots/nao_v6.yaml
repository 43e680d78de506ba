# The simulated NAO V6 (proprio builds its model: drivers/sim/model.py, from
# shared/reference/nao_v6.md).  Joint names, limits and speeds are NAOqi's
# (ALMotion.getLimits); the model's joints carry the same names, so the map
# is the identity.  tests/test_robots.py checks this file against the builder.
name: nao_v6
summary: NAO V6 (built by proprio from the public model facts), 24 joints, 5.4 kg
model: {builtin: nao_v6}
rig: sim_nao_v6
joints:
  HeadYaw:        {joint: HeadYaw, limits: [-2.0857, 2.0857], max_velocity: 8.26797}
  HeadPitch:      {joint: HeadPitch, limits: [-0.672, 0.5149], max_velocity: 7.19407}
  LShoulderPitch: {joint: LShoulderPitch, limits: [-2.0857, 2.0857], max_velocity: 8.26797}
  LShoulderRoll:  {joint: LShoulderRoll, limits: [-0.3142, 1.3265], max_velocity: 7.19407}
  LElbowYaw:      {joint: LElbowYaw, limits: [-2.0857, 2.0857], max_velocity: 8.26797}
  LElbowRoll:     {joint: LElbowRoll, limits: [-1.5446, -0.0349], max_velocity: 7.19407}
  LWristYaw:      {joint: LWristYaw, limits: [-1.8238, 1.8238], max_velocity: 24.6229}
  LHipYawPitch:   {joint: LHipYawPitch, limits: [-1.145303, 0.74081], max_velocity: 4.16174}
  LHipRoll:       {joint: LHipRoll, limits: [-0.379472, 0.790477], max_velocity: 4.16174}
  LHipPitch:      {joint: LHipPitch, limits: [-1.535889, 0.48409], max_velocity: 6.40239}
  LKneePitch:     {joint: LKneePitch, limits: [-0.092346, 2.112528], max_velocity: 6.40239}
  LAnklePitch:    {joint: LAnklePitch, limits: [-1.189516, 0.922747], max_velocity: 6.40239}
  LAnkleRoll:     {joint: LAnkleRoll, limits: [-0.39788, 0.769001], max_velocity: 4.16174}
  # one motor for both HipYawPitch joints (a joint equality couples them)
  RHipYawPitch:   {joint: RHipYawPitch, limits: [-1.145303, 0.74081], max_velocity: 4.16174,
                   driven_by: LHipYawPitch}
  RHipRoll:       {joint: RHipRoll, limits: [-0.790477, 0.379472], max_velocity: 4.16174}
  RHipPitch:      {joint: RHipPitch, limits: [-1.535889, 0.48409], max_velocity: 6.40239}
  RKneePitch:     {joint: RKneePitch, limits: [-0.103083, 2.120198], max_velocity: 6.40239}
  RAnklePitch:    {joint: RAnklePitch, limits: [-1.186448, 0.932056], max_velocity: 6.40239}
  RAnkleRoll:     {joint: RAnkleRoll, limits: [-0.768992, 0.397935], max_velocity: 4.16174}
  RShoulderPitch: {joint: RShoulderPitch, limits: [-2.0857, 2.0857], max_velocity: 8.26797}
  RShoulderRoll:  {joint: RShoulderRoll, limits: [-1.3265, 0.3142], max_velocity: 7.19407}
  RElbowYaw:      {joint: RElbowYaw, limits: [-2.0857, 2.0857], max_velocity: 8.26797}
  RElbowRoll:     {joint: RElbowRoll, limits: [0.0349, 1.5446], max_velocity: 7.19407}
  RWristYaw:      {joint: RWristYaw, limits: [-1.8238, 1.8238], max_velocity: 24.6229}
leg_joints: [LHipYawPitch, LHipRoll, LHipPitch, LKneePitch, LAnklePitch, LAnkleRoll,
             RHipYawPitch, RHipRoll, RHipPitch, RKneePitch, RAnklePitch, RAnkleRoll]
# Sole outline 154.7 x 90.5 mm, 45.19 mm below the ankle joint (FootHeight).
feet:
  left:  {body: LFoot, sole_centre_m: [0.02275, 0.00645, -0.04519], sole_size_m: [0.1547, 0.0905]}
  right: {body: RFoot, sole_centre_m: [0.02275, -0.00645, -0.04519], sole_size_m: [0.1547, 0.0905]}
torso: Torso
imu: {body: Torso, position_m: [-0.008, 0.006, 0.029]}
bodies:
  Torso: Torso
  Neck: Neck
  Head: Head
  LPelvis: LPelvis
  LHip: LHip
  LThigh: LThigh
  LTibia: LTibia
  LAnklePitch: LAnklePitch
  LFoot: LFoot
  RPelvis: RPelvis
  RHip: RHip
  RThigh: RThigh
  RTibia: RTibia
  RAnklePitch: RAnklePitch
  RFoot: RFoot
  LShoulder: LShoulder
  LBiceps: LBiceps
  LElbow: LElbow
  LForeArm: LForeArm
  LHand: LHand
  RShoulder: RShoulder
  RBiceps: RBiceps
  RElbow: RElbow
  RForeArm: RForeArm
  RHand: RHand
postures:
  # NAOqi's StandInit
  stand:
    HeadYaw: 0.0
    HeadPitch: 0.0
    LShoulderPitch: 1.4
    LShoulderRoll: 0.3
    LElbowYaw: -1.39
    LElbowRoll: -1.01
    LWristYaw: 0.0
    LHipYawPitch: 0.0
    LHipRoll: 0.0
    LHipPitch: -0.45
    LKneePitch: 0.7
    LAnklePitch: -0.35
    LAnkleRoll: 0.0
    RHipYawPitch: 0.0
    RHipRoll: 0.0
    RHipPitch: -0.45
    RKneePitch: 0.7
    RAnklePitch: -0.35
    RAnkleRoll: 0.0
    RShoulderPitch: 1.4
    RShoulderRoll: -0.3
    RElbowYaw: 1.39
    RElbowRoll: 1.01
    RWristYaw: 0.0
mirror:
  negate: [HipRoll, AnkleRoll, ShoulderRoll, ElbowYaw, ElbowRoll, WristYaw, HeadYaw]
