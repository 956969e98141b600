"""``chaosplan init``: a starter config for any fixed-base arm, which runs and validates as written.

In the manner of MoveIt's setup assistant, :func:`write_starter` looks at the robot and
writes one commented YAML file: the robot with a gripper's joints locked, the joint
order and limits as comments, a start and a goal (the SRDF's named group states where
it has them, else seeded poses inside the joint limits, clear of self-collision, the
end effector above the floor, moving four or more joints), an uncertain payload at the
suggested end-effector frame sized against the arm's effort limits, a floor half-space,
one sphere beside the joint-space line, and the time-optimal inverse plan with torque
bounds on mu +/- sigma. Every key written is one of the strict schema's (docs/config.md).

The checks of the ends use Pinocchio (forward kinematics, ``computeGeneralizedGravity``)
and the project's coal distances (:class:`chaosplan.collision.SignedDistance`,
:func:`chaosplan.collision.self_collision_pairs`).
"""

from __future__ import annotations

import math
import os
import re
import tempfile
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import pinocchio as pin

from chaosplan.errors import ConfigError, RobotError
from chaosplan.robot import resolve_frame

__all__ = ["StarterConfig", "gripper_joints", "group_states", "make_starter", "write_starter"]

#: The collision margin the starter writes [m] (``constraints.collision.margin``).
COLLISION_MARGIN = 0.01
#: Extra clearance [m] the ends and the start's joint-space line keep beyond the margin.
END_CLEARANCE = 0.02
#: The share of each joint's range left out at either side when poses are drawn.
RANGE_MARGIN = 0.1
#: How far [rad] a drawn pose may be from the range's middle on joints of wide (> 2 pi) or no range.
WIDE_RANGE = 2.5
#: The least change [rad or m] of a joint that counts as moved, and how many must move.
MIN_MOVE, N_MOVED = 0.3, 4
#: The share of an effort limit the heaviest payload's static torque may use at the ends and on the line.
STATIC_SHARE = 0.5
#: The payload's mean as a share of the arm's moving mass (rated payloads are about 20-30 % of it: 10-20 % of rated).
PAYLOAD_SHARE = 0.04
#: Poses drawn at most before init gives up.
MAX_DRAWS = 4000
#: Goals tried from each good drawn start.
GOALS_PER_START = 20
#: With ``--obstacle in-the-way``, drawn ends are drawn again this often while no sphere fits on the hand's path.
REDRAWS_FOR_OBSTACLE = 10


@dataclass
class StarterConfig:
    """What :func:`make_starter` chose, and the YAML text that says it.

    Attributes:
        robot: The ``robot.urdf`` name.
        text: The config's YAML text (with comments).
        q0, qf: The start and goal [rad or m], in planning order.
        locked: The locked joints and their positions.
        end_effector: The payload's and the half-space's end-effector frame.
        wrist: The wrist frame the half-space also keeps above the floor.
        floor: The half-space's offset [m] (n = z).
        payload_mean, payload_std: The uniform payload's mean and std [kg].
        sphere: The sphere's centre and radius [m], or None.
        sphere_in_the_way: The sphere is on the end effector's straight path (``--obstacle in-the-way``).
        source: Where the ends came from (``srdf:NAME`` or ``drawn``), start then goal.
        self_collision: Whether the config checks self-collision (the robot has an SRDF).
    """

    robot: str
    text: str
    q0: np.ndarray
    qf: np.ndarray
    locked: dict[str, float]
    end_effector: str
    wrist: str
    floor: float
    payload_mean: float
    payload_std: float
    sphere: tuple[tuple[float, float, float], float] | None
    source: tuple[str, str]
    self_collision: bool
    notes: list[str] = field(default_factory=list)
    sphere_in_the_way: bool = False


def group_states(srdf: str | Path | None) -> dict[str, dict[str, float]]:
    """The SRDF's ``<group_state name=... group=...>`` as ``{name: {joint: value}}`` (empty without an SRDF)."""
    if srdf is None:
        return {}
    from chaosplan.inspection import xml_root

    root = xml_root(srdf, "SRDF")
    out: dict[str, dict[str, float]] = {}
    for gs in root.findall("group_state"):
        values = {}
        for j in gs.findall("joint"):
            try:
                values[str(j.get("name"))] = float(str(j.get("value")).split()[0])
            except ValueError:
                continue
        out[str(gs.get("name"))] = values
    return out


def gripper_joints(model: pin.Model) -> dict[str, float]:
    """The joints off the arm's chain (a gripper's fingers, jaw), each at a position inside its limits.

    A joint of one coordinate that :func:`chaosplan.robot.arm_chain` leaves out is a
    gripper's; it is locked at 0 where 0 lies strictly inside its limits, else at the middle.
    """
    from chaosplan.robot import arm_chain

    arm = set(arm_chain(model))
    out = {}
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if j in arm or jm.nq != 1:
            continue
        lo, hi = float(model.lowerPositionLimit[jm.idx_q]), float(model.upperPositionLimit[jm.idx_q])
        value = 0.0 if not (np.isfinite(lo) and np.isfinite(hi)) or lo < 0.0 < hi else 0.5 * (lo + hi)
        out[str(model.names[j])] = round(value, 4)
    return out


def _wrist_frame(model: pin.Model) -> str:
    """The link frame of the arm's last joint but one (UR: wrist_2_link), or of the last joint if the chain is short."""
    from chaosplan.robot import arm_chain, frame_key

    chain = arm_chain(model)
    joint = chain[-2] if len(chain) >= 2 else chain[-1]
    bodies = [i for i, f in enumerate(model.frames) if f.type == pin.FrameType.BODY and f.parentJoint == joint]
    return frame_key(model, bodies[0] if bodies else len(model.frames) - 1)


class _Poses:
    """Checks of a pose: joint limits, self-collision (coal), the floor, static torque (Pinocchio)."""

    def __init__(self, robot, ee: str, wrist: str, floor: float, self_pairs: Sequence[tuple[str, str]]) -> None:
        from chaosplan.collision import SignedDistance

        self.model = robot.model
        self.data = self.model.createData()
        self.frames = [resolve_frame(self.model, ee), resolve_frame(self.model, wrist)]
        self.ee = self.frames[0]
        self.floor = floor
        # The meshes as they are, not their convex hulls (which overlap across an elbow): separation distances
        self.sd = SignedDistance(self.model, robot.collision_model, [], robot_geometries=[], self_pairs=self_pairs,
                                 convex_hull_meshes=False) if self_pairs else None
        lo, hi = self.model.lowerPositionLimit.copy(), self.model.upperPositionLimit.copy()
        lo[~np.isfinite(lo) | (lo < -1e10)], hi[~np.isfinite(hi) | (hi > 1e10)] = -np.inf, np.inf
        self._bounds(lo, hi)
        self.effort = np.asarray(self.model.effortLimit, dtype=float)

    def _bounds(self, lo: np.ndarray, hi: np.ndarray) -> None:
        """The box poses are drawn in: the limits less :data:`RANGE_MARGIN`; wide ranges within :data:`WIDE_RANGE` of 0."""
        finite = np.isfinite(lo) & np.isfinite(hi)
        lo_f, hi_f = np.where(finite, lo, -1.0), np.where(finite, hi, 1.0)
        wide = ~finite | (hi_f - lo_f > 2 * math.pi)
        mid = np.where(wide, np.clip(0.0, lo, hi), 0.5 * (lo_f + hi_f))
        lo_m = np.where(wide, mid - WIDE_RANGE, lo_f + RANGE_MARGIN * (hi_f - lo_f))
        hi_m = np.where(wide, mid + WIDE_RANGE, hi_f - RANGE_MARGIN * (hi_f - lo_f))
        self.lo = np.maximum(lo_m, lo + RANGE_MARGIN * 0.5)
        self.hi = np.minimum(hi_m, hi - RANGE_MARGIN * 0.5)

    def heights(self, q: np.ndarray) -> np.ndarray:
        """The z [m] of the end-effector and wrist frames."""
        pin.framesForwardKinematics(self.model, self.data, q)
        return np.array([self.data.oMf[f].translation[2] for f in self.frames])

    def self_clearance(self, q: np.ndarray) -> float:
        """The least signed distance [m] of the self-collision pairs (inf without pairs)."""
        return float(np.min(self.sd.distances(q))) if self.sd is not None else math.inf

    def gravity(self, q: np.ndarray, mass: float = 0.0) -> np.ndarray:
        """The static torque [N m] at ``q`` with a point mass ``mass`` [kg] at the end-effector frame."""
        m = self.model.copy()
        if mass > 0:
            f = m.frames[self.ee]
            m.inertias[f.parentJoint] += pin.Inertia(mass, f.placement.translation, np.zeros((3, 3)))
        return pin.computeGeneralizedGravity(m, m.createData(), q)

    def problem(self, q: np.ndarray) -> str:
        """Why ``q`` is not a good end (``""`` when it is)."""
        if np.any(q < self.lo - 1e-9) or np.any(q > self.hi + 1e-9):
            return "outside the joint limits less their margin"
        if np.any(self.heights(q) < self.floor + END_CLEARANCE):
            return "the end effector or wrist too near the floor"
        if self.self_clearance(q) < COLLISION_MARGIN:
            return "in self-collision (or within the margin)"
        ok = np.isfinite(self.effort) & (self.effort > 0)
        if np.any(np.abs(self.gravity(q))[ok] > STATIC_SHARE * self.effort[ok]):
            return "needs more than half an effort limit against gravity"
        return ""


def _line(q0: np.ndarray, qf: np.ndarray, n: int = 15) -> list[np.ndarray]:
    return [q0 + s * (qf - q0) for s in np.linspace(0.0, 1.0, n)]


def _line_ok(poses: _Poses, q0: np.ndarray, qf: np.ndarray) -> bool:
    """The joint-space line (the solver's start) clear of self-collision and above the floor."""
    for q in _line(q0, qf)[1:-1]:
        if np.any(poses.heights(q) < poses.floor + END_CLEARANCE) or poses.self_clearance(q) < COLLISION_MARGIN:
            return False
    return True


def _n_needed(nv: int) -> int:
    return min(N_MOVED, nv)


def _draw_ends(poses: _Poses, states: Mapping[str, np.ndarray], rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, tuple[str, str]]:
    """A start and a goal: SRDF states where they pass :meth:`_Poses.problem`, else drawn poses."""
    good = {k: q for k, q in states.items() if not poses.problem(q)}
    names = list(good)
    for a in names:
        for b in names:
            if a != b and np.sum(np.abs(good[a] - good[b]) >= MIN_MOVE) >= _n_needed(len(good[a])) and _line_ok(poses, good[a], good[b]):
                return good[a], good[b], (f"srdf:{a}", f"srdf:{b}")
    fixed = (names[0], good[names[0]]) if names else None
    nv = poses.model.nv
    for _ in range(MAX_DRAWS):
        q0 = fixed[1] if fixed else poses.lo + rng.random(nv) * (poses.hi - poses.lo)
        if fixed is None and poses.problem(q0):
            continue
        # Several goals per good start: where most of the box is in self-collision (an arm beside a torso) a good
        # start is the rare draw, and a goal a step from it is the likelier one
        for _ in range(1 if fixed else GOALS_PER_START):
            step = rng.uniform(0.5, 1.2, nv) * rng.choice([-1.0, 1.0], nv)
            qf = np.clip(q0 + step, poses.lo, poses.hi)
            if np.sum(np.abs(qf - q0) >= MIN_MOVE) < _n_needed(nv) or poses.problem(qf) or not _line_ok(poses, q0, qf):
                continue
            return q0, qf, ((f"srdf:{fixed[0]}" if fixed else "drawn"), "drawn")
    raise RobotError(f"init: no start and goal found in {MAX_DRAWS} draws inside the joint limits, clear of self-collision "
                     "and above the floor (try --seed, or --locked-joints)")


def _payload(poses: _Poses, q0: np.ndarray, qf: np.ndarray) -> tuple[float, float]:
    """A uniform payload's mean and std [kg]: about :data:`PAYLOAD_SHARE` of the moving mass, its heaviest
    robot's static torque within :data:`STATIC_SHARE` of the effort limits at the ends and on the line."""
    mean = PAYLOAD_SHARE * float(pin.computeTotalMass(poses.model))
    ok = np.isfinite(poses.effort) & (poses.effort > 0)
    for _ in range(40):
        heaviest = mean * (1.0 + math.sqrt(3.0) / 4.0)  # the top of U(mean, std = mean / 4)
        if all(np.all(np.abs(poses.gravity(q, heaviest))[ok] <= STATIC_SHARE * poses.effort[ok]) for q in _line(q0, qf, 7)):
            break
        mean *= 0.7
    mean = float(f"{mean:.2g}")
    return mean, float(f"{mean / 4:.2g}")


def _sphere(robot, poses: _Poses, q0: np.ndarray, qf: np.ndarray, reach: float,
            in_the_way: bool = False) -> tuple[tuple[float, float, float], float] | None:
    """A sphere beside the end effector's path along the joint-space line, clear of the robot there by a few cm;
    ``in_the_way``: on that path (the line passes through it, the ends clear of it), so the plan must go around it."""
    from chaosplan.collision import SignedDistance, obstacles_from_config

    radius = float(f"{np.clip(0.08 * reach, 0.02, 0.08):.2g}")
    if in_the_way:
        # Centred on the path of the end-effector frame, else of the wrist's (a tool frame between open fingers
        # has no shape of its own: the line would only graze a sphere there); the line must pass well inside it
        for frame in poses.frames:
            for frac in (0.5, 0.4, 0.6, 0.3, 0.7):
                pin.framesForwardKinematics(poses.model, poses.data, q0 + frac * (qf - q0))
                c = np.round(poses.data.oMf[frame].translation, 3)
                for r in (radius, 0.75 * radius, 0.5 * radius):
                    r = float(f"{r:.2g}")
                    if c[2] - r < poses.floor + END_CLEARANCE:
                        continue
                    obs = obstacles_from_config([{"name": "sphere", "shape": "sphere", "radius": r, "position": c.tolist()}])
                    sd = SignedDistance(poses.model, robot.collision_model, obs)
                    ends = min(float(np.min(sd.distances(q))) for q in (q0, qf))
                    if ends >= COLLISION_MARGIN + 0.02 and min(float(np.min(sd.distances(q))) for q in _line(q0, qf, 21)) < -0.25 * r:
                        return (float(c[0]), float(c[1]), float(c[2])), r
        return None
    pts = []
    for q in _line(q0, qf, 3):
        pin.framesForwardKinematics(poses.model, poses.data, q)
        pts.append(poses.data.oMf[poses.ee].translation.copy())
    chord = pts[2] - pts[0]
    side = np.cross(chord, [0.0, 0.0, 1.0])
    side = side / np.linalg.norm(side) if np.linalg.norm(side) > 1e-6 else np.array([1.0, 0.0, 0.0])
    best = None
    for d in (0.10, 0.15, 0.2, 0.3):
        for u in (side, -side, np.array([0.0, 0.0, 1.0])):
            c = np.round(pts[1] + d * reach * u, 3)
            if c[2] - radius < poses.floor + END_CLEARANCE:
                continue
            obs = obstacles_from_config([{"name": "sphere", "shape": "sphere", "radius": radius, "position": c.tolist()}])
            sd = SignedDistance(poses.model, robot.collision_model, obs)
            clear = min(float(np.min(sd.distances(q))) for q in _line(q0, qf, 21))
            ends = min(float(np.min(sd.distances(q))) for q in (q0, qf))
            if clear >= COLLISION_MARGIN + 0.03 and ends >= COLLISION_MARGIN + 0.05 and (best is None or clear < best[0]):
                best = (clear, (float(c[0]), float(c[1]), float(c[2])))
        if best is not None:
            return best[1], radius
    return None


def _reach(model: pin.Model, ee: int) -> float:
    """The arm's length [m]: the joints' and the end effector's offsets along the chain, summed."""
    from chaosplan.robot import arm_chain

    length = sum(float(np.linalg.norm(model.jointPlacements[j].translation)) for j in arm_chain(model)[1:])
    return max(0.1, length + float(np.linalg.norm(model.frames[ee].placement.translation)))


def _floor(model: pin.Model, ee: int, reach: float) -> float:
    """The floor half-space's offset [m] (n = z): 5 cm (a tenth of the reach for small arms) above the base of an
    arm that stands on it; for an arm that hangs (its hand at the neutral pose more than 0.3 reach below its first
    joint: a humanoid's arm, a drone's), a quarter reach below the hanging hand."""
    from chaosplan.robot import arm_chain

    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    z_first, z_ee = float(data.oMi[arm_chain(model)[0]].translation[2]), float(data.oMf[ee].translation[2])
    if z_ee < z_first - 0.3 * reach:
        return float(f"{z_ee - 0.25 * reach:.2g}")
    return float(f"{min(0.05, 0.1 * reach):.2g}")


def _num(x: float) -> str:
    return f"{x:.4f}".rstrip("0").rstrip(".") if abs(x) >= 1e-4 else "0.0"


def _vec(xs: Sequence[float]) -> str:
    return "[" + ", ".join(_num(float(x)) for x in xs) + "]"


def _joint_comments(robot, locked: Mapping[str, float]) -> list[str]:
    model = robot.model
    lines = ["# Joints in planning order (the order of task.q0, task.qf and every per-joint list):",
             "#   index name: position limits [rad or m], velocity limit [rad/s or m/s], effort limit [N m or N]"]
    for i, name in enumerate(robot.joint_names):
        j = model.joints[model.getJointId(name)]
        lo, hi = model.lowerPositionLimit[j.idx_q], model.upperPositionLimit[j.idx_q]
        rng = "continuous (no position limits)" if name in robot.continuous_joints else f"[{lo:.4g}, {hi:.4g}]"
        lines.append(f"#   {i} {name}: {rng}, {model.velocityLimit[j.idx_v]:.4g}, {model.effortLimit[j.idx_v]:.4g}")
    lines += [f"#   locked: {name} at {value:g}" for name, value in locked.items()]
    return lines


def _t_f(model: pin.Model, q0: np.ndarray, qf: np.ndarray) -> tuple[float, float, float]:
    """t_f's initial guess, lower and upper bound [s]: the minimum-jerk line at the velocity limits, times 2."""
    v = np.asarray(model.velocityLimit, dtype=float)
    v = np.where(np.isfinite(v) & (v > 0), v, 1.0)
    t_min = float(np.max(1.875 * np.abs(qf - q0) / v))
    initial = float(f"{max(0.5, 2.0 * t_min):.2g}")
    return initial, 0.05, float(f"{max(5.0, 10.0 * initial):.2g}")


def _render(s: StarterConfig, robot, mode: str, t_f: tuple[float, float, float], n_pairs: int, seed: int) -> str:
    """The starter's YAML text: every key a user is likely to change, with what it does and its unit."""
    name = re.sub(r"[^A-Za-z0-9_]+", "_", s.robot.split(":")[-1]).strip("_") or "arm"
    L = [f"# Starter config written by `chaosplan init {s.robot}` (seed {seed}): a time-optimal move of the arm",
         "# carrying a payload of uncertain mass, around one sphere, above the floor. It runs as written:",
         "#   chaosplan check FILE; chaosplan run FILE --out DIR; chaosplan validate DIR --samples 500",
         "# Every key: docs/config.md. The robot's joints, frames and collision links: chaosplan inspect " + s.robot,
         f"name: {name}_starter{'_deterministic' if mode == 'deterministic' else ''}",
         f"description: {s.robot} time-optimal move, payload U(mean {s.payload_mean:g}, std {s.payload_std:g}) kg at {s.end_effector}",
         "robot:",
         f"  urdf: {s.robot}"]
    if s.locked:
        L += ["  # The gripper's joints are locked (removed from the plan) at a position inside their limits [rad or m];",
              "  # delete a line to plan that joint too.",
              "  locked_joints: {" + ", ".join(f"{k}: {_num(v)}" for k, v in s.locked.items()) + "}"]
    else:
        L += ["  # locked_joints: {JOINT: VALUE}   # joints to lock at a position [rad or m] (a gripper's fingers)"]
    L += _joint_comments(robot, s.locked)
    L += [f"# Suggested end-effector frame: {s.end_effector} (where the payload and the half-space go).",
          "formulation: inverse          # plan the joint path; the torques follow by inverse dynamics",
          f"mode: {mode}" + ("              # plan for every payload of the family (mu +/- alpha sigma)" if mode == "uncertain"
                              else "          # plan for the mean payload; run and validate evaluate it over the family"),
          "uncertainty:",
          "  parameters:",
          "    # A payload of uncertain mass [kg] at the end effector: uniform, mean and std in kg (support mean +/- 1.73 std).",
          "    # Sized from the arm's mass, its heaviest robot's static torque within half the effort limits at the ends.",
          f"    - {{name: payload_mass, kind: payload, frame: {s.end_effector}, distribution: {{type: uniform, mean: {s.payload_mean:g}, std: {s.payload_std:g}}}}}",
          "gpc:",
          "  order: 2                     # polynomial-chaos order (the torques are affine in the mass: 1 is exact)",
          "  rule: roots                  # collocation points: tensor roots of the Legendre polynomials (n_cp = 3)",
          "task:",
          f"  q0: {_vec(s.q0)}   # start [rad or m], {s.source[0]}",
          f"  qf: {_vec(s.qf)}   # goal [rad or m], {s.source[1]}",
          f"  # free duration [s]: initial guess (the velocity limits' bound, doubled), lower and upper bound",
          f"  t_f: {{free: true, initial: {t_f[0]:g}, lower: {t_f[1]:g}, upper: {t_f[2]:g}}}",
          "trajectory:",
          "  degree: 5                    # B-spline degree of the joint path",
          "  n_ctrl: 12                   # control points (more: a finer plan, a larger NLP)",
          "  n_nodes: 61                  # time nodes where torques and distances are constrained (odd)",
          "objective:",
          "  terms: {time: 1.0}           # minimise t_f; also effort, power, jerk (weights >= 0)",
          "constraints:",
          "  alpha: 1.0                   # torques: mu +/- alpha sigma within the bounds (default: the URDF's effort limits)",
          "  # torque: {lower: [...], upper: [...]}   # per-joint torque bounds [N m]; default +/- the URDF's effort limits",
          "  joint_limits: true           # the URDF's position limits, on the spline's control points (hold between nodes)",
          "  velocity_limits: true        # the URDF's velocity limits, likewise",
          "  joint_limit_margin: 0.0      # keep q this far inside the position limits [rad or m]",
          "  velocity_limit_margin: 0.0   # keep qdot this far inside the velocity limits [rad/s or m/s]"]
    if s.sphere is not None:
        (x, y, z), r = s.sphere
        L += ["  obstacles:                   # static obstacles [m]: box (size), sphere (radius), cylinder, capsule, mesh",
              ("    # A sphere on the end effector's path along the joint-space line from q0 to qf: the plan goes around it."
               if s.sphere_in_the_way else "    # A sphere beside the joint-space line from q0 to qf, clear of the robot there."),
              f"    - {{name: sphere, shape: sphere, radius: {r:g}, position: {_vec((x, y, z))}}}"]
    else:
        L += ["  obstacles: []                # e.g. - {name: ball, shape: sphere, radius: 0.05, position: [0.4, 0.0, 0.3]}"]
    L += [f"  collision: {{margin: {COLLISION_MARGIN:g}}}     # every robot shape at least this far [m] from every obstacle"]
    L += ["  # The robot's own shapes kept apart too (the SRDF's pairs, else every pair but adjacent links: slower;",
          f"  # {n_pairs} pairs for this robot). The ends are clear of self-collision either way.",
          f"  self_collision: {{enabled: {'true' if s.self_collision else 'false'}}}"]
    L += ["  half_spaces:",
          "    # The floor: n . p >= offset [m] for the end-effector and wrist frames' origins (z up, the robot's root at 0).",
          f"    - {{frames: [{s.end_effector}, {s.wrist}], normal: [0, 0, 1], offset: {_num(s.floor)}}}",
          "solver:",
          "  max_iter: 3000               # IPOPT's iteration limit",
          "  tol: 1.0e-8                  # IPOPT's tolerance",
          "  print_level: 0               # IPOPT's output (0-12)",
          ""]
    return "\n".join(L)


def _checked_pairs(robot, kept: Sequence[tuple[str, str]]) -> list[tuple[str, str]]:
    """The self-collision pairs the ends are checked on: those kept (SRDF or default rule) that are not on a joint
    and its parent (their meshes' convex hulls overlap at the joint by construction: kinova's link_1 and link_2)."""
    gm, parents = robot.collision_model, robot.model.parents

    def joint(name: str) -> int:
        return gm.geometryObjects[gm.getGeometryId(name)].parentJoint

    return [(a, b) for a, b in kept if parents[joint(a)] != joint(b) and parents[joint(b)] != joint(a)]


def make_starter(robot_name: str, mode: str = "uncertain", locked_joints: Mapping[str, float] | None = None,
                 seed: int = 0, obstacle: str = "beside") -> StarterConfig:
    """Choose a starter config for a fixed-base arm and write its text (:class:`StarterConfig`).

    Args:
        robot_name: As ``robot.urdf`` takes it (``erd:ur10``, a URDF path).
        mode: ``uncertain`` or ``deterministic``.
        locked_joints: Joints to lock instead of the gripper joints found (:func:`gripper_joints`).
        seed: Seed of the drawn poses (the same seed, the same file).
        obstacle: ``beside`` (a sphere beside the end effector's straight path: the plan may pass it) or
            ``in-the-way`` (on that path, the ends clear of it: the plan must go around it).

    Raises:
        ConfigError: For a mode that is not one of the two.
        RobotError: For a robot that cannot be loaded, is not a fixed-base arm, or has no good ends.
    """
    from chaosplan.collision import self_collision_pairs
    from chaosplan.inspection import classify_robot
    from chaosplan.robot import find_srdf, load_robot, suggested_end_effector_frame

    if mode not in ("uncertain", "deterministic"):
        raise ConfigError("--mode", f"expected uncertain or deterministic, got {mode!r}")
    if obstacle not in ("beside", "in-the-way"):
        raise ConfigError("--obstacle", f"expected beside or in-the-way, got {obstacle!r}")
    cls = classify_robot(robot_name)
    if not cls.arm:
        raise RobotError(f"init: {robot_name} is not a fixed-base arm ({cls.why}); chaosplan robots --arms lists the arms")
    full = load_robot(robot_name)
    locked = dict(locked_joints) if locked_joints is not None else gripper_joints(full.model)
    robot = load_robot(robot_name, locked_joints=locked) if locked else full
    model = robot.model
    ee, wrist = suggested_end_effector_frame(full.model), _wrist_frame(model)  # the tool frame of the whole arm
    ee_id = resolve_frame(model, ee)
    reach = _reach(model, ee_id)
    floor = _floor(model, ee_id, reach)
    srdf = find_srdf(robot.urdf_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = self_collision_pairs(model, robot.collision_model, srdf)
    pairs = _checked_pairs(robot, sc.kept)
    poses = _Poses(robot, ee, wrist, floor, pairs)
    if poses.sd is not None:  # pairs touching at the neutral pose: the hulls' overlap, not a collision
        d = poses.sd.distances(np.clip(pin.neutral(model), poses.lo, poses.hi))
        poses = _Poses(robot, ee, wrist, floor, [p for p, x in zip(pairs, d) if x > 0])
    states = {}
    for k, values in group_states(srdf).items():
        if all(n in values for n in robot.joint_names):
            states[k] = np.array([values[n] for n in robot.joint_names])
    rng = np.random.default_rng(seed)
    in_the_way = obstacle == "in-the-way"
    q0, qf, source = _draw_ends(poses, states, rng)
    sphere = _sphere(robot, poses, q0, qf, reach, in_the_way)
    for _ in range(REDRAWS_FOR_OBSTACLE if in_the_way else 0):  # ends too near the hand's mid-path for a sphere there
        if sphere is not None or source[1] != "drawn":
            break
        q0, qf, source = _draw_ends(poses, {}, rng)
        sphere = _sphere(robot, poses, q0, qf, reach, in_the_way)
    mean, std = _payload(poses, q0, qf)
    s = StarterConfig(robot=robot_name, text="", q0=q0, qf=qf, locked=locked, end_effector=ee, wrist=wrist, floor=floor,
                      payload_mean=mean, payload_std=std, sphere=sphere, sphere_in_the_way=in_the_way, source=source,
                      self_collision=False)
    s.text = _render(s, robot, mode, _t_f(model, q0, qf), len(sc.kept), seed)
    return s


def write_starter(robot_name: str, out: str | Path, mode: str = "uncertain", force: bool = False,
                  locked_joints: Mapping[str, float] | None = None, seed: int = 0, obstacle: str = "beside") -> StarterConfig:
    """Write :func:`make_starter`'s config to ``out`` atomically (a temporary file, then ``os.replace``).

    Raises:
        ConfigError: ``--out`` names a file that exists (without ``force``) or a folder, or cannot be written.
    """
    out = Path(out)
    if out.is_dir():
        raise ConfigError("--out", f"{out} is a folder; give a file name, e.g. {out / 'starter.yaml'}")
    if out.exists() and not force:
        raise ConfigError("--out", f"{out} exists; pass --force to overwrite it")
    s = make_starter(robot_name, mode, locked_joints, seed, obstacle)
    folder = out.parent if str(out.parent) else Path(".")
    if not folder.is_dir():
        raise ConfigError("--out", f"folder {folder} does not exist")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=folder)
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(s.text)
        os.replace(tmp, out)
    except OSError as exc:
        raise ConfigError("--out", f"cannot write {out}: {exc.strerror or exc}") from None
    return s
