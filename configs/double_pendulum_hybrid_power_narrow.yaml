# The paper's Sec. 5.3 result in kind (Eq. 55-56) on a narrower family than docs/design.md's: link 2's mass uniform
# with mean 1 kg and std 0.125 kg (U[0.783, 1.217] kg, a quarter of the declared spread; rotational inertia about
# the COM kept). At the declared std 0.5 kg no plan inverts the family (double_pendulum_hybrid_power.yaml and
# README "Feasibility diagnosis": the least terminal variance under the hard mean is 0.55 m^2 for the tip by Monte
# Carlo); a variance <= 0.01 on (q2, qdot2) is reachable up to about this spread. Joint 1 follows one deterministic
# B-spline, joint 2 is passive and integrated in the NLP for every collocation point (Hermite-Simpson).
# Measured: power 29.47 J over t_f 4.50 s (407 iterations, 83 s with the warm start and the stages),
# E[(q2, qdot2)(t_f)] = 0 (hard; Monte Carlo within 0.002), Var sum 0.00999 (gPC) vs Monte Carlo 0.0103
# [0.0088, 0.0119] (300 draws; the bound is active); the deterministic plan over the same family: 14.6.
name: double_pendulum_hybrid_power_narrow
description: Power-optimal swing-up of the double pendulum, joint 1 actuated, link-2 mass U[0.783, 1.217] kg
robot:
  urdf: double_pendulum
formulation: hybrid
mode: uncertain
hybrid:
  actuated: [joint1]
uncertainty:
  parameters:
    - name: link2_mass
      kind: link_mass        # mass changes, rotational inertia about the COM kept (docs/design.md)
      link: link2
      distribution: {type: uniform, mean: 1.0, std: 0.125}   # U[0.783, 1.217] kg
gpc:
  order: 4                   # on this narrow family the surrogate matches Monte Carlo (19 of 19 terminal statistics)
  n_points: 8                # Legendre roots
  rule: roots
  quadrature_points: 8       # Gauss-Legendre points of E|tau_1 qdot_1|
task:
  q0: [-pi, 0]
  qf: [0, 0]
  t_f: {free: true, initial: 5.0, lower: 2.0, upper: 8.0}
trajectory:
  degree: 5
  n_ctrl: 16
  n_nodes: 101               # 81 nodes gave a transcription error of 1.3e-3 rad
transcription:
  tolerance: 1.0e-3
objective:
  # J_S4 = int E|tau_1 qdot_1| dt [J], the true expectation of the surrogate on a Gauss rule; the mean terminal
  # state is a hard constraint (J_S1 = 0), so a J_S1 weight would not change the plan.
  terms: {power: 1.0}
terminal:
  hard_mean: true            # E[q2(t_f)] = 0, E[qdot2(t_f)] = 0
  error: q_qdot              # e = (q2, qdot2)(t_f) - (0, 0)
  variance_max: 0.01         # Eq. (56): Var[q2(t_f)] + Var[qdot2(t_f)] <= 0.01
constraints:
  alpha: 1.0
  torque: {lower: [-10, -.inf], upper: [10, .inf]}   # on mu +/- sigma of the uncertain tau_1
solver:
  # Warm start from the deterministic plan, then continuation in the spread (25 %, 50 %, 75 % of the points'
  # distance from 1 kg) as a feasibility phase (J_S2 under the hard mean, no variance bound), then J_S4 under
  # Eq. (56) at the full spread. Straight from the deterministic plan the bounded problem was locally infeasible.
  warm_start: double_pendulum_hybrid_power_narrow_deterministic.yaml
  continuation: [0.25, 0.5, 0.75]
  max_iter: 1500
