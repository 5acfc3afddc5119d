# Talos standing on two 6-D soles (r = 12) with declared sole rectangles, swaying its base
# sideways while it tracks six force rows.  The full model (n = 38: a free-flyer and 32 joints,
# all actuated, l = 32); the outputs are the base placement (6 rows) and the 20 upper-body joints
# (torso, arms, grippers, head), held at the standing posture.  r - n + l = 6 tracked rows.
#
# About the name: example-robot-data's loader gives this same full 38-dof model for both
# "talos" and "talos_legs" (flatforce inspect talos_legs shows it); a legs-only model would
# need the upper-body joints locked (robot.locked_joints).
name: talos_stand
robot:
  example_robot_data: talos
constraints:                             # the soles stay where they stand [m]; a sole is about 0.21 x 0.13 m
  - {name: left_sole, type: frame_placement, frame: left_sole_link, position: [-0.008847, 0.084817, -0.000002],
     rotation: {rpy: [-0.001708, 0, 0]}, contact: {friction: 0.7, sole: {x: [-0.1, 0.11], y: [-0.065, 0.065]}}}
  - {name: right_sole, type: frame_placement, frame: right_sole_link, position: [-0.008847, -0.085183, -0.000002],
     rotation: {rpy: [-0.001708, 0, 0]}, contact: {friction: 0.7, sole: {x: [-0.1, 0.11], y: [-0.065, 0.065]}}}
outputs:
  - {name: base, type: frame_placement, frame: base_link, position: [0, 0, 1.01927]}
  - {name: torso_1_joint, type: joint, joint: torso_1_joint, target: 0.0}
  - {name: torso_2_joint, type: joint, joint: torso_2_joint, target: 0.006761}
  - {name: arm_left_1_joint, type: joint, joint: arm_left_1_joint, target: 0.25847}
  - {name: arm_left_2_joint, type: joint, joint: arm_left_2_joint, target: 0.173046}
  - {name: arm_left_3_joint, type: joint, joint: arm_left_3_joint, target: -0.0002}
  - {name: arm_left_4_joint, type: joint, joint: arm_left_4_joint, target: -0.525366}
  - {name: arm_left_5_joint, type: joint, joint: arm_left_5_joint, target: 0.0}
  - {name: arm_left_6_joint, type: joint, joint: arm_left_6_joint, target: 0.0}
  - {name: arm_left_7_joint, type: joint, joint: arm_left_7_joint, target: 0.1}
  - {name: gripper_left_joint, type: joint, joint: gripper_left_joint, target: 0.0}
  - {name: arm_right_1_joint, type: joint, joint: arm_right_1_joint, target: -0.25847}
  - {name: arm_right_2_joint, type: joint, joint: arm_right_2_joint, target: -0.173046}
  - {name: arm_right_3_joint, type: joint, joint: arm_right_3_joint, target: 0.0002}
  - {name: arm_right_4_joint, type: joint, joint: arm_right_4_joint, target: -0.525366}
  - {name: arm_right_5_joint, type: joint, joint: arm_right_5_joint, target: 0.0}
  - {name: arm_right_6_joint, type: joint, joint: arm_right_6_joint, target: 0.0}
  - {name: arm_right_7_joint, type: joint, joint: arm_right_7_joint, target: 0.1}
  - {name: gripper_right_joint, type: joint, joint: gripper_right_joint, target: 0.0}
  - {name: head_1_joint, type: joint, joint: head_1_joint, target: 0.0}
  - {name: head_2_joint, type: joint, joint: head_2_joint, target: 0.0}
controlled_forces: [left_sole.x, left_sole.z, right_sole.y, right_sole.rx, right_sole.ry, right_sole.rz]
reference:
  outputs:
    base.x: 0.0
    base.y: {type: sine, amplitude: 0.02, frequency: 0.25}  # sway 2 cm sideways
    base.z: 0.0
    base.rx: 0.0
    base.ry: 0.0
    base.rz: 0.0
    torso_1_joint: 0.0
    torso_2_joint: 0.0
    arm_left_1_joint: 0.0
    arm_left_2_joint: 0.0
    arm_left_3_joint: 0.0
    arm_left_4_joint: 0.0
    arm_left_5_joint: 0.0
    arm_left_6_joint: 0.0
    arm_left_7_joint: 0.0
    gripper_left_joint: 0.0
    arm_right_1_joint: 0.0
    arm_right_2_joint: 0.0
    arm_right_3_joint: 0.0
    arm_right_4_joint: 0.0
    arm_right_5_joint: 0.0
    arm_right_6_joint: 0.0
    arm_right_7_joint: 0.0
    gripper_right_joint: 0.0
    head_1_joint: 0.0
    head_2_joint: 0.0
  forces:                                # N, N m; Talos weighs 90.3 kg
    left_sole.x: 0.0
    left_sole.z: 442.8                   # half the weight on the left sole
    right_sole.y: 0.0
    right_sole.rx: 0.0
    right_sole.ry: 0.0
    right_sole.rz: 0.0
gains: {natural_frequency: 6.0, damping_ratio: 1.0}
simulation:
  duration: 2.0
  dt: 0.002
  initial: {offset: {base.y: 0.005}, v: reference}   # 5 mm off: the law's transient asks 150 N/s of the soles' friction
  mujoco:                                # --engine mujoco: stiff soles.  MuJoCo's default impedance (0.9, 0.95) lets a
    solimp: [0.99, 0.999, 0.001, 0.5, 2] # jump of the effort reach the sole friction over two steps (62 % in the first):
                                         # with settled_start the whole run was 4.6x the error after the transient
                                         # (0.133 / 0.029 N); with this one 1.18x (0.0148 / 0.0126 N)
output: {dir: results, transient: 1.0}
