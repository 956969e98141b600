# The deterministic twin (Eq. 17) of pick_place_forward_effort.yaml: effort-optimal pick-and-place of the
# planar 2-link arm in t_f = 1.5 s by forward dynamics, planned for the nominal payload (1 kg) with hard
# terminal conditions q(t_f) = qf, qdot(t_f) = 0; the payload distribution below is not planned for, only
# used afterwards to show what the family of robots does with this plan (margins_family, terminal.family).
# Without the post this problem is docs/design.md's reference (101.04-101.06 (N m)^2 s; this spline, with its control points bounded: 101.26).
name: pick_place_forward_effort_deterministic
description: Effort-optimal 2-link pick-and-place by forward dynamics for the nominal payload of 1 kg, evaluated over U[0.134, 1.866] kg
robot:
  urdf: planar_2link
formulation: forward
mode: deterministic        # one state trajectory, the nominal robot's (payload 1 kg, the mean)
uncertainty:
  parameters:
    - name: payload_mass
      kind: payload
      frame: tip
      distribution: {type: uniform, mean: 1.0, std: 0.5}   # U[0.134, 1.866] kg
gpc:
  order: 4
  n_points: 15        # the family the plan is evaluated on
  rule: roots
task:
  q0: [pi/6, pi/6]
  qf: [-pi/6, -pi/6]
  t_f: 1.5
trajectory:
  degree: 5           # the torque spline; every control point free (no torque end conditions)
  n_ctrl: 16
  n_nodes: 61         # Hermite-Simpson nodes (plus the 60 midpoints)
transcription:
  tolerance: 1.0e-3   # [rad] max |q_NLP - q_adaptive| (measured: about 1.1e-4 rad)
objective:
  terms: {effort: 1.0}
terminal:
  hard_mean: true     # deterministic: q(t_f) = qf and qdot(t_f) = 0 exactly
  error: q
  frame: tip
constraints:
  alpha: 1.0
  torque: {lower: [-10, -10], upper: [10, 10]}
  # docs/design.md puts the post near (1.6, 0). The effort-optimal transfer folds the elbow so far that a post
  # there is 0.45 m clear, and the problem is mirror-symmetric (q -> -q with time reversed), so a post off
  # the axis is dodged by the mirror-image plan unless both plans sweep it. This post stands where the
  # optimal plan and its mirror image both wind the arm up before the swing (the elbow passes it just
  # after the start) and is active in the deterministic optimum (effort 101.26 -> 101.89 (N m)^2 s);
  # the uncertain twin keeps mu_q +/- alpha sigma_q clear of it. A capsule (strictly convex: the distance
  # is C^1 in q, so chaosplan gives IPOPT its curvature); its axis is vertical, so in the plane of motion
  # it is a disc of radius 0.1 m.
  obstacles:
    - {name: post, shape: capsule, radius: 0.1, length: 0.4, position: [0.75, 0.8, 0.0]}
  collision: {margin: 0.0}
  # The wall the arm is mounted on is the plane x = 0 (Eq. 54: elbow and tip keep x >= 0).
  half_spaces:
    - {frames: [joint2, tip], normal: [1, 0, 0], offset: 0.0}
solver:
  # Fold the elbow up early (as the uncertain twin): 16 iterations; from the elbow-down guess (offset [0, -1])
  # IPOPT reports the problem locally infeasible past the post.
  initial_guess: {offset: [-0.5, 1.5]}
  mu_strategy: adaptive
