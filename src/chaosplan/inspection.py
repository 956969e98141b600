"""What a robot is, before a config is written: ``chaosplan inspect``, ``chaosplan robots --arms``, robot-data warnings.

* :func:`inspect_robot` reports a robot's joints in planning order (type, limits,
  continuous, mimic, locked), its frames with their Pinocchio types (names several
  frames share marked), its links with and without collision geometry, its total
  mass, the self-collision pairs its SRDF leaves (:func:`chaosplan.collision.self_collision_pairs`),
  the suggested end-effector frame (:func:`chaosplan.robot.suggested_end_effector_frame`)
  and the warnings of :func:`robot_warnings`; :func:`format_report` prints it.
* :func:`classify_robot` tells a fixed-base arm from a quadruped, a hand or a humanoid
  from the URDF alone (:data:`ARM_RULE`), cheaply enough to list every robot.
* :func:`robot_warnings` flags implausible robot data: one effort limit copied to
  every joint, effort limits far from what the arm's weight needs against gravity,
  missing or zero velocity or effort limits, links of mass without collision geometry.
  Warnings never change an exit status.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import pinocchio as pin

from chaosplan.errors import ConfigError, RobotError
from chaosplan.robot import (
    ERD_ALIASES,
    Robot,
    _continuous_as_revolute,
    arm_chain,
    available_robots,
    kinematic_chain,
    resolve_robot,
    suggested_end_effector_frame,
)
from chaosplan.uncertainty import kind_named

__all__ = [
    "ARM_RULE",
    "EFFORT_FAR_ABOVE",
    "EFFORT_FAR_BELOW",
    "RobotClass",
    "classify_robot",
    "format_report",
    "gravity_need",
    "inspect_robot",
    "list_robots",
    "parse_locked_joints",
    "robot_warnings",
    "scenario_notes",
    "urdf_joints",
    "urdf_link_masses",
]

#: An effort limit above this many times the worst static torque the joint needs against
#: gravity (the arm's own weight plus the known payload) is reported as far above it.
EFFORT_FAR_ABOVE = 20.0
#: An effort limit below this many times that torque (the arm cannot hold itself in some pose).
EFFORT_FAR_BELOW = 1.0
#: Joints whose worst gravity torque is below this fraction of the largest joint's are not
#: compared with their effort limit (a base yaw or a wrist roll carries almost no weight).
_LOAD_BEARING = 0.1

#: What ``chaosplan robots --arms`` counts as a fixed-base arm (docs/config.md, "Inspecting a robot").
ARM_RULE = (
    "a fixed-base arm: no floating or planar joint; every joint one coordinate (revolute, continuous, prismatic); "
    "the longest chain from the root holds at least 3 joints besides a gripper's; every other joint branches off "
    "that chain at or after the arm's last joint (a gripper's fingers, not legs, a second arm, a head or wheels)"
)

_FRAME_TYPES = {
    pin.FrameType.BODY: "body", pin.FrameType.JOINT: "joint", pin.FrameType.FIXED_JOINT: "fixed_joint",
    pin.FrameType.OP_FRAME: "op_frame", pin.FrameType.SENSOR: "sensor",
}


def _finite(x: float) -> float | None:
    """A number for JSON: None for an unbounded (infinite) or missing value."""
    return float(x) if math.isfinite(float(x)) else None


def xml_root(path: str | Path, what: str) -> ET.Element:
    """The root element of an XML file (a URDF, an SRDF); one that cannot be read or parsed is a RobotError."""
    try:
        return ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise RobotError(f"cannot read {what} {path}: {exc}") from None


def urdf_joints(urdf: Path) -> dict[str, dict[str, Any]]:
    """Every ``<joint>`` of a URDF by name: ``type``, ``mimic`` (``{joint, multiplier, offset}`` or None) and
    the ``<limit>`` attributes written (``effort``, ``velocity``, ``lower``, ``upper``: None where absent)."""
    root = xml_root(urdf, "URDF")
    out: dict[str, dict[str, Any]] = {}
    for j in root.findall("joint"):
        mimic = j.find("mimic")
        limit = j.find("limit")
        out[str(j.get("name"))] = {
            "type": j.get("type", "?"),
            "mimic": None if mimic is None else {
                "joint": mimic.get("joint"), "multiplier": float(mimic.get("multiplier", 1.0)),
                "offset": float(mimic.get("offset", 0.0))},
            "limit": {k: (None if limit is None else limit.get(k)) for k in ("effort", "velocity", "lower", "upper")},
            "child": (j.find("child").get("link") if j.find("child") is not None else None),  # type: ignore[union-attr]
        }
    return out


def urdf_link_masses(urdf: Path) -> dict[str, float]:
    """Every URDF link's ``<inertial><mass>`` [kg] by link name (0 without one)."""
    out: dict[str, float] = {}
    for link in ET.parse(urdf).getroot().findall("link"):
        m = link.find("inertial/mass")
        try:
            out[str(link.get("name"))] = float(m.get("value", 0.0)) if m is not None else 0.0
        except ValueError:
            out[str(link.get("name"))] = 0.0
    return out


# --------------------------------------------------------------------------- #
# Fixed-base arms
# --------------------------------------------------------------------------- #


@dataclass(frozen=True)
class RobotClass:
    """What :func:`classify_robot` found: whether it is an arm, its DOF, its suggested end effector."""

    name: str
    arm: bool
    dof: int
    end_effector: str | None
    why: str  # for a robot that is not an arm: the first rule it breaks
    gripper: tuple[str, ...] = ()  # the joints off the arm's chain (a gripper's): planned unless robot.locked_joints fixes them


def _arm_verdict(model: pin.Model, types: Sequence[str]) -> str:
    """The first part of :data:`ARM_RULE` the model breaks, or ``""`` for an arm."""
    if any(t in ("floating", "planar") for t in types):
        return "a floating or planar joint"
    if any(model.joints[j].nv != 1 for j in range(1, model.njoints)):
        return "a joint of more than one coordinate"
    arm = arm_chain(model)
    if len(arm) < 3:
        return f"{len(arm)} joint{'s' if len(arm) != 1 else ''} on its longest chain"
    chain = kinematic_chain(model)
    position = {j: i for i, j in enumerate(chain)}
    for j in range(1, model.njoints):
        if j in position:
            continue
        a = model.parents[j]
        while a not in position and a > 0:
            a = model.parents[a]
        if a == 0 or position[a] < len(arm) - 1:  # branches off before the arm's last joint: not a gripper's
            return f"joint {model.names[j]!r} branches off the main chain before its end (joint {model.names[arm[-1]]!r})"
    return ""


def classify_robot(name: str) -> RobotClass:
    """Whether a robot is a fixed-base arm (:data:`ARM_RULE`), from its URDF alone (no meshes loaded).

    Raises:
        RobotError: For a name that does not exist or a URDF Pinocchio cannot read.
    """
    urdf, _ = resolve_robot(name)
    text, _continuous = _continuous_as_revolute(urdf)
    try:
        model = pin.buildModelFromXML(text) if text is not None else pin.buildModelFromUrdf(str(urdf))
    except (ValueError, RuntimeError, OSError) as exc:
        raise RobotError(f"cannot read URDF {urdf}: {exc}") from exc
    types = [j["type"] for j in urdf_joints(urdf).values()]
    why = _arm_verdict(model, types)
    ee = suggested_end_effector_frame(model) if model.njoints > 1 else None
    arm = set(arm_chain(model)) if not why else set()
    gripper = tuple(str(model.names[j]) for j in range(1, model.njoints) if arm and j not in arm)
    return RobotClass(name=name, arm=not why, dof=int(model.nv), end_effector=ee, why=why, gripper=gripper)


def list_robots(arms_only: bool = False) -> list[str]:
    """The lines of ``chaosplan robots``: every name, arms marked with their DOF and end effector.

    Args:
        arms_only: Only the fixed-base arms (``chaosplan robots --arms``).
    """
    lines = []
    for name in available_robots():
        try:
            c = classify_robot(name)
        except RobotError as exc:
            if not arms_only:
                lines.append(f"{name}  (cannot be read: {exc})")
            continue
        if c.arm:
            grip = f" ({c.dof - len(c.gripper)} arm + {len(c.gripper)} gripper: {', '.join(c.gripper)})" if c.gripper else ""
            short = ERD_ALIASES.get(name[4:]) if name.startswith("erd:") else None
            same = f"; the file of erd:{Path(short).stem}" if short and Path(short).stem != name[4:] else ""
            lines.append(f"{name:32s} arm, {c.dof} DOF{grip}, end effector {c.end_effector}{same}")
        elif not arms_only:
            lines.append(name)
    return lines


# --------------------------------------------------------------------------- #
# Warnings
# --------------------------------------------------------------------------- #


def _configurations(model: pin.Model, samples: int, seed: int) -> np.ndarray:
    """``samples`` configurations drawn uniformly within the joint limits (unbounded: [-pi, pi]), the neutral one first."""
    lo = np.where(np.isfinite(model.lowerPositionLimit), model.lowerPositionLimit, -math.pi)
    hi = np.where(np.isfinite(model.upperPositionLimit), model.upperPositionLimit, math.pi)
    lo, hi = np.minimum(lo, hi), np.maximum(lo, hi)
    rng = np.random.default_rng(seed)
    q = lo + (hi - lo) * rng.random((samples, model.nq))
    return np.vstack([np.clip(pin.neutral(model), lo, hi), q])


def gravity_need(model: pin.Model, dynamic_parameters: np.ndarray | None = None, samples: int = 256,
                 seed: int = 0) -> np.ndarray:
    """The worst static torque [N m] each joint needs against gravity over configurations within its limits.

    ``max_q |g(q)|`` by ``pin.computeGeneralizedGravity`` over the neutral configuration and
    ``samples`` configurations drawn uniformly (seeded) within the limits.

    Args:
        model: The robot's model.
        dynamic_parameters: The 10 dynamic parameters per body of the robot to weigh
            (e.g. the nominal robot with its payloads, ``Scenario.pi_nominal``); None: the model's own.
    """
    m = model.copy()
    if dynamic_parameters is not None:
        pi = np.asarray(dynamic_parameters, dtype=float).reshape(-1, 10)
        for j in range(1, m.njoints):
            m.inertias[j] = pin.Inertia.FromDynamicParameters(pi[j - 1])
    data = m.createData()
    return np.max([np.abs(pin.computeGeneralizedGravity(m, data, q)) for q in _configurations(m, samples, seed)], axis=0)


def _limit_warnings(robot: Robot, passive: Sequence[str] = ()) -> list[str]:
    """Missing, zero or non-finite velocity and effort limits (effort: not of ``passive`` joints); one effort limit on every joint."""
    model, out = robot.model, []
    names = robot.joint_names
    for key, what, unit in (("velocityLimit", "velocity", "rad/s or m/s"), ("effortLimit", "effort", "N m or N")):
        limit = np.asarray(getattr(model, key), dtype=float)
        bad = [f"{n} ({'none' if not np.isfinite(v) else f'{v:g}'})" for n, v in zip(names, limit)
               if not (np.isfinite(v) and v > 0) and not (what == "effort" and n in passive)]
        if bad:
            out.append(f"robot {robot.name}: {'no' if len(bad) == len(names) else 'a missing or zero'} {what} limit "
                       f"[{unit}] on joint{'s' if len(bad) > 1 else ''} {', '.join(bad)}: "
                       f"the plan is not held to {'them' if len(bad) > 1 else 'it'} (set constraints.{'torque' if what == 'effort' else 'velocity_limits'} or fix the URDF)")
    effort = np.asarray(model.effortLimit, dtype=float)
    if len(effort) >= 3 and np.all(np.isfinite(effort)) and effort[0] > 0 and np.all(effort == effort[0]):
        out.append(f"robot {robot.name}: every joint has the same effort limit, {effort[0]:g} N m: likely copied, not the "
                   "actuators' (the torque bounds mean little; set constraints.torque from the data sheet)")
    return out


def _gravity_warnings(robot: Robot, dynamic_parameters: np.ndarray | None, with_payload: bool) -> list[str]:
    """Effort limits far above (> :data:`EFFORT_FAR_ABOVE` x) or below (< :data:`EFFORT_FAR_BELOW` x) the static need."""
    need = gravity_need(robot.model, dynamic_parameters)
    effort = np.asarray(robot.model.effortLimit, dtype=float)
    if not need.size or not need.max() > 0:
        return []
    weight = "the arm's weight and its payloads" if with_payload else "the arm's weight"
    needs = "need" if with_payload else "needs"
    above, below = [], []
    for name, e, g in zip(robot.joint_names, effort, need):
        if not (np.isfinite(e) and e > 0) or g < _LOAD_BEARING * need.max():
            continue
        if e > EFFORT_FAR_ABOVE * g:
            above.append(f"{name} ({e:g} N m, {e / g:.0f}x)")
        elif e < EFFORT_FAR_BELOW * g:
            below.append(f"{name} ({e:g} N m, needs {g:.3g})")
    out = []
    if above:
        out.append(f"robot {robot.name}: effort limits far above what {weight} {needs} against gravity (more than "
                   f"{EFFORT_FAR_ABOVE:g}x the worst static torque within the joint limits): {', '.join(above)}")
    if below:
        out.append(f"robot {robot.name}: effort limits below the static torque {weight} {needs} against gravity in some "
                   f"pose within the joint limits: {', '.join(below)}")
    return out


def links_without_collision(robot: Robot) -> tuple[list[str], list[str]]:
    """The robot's links (BODY frames) with collision geometry, and those without, in model order."""
    model = robot.model
    with_geom = {model.frames[go.parentFrame].name for go in robot.collision_model.geometryObjects}
    links = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
    return [n for n in links if n in with_geom], [n for n in links if n not in with_geom]


def robot_warnings(robot: Robot, dynamic_parameters: np.ndarray | None = None, with_payload: bool = False,
                   collision_needed: bool | None = None, passive: Sequence[str] = ()) -> list[str]:
    """Implausible robot data, one line each (printed as ``chaosplan: warning: ...``; never a failure).

    Args:
        robot: The loaded robot (locked joints removed).
        dynamic_parameters: The robot to weigh against gravity (``Scenario.pi_nominal``:
            the nominal robot with its payloads); None: the URDF's own bodies.
        with_payload: Whether ``dynamic_parameters`` holds payloads (said in the line).
        collision_needed: Whether a scene or self-collision uses the collision geometry
            (True: warn about moving links of mass without it; None: warn, saying they
            would be missed if one did; False: no such warning).
        passive: Joints meant to be unactuated (a hybrid plan's): no effort limit is expected of them.
    """
    out = _limit_warnings(robot, passive) + _gravity_warnings(robot, dynamic_parameters, with_payload)
    if collision_needed is not False:
        _, without = links_without_collision(robot)
        mass = urdf_link_masses(robot.urdf_path)
        moving = [f.name for f in robot.model.frames if f.type == pin.FrameType.BODY and f.parentJoint > 0
                  and f.name in without and mass.get(f.name, 0.0) > 0]
        if moving:
            cond = "the scene and self-collision checks" if collision_needed else "a scene or self-collision check would"
            out.append(f"robot {robot.name}: link{'s' if len(moving) > 1 else ''} {', '.join(moving)} "
                       f"{'have' if len(moving) > 1 else 'has'} mass but no collision geometry: {cond} "
                       f"{'do not see ' if collision_needed else 'not see '}{'them' if len(moving) > 1 else 'it'}")
    return out


# --------------------------------------------------------------------------- #
# The report
# --------------------------------------------------------------------------- #


def parse_locked_joints(text: str | None) -> dict[str, float]:
    """``--locked-joints J=V,...`` as a mapping of joint to position (rad or m).

    Raises:
        ConfigError: ``--locked-joints`` with the item that is not ``NAME=NUMBER`` (finite).
    """
    out: dict[str, float] = {}
    for item in (text or "").split(","):
        if not item.strip():
            continue
        name, sep, value = item.partition("=")
        try:
            v = float(value)
        except ValueError:
            v = math.nan
        if not sep or not name.strip() or not math.isfinite(v):
            raise ConfigError("--locked-joints", f"expected NAME=VALUE (a finite number), got {item.strip()!r}")
        out[name.strip()] = v
    return out


def _joint_rows(robot: Robot, urdf: Mapping[str, dict[str, Any]], locked: Mapping[str, float]) -> list[dict[str, Any]]:
    model = robot.model
    rows = []
    for i, name in enumerate(robot.joint_names):
        j = model.joints[model.getJointId(name)]
        rows.append({
            "name": name, "index": i, "type": urdf.get(name, {}).get("type", "?"), "pinocchio_type": j.shortname(),
            "lower": _finite(model.lowerPositionLimit[j.idx_q]), "upper": _finite(model.upperPositionLimit[j.idx_q]),
            "velocity": _finite(model.velocityLimit[j.idx_v]), "effort": _finite(model.effortLimit[j.idx_v]),
            "continuous": name in robot.continuous_joints, "mimic": urdf.get(name, {}).get("mimic"),
            "locked": False, "value": None,
        })
    for name, value in locked.items():
        u = urdf.get(name, {})
        lim = u.get("limit", {})
        rows.append({
            "name": name, "index": None, "type": u.get("type", "?"), "pinocchio_type": None,
            "lower": _finite(float(lim.get("lower") or "nan")) if lim.get("lower") else None,
            "upper": _finite(float(lim.get("upper") or "nan")) if lim.get("upper") else None,
            "velocity": _finite(float(lim["velocity"])) if lim.get("velocity") else None,
            "effort": _finite(float(lim["effort"])) if lim.get("effort") else None,
            "continuous": u.get("type") == "continuous", "mimic": u.get("mimic"), "locked": True, "value": float(value),
        })
    return rows


def _self_collision(robot: Robot) -> dict[str, Any]:
    import warnings

    from chaosplan.collision import self_collision_pairs
    from chaosplan.robot import find_srdf

    srdf = find_srdf(robot.urdf_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = self_collision_pairs(robot.model, robot.collision_model, srdf)
    return {"rule": sc.rule, "srdf": sc.srdf, "n_candidates": sc.n_candidates, "pairs": [list(p) for p in sc.kept],
            "n_dropped_srdf": len(sc.dropped_srdf), "n_dropped_adjacent": len(sc.dropped_adjacent)}


def inspect_robot(name: str, locked_joints: Mapping[str, float] | None = None) -> dict[str, Any]:
    """``chaosplan inspect``'s report of a robot as one JSON-ready mapping (docs/outputs.md, "chaosplan inspect --json").

    Args:
        name: As ``robot.urdf`` takes it: ``erd:NAME``, a project robot, a URDF path.
        locked_joints: Joints locked at a position (``robot.locked_joints``), left out of the planned ones.

    Raises:
        RobotError: For a robot that does not exist or cannot be loaded, or a locked joint that does not exist.
    """
    from chaosplan.robot import load_robot

    locked = dict(locked_joints or {})
    robot = load_robot(name, locked_joints=locked)
    model = robot.model
    urdf = urdf_joints(robot.urdf_path)
    counts: dict[str, int] = {}
    for f in model.frames:
        counts[f.name] = counts.get(f.name, 0) + 1
    with_geom, without = links_without_collision(robot)
    n_shapes = {n: 0 for n in with_geom}
    for go in robot.collision_model.geometryObjects:
        n_shapes[model.frames[go.parentFrame].name] += 1
    cls = classify_robot(name)
    return {
        "robot": name, "urdf": str(robot.urdf_path), "dof": int(model.nv), "fixed_base_arm": cls.arm,
        "not_an_arm_because": cls.why or None,
        "joints": _joint_rows(robot, urdf, locked),
        "frames": [{"name": f.name, "type": _FRAME_TYPES.get(f.type, str(f.type)), "parent_joint": str(model.names[f.parentJoint]),
                    "shared": counts[f.name] > 1} for f in model.frames],
        "links": {"with_collision": [{"name": n, "shapes": n_shapes[n]} for n in with_geom], "without_collision": without},
        "total_mass": float(sum(model.inertias[j].mass for j in range(model.njoints))),  # the base's links too
        "moving_mass": float(pin.computeTotalMass(model)),
        "self_collision": _self_collision(robot),
        "arm_chain": [str(model.names[j]) for j in arm_chain(model)],
        "suggested_end_effector_frame": suggested_end_effector_frame(model),
        "warnings": robot_warnings(robot),
    }


def _limit_text(x: float | None, fmt: str = ".4g") -> str:
    return "-" if x is None else format(x, fmt)


def format_report(rep: Mapping[str, Any]) -> str:
    """The readable text of :func:`inspect_robot`'s report (what ``chaosplan inspect`` prints)."""
    lines = [f"robot {rep['robot']}: {rep['urdf']}",
             f"  {rep['dof']} planned joints, total mass {rep['total_mass']:.4g} kg ({rep['moving_mass']:.4g} kg moving); "
             + ("a fixed-base arm" if rep["fixed_base_arm"] else f"not a fixed-base arm ({rep['not_an_arm_because']})"),
             f"  suggested end-effector frame: {rep['suggested_end_effector_frame']} "
             f"(at the end of the chain {' > '.join(rep['arm_chain'])})", "",
             "joints in planning order (task.q0, task.qf, per-joint lists; '-': none given, unbounded):",
             f"  {'#':>2} {'name':24s} {'type':10s} {'lower':>9s} {'upper':>9s} {'velocity':>9s} {'effort':>9s}  notes"]
    for j in rep["joints"]:
        notes = [n for n, on in (("continuous", j["continuous"]), (f"mimics {j['mimic']['joint']}" if j["mimic"] else "", j["mimic"]),
                                 (f"locked at {j['value']:g}" if j["locked"] else "", j["locked"])) if on]
        idx = "-" if j["index"] is None else str(j["index"])
        lines.append(f"  {idx:>2} {j['name']:24s} {j['type']:10s} {_limit_text(j['lower']):>9s} {_limit_text(j['upper']):>9s} "
                     f"{_limit_text(j['velocity']):>9s} {_limit_text(j['effort']):>9s}  {', '.join(notes)}")
    lines += ["", "frames (name, Pinocchio type, joint; * a name several frames share: alone it means the link (body) frame, TYPE:NAME another, e.g. fixed_joint:NAME):"]
    for f in rep["frames"]:
        lines.append(f"  {'*' if f['shared'] else ' '} {f['name']:36s} {f['type']:12s} on {f['parent_joint']}")
    links = rep["links"]
    lines += ["", f"links with collision geometry ({len(links['with_collision'])}): "
              + ", ".join(f"{x['name']} ({x['shapes']})" for x in links["with_collision"]),
              f"links without ({len(links['without_collision'])}): {', '.join(links['without_collision']) or '(none)'}"]
    sc = rep["self_collision"]
    src = f"SRDF {sc['srdf']}" if sc["srdf"] else "no SRDF: every pair but adjacent links"
    lines += ["", f"self-collision pairs ({src}): {len(sc['pairs'])} of {sc['n_candidates']} candidates kept"]
    lines += [f"  {a} -- {b}" for a, b in sc["pairs"]]
    lines += ["", f"warnings ({len(rep['warnings'])}):"] + [f"  {w}" for w in rep["warnings"]] if rep["warnings"] else ["", "warnings: none"]
    return "\n".join(lines)


def default_frame_notes(cfg: Any, robot_name: str, frame: str) -> list[str]:
    """One line per payload (or wrench) whose frame the config omits: it is at ``frame``, the suggested end effector."""
    def where(what: str) -> str:
        return f"the {what} is at {frame}, the suggested end-effector frame (chaosplan inspect {robot_name})"
    out = [f"robot.payloads[{i}]: no frame given: {where('payload')}"
           for i, p in enumerate(cfg.robot.payloads) if isinstance(p, Mapping) and "frame" not in p]
    out += [f"uncertainty.parameters[{i}]: no frame given: {where('wrench' if p.get('kind') == 'external_wrench' else 'payload')}"
            for i, p in enumerate(cfg.uncertainty.parameters)
            if isinstance(p, Mapping) and kind_named(p.get("kind")).at_frame and "frame" not in p]
    return out


def scenario_notes(scn: Any) -> list[str]:
    """What ``run`` and ``check`` print before planning: where omitted payload frames went, and
    :func:`robot_warnings` of the scenario's robot (weighed with its nominal payloads; the
    collision-geometry warning only when obstacles or self-collision use it), as ``warning: ...``."""
    cfg = scn.config
    notes = default_frame_notes(cfg, cfg.robot.urdf, suggested_end_effector_frame(scn.robot.model))
    with_payload = bool(cfg.robot.payloads) or any(
        isinstance(p, Mapping) and kind_named(p.get("kind")).attaches_payload for p in cfg.uncertainty.parameters)
    collision = bool(scn.obstacles) or scn.self_collision is not None
    passive = [scn.robot.joint_names[int(i)] for i in scn.hybrid.unactuated] if scn.hybrid is not None else []
    warnings = robot_warnings(scn.robot, scn.pi_nominal, with_payload, collision_needed=collision, passive=passive)
    return notes + [f"warning: {w}" for w in warnings]
