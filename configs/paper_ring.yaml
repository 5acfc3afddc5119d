# The paper's two-link arm with its tip on a ring (issue 23: charts): the circle |p - c| = 0.4 m
# around c = (0, -1.2) m, one full revolution of the tip's polar angle while tracking the ring's
# force lambda = 5 + 2 sin(pi t) N.  No single coordinate of the tip covers a circle (x is singular
# where the tangent is vertical, z where it is horizontal); the polar angle does, once its error is
# taken modulo 2 pi (period): the reference runs from -pi/2 to 3 pi/2, past the atan2 cut at pi.
name: paper_ring
robot:
  urdf: ../robots/two_link_arm.urdf
constraints:                              # phi = |p_tip - c| - 0.4  (p_tip = (x, z), c = (0, -1.2))
  - {name: ring, type: expression,
     expr: "sqrt((sin(joint1) + sin(joint1 + joint2))**2 + (1.2 - cos(joint1) - cos(joint1 + joint2))**2) - 0.4"}
outputs:                                  # psi = the polar angle of the tip about c [rad], wrapping
  - {name: angle, type: expression, period: 6.283185307179586,
     expr: "atan2(1.2 - cos(joint1) - cos(joint1 + joint2), sin(joint1) + sin(joint1 + joint2))"}
actuation: {active: [joint1, joint2]}
reference:
  outputs: {angle: {type: minimum_jerk, start: -1.5707963267948966, end: 4.71238898038469, duration: 4.0, t0: 0.25}}
  forces:  {ring: {type: sine, offset: 5.0, amplitude: 2.0, frequency: 0.5}}   # N, outward
gains: {natural_frequency: 5.0, damping_ratio: 1.0}
simulation:
  duration: 4.5
  dt: 0.001
  initial: {offset: {angle: 0.05}, q_guess: [0.3, 1.2], v: zero}
plan: {dt: 0.01}
output: {dir: results, transient: 1.5}
