# The paper's Sec. 5.1 case (Eq. 43, 49): effort-optimal pick-and-place of the planar 2-link arm in
# t_f = 1.5 s, planned with forward dynamics: the torques are a B-spline, every gPC collocation point's
# robot (uncertain payload at the tip) is driven by them, and the statistics of the states are constrained.
# Paper: effort 3530 (uncertain) vs 2770 (deterministic), sums over samples; we report the integral of
# tau1^2 + tau2^2 in (N m)^2 s and compare the ratio and the direction.
name: pick_place_forward_effort
description: Effort-optimal 2-link pick-and-place by forward dynamics, uncertain payload mass U[0.134, 1.866] kg (mean 1, std 0.5)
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
  # q(t_f) is strongly nonlinear in the payload mass (the elbow's inertia varies 0.47..2.2 kg m^2):
  # order 2 misses the Monte Carlo std of q(t_f) by 5-9 %, order 4 by under 5 % (q2: 0.787 vs 0.823 rad,
  # so the bound below holds for the surrogate; Monte Carlo puts the variance at 1.05 rad^2).
  order: 4
  n_points: 15        # 3 n_b, the paper's suggested 3 n_b .. 4 n_b
  rule: roots
task:
  q0: [pi/6, pi/6]
  qf: [-pi/6, -pi/6]
  t_f: 1.5
trajectory:
  degree: 5           # the torque spline; every control point free (no torque end conditions)
  n_ctrl: 16
  n_nodes: 81         # Hermite-Simpson nodes (plus the 80 midpoints); the light-payload robots move fast
transcription:
  tolerance: 1.0e-3   # [rad] max |q_NLP - q_adaptive| over every point, node and midpoint (measured: 5e-4)
objective:
  terms: {effort: 1.0}
terminal:
  # A mean condition alone is weak (docs/design.md): the family may end far off target on both sides.
  # This run bounds the terminal variance (Eq. 56): sum_i Var[q_i(t_f)] <= 1 rad^2 together with the
  # hard mean E[q(t_f)] = qf, E[qdot(t_f)] = 0. With a deterministic torque the variance cannot be
  # made small (the variance-optimal plan reaches 0.88 rad^2, configs/pick_place_forward_variance.yaml).
  hard_mean: true
  error: q
  frame: tip          # the end-effector whose terminal std is reported (m)
  variance_max: 1.0
constraints:
  alpha: 1.0
  torque: {lower: [-10, -10], upper: [10, 10]}
  # The post of the deterministic twin (see there). The family's mean passes it 0.1 m clear; the
  # configurations mu_q +/- alpha sigma_q touch it (Eq. 49, active). Posts where the family's spread is
  # large (e.g. (1.1, 0.4), swept in mid-swing) made the problem locally infeasible for IPOPT.
  obstacles:
    - {name: post, shape: capsule, radius: 0.1, length: 0.4, position: [0.75, 0.8, 0.0]}
  collision:
    margin: 0.0
    form: configuration   # Eq. (49): distance of mu_q +/- alpha sigma_q; 'distance': mu_d - alpha sigma_d
  # The wall the arm is mounted on is the plane x = 0 (Eq. 54: elbow and tip keep x >= 0), on mu - alpha sigma.
  half_spaces:
    - {frames: [joint2, tip], normal: [1, 0, 0], offset: 0.0}
solver:
  # Fold the elbow up early: from the elbow-down guess (offset [0, -1]) the variance bound is locally infeasible.
  initial_guess: {offset: [-0.5, 1.5]}
  max_iter: 1500
