# The deterministic twin of ur5_closed_loop_start.yaml: the nominal robot (the mean payload, no start or encoder offsets, no
# noise), the same controller, task and bounds; `chaosplan validate` draws the same family for both.
name: ur5_closed_loop_start_deterministic
description: Deterministic twin of ur5_closed_loop_start, UR5 2.5 s move under computed-torque control, payload U(mean 2, std 0.8) kg, uncertain start of two joints (5 mrad) and their encoder offsets (1 mrad)
robot:
  urdf: erd:ur5
formulation: closed_loop
mode: deterministic
uncertainty:
  parameters:
    - {name: payload_mass, kind: payload, frame: tool0, distribution: {type: uniform, mean: 2.0, std: 0.8}}
    - {name: start_shoulder_lift, kind: initial_state, joint: shoulder_lift_joint, component: q, distribution: {type: normal, mean: 0.0, std: 0.005}}
    - {name: start_elbow, kind: initial_state, joint: elbow_joint, component: q, distribution: {type: normal, mean: 0.0, std: 0.005}}
    - {name: encoder_shoulder_lift, kind: sensor_bias, joint: shoulder_lift_joint, distribution: {type: uniform, mean: 0.0, std: 0.001}}
    - {name: encoder_elbow, kind: sensor_bias, joint: elbow_joint, distribution: {type: uniform, mean: 0.0, std: 0.001}}
gpc:
  order: 1
  rule: sobol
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
