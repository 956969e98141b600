# The paper's Sec. 5.3 case (Eq. 19), deterministic twin: power-optimal swing-up of the double pendulum
# planned for the nominal robot (link 2 of 1 kg), then evaluated over the declared distribution of link 2's
# mass (margins_family), which is how the plan is shown to break the torque and terminal-variance bounds.
# Hybrid dynamics: joint 1 follows a B-spline (hard end conditions on q1, qdot1), joint 2 is passive (zero
# torque) and integrated in the NLP by Hermite-Simpson; tau_1 follows from the partitioned EOM.
# Paper: 1060 "W" at t_f = 5.66 s. chaosplan reports J_S4 as the integral of |tau_1 qdot_1| in J.
name: double_pendulum_hybrid_power_deterministic
description: Power-optimal swing-up of the double pendulum, joint 1 actuated, planned for the nominal link-2 mass of 1 kg
robot:
  urdf: double_pendulum
formulation: hybrid
mode: deterministic
hybrid:
  actuated: [joint1]        # joint2 unactuated, no passive torque
uncertainty:
  parameters:
    - name: link2_mass
      kind: link_mass        # mass changes, rotational inertia about the COM kept (docs/design.md)
      link: link2
      distribution: {type: uniform, mean: 1.0, std: 0.5}   # U[0.134, 1.866] kg
gpc:
  order: 3                   # only for the evaluation over the distribution (margins_family)
  n_points: 8
  rule: roots
  quadrature_points: 8
task:
  q0: [-pi, 0]               # hanging
  qf: [0, 0]                 # inverted
  t_f: {free: true, initial: 5.0, lower: 2.0, upper: 8.0}
trajectory:
  degree: 5
  n_ctrl: 16
  n_nodes: 81                # Hermite-Simpson nodes (plus 80 midpoints)
transcription:
  tolerance: 1.0e-3          # [rad] max |q2_NLP - q2_adaptive| (measured: 8.6e-4)
objective:
  # a J_S1 + b J_S4 (the paper's soft terminal condition): J_S1 = |E[e(t_f)]|^2 with e the unactuated
  # joint's (q2, qdot2) at t_f against (0, 0); J_S4 = int |tau_1 qdot_1| dt [J].
  terms: {terminal_error: 100.0, power: 1.0}
terminal:
  hard_mean: false
  error: q_qdot              # e(t_f) = (q2(t_f) - 0, qdot2(t_f) - 0): the unactuated joint's state
  variance_max: 0.01         # not imposed (deterministic); reported over the family as margins_family.terminal_variance
constraints:
  alpha: 1.0
  torque: {lower: [-10, -.inf], upper: [10, .inf]}   # |tau_1| <= 10 N m; joint2 is unactuated (bound unused)
solver:
  # Swing-up has many local optima (power 24.6-26.7 J at t_f 3.2-6.6 s from 18 pumping guesses tried, some
  # ending with link 2 down). The guess: q1 on the minimum-jerk line from -pi to 0 plus a pumping term
  # amplitude * sin(pi s) * sin(2 pi cycles s); q2 and qdot2 start as the passive link driven by that motion
  # (integrated, so the start is dynamically consistent). Three starts; the converged one of least objective
  # is kept (the first and best of the 18 tried: 24.59 J at t_f = 4.64 s).
  initial_guess: {amplitude: [1.5, 0], cycles: 1.5, t_f: 5.0}
  multistart:
    - {amplitude: [1.0, 0], cycles: 1.5, t_f: 4.0}
    - {amplitude: [3.0, 0], cycles: 1.0, t_f: 4.0}
  max_iter: 1500
