# solo12 (free-flyer, n = 18) standing on four point feet (r = 12), its 12 joints actuated
# (l = 12).  The flat output is the base placement (6 rows) and r - n + l = 6 foot-force rows.
# The six rows left to follow (lambda_bar) must be able to balance any wrench on the
# unactuated base: three vertical and three well-placed horizontal foot forces do.
name: solo12_stand
robot:
  example_robot_data: solo12            # root: free_flyer (the set's default), SRDF "standing" posture
constraints:                            # the feet stay where they stand (m), on flat ground:
  - {name: FL_FOOT, type: frame_position, frame: FL_FOOT, target: [0.1946, 0.16891, 0.019103],
     contact: {normal: [0, 0, 1], friction: 0.7}}   # the ground pushes up; Coulomb mu = 0.7
  - {name: FR_FOOT, type: frame_position, frame: FR_FOOT, target: [0.1946, -0.16891, 0.019103],
     contact: {normal: [0, 0, 1], friction: 0.7}}
  - {name: HL_FOOT, type: frame_position, frame: HL_FOOT, target: [-0.1946, 0.16891, 0.019103],
     contact: {normal: [0, 0, 1], friction: 0.7}}
  - {name: HR_FOOT, type: frame_position, frame: HR_FOOT, target: [-0.1946, -0.16891, 0.019103],
     contact: {normal: [0, 0, 1], friction: 0.7}}
outputs:
  - {name: base, type: frame_placement, frame: base_link}   # base.x .y .z .rx .ry .rz
controlled_forces: [FR_FOOT.x, FR_FOOT.y, HL_FOOT.x, HL_FOOT.y, HR_FOOT.y, HR_FOOT.z]
reference:
  outputs:
    base.x: 0.0
    base.y: {type: sine, amplitude: 0.03, frequency: 0.5}
    base.z: {type: sine, amplitude: 0.02, frequency: 1.0, offset: 0.235}
    base.rx: 0.0
    base.ry: {type: sine, amplitude: 0.1, frequency: 0.5}
    base.rz: 0.0
  forces:                                # N; the robot weighs 2.5 kg
    FR_FOOT.x: 0.0
    FR_FOOT.y: 0.0
    HL_FOOT.x: 0.0
    HL_FOOT.y: 0.0
    HR_FOOT.y: {type: sine, amplitude: 0.5, frequency: 0.5}   # a sideways squeeze
    HR_FOOT.z: 6.13                      # a quarter of the weight
gains: {natural_frequency: 6.0, damping_ratio: 1.0}
simulation:
  duration: 3.0
  dt: 0.002
  initial: {offset: {base.z: 0.01}, v: reference}
output: {dir: results, transient: 1.5}
