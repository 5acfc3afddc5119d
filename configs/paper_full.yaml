# The seed paper's example, fully actuated (figures 2-5): the two-link arm's tip slides on
# the line z = -L (L = 1.2 m) while it tracks a position x_ref(t) along the line AND a
# contact force lambda_ref(t).  Flat output (psi, lambda) = (x, lambda_line).
name: paper_full
robot:
  urdf: ../robots/two_link_arm.urdf      # relative to this file
  root: fixed
  gravity: [0, 0, -9.81]
constraints:                              # phi(q) = -z_tip - L = 0   (equation 3.15)
  - {name: line, type: frame_position, frame: tip, axes: [[0, 0, -1]], target: 1.2}
outputs:                                  # psi(q) = x_tip
  - {name: x, type: frame_position, frame: tip, axes: [[1, 0, 0]]}
actuation: {active: [joint1, joint2]}
controlled_forces: auto                   # here: lambda_hat = [line] (l = n)
reference:
  outputs: {x: {type: sine, offset: 0.3, amplitude: 0.4, frequency: 0.25}}   # m, Hz
  forces:  {line: {type: sine, offset: 5.0, amplitude: 2.0, frequency: 0.5}}  # N, along -z on the tip
gains: {natural_frequency: 5.0, damping_ratio: 1.0}   # rad/s
simulation:
  duration: 10.0
  dt: 0.001
  initial: {offset: {x: 0.1}, branch: {joint2: positive}, v: zero}   # e(0) = 0.1 m, at rest
output: {dir: results, transient: 2.0}
