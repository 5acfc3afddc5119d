# An xArm7 whose URDF declares joint dynamics (damping 2-10 N m s/rad, 1 N m of Coulomb friction
# per joint: `flatforce inspect xarm7`) wipes a table (z = 0.25 m) with Coulomb friction mu = 0.3,
# its flange pointing down, pressing 10 N while it draws a circle of 5 cm. The law compensates
# the joints' dynamics (D qdot + F s, with D (qdot + h qdd*) in MuJoCo, which integrates damping
# implicitly) and the table's friction (J_eff). n = 7, r = 1, l = 7: flat output (tool x, y,
# orientation, joint3; lambda_table).
name: xarm7_table
robot:
  example_robot_data: xarm7
constraints:
  - {name: table, type: frame_position, frame: link_eef, axes: [[0, 0, 1]], target: 0.25,
     contact: {normal: [0, 0, 1], friction: 0.3}}
outputs:
  - {name: tool, type: frame_position, frame: link_eef, axes: [[1, 0, 0], [0, 1, 0]]}
  - {name: tool_R, type: frame_orientation, frame: link_eef, target: {rpy: [3.141592653589793, 0, 0]}}
  - {name: elbow, type: joint, joint: joint3}
controlled_forces: auto
reference:
  outputs:
    tool.x: {type: sine, offset: 0.45, amplitude: 0.05, frequency: 0.25, phase: 1.5707963267948966}
    tool.y: {type: sine, offset: 0.0, amplitude: 0.05, frequency: 0.25}
    tool_R.rx: 0.0
    tool_R.ry: 0.0
    tool_R.rz: 0.0
    elbow: 0.0
  forces:
    table: {type: minimum_jerk, start: 2.0, end: 10.0, duration: 1.0}   # N: press on smoothly
gains: {natural_frequency: 8.0, damping_ratio: 1.0}
simulation:
  duration: 4.0
  dt: 0.001
  initial:
    offset: {tool.y: 0.01}
    q_guess: [0.0, 0.3, 0.0, 1.2, 0.0, 0.9, 0.0]
    v: reference
output: {dir: results, transient: 1.5}
