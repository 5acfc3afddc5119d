# paper_under with the friction along the line: joint2 passive (tau2 = 0), the tip sliding on
# z = -L with Coulomb friction mu = 0.3. The line pushes the tip up (the under-actuated arm's
# force lambda < 0 on the row whose axis is -z), and its friction -mu f_n s moves the
# non-orthogonality condition: det [J_eff^T Rbar P] is the moment of the whole contact force
# about the passive elbow, so the law's split is taken against J_eff and checked along the plan.
name: paper_under_friction
robot:
  urdf: ../robots/two_link_arm.urdf
  root: fixed
  gravity: [0, 0, -9.81]
constraints:
  - {name: line, type: frame_position, frame: tip, axes: [[0, 0, -1]], target: 1.2,
     contact: {normal: [0, 0, 1], friction: 0.3}}
outputs:
  - {name: x, type: frame_position, frame: tip, axes: [[1, 0, 0]]}
actuation: {active: [joint1]}
controlled_forces: auto                   # none tracked (r - n + l = 0)
reference:
  outputs: {x: {type: sine, offset: 0.3, amplitude: 0.4, frequency: 0.25}}
gains: {natural_frequency: 5.0, damping_ratio: 1.0}
simulation:
  duration: 10.0
  dt: 0.001
  initial: {offset: {x: 0.1}, branch: {joint2: positive}, v: zero}
output: {dir: results, transient: 2.0}
