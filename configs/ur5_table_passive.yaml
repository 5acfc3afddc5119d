# The UR5 tool on the table of ur5_table.yaml with wrist_1 passive: n = 6, r = 1, l = 5, so
# r - n + l = 0 and no force is tracked: the table force follows the motion.  Which wrist may be
# passive is the non-orthogonality test's answer (flatforce actuators configs/ur5_table_passive.yaml):
# not wrist_3, because tool0 lies on its axis, so the table row of Jphi^T is zero there and no
# actuator acts on that coordinate.
name: ur5_table_passive
robot:
  example_robot_data: ur5
constraints:
  - {name: table, type: frame_position, frame: tool0, axes: [[0, 0, 1]], target: 0.10,
     contact: {normal: [0, 0, 1]}}              # frictionless sliding: the table only pushes
outputs:
  - {name: tool, type: frame_position, frame: tool0, axes: [[1, 0, 0], [0, 1, 0]]}   # rows tool.x, tool.y
  - {name: tool_R, type: frame_orientation, frame: tool0, target: {rpy: [3.141592653589793, 0, 0]}}
actuation: {active: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_2_joint, wrist_3_joint]}
controlled_forces: auto
reference:
  outputs:
    tool.x: {type: sine, offset: 0.45, amplitude: 0.10, frequency: 0.2, phase: 1.5707963267948966}
    tool.y: {type: sine, offset: 0.0, amplitude: 0.10, frequency: 0.2}
    tool_R.rx: 0.0
    tool_R.ry: 0.0
    tool_R.rz: 0.0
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
