# Talos shifts its weight onto the right sole, lifts the left foot 3 cm and puts it back, and shifts
# back: four phases over one deck of functions (the two soles, the base, the 20 upper-body joints).
#   double:      both soles down; the base sways 8.5 cm over the right sole while the left sole's
#                normal force ramps to 0 N (its other wrench rows held at 0: its centre of pressure
#                stays at the sole frame's origin); the right sole follows (R-bar = its 6 rows);
#   single:      the right sole alone (r = 6, r - n + l = 0: no force tracked); the left sole is an
#                output, lifted 3 cm and put back down at rest;
#   double_back: the left sole touches down at 0 N and takes half the weight back while the base
#                returns over the middle.
# The normal force follows the base, F_left = m g (1 + y_base / 0.085) / 2, so that the right sole's
# centre of pressure stays under its origin (quasi-static); every sole's centre of pressure inside
# its rectangle throughout (flatforce check).
name: talos_weight_shift
robot:
  example_robot_data: talos
functions:
  - {name: left_sole, type: frame_placement, frame: left_sole_link, position: [-0.008847, 0.084817, -0.000002],
     rotation: {rpy: [-0.001708, 0, 0]}, contact: {friction: 0.7, sole: {x: [-0.1, 0.11], y: [-0.065, 0.065]}}}
  - {name: right_sole, type: frame_placement, frame: right_sole_link, position: [-0.008847, -0.085183, -0.000002],
     rotation: {rpy: [-0.001708, 0, 0]}, contact: {friction: 0.7, sole: {x: [-0.1, 0.11], y: [-0.065, 0.065]}}}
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
phases:
  - name: double
    until: {time: 1.6}
    constraints: [left_sole, right_sole]
    outputs: [base, torso_1_joint, torso_2_joint, arm_left_1_joint, arm_left_2_joint, arm_left_3_joint, arm_left_4_joint, arm_left_5_joint, arm_left_6_joint, arm_left_7_joint, gripper_left_joint, arm_right_1_joint, arm_right_2_joint, arm_right_3_joint, arm_right_4_joint, arm_right_5_joint, arm_right_6_joint, arm_right_7_joint, gripper_right_joint, head_1_joint, head_2_joint]
    controlled_forces: [left_sole]           # R-bar = the right sole's 6 rows, kept in every phase
  - name: single
    until: {time: 2.8}
    constraints: [right_sole]
    outputs: [base, left_sole, torso_1_joint, torso_2_joint, arm_left_1_joint, arm_left_2_joint, arm_left_3_joint, arm_left_4_joint, arm_left_5_joint, arm_left_6_joint, arm_left_7_joint, gripper_left_joint, arm_right_1_joint, arm_right_2_joint, arm_right_3_joint, arm_right_4_joint, arm_right_5_joint, arm_right_6_joint, arm_right_7_joint, gripper_right_joint, head_1_joint, head_2_joint]
  - name: double_back
    constraints: [left_sole, right_sole]
    outputs: [base, torso_1_joint, torso_2_joint, arm_left_1_joint, arm_left_2_joint, arm_left_3_joint, arm_left_4_joint, arm_left_5_joint, arm_left_6_joint, arm_left_7_joint, gripper_left_joint, arm_right_1_joint, arm_right_2_joint, arm_right_3_joint, arm_right_4_joint, arm_right_5_joint, arm_right_6_joint, arm_right_7_joint, gripper_right_joint, head_1_joint, head_2_joint]
    controlled_forces: [left_sole]
switching: {continuity: strict}
reference:
  outputs:
    base.x: 0.0
    base.y: {type: sum, terms: [{type: minimum_jerk, start: 0.0, end: -0.085, t0: 0.1, duration: 1.4}, {type: minimum_jerk, start: 0.0, end: 0.085, t0: 2.9, duration: 1.4}]}
    base.z: 0.0
    base.rx: 0.0
    base.ry: 0.0
    base.rz: 0.0
    left_sole.x: 0.0
    left_sole.y: 0.0
    left_sole.z: {type: sum, terms: [{type: minimum_jerk, start: 0.0, end: 0.03, t0: 1.6, duration: 0.6}, {type: minimum_jerk, start: 0.0, end: -0.03, t0: 2.2, duration: 0.6}]}   # 3 cm up, down at rest at 2.8 s
    left_sole.rx: 0.0
    left_sole.ry: 0.0
    left_sole.rz: 0.0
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
  forces:                                    # N, N m; Talos weighs 90.3 kg: m g / 2 = 442.8 N
    left_sole.x: 0.0
    left_sole.y: 0.0
    left_sole.z: {type: sum, terms: [{type: minimum_jerk, start: 442.8, end: 0.0, t0: 0.1, duration: 1.4}, {type: minimum_jerk, start: 0.0, end: 442.8, t0: 2.9, duration: 1.4}]}
    left_sole.rx: 0.0
    left_sole.ry: 0.0
    left_sole.rz: 0.0
gains: {natural_frequency: 6.0, damping_ratio: 1.0}
simulation:
  duration: 4.5
  dt: 0.002
  initial: {offset: {base.y: 0.005}, v: reference}   # e(0) = 5 mm: the error decays in every phase by its closed form
  mujoco: {solimp: [0.99, 0.999, 0.001, 0.5, 2]}      # --engine mujoco: Talos' stiff soles, as in talos_stand (MuJoCo's
                                                       # default 0.9/0.95: force error after the transient, median 0.019 N,
                                                       # the touchdown's 20 N settled; with these 0.0021 N and 9.0 N)
output: {dir: results, transient: 1.0}
