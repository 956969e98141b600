# A UR5 workcell (issue 11): time-optimal pick-and-place around a crate into a bin, with
# the payload's mass and its grasp position along the tool axis both uncertain (two
# parameters, total-order gPC), self-collision on (the UR5's SRDF pairs), the URDF's
# torque and velocity limits. The robot stands on the table (z = 0); the half-space keeps
# the tool and the wrist above it.
name: ur5_pick_place
description: UR5 time-optimal pick-and-place into a bin, payload mass U(mean 2, std 0.5) kg and grasp offset along the tool axis U(mean 0.05, std 0.02) m
robot:
  urdf: erd:ur5
formulation: inverse
mode: uncertain
uncertainty:
  parameters:
    - {name: payload_mass, kind: payload, frame: tool0, distribution: {type: uniform, mean: 2.0, std: 0.5}}
    - {name: grasp_offset, kind: payload_com, frame: tool0, axis: z, distribution: {type: uniform, mean: 0.05, std: 0.02}}
gpc:
  # The torques are polynomial of degree 3 in (mass, offset): m, m d and m d^2 (the point's
  # inertia about the joint axes); order 3 is exact, with the 4 x 4 tensor roots (n_cp = 16).
  order: 3
  rule: roots
task:
  q0: [-pi/4, -pi/2, pi/2, -pi/2, -pi/2, 0.0]           # tool above the pick at (0.42, -0.27, 0.43)
  qf: [3*pi/4, -2*pi/3, 2*pi/3, -pi/2, -pi/2, pi/2]     # tool above the bin at (-0.27, 0.12, 0.38)
  t_f: {free: true, initial: 2.0, lower: 0.3, upper: 5.0}
trajectory:
  degree: 5
  n_ctrl: 12
  n_nodes: 61
objective:
  terms: {time: 1.0}
constraints:
  alpha: 1.0          # torques: mu +/- sigma within the URDF's effort limits (the default bounds)
  obstacles:
    # The crate stands where the joint-space line sweeps the wrist through it.
    - {name: crate, shape: box, size: [0.25, 0.25, 0.5], position: [0.20, 0.35, 0.25]}
    # The bin's outer wall beyond the drop point.
    - {name: bin_wall, shape: box, size: [0.02, 0.3, 0.15], position: [-0.45, 0.12, 0.075]}
  collision: {margin: 0.01}
  self_collision: {enabled: true}
  half_spaces:
    - {frames: [tool0, wrist_2_link], normal: [0, 0, 1], offset: 0.1}
