# The deterministic twin of panda_shelf.yaml: planned for the mean payload (1.5 kg), evaluated
# and validated over the same uncertain payload.
name: panda_shelf_deterministic
description: Panda time-optimal reach into a shelf, planned for the mean payload (1.5 kg) and evaluated over the payload mass U(mean 1.5, std 0.5) kg at the hand
robot:
  urdf: erd:panda
  locked_joints: {panda_finger_joint1: 0.0, panda_finger_joint2: 0.0}
formulation: inverse
mode: deterministic
uncertainty:
  parameters:
    - {name: payload_mass, kind: payload, frame: panda_hand_tcp, distribution: {type: uniform, mean: 1.5, std: 0.5}}
gpc:
  order: 2            # the torques are affine in the mass: order 1 would be exact
  rule: roots
task:
  q0: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]                  # "ready": the hand above (0.31, 0, 0.49), pointing down
  qf: [-0.0157, 0.0118, 0.0157, -1.9912, 0.0011, 3.5736, 0.785]     # the hand at (0.68, 0, 0.65) pointing into the shelf
  t_f: {free: true, initial: 2.0, lower: 0.3, upper: 5.0}
trajectory:
  degree: 5
  n_ctrl: 12
  n_nodes: 61
objective:
  terms: {time: 1.0}
constraints:
  alpha: 1.0
  scene: {urdf: ../robots/scenes/shelf.urdf}
  # Broad phase: of the 146 pairs (102 to the shelf, 44 self) only those within 0.2 m of the start's line, then of
  # the plan, enter the NLP; every pair is checked on the plan (result.json broad_phase). The same t_f as with
  # every pair, in a fraction of the time (docs/benchmarks_arms.md).
  collision: {margin: 0.01, broad_phase: 0.2}
  self_collision: {enabled: true}
