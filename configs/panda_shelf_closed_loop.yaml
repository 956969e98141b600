# The closed-loop forward twin of panda_shelf.yaml (issue "real arm workcells"): the same reach into the shelf
# (robots/scenes/shelf.urdf), self-collision on, the same payload family U(mean 1.5, std 0.5) kg at the hand,
# planned as the robot runs it: each robot of the family tracks a reference under computed torque with the nominal
# model, tau = RNEA_nominal(q, qdot, qddot_ref + Kp e + Kd edot); the plan is the reference with the gains.
# An open-loop torque plan cannot serve this family in gravity (docs/case_studies.md, "A UR5 under its controller").
# The hand's mean position is held at its goal (terminal.hard_mean: error, three equalities), its spread bounded,
# and the applied torque (feedback included) bounded on mu +/- sigma by the URDF's limits.
# Measured (docs/case_studies.md, 2026-12-24, empty kernel cache, load 1): 169 iterations, then one refinement round (25)
# that mends the velocity limits between the nodes: 194 iterations, 69 s of solve, 88 s of process, 1.1 GB with the
# background compiler (0.56 GB warm); validate 300 draws: every claim holds. (With MUMPS's own ordering, before solver.mumps_pivot_order: 299 iterations, 249 s. Before the
# distances' evaluation changed, IPOPT met its acceptable level at iteration 194, lost it and ended in Restoration_Failed:
# that iterate is now kept, result.json acceptable_iterate.)
name: panda_shelf_closed_loop
description: Panda reach into a shelf under computed-torque control, payload mass U(mean 1.5, std 0.5) kg, hand mean and variance bounded
robot:
  urdf: erd:panda
  locked_joints: {panda_finger_joint1: 0.0, panda_finger_joint2: 0.0}
formulation: closed_loop
mode: uncertain
uncertainty:
  parameters:
    - {name: payload_mass, kind: payload, frame: panda_hand_tcp, distribution: {type: uniform, mean: 1.5, std: 0.5}}
gpc:
  # Order 3 (4 points): with order 2 the hand's Monte Carlo mean was 8e-6 m off the goal in y, outside its
  # interval [-9.0e-6, -7.3e-6] (that coordinate barely varies), so the hard mean failed validation.
  order: 3
  rule: roots
task:
  q0: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
  qf: [-0.0157, 0.0118, 0.0157, -1.9912, 0.0011, 3.5736, 0.785]
  t_f: 2.0
trajectory:
  degree: 5
  n_ctrl: 12
  n_nodes: 41
objective:
  # The applied torque's expected effort, and the family's tracking error: without it the effort-optimal reference
  # swings the wrist (joint 7, which does not move the hand's position) at its velocity limit with a low gain, and
  # 7.7 % of drawn robots passed that limit by up to 0.095 rad/s.
  terms: {effort: 1.0, tracking: 1.0e+4}
terminal:
  hard_mean: error      # E[p_hand(t_f)] = p_goal: the hand's mean, not every joint's (that made IPOPT crawl)
  error: frame
  frame: panda_hand_tcp
  variance_max: 2.0e-5  # [m^2] Sum_i Var[p_hand,i(t_f)]: std ~2.6 mm per axis (no bound: 3.1e-5)
controller:
  law: computed_torque
  feedforward: zero
  kp: [100, 100, 100, 100, 100, 100, 100]
  kd: [20, 20, 20, 20, 20, 20, 20]
  optimize_gains: true
  kp_bounds: {lower: 25, upper: 400}
  kd_bounds: {lower: 10, upper: 40}
constraints:
  alpha: 1.0
  scene: {urdf: ../robots/scenes/shelf.urdf}
  collision: {margin: 0.01}
  self_collision: {enabled: true}
  # Bounded at the nodes, the replays pass the limits between them: the nodes stay this far inside (as on the UR5).
  velocity_limit_margin: 0.05
  joint_limit_margin: 0.01
