# An open-loop forward-dynamics plan for a 7-DOF arm and a payload family (issue "real arms, fast": "a forward-dynamics
# uncertain plan for a 7-DOF arm, n_cp >= 2 n_b, under 2 minutes and 4 GB; choose a problem an open-loop plan can
# meet"). Open loop, a Panda's torques amplify a state error by 1e7-1e11 over a 2 s move in gravity, and a payload
# spread of 0.6-3.4 kg drives the robots of one torque plan apart beyond the joint and velocity limits (the 2 s move
# does not converge; docs/benchmarks_arms.md). A quick jog does: 0.3 s from the ready pose, the base turning 0.2 rad
# and the shoulder and elbow 0.1 rad, with the full declared spread. Its open-loop gain is about 50, so every point's
# adaptive replay stays within 6e-5 rad of the NLP (the run's replay check passes). The family ends with a per-joint
# std of 0.01-0.14 rad (Sum Var q(t_f) ~ 0.026 rad^2, the hand's height 6 cm): what one torque plan does for a 2.8 kg
# wide spread. gPC order 3 on 8 Gauss points (n_cp = 2 n_b). The velocities' mu + sigma keeps 0.05 rad/s inside the
# limits (the wrist runs near its 2.61 rad/s), for the robots lighter than the lightest point.
name: panda_jog_forward_uncertain
description: Panda 0.3 s jog from the ready pose, open-loop forward plan, payload mass U(mean 2, std 0.8) kg at the hand
robot:
  urdf: erd:panda
  locked_joints: {panda_finger_joint1: 0.0, panda_finger_joint2: 0.0}
formulation: forward
mode: uncertain
uncertainty:
  parameters:
    - {name: payload_mass, kind: payload, frame: panda_hand_tcp, distribution: {type: uniform, mean: 2.0, std: 0.8}}
gpc: {order: 3, n_points: 8, rule: roots}
task:
  q0: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
  qf: [0.2, -0.685, 0.0, -2.256, 0.0, 1.571, 0.785]
  t_f: 0.3
trajectory: {degree: 5, n_ctrl: 16, n_nodes: 61}
objective: {terms: {effort: 1.0}}
terminal: {hard_mean: true, error: q, frame: panda_hand_tcp}
constraints: {alpha: 1.0, velocity_limit_margin: 0.05}
