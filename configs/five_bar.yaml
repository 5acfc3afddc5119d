# A planar five-bar parallel linkage (robots/five_bar.urdf): two serial arms from base joints
# 0.2 m apart, closed by a loop-closure constraint: left_tip and right_tip coincide in the x-z
# plane (r = 2 rows).  n = 4, l = 2 (the base joints; the elbows are passive), so
# r - n + l = 0: no force is tracked; the loop's internal forces follow the motion.
# The end point draws a figure-eight (a Lissajous 1:2) above the base.
name: five_bar
robot:
  urdf: ../robots/five_bar.urdf
  root: fixed
  gravity: [0, 0, -9.81]
constraints:
  - {name: loop, type: frames_coincide, frame_a: left_tip, frame_b: right_tip, axes: [[1, 0, 0], [0, 0, 1]]}
outputs:
  - {name: tip, type: frame_position, frame: left_tip, axes: [[1, 0, 0], [0, 0, 1]]}   # tip.x, tip.z [m]
actuation: {active: [left_base, right_base]}
controlled_forces: auto
reference:
  outputs:
    tip.x: {type: sine, amplitude: 0.06, frequency: 0.25}
    tip.z: {type: sine, amplitude: 0.03, frequency: 0.5, offset: 0.55}
gains: {natural_frequency: 6.0, damping_ratio: 1.0}
simulation:
  duration: 8.0
  dt: 0.001
  initial:
    offset: {tip.z: 0.01}
    q_guess: [-0.4, 1.068, 0.4, -1.068]
    branch: {left_elbow: positive, right_elbow: negative}
    v: reference
output: {dir: results, transient: 2.0}
