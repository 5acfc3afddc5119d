# A Panda (fingers locked) presses a flat tool on a table while wiping a circle of 5 cm radius.
# Constraints (r = 3): the tool's normal position and its two tilt angles (the rotation error's
# components about the world x and y axes); the rotation about the normal stays free and is an
# output.  n = 7, l = 7: r - n + l = 3 tracked forces: the normal force and the contact moments
# about the two tilt axes (zero here).  The table is a unilateral contact, and the pad slides on it
# with Coulomb friction mu = 0.3: the friction acts at the tool point, which is the pad's centre of
# pressure while the tilt moments are held at 0 (the law compensates it through J_eff).
name: panda_wipe
robot:
  example_robot_data: panda
  locked_joints: {panda_finger_joint1: 0.0, panda_finger_joint2: 0.0}
constraints:
  - {name: table, type: frame_position, frame: panda_hand_tcp, axes: [[0, 0, 1]], target: 0.45,
     contact: {normal: [0, 0, 1], friction: 0.3}}   # pushes up (lambda_table > 0); mu = 0.3 along it
  - {name: flat, type: frame_orientation, frame: panda_hand_tcp, target: {rpy: [3.141592653589793, 0, 0]},
     axes: [[1, 0, 0], [0, 1, 0]]}         # rows flat.rx, flat.ry [rad]: the two tilts
outputs:
  - {name: tcp, type: frame_position, frame: panda_hand_tcp, axes: [[1, 0, 0], [0, 1, 0]]}
  - {name: yaw, type: frame_orientation, frame: panda_hand_tcp, target: {rpy: [3.141592653589793, 0, 0]},
     axes: [[0, 0, 1]]}                    # the rotation about the normal
  - {name: elbow, type: joint, joint: panda_joint3}
controlled_forces: [table, flat.rx, flat.ry]
reference:
  outputs:
    tcp.x: {type: sine, amplitude: 0.05, frequency: 0.25, offset: 0.35, phase: 1.5707963267948966}
    tcp.y: {type: sine, amplitude: 0.05, frequency: 0.25}
    yaw: 0.0
    elbow: 0.0
  forces:
    table: {type: minimum_jerk, start: 2.0, end: 10.0, duration: 1.5}     # N: press on smoothly
    flat.rx: 0.0
    flat.ry: 0.0
gains: {natural_frequency: 8.0, damping_ratio: 1.0}
simulation:
  duration: 4.0
  dt: 0.001
  initial:
    offset: {tcp.y: 0.01}
    q_guess: [0.0, -0.5, 0.0, -2.2, 0.0, 1.7, 0.785398]
    v: reference
output: {dir: results, transient: 1.5}
