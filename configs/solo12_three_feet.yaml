# solo12 asked to pull its HR foot off the ground (HR_FOOT.z = -3 N, a force the ground cannot
# give) while it stands with its base moved towards the other three feet.  The plant's contacts
# only push (simulation.on_contact_loss: adapt): HR is released at t = 0, and the law is re-formed
# on the three feet that remain (FL, FR, HL: r' = 9, r' - n + l = 3 tracked rows), HR's foot held
# where it left, the tracked forces from the force distribution on the triangle they span.
# The base (its centre of mass on the FR-HL diagonal at x = y = 0) stands 2 cm forward and 2 cm to
# the left, 2.8 cm inside that triangle, and breathes 1 cm up and down.
name: solo12_three_feet
robot:
  example_robot_data: solo12
constraints:
  - {name: FL_FOOT, type: frame_position, frame: FL_FOOT, target: [0.1946, 0.16891, 0.019103],
     contact: {normal: [0, 0, 1], friction: 0.7}}
  - {name: FR_FOOT, type: frame_position, frame: FR_FOOT, target: [0.1946, -0.16891, 0.019103],
     contact: {normal: [0, 0, 1], friction: 0.7}}
  - {name: HL_FOOT, type: frame_position, frame: HL_FOOT, target: [-0.1946, 0.16891, 0.019103],
     contact: {normal: [0, 0, 1], friction: 0.7}}
  - {name: HR_FOOT, type: frame_position, frame: HR_FOOT, target: [-0.1946, -0.16891, 0.019103],
     contact: {normal: [0, 0, 1], friction: 0.7}}
outputs:
  - {name: base, type: frame_placement, frame: base_link}
controlled_forces: [FR_FOOT.x, FR_FOOT.y, HL_FOOT.x, HL_FOOT.y, HR_FOOT.y, HR_FOOT.z]
reference:
  outputs:
    base.x: 0.02
    base.y: 0.02
    base.z: {type: sine, amplitude: 0.01, frequency: 0.5, offset: 0.235}
    base.rx: 0.0
    base.ry: 0.0
    base.rz: 0.0
  forces:
    FR_FOOT.x: 0.0
    FR_FOOT.y: 0.0
    HL_FOOT.x: 0.0
    HL_FOOT.y: 0.0
    HR_FOOT.y: 0.0
    HR_FOOT.z: -3.0                      # N: a pull (the ground only pushes)
gains: {natural_frequency: 6.0, damping_ratio: 1.0}
simulation:
  duration: 3.0
  dt: 0.002
  on_contact_loss: adapt                 # release HR, re-form the law on FL, FR, HL
  initial: {v: reference}
output: {dir: results, transient: 0.5}
