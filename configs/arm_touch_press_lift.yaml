# The seed paper's arm, fully actuated, in three phases over one deck of functions:
#   approach (free): the tip comes down onto the line z = -1.2 m, 10 cm from above, and
#                    reaches it with zero velocity and acceleration at t = 2 s;
#   press (on the line): the tip slides along x while the line's force ramps up from 0 N,
#                    holds, and ramps back to 0 N at t = 6 s;
#   lift (free): the tip lifts 10 cm off the line.
# The line is one function: a constraint phi = -z - 1.2 while pressing, the output
# psi = -z - 1.2 (the height's negative) otherwise. The contact is unilateral: the line can
# only push the tip up (+z), so on this row (axis -z) the pushing force is lambda < 0.
name: arm_touch_press_lift
robot:
  urdf: ../robots/two_link_arm.urdf
  root: fixed
  gravity: [0, 0, -9.81]
functions:
  - {name: line, type: frame_position, frame: tip, axes: [[0, 0, -1]], target: 1.2, contact: {normal: [0, 0, 1]}}
  - {name: x, type: frame_position, frame: tip, axes: [[1, 0, 0]]}
actuation: {active: [joint1, joint2]}
phases:
  - {name: approach, until: {time: 2.0}, constraints: [], outputs: [x, line]}
  - {name: press, until: {time: 6.0}, constraints: [line], outputs: [x], controlled_forces: [line]}
  - {name: lift, constraints: [], outputs: [x, line]}       # ends with simulation.duration
switching: {continuity: strict}
reference:                                   # one task clock
  outputs:
    x: {type: sine, offset: 0.3, amplitude: 0.2, frequency: 0.25}      # m
    line:                                    # used while the line is an output: 0 with zero rate at 2 s and 6 s
      type: sum
      terms:
        - {type: minimum_jerk, start: -0.1, end: 0.0, t0: 0.0, duration: 2.0}
        - {type: minimum_jerk, start: 0.0, end: -0.1, t0: 6.0, duration: 1.0}
  forces:
    line:                                    # used while the line is tracked: 0 N at touchdown and release
      type: sum
      terms:
        - {type: minimum_jerk, start: 0.0, end: -5.0, t0: 2.0, duration: 1.0}
        - {type: minimum_jerk, start: 0.0, end: 5.0, t0: 5.0, duration: 1.0}
gains: {natural_frequency: 5.0, damping_ratio: 1.0}
simulation:
  duration: 8.0
  dt: 0.001
  initial: {offset: {x: 0.02}, branch: {joint2: positive}, v: reference}
output: {dir: results, transient: 1.0}
