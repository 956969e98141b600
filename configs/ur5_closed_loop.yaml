# The UR5 under its controller (issue "closed-loop uncertain planning"): a 2.5 s move carrying a payload whose mass is
# U(mean 2, std 0.8) kg (0.61 .. 3.39 kg) at tool0. An open-loop torque plan cannot serve this family in gravity (the
# forward formulation's uncertain plan does not converge, and the nominal robot's torques replayed open loop leave the
# tool 0.1-1 m off target, docs/case_studies.md); every real arm tracks a reference. Here each robot of the family runs
# computed torque with the nominal model, tau = RNEA_nominal(q, qdot, qddot_ref + Kp e + Kd edot), and the plan is the
# reference together with the gains (decision variables, constant, bounded). The family's tool position must end with
# Sum Var <= 2.5e-5 m^2 (std ~3 mm per axis); without the bound the fixed gains Kp = 100, Kd = 20 leave 9.3e-5.
name: ur5_closed_loop
description: UR5 2.5 s move under computed-torque control, payload mass U(mean 2, std 0.8) kg, tool-position variance bounded
robot:
  urdf: erd:ur5
formulation: closed_loop
mode: uncertain
uncertainty:
  parameters:
    - {name: payload_mass, kind: payload, frame: tool0, distribution: {type: uniform, mean: 2.0, std: 0.8}}
gpc:
  order: 2
  rule: roots
task:
  q0: [-pi/4, -pi/2, pi/2, -pi/2, -pi/2, 0.0]
  qf: [3*pi/4, -2*pi/3, 2*pi/3, -pi/2, -pi/2, pi/2]
  t_f: 2.5
trajectory:
  degree: 5
  n_ctrl: 12            # the reference's control points (4 fixed by the end conditions)
  n_nodes: 41           # Hermite-Simpson nodes of every robot's closed loop
objective:
  # The applied torque's expected effort, and the soft terminal condition J_S1 = |E[p_tool(t_f)] - p_goal|^2 [m^2]:
  # under feedback the family's mean lags the nominal robot by O(sigma^2), and a hard mean on every joint's
  # position and velocity made IPOPT crawl (infeasibility 0.4 after 170 iterations); soft, it converges in ~70.
  terms: {effort: 1.0, terminal_error: 1.0e+4}
terminal:
  hard_mean: false
  error: frame
  frame: tool0
  variance_max: 2.5e-5  # [m^2] Sum_i Var[p_tool,i(t_f)] (Eq. 56)
controller:
  law: computed_torque  # gains in 1/s^2 and 1/s: the same bandwidth on every joint whatever its inertia
  feedforward: zero     # computed torque has the nominal inverse dynamics built in
  kp: [100, 100, 100, 100, 100, 100]
  kd: [20, 20, 20, 20, 20, 20]
  optimize_gains: true
  kp_bounds: {lower: 25, upper: 400}   # at most 20 rad/s: the closed loop stays resolved by the 0.05 s nodes
  kd_bounds: {lower: 10, upper: 40}
constraints:
  alpha: 1.0            # the applied torque (feedback included): mu +/- sigma within the URDF's effort limits
  # The effort-optimal motion runs at the URDF's velocity limits (3.15-3.2 rad/s) and the elbow's joint limit (pi);
  # the NLP bounds every robot's states at the nodes, and between them the replays passed the limits by up to
  # 0.026 rad/s and 7e-5 rad. The margins keep the nodes that far inside.
  velocity_limit_margin: 0.05
  joint_limit_margin: 0.01
