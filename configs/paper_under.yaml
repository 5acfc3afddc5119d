# The seed paper's example, under-actuated (figures 6-9): joint2 is passive (tau2 = 0).
# Only the position along the line is a flat output; the contact force follows the motion.
# The reference stays clear of both singular sets: theta2 = 0 (chart) and
# theta1 + theta2 = 0 (non-orthogonality, x = +-0.98 m for L = 1.2 m on the joint2 < 0 branch).
name: paper_under
robot:
  urdf: ../robots/two_link_arm.urdf
  root: fixed
  gravity: [0, 0, -9.81]
constraints:                              # phi(q) = -z_tip - L = 0 (3.15); the same as
  - {name: line, type: frame_position, frame: tip, axes: [[0, 0, -1]], target: 1.2}   # cos(joint1) + cos(joint1 + joint2) - L
outputs:                                  # psi(q) = x_tip = sin(joint1) + sin(joint1 + joint2)
  - {name: x, type: frame_position, frame: tip, axes: [[1, 0, 0]]}
actuation: {active: [joint1]}             # P = [1, 0]^T
controlled_forces: auto                   # here: none tracked (r - n + l = 0)
reference:
  outputs: {x: {type: sine, offset: 0.3, amplitude: 0.4, frequency: 0.25}}
gains: {natural_frequency: 5.0, damping_ratio: 1.0}
simulation:
  duration: 10.0
  dt: 0.001
  initial: {offset: {x: 0.1}, branch: {joint2: positive}, v: zero}
output: {dir: results, transient: 2.0}
