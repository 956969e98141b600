# The paper's Sec. 5.3 case (Eq. 55-56): power-optimal swing-up of the double pendulum for the family of
# robots whose link 2 has an uncertain mass (uniform, mean 1 kg, std 0.5 kg: U[0.134, 1.866] kg, rotational
# inertia about its COM kept). Joint 1 follows one deterministic B-spline; joint 2 is passive and integrated
# in the NLP for every collocation point (Hermite-Simpson), tau_1 is uncertain and bounded on mu +/- sigma.
# Paper: 310 "W" at t_f = 4.46 s with terminal variance 0.0032 <= 0.01. chaosplan (README, Sec. 5.3): the converged
# plan meets the bounds for the surrogate but leaves link 2 hanging (E[q2(t_f)] = -3.02 rad); no inverting plan found.
# Feasibility (README, "Feasibility diagnosis"): minimising J_S2 under the hard mean E[(q2, qdot2)(t_f)] = 0 and
# the torque bounds, the least terminal variance found at the declared std 0.5 kg is 0.55 m^2 for the tip position
# (Monte Carlo, 200 draws; the order-7 surrogate says 0.20 on 8 roots, 0.13 on 16) and ~48 for (q2, qdot2), with
# the Monte Carlo mean of q2(t_f) at -0.3 rad: no plan inverts this family, so no bound near 0.01 is achievable and
# a hard-mean config at 1.5x the surrogate minimum (0.3 m^2) breaks in Monte Carlo (0.56 m^2). A variance <= 0.01
# is reached up to ~25 % of the spread for (q2, qdot2) (MC 0.0018) and ~50 % for the tip (0.0003 m^2).
name: double_pendulum_hybrid_power
description: Power-optimal swing-up of the double pendulum, joint 1 actuated, link-2 mass U[0.134, 1.866] kg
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
      distribution: {type: uniform, mean: 1.0, std: 0.5}   # U[0.134, 1.866] kg
gpc:
  order: 3
  n_points: 8                # 2 n_b Legendre roots (12 points made every iteration 2x slower and also failed)
  rule: roots
  quadrature_points: 8       # Gauss-Legendre points of E|tau_1 qdot_1|
task:
  q0: [-pi, 0]
  qf: [0, 0]
  t_f: {free: true, initial: 5.0, lower: 2.0, upper: 8.0}
trajectory:
  degree: 5
  n_ctrl: 16
  n_nodes: 81
transcription:
  tolerance: 1.0e-3
objective:
  # a J_S1 + b J_S4: J_S1 = |E[e(t_f)]|^2, e = (q2(t_f), qdot2(t_f)) - (0, 0); J_S4 = int E|tau_1 qdot_1| dt [J]
  terms: {terminal_error: 100.0, power: 1.0}
terminal:
  hard_mean: false           # the paper's soft terminal condition
  error: q_qdot              # the unactuated joint's position and velocity at t_f against the goal
  variance_max: 0.01         # Eq. (56): Var[q2(t_f)] + Var[qdot2(t_f)] <= 0.01
constraints:
  alpha: 1.0
  torque: {lower: [-10, -.inf], upper: [10, .inf]}
solver:
  # What was tried (README, "Sec. 5.3"): from the pumping guess alone IPOPT converged to a plan that never
  # swings link 2 up; from the deterministic plan with the full spread it ended locally infeasible (the torque
  # bound on mu + sigma). What converged: a warm start from the deterministic twin's plan (solved first), then
  # continuation in the spread of the distribution: the collocation points moved to 25 %, 50 %, 75 % and
  # 100 % of their distance from the nominal mass, each stage started from the last.
  warm_start: double_pendulum_hybrid_power_deterministic.yaml
  continuation: [0.25, 0.5, 0.75]
  max_iter: 1500
