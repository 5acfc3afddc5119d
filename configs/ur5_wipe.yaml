# A UR5 wiping a table (z = 0.10 m) with Coulomb friction mu = 0.3: strokes of +-10 cm along x
# that reverse every second, pressing with 15 N. At each reversal the friction -mu lambda s
# turns with the sliding direction s and the torques jump by about 2 mu lambda |J_t| (the
# motion stays smooth); the law compensates it through J_eff in its force columns.
# lambda_table > 0 is the table pushing up on the tool, i.e. the tool pressing down.
# n = 6, r = 1, l = 6: flat output (tool x, y, orientation; lambda_table).
name: ur5_wipe
robot:
  example_robot_data: ur5
constraints:
  - {name: table, type: frame_position, frame: tool0, axes: [[0, 0, 1]], target: 0.10,
     contact: {normal: [0, 0, 1], friction: 0.3}}   # sliding with Coulomb friction; the table only pushes
outputs:
  - {name: tool, type: frame_position, frame: tool0, axes: [[1, 0, 0], [0, 1, 0]]}   # rows tool.x, tool.y
  - {name: tool_R, type: frame_orientation, frame: tool0, target: {rpy: [3.141592653589793, 0, 0]}}
controlled_forces: auto
reference:
  outputs:
    tool.x: {type: sine, offset: 0.45, amplitude: 0.10, frequency: 0.5}
    tool.y: 0.0
    tool_R.rx: 0.0
    tool_R.ry: 0.0
    tool_R.rz: 0.0
  forces:
    table:
      type: sum
      terms:
        - {type: minimum_jerk, start: 2.0, end: 15.0, duration: 2.0}    # N: press on smoothly
        - {type: sine, amplitude: 3.0, frequency: 0.5}
gains: {natural_frequency: 8.0, damping_ratio: 1.0}
simulation:
  duration: 5.0
  dt: 0.001
  initial:
    offset: {tool.y: 0.02}
    q_guess: [0.0, -1.2, 1.6, -1.97, -1.57, 0.0]
    branch: {elbow_joint: positive}
    v: reference
output: {dir: results, transient: 1.5}
