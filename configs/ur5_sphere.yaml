# A UR5 holds its tool point on a ball (centre (0.45, 0, 0.25) m, radius 0.15 m) and slides it over
# the top and down across the equator, pointing straight down, while it tracks the ball's force
# (issue 23: an atlas where no single output pair works). A sphere has no global pair of
# coordinates: the tool's (x, y) is singular where the ball's normal is horizontal (the equator),
# its (y, z) where the normal has no x part (the top), its (z, x) all along this path (it stays in
# the plane y = 0); the path crosses both the top and the equator. The law switches chart by margin; the reference is given in the ball's own
# spherical chart about the world y axis (azimuth from the top towards +x, elevation 0 on the
# path), regular all along it, and every chart's reference is carried over from the plan in it.
# n = 6, r = 1, l = 6: five outputs (two of the point, three of the orientation), one force.
name: ur5_sphere
robot:
  example_robot_data: ur5
functions:
  - {name: ball, type: frame_sphere, frame: tool0, centre: [0.45, 0.0, 0.25], radius: 0.15, rows: [radius]}
  - {name: on_ball, type: frame_sphere, frame: tool0, centre: [0.45, 0.0, 0.25],     # the reference chart [rad]
     axes: [[0, 0, 1], [1, 0, 0], [0, 1, 0]], rows: [azimuth, elevation]}          # polar axis: world y
  - {name: tool, type: frame_position, frame: tool0}                                 # tool.x, .y, .z [m]
  - {name: tool_R, type: frame_orientation, frame: tool0, target: {rpy: [3.141592653589793, 0, 0]}}
phases:
  - name: over
    constraints: [ball]
    outputs:
      atlas:
        - [tool.x, tool.y, tool_R]
        - [tool.y, tool.z, tool_R]
        - [tool.z, tool.x, tool_R]
      select: {hysteresis: 0.25, min_dwell: 0.2, floor: 0.02}
    controlled_forces: [ball]
reference:
  chart: [on_ball.azimuth, on_ball.elevation, tool_R.rx, tool_R.ry, tool_R.rz]
  outputs:
    on_ball.azimuth: {type: minimum_jerk, start: -0.8, end: 2.0, duration: 3.0, t0: 0.25}  # rad from the top
    on_ball.elevation: 0.0
    tool_R.rx: 0.0
    tool_R.ry: 0.0
    tool_R.rz: 0.0
  forces:
    ball.radius: {type: sine, offset: 10.0, amplitude: 3.0, frequency: 0.5}   # N along the outward normal
gains: {natural_frequency: 8.0, damping_ratio: 1.0}
simulation:
  duration: 3.5
  dt: 0.001
  initial:
    q_guess: [0.0, -1.2, 1.6, -1.97, -1.57, 0.0]
    branch: {elbow_joint: positive}
    v: zero
plan: {dt: 0.01}
output: {dir: results, transient: 1.0}
