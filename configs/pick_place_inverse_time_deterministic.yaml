# The deterministic twin (Eq. 18) of pick_place_inverse_time.yaml: time-optimal pick-and-place of the planar
# 2-link arm planned for the nominal payload (1 kg) with |tau| <= 10 N m; the payload distribution
# below is not planned for, only used afterwards to show what the family of robots does with this plan.
# Paper: t_f = 1.2 s (uncertain) vs 1.12 s (deterministic). Geometry as docs/design.md.
name: pick_place_inverse_time_deterministic
description: Time-optimal 2-link pick-and-place for the nominal payload of 1 kg, evaluated over U[0.134, 1.866] kg
robot:
  urdf: planar_2link
formulation: inverse
mode: deterministic        # plans for the nominal robot (payload 1 kg, the mean); the distribution is used to evaluate the plan
uncertainty:
  parameters:
    - name: payload_mass
      kind: payload
      frame: tip
      distribution: {type: uniform, mean: 1.0, std: 0.5}   # U[0.134, 1.866] kg
gpc:
  order: 2            # tau is affine in the payload mass, so order 1 would already be exact
  n_points: 9         # 3 n_b, the paper's suggested 3 n_b .. 4 n_b
  rule: roots
task:
  q0: [pi/6, pi/6]
  qf: [-pi/6, -pi/6]
  t_f: {free: true, initial: 2.5, lower: 0.3, upper: 5.0}
trajectory:
  degree: 5
  n_ctrl: 14
  n_nodes: 121
objective:
  terms: {time: 1.0}
constraints:
  alpha: 1.0
  torque: {lower: [-10, -10], upper: [10, 10]}
  # The stretched arm would sweep through (2, 0); this post rules that path out (a local
  # optimum at t_f = 1.76 s) and the elbow folds. At the folded optimum it is not active
  # (0.45 m clear): the torque bounds, not the post, set t_f in this time-optimal case.
  obstacles:
    - {name: post, shape: box, size: [0.2, 0.2, 0.4], position: [1.6, 0.0, 0.0]}
  collision: {margin: 0.0}
  # The wall the arm is mounted on is the plane x = 0 (Eq. 54: elbow and tip keep x >= 0).
  half_spaces:
    - {frames: [joint2, tip], normal: [1, 0, 0], offset: 0.0}
solver:
  # Fold the elbow early and long: the straight line passes the singular stretched arm and
  # hits the post; with this guess IPOPT needs about 50 iterations (offset [0, 1] needs 600+).
  initial_guess: {offset: [-0.5, 1.5]}
