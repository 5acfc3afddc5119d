# A Panda (fingers locked) presses a flat wiping pad on a table while wiping a circle of 5 cm radius.
# The pad is a frame of its own (robot.frames: the hand's tool point turned so that its z axis points
# out of the pad's face, away from the table) and a contact of three rows (r = 3): its height and its
# two tilts (frame_placement rows z, rx, ry).  It slides in x and y and turns about its normal: those
# stay free, and the rotation about the normal is an output.  n = 7, l = 7: r - n + l = 3 tracked
# forces: the normal force and the pad's moments about its two tilt axes (zero here: the centre of
# pressure at the pad's centre).  The pad slides with Coulomb friction mu = 0.3, acting at its centre
# of pressure (the law compensates it through J_eff, its tilt rows included).  In MuJoCo the pad is a
# box on the table's plane.
name: panda_wipe
robot:
  example_robot_data: panda
  locked_joints: {panda_finger_joint1: 0.0, panda_finger_joint2: 0.0}
  frames:
    pad: {parent: panda_hand_tcp, rotation: {rpy: [3.141592653589793, 0, 0]}}   # z out of the pad's face
constraints:
  - {name: pad, type: frame_placement, frame: pad, position: [0, 0, 0.45], rows: [z, rx, ry],
     contact: {friction: 0.3, sole: {x: [-0.03, 0.03], y: [-0.03, 0.03]}}}
     # rows pad.z [m], pad.rx, pad.ry [rad]; the table pushes up (lambda_pad.z > 0); mu = 0.3 along it
outputs:
  - {name: tcp, type: frame_position, frame: pad, axes: [[1, 0, 0], [0, 1, 0]]}
  - {name: yaw, type: frame_orientation, frame: pad, axes: [[0, 0, 1]]}   # the rotation about the normal
  - {name: elbow, type: joint, joint: panda_joint3}
controlled_forces: [pad.z, pad.rx, pad.ry]
reference:
  outputs:
    tcp.x: {type: sine, amplitude: 0.05, frequency: 0.25, offset: 0.35, phase: 1.5707963267948966}
    tcp.y: {type: sine, amplitude: 0.05, frequency: 0.25}
    yaw: 0.0
    elbow: 0.0
  forces:
    pad.z: {type: minimum_jerk, start: 2.0, end: 10.0, duration: 1.5}     # N: press on smoothly
    pad.rx: 0.0   # N m: the centre of pressure at the pad's centre
    pad.ry: 0.0
gains: {natural_frequency: 8.0, damping_ratio: 1.0}
simulation:
  duration: 4.0
  dt: 0.001
  initial:
    offset: {tcp.y: 0.01}
    q_guess: [0.0, -0.5, 0.0, -2.2, 0.0, 1.7, 0.785398]
    v: reference
output: {dir: results, transient: 1.5}
