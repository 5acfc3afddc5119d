# The paper's two-link arm with its tip on a ring, as paper_ring.yaml, with an atlas of outputs
# instead of the wrapped angle (issue 23: the paper's remark after (2.12), "switch the
# corresponding control law according the operation point"). The reference is given in the
# ring's polar angle (reference.chart: regular all the way round); the law runs in the tip's x
# or z, whichever is farther from its singular points (x where the tangent is vertical, z where
# it is horizontal), switching by margin with hysteresis. Every chart's reference is carried over
# from the plan in the angle chart, so each switch is exact at zero error (|d tau_bar| ~ 1e-12).
# Off the plan a switch kicks the error (docs: an isometric or wrapped output, paper_ring.yaml,
# beats an atlas wherever one exists; an atlas is needed where none does, a sphere). The ring is the
# tip's distance from c (a frame_sphere radius: in the arm's plane, a circle), so MuJoCo holds it
# too, as a tendon of fixed length (--engine mujoco).
name: paper_ring_atlas
robot:
  urdf: ../robots/two_link_arm.urdf
functions:
  - {name: ring, type: frame_sphere, frame: tip, centre: [0, 0, -1.2], radius: 0.4, rows: [radius]}  # phi = |p_tip - c| - 0.4 m
  - {name: angle, type: expression, period: 6.283185307179586,   # the tip's polar angle about c [rad]
     expr: "atan2(1.2 - cos(joint1) - cos(joint1 + joint2), sin(joint1) + sin(joint1 + joint2))"}
  - {name: x, type: frame_position, frame: tip, axes: [[1, 0, 0]]}   # m
  - {name: z, type: frame_position, frame: tip, axes: [[0, 0, 1]]}   # m
actuation: {active: [joint1, joint2]}
phases:
  - name: around
    constraints: [ring]
    outputs:
      atlas: [[x], [z]]
      select: {hysteresis: 0.25, min_dwell: 0.1, floor: 0.05}
reference:
  chart: [angle]
  outputs: {angle: {type: minimum_jerk, start: -1.5707963267948966, end: 4.71238898038469, duration: 4.0, t0: 0.25}}
  forces:  {ring.radius: {type: sine, offset: 5.0, amplitude: 2.0, frequency: 0.5}}   # N, outward
gains: {natural_frequency: 5.0, damping_ratio: 1.0}
simulation:
  duration: 4.5
  dt: 0.001
  initial: {offset: {x: 0.02}, q_guess: [0.3, 1.2], v: zero}
  mujoco: {integrator: implicit}   # --engine mujoco: implicitfast spikes the ring's force to 23 N for 3 ms at the top,
                                   # where the light arm is fastest (implicit 0.07 N, euler 0.2 N; the own plant 4e-9 N)
plan: {dt: 0.01}
output: {dir: results, transient: 1.5}
