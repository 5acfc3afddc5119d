# The seed paper's example with its closing extension: the friction along the constraint
# surface. The two-link arm's tip slides on the line z = -L (L = 1.2 m) with Coulomb friction
# mu = 0.3 while it tracks x_ref(t) and the contact force lambda_ref(t), as in paper_full. The
# line pushes the tip along -z (lambda > 0), so its friction is -mu lambda s along the sliding
# direction s: the law compensates it through J_eff = Jphi - mu s^T J_x in its force columns, and
# at every reversal of x the torques jump by about 2 mu lambda |J_x| (3.6 N m here) while the
# motion stays smooth. A law that ignores the friction is off by about 5 cm and 0.7 N
# (notebooks/09_friction.ipynb).
name: paper_full_friction
robot:
  urdf: ../robots/two_link_arm.urdf
  root: fixed
  gravity: [0, 0, -9.81]
constraints:                              # phi(q) = -z_tip - L = 0 (3.15), a sliding contact with friction
  - {name: line, type: frame_position, frame: tip, axes: [[0, 0, -1]], target: 1.2,
     contact: {normal: [0, 0, -1], friction: 0.3}}
outputs:                                  # psi(q) = x_tip
  - {name: x, type: frame_position, frame: tip, axes: [[1, 0, 0]]}
actuation: {active: [joint1, joint2]}
controlled_forces: auto                   # lambda_hat = [line] (l = n)
reference:
  outputs: {x: {type: sine, offset: 0.3, amplitude: 0.4, frequency: 0.25}}   # m, Hz: reverses at t = 1, 3, 5 ... s
  forces:  {line: {type: sine, offset: 5.0, amplitude: 2.0, frequency: 0.5}}  # N, along -z on the tip
gains: {natural_frequency: 5.0, damping_ratio: 1.0}   # rad/s
simulation:
  duration: 10.0
  dt: 0.001
  initial: {offset: {x: 0.1}, branch: {joint2: positive}, v: zero}   # e(0) = 0.1 m, at rest
output: {dir: results, transient: 2.0}
