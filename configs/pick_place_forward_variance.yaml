# The paper's terminal-variance-optimal design (Sec. 5.1, Eq. 43 with the objective Eq. 45): the same
# pick-and-place as pick_place_forward_effort.yaml, but the torques minimise the terminal variance
# J_S2 = Var[q1(t_f)] + Var[q2(t_f)] over the payload family, with the hard mean E[q(t_f)] = qf,
# E[qdot(t_f)] = 0. Paper: the terminal std falls from (0.191, 0.133) m to (0.144, 0.114) m while the
# effort rises from 3530 to 5910; with a deterministic torque the variance cannot reach zero.
name: pick_place_forward_variance
description: Terminal-variance-optimal 2-link pick-and-place by forward dynamics, uncertain payload mass U[0.134, 1.866] kg
robot:
  urdf: planar_2link
formulation: forward
mode: uncertain
uncertainty:
  parameters:
    - name: payload_mass
      kind: payload
      frame: tip
      distribution: {type: uniform, mean: 1.0, std: 0.5}   # U[0.134, 1.866] kg
gpc:
  order: 4            # see pick_place_forward_effort.yaml
  n_points: 15        # 3 n_b
  rule: roots
task:
  q0: [pi/6, pi/6]
  qf: [-pi/6, -pi/6]
  t_f: 1.5
trajectory:
  degree: 5
  n_ctrl: 16
  n_nodes: 81
transcription:
  tolerance: 1.0e-3   # [rad] max |q_NLP - q_adaptive| (see pick_place_forward_effort.yaml)
objective:
  # J_S2 (Eq. 45) on e = q(t_f) - qf [rad^2]; the small effort weight only picks one plan among
  # those of (nearly) equal variance, it changes J_S2 by less than 1e-3.
  terms: {terminal_variance: 1.0, effort: 1.0e-4}
terminal:
  hard_mean: true
  error: q
  frame: tip          # the end-effector whose terminal std is reported (m), as in the paper
constraints:
  alpha: 1.0
  torque: {lower: [-10, -10], upper: [10, 10]}
  # The post of pick_place_forward_effort.yaml (active here too).
  obstacles:
    - {name: post, shape: capsule, radius: 0.1, length: 0.4, position: [0.75, 0.8, 0.0]}
  collision: {margin: 0.0, form: configuration}
  half_spaces:
    - {frames: [joint2, tip], normal: [1, 0, 0], offset: 0.0}
solver:
  initial_guess: {offset: [-0.5, 1.5]}
  mu_strategy: adaptive
  max_iter: 1500
