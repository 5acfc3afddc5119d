# A UR5 tool approaches the table (z = 0.10 m) from 5 cm above while it starts a circle,
# touches down with zero velocity at 1.5 s, presses up to 15 N while sliding the circle,
# releases to 0 N at 6 s and lifts off. One deck of functions: the table row is the
# constraint phi = z - 0.10 while pressing and the output psi = z - 0.10 (the height above
# the table) otherwise. lambda_table > 0 is the table pushing up: the tool pressing down. The
# table has Coulomb friction mu = 0.3: while pressing, the law compensates -mu lambda s along the
# sliding direction s; at the touchdown and the release lambda = 0, so the friction is 0 too and
# the switches stay exact.
name: ur5_touch_slide_lift
robot:
  example_robot_data: ur5
functions:
  - {name: table, type: frame_position, frame: tool0, axes: [[0, 0, 1]], target: 0.10,
     contact: {normal: [0, 0, 1], friction: 0.3}}     # Coulomb sliding friction while pressing
  - {name: tool, type: frame_position, frame: tool0, axes: [[1, 0, 0], [0, 1, 0]]}   # rows tool.x, tool.y
  - {name: tool_R, type: frame_orientation, frame: tool0, target: {rpy: [3.141592653589793, 0, 0]}}
phases:
  - {name: approach, until: {time: 1.5}, constraints: [], outputs: [table, tool, tool_R]}
  - {name: press, until: {time: 6.0}, constraints: [table], outputs: [tool, tool_R], controlled_forces: [table]}
  - {name: lift, constraints: [], outputs: [table, tool, tool_R]}
switching: {continuity: strict}
reference:
  outputs:
    tool.x: {type: sine, offset: 0.45, amplitude: 0.10, frequency: 0.2, phase: 1.5707963267948966}
    tool.y: {type: sine, offset: 0.0, amplitude: 0.10, frequency: 0.2}
    tool_R.rx: 0.0
    tool_R.ry: 0.0
    tool_R.rz: 0.0
    table:                                   # height above the table: 5 cm -> 0 (at rest) -> 5 cm
      type: sum
      terms:
        - {type: minimum_jerk, start: 0.05, end: 0.0, t0: 0.0, duration: 1.5}
        - {type: minimum_jerk, start: 0.0, end: 0.05, t0: 6.0, duration: 1.0}
  forces:
    table:                                   # N: 0 at touchdown (1.5 s), 15 N, 0 at release (6 s)
      type: sum
      terms:
        - {type: minimum_jerk, start: 0.0, end: 15.0, t0: 1.5, duration: 1.5}
        - {type: minimum_jerk, start: 0.0, end: -15.0, t0: 4.5, duration: 1.5}
gains: {natural_frequency: 8.0, damping_ratio: 1.0}
simulation:
  duration: 7.5
  dt: 0.001
  initial:
    offset: {tool.y: 0.01}
    q_guess: [0.0, -1.2, 1.6, -1.97, -1.57, 0.0]
    branch: {elbow_joint: positive}
    v: reference
output: {dir: results, transient: 1.0}
