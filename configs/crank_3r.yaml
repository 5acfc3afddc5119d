# A planar three-link arm whose tip is pinned at (0.3, 0) m, a drag-link four-bar (the ground link
# O-P, 0.3 m, is the shortest: both joint 1 and the tip's link turn all the way round). Joints 1 and
# 2 are actuated, joint 3 is passive: n = 3, r = 2, l = 2, so one of the pin's two force rows is
# tracked (r - n + l = 1) and the other follows (R-bar, n - l = 1 row). Joint 1 cranks once round
# (issue 23: R-bar handed over by margin). A split R-bar = {pin.x} or {pin.z} is singular where
# the passive joint no longer feels that row (det [Jphi^T R-bar P] = 0): each crosses that set
# twice per revolution, so no single split can do it; with handover: {when: margin} the split is
# handed over before it gets there, the newly tracked row taking its planned force.
name: crank_3r
robot:
  urdf: ../robots/three_link_arm.urdf
functions:
  - {name: pin, type: frame_position, frame: tip, axes: [[1, 0, 0], [0, 0, 1]], target: [0.3, 0.0]}   # pin.x, pin.z [m]
  - {name: crank, type: joint, joint: joint1}                                                           # [rad]
actuation: {active: [joint1, joint2]}
phases:
  - name: round
    constraints: [pin]
    outputs: [crank]
    handover: {when: margin, hysteresis: 0.25, min_dwell: 0.1}
reference:
  outputs:
    crank: {type: minimum_jerk, start: 0.0, end: 6.283185307179586, duration: 4.0, t0: 0.5}
  forces:            # the first segment's tracked row uses its signal; each row a handover newly tracks
    pin.x: 2.0       # takes the force the plan has there, and holds it
    pin.z: 2.0
gains: {natural_frequency: 4.0, damping_ratio: 1.0}
simulation:
  duration: 5.0
  dt: 0.001
  initial: {q_guess: [0.0, 2.0, 2.0], v: zero}
plan: {dt: 0.01}
output: {dir: results, transient: 1.0}
