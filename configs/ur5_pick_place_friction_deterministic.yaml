# The UR5 pick-and-place of ur5_pick_place.yaml (issue 25) with what a user knows least about a real
# arm beside the payload: every joint's viscous and Coulomb friction, uniform over +/- 43 % of its
# mean (units vary by tens of percent and with temperature), the three large joints' armature (the
# rotors' inertia through the gears, U(mean 0.1, std 0.03) kg m^2), and a cable pulling the tool down
# with 5 +/- 2.6 N nobody measured (external forcing): 17 random dimensions. The torques are linear in
# all 17 (the payload is a point mass at tool0; friction and armature are linear in their coefficients
# along the deterministic q(t), the cable's torque J^T f in its force), so order 1 is exact; a scrambled
# Sobol' rule of 3 n_b = 54 points (the tensor roots would be 2^17 = 131072).
# This is the deterministic twin: the nominal robot (every parameter at its mean), validated over the same family.
name: ur5_pick_place_friction_deterministic
description: Deterministic twin of ur5_pick_place_friction (the mean payload and friction); validated over the family of payload U(mean 2, std 0.5) kg and uncertain viscous and Coulomb friction on every joint armature on three and a cable's pull at the tool (17 dimensions)
robot:
  urdf: erd:ur5
formulation: inverse
mode: deterministic
uncertainty:
  parameters:
    - {name: payload_mass, kind: payload, frame: tool0, distribution: {type: uniform, mean: 2.0, std: 0.5}}
    - {name: viscous_shoulder_pan, kind: joint_friction, joint: shoulder_pan_joint, component: viscous, distribution: {type: uniform, mean: 2.0, std: 0.5}}
    - {name: coulomb_shoulder_pan, kind: joint_friction, joint: shoulder_pan_joint, component: coulomb, distribution: {type: uniform, mean: 3.0, std: 1.0}}
    - {name: viscous_shoulder_lift, kind: joint_friction, joint: shoulder_lift_joint, component: viscous, distribution: {type: uniform, mean: 2.0, std: 0.5}}
    - {name: coulomb_shoulder_lift, kind: joint_friction, joint: shoulder_lift_joint, component: coulomb, distribution: {type: uniform, mean: 3.0, std: 1.0}}
    - {name: viscous_elbow, kind: joint_friction, joint: elbow_joint, component: viscous, distribution: {type: uniform, mean: 2.0, std: 0.5}}
    - {name: coulomb_elbow, kind: joint_friction, joint: elbow_joint, component: coulomb, distribution: {type: uniform, mean: 3.0, std: 1.0}}
    - {name: viscous_wrist_1, kind: joint_friction, joint: wrist_1_joint, component: viscous, distribution: {type: uniform, mean: 0.5, std: 0.15}}
    - {name: coulomb_wrist_1, kind: joint_friction, joint: wrist_1_joint, component: coulomb, distribution: {type: uniform, mean: 1.0, std: 0.3}}
    - {name: viscous_wrist_2, kind: joint_friction, joint: wrist_2_joint, component: viscous, distribution: {type: uniform, mean: 0.5, std: 0.15}}
    - {name: coulomb_wrist_2, kind: joint_friction, joint: wrist_2_joint, component: coulomb, distribution: {type: uniform, mean: 1.0, std: 0.3}}
    - {name: viscous_wrist_3, kind: joint_friction, joint: wrist_3_joint, component: viscous, distribution: {type: uniform, mean: 0.5, std: 0.15}}
    - {name: coulomb_wrist_3, kind: joint_friction, joint: wrist_3_joint, component: coulomb, distribution: {type: uniform, mean: 1.0, std: 0.3}}
    - {name: armature_shoulder_pan, kind: armature, joint: shoulder_pan_joint, distribution: {type: uniform, mean: 0.1, std: 0.03}}
    - {name: armature_shoulder_lift, kind: armature, joint: shoulder_lift_joint, distribution: {type: uniform, mean: 0.1, std: 0.03}}
    - {name: armature_elbow, kind: armature, joint: elbow_joint, distribution: {type: uniform, mean: 0.1, std: 0.03}}
    - {name: cable_pull, kind: external_wrench, frame: tool0, component: force, axis: [0, 0, -1], reference: world, distribution: {type: uniform, mean: 5.0, std: 1.5}}
gpc:
  order: 1
  rule: sobol
task:
  q0: [-pi/4, -pi/2, pi/2, -pi/2, -pi/2, 0.0]           # tool above the pick at (0.42, -0.27, 0.43)
  qf: [3*pi/4, -2*pi/3, 2*pi/3, -pi/2, -pi/2, pi/2]     # tool above the bin at (-0.27, 0.12, 0.38)
  t_f: {free: true, initial: 2.0, lower: 0.3, upper: 5.0}
trajectory:
  degree: 5
  n_ctrl: 12
  n_nodes: 61
objective:
  terms: {time: 1.0}
constraints:
  alpha: 1.0          # torques: mu +/- sigma within the URDF's effort limits (the default bounds)
  obstacles:
    # The crate stands where the joint-space line sweeps the wrist through it.
    - {name: crate, shape: box, size: [0.25, 0.25, 0.5], position: [0.20, 0.35, 0.25]}
    # The bin's outer wall beyond the drop point.
    - {name: bin_wall, shape: box, size: [0.02, 0.3, 0.15], position: [-0.45, 0.12, 0.075]}
  collision: {margin: 0.01}
  self_collision: {enabled: true}
  half_spaces:
    - {frames: [tool0, wrist_2_link], normal: [0, 0, 1], offset: 0.1}
