"""Refuse the impossible before solving: the ends of the move tested against the constraints.

The start ``task.q0`` and the goal ``task.qf`` are fixed points of every plan (the
inverse plans' splines are clamped to them; forward, hybrid and closed-loop plans
start at ``q0`` and, with ``terminal.hard_mean``, end at ``qf`` in the mean). An end
that breaks a hard constraint makes the NLP infeasible whatever IPOPT does, and IPOPT
may take hundreds of iterations to say "Infeasible_Problem_Detected" without naming
the cause (issue 23). :func:`check_ends` tests them before any NLP is built:

* collision: coal's signed distance of every pair of the scenario (obstacles, scene
  links and self-collision pairs) at the end, against ``constraints.collision.margin``;
* half-spaces: every frame of every half-space, ``n . p >= offset``;
* static torque: at an end at rest (``v0`` / ``vf`` = 0) the robot is held there
  before the move starts or after it ends, with the torque of gravity
  (``pin.computeGeneralizedGravity``): for a plan made for the nominal robot, the
  nominal robot's; for an uncertain plan, every collocation point's robot, whose
  ``mu +/- alpha sigma`` must lie within the torque bounds as the NLP requires.

(The joint and velocity limits of the ends are checked where the scenario is built,
:func:`chaosplan.scenario._check_end_states`.) Each failure is a :class:`ConfigError`
at ``task.q0`` or ``task.qf`` naming the link, the obstacle or joint and the amount.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from chaosplan.collision import PAIR_SEPARATOR
from chaosplan.errors import ConfigError
from chaosplan.pce.projection import mean_std

__all__ = ["check_ends", "static_torques"]

#: Slack of the tests [m, N m]: IPOPT's own tolerance is 1e-8, an end this near a bound is not refused.
TOLERANCE = 1e-6


def _ends(scn: Any) -> list[tuple[str, np.ndarray, np.ndarray, str]]:
    """``(key, q, v, what)`` of the ends every plan holds: the start; the goal of inverse plans and of hard terminal means."""
    ends = [("task.q0", scn.q0, scn.v0, "start")]
    if scn.config.formulation == "inverse" or scn.config.terminal.hard_mean:
        ends.append(("task.qf", scn.qf, scn.vf, "goal"))
    return ends


def _link_of(scn: Any, geometry: str) -> str:
    """The link (body frame) a robot collision geometry is attached to, else the geometry's own name."""
    gm = scn.robot.collision_model
    if gm.existGeometryName(geometry):
        go = gm.geometryObjects[gm.getGeometryId(geometry)]
        return str(scn.robot.model.frames[go.parentFrame].name)
    return geometry


def _check_collision(scn: Any, key: str, q: np.ndarray, what: str) -> None:
    """Every pair's signed distance at ``q`` at least the collision margin."""
    if scn.distance is None:
        return
    margin = float(scn.config.constraints.collision.margin)
    d = np.asarray(scn.distance.distances(q), dtype=float)
    k = int(np.argmin(d))
    if d[k] >= margin - TOLERANCE:
        return
    a, b = scn.distance.pair_names[k].split(PAIR_SEPARATOR, 1)
    is_obstacle = any(o.name == b for o in scn.obstacles)
    other = f"obstacle {b}" if is_obstacle else f"link {_link_of(scn, b)} (self-collision)"
    place = f"{1e3 * -d[k]:.1f} mm inside" if d[k] < 0 else f"{1e3 * d[k]:.1f} mm from"
    state = "in collision" if d[k] < 0 else "inside the collision margin"
    raise ConfigError(key, f"link {_link_of(scn, a)} is {place} {other} (collision margin {1e3 * margin:g} mm): "
                           f"the {what} is {state}")


def _check_half_spaces(scn: Any, key: str, q: np.ndarray, what: str) -> None:
    """Every half-space frame's ``n . p - offset >= 0`` at ``q``."""
    if not scn.half_spaces:
        return
    model = scn.robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    for h in scn.half_spaces:
        for frame in h.frames:
            y = float(h.value(data.oMf[scn.robot.frame_id(frame)].translation[None])[0])
            if y < -TOLERANCE:
                raise ConfigError(key, f"frame {frame} is {1e3 * -y:.1f} mm beyond constraints.half_spaces[{h.index}] "
                                       f"(normal . p >= {h.offset:g}): the {what} breaks it")


def static_torques(scn: Any, q: np.ndarray, nominal: bool = False) -> tuple[np.ndarray, np.ndarray, str]:
    """The torques holding ``q`` at rest that the NLP bounds: ``(upper_side, lower_side, who)``, each ``(nv,)`` [N m].

    A plan made for the nominal robot: its gravity torque on both sides. An uncertain
    plan: ``mu + alpha sigma`` and ``mu - alpha sigma`` of the collocation points' gravity
    torques (the LSCM projector's moments, as the NLP's Eq. 54). ``nominal``: the nominal robot's
    whatever the mode (a forward plan's one input torque). External wrenches (``external_wrench``) take their
    share, :math:`g(q) - J^T w`; at rest friction is zero.
    """
    inertia = scn.inertia

    def holding(theta: np.ndarray) -> np.ndarray:
        model, effects = inertia.robot_at(theta)
        data = model.createData()
        g = np.array(pin.computeGeneralizedGravity(model, data, q))
        return g if effects is None else g - effects.external(model, data, q)

    if nominal or not scn.uncertain or scn.gpc is None:
        g = holding(inertia.nominal)
        return g, g, "the nominal robot"
    coll = scn.gpc.collocation
    G = [holding(theta) for theta in np.asarray(coll.physical_points)]
    mu, sd = mean_std(np.asarray(coll.projector), np.stack(G))
    alpha = float(scn.alpha)
    return mu + alpha * sd, mu - alpha * sd, f"mu +/- {alpha:g} sigma over the family"


def _check_static_torque(scn: Any, key: str, q: np.ndarray, v: np.ndarray, what: str) -> None:
    """An end at rest is held against gravity within the torque bounds (inverse and closed-loop plans: the family's)."""
    if np.any(v != 0.0) or scn.config.formulation == "hybrid":  # a hybrid plan's unactuated joints are not held
        return
    # A forward plan's input is one torque for every robot: the nominal one's
    up, lo, who = static_torques(scn, q, nominal=scn.config.formulation == "forward")
    over, under = up - scn.tau_upper, scn.tau_lower - lo
    j = int(np.argmax(np.maximum(over, under)))
    if max(over[j], under[j]) <= TOLERANCE:
        return
    name = scn.robot.joint_names[j]
    if over[j] >= under[j]:
        need, bound, side = up[j], scn.tau_upper[j], "upper"
    else:
        need, bound, side = lo[j], scn.tau_lower[j], "lower"
    raise ConfigError(key, f"joint {name} needs {need:.4g} N m against gravity to hold the {what} at rest ({who}), "
                           f"beyond its {side} torque bound {bound:.4g} N m by {abs(need - bound):.4g} N m")


def check_ends(scn: Any) -> None:
    """Refuse a start or goal that breaks a collision, half-space or static-torque constraint.

    Called at the end of :func:`chaosplan.scenario.build_scenario`, so that ``chaosplan
    check``, ``run``, ``batch`` and ``certify`` all refuse such a config before any NLP
    is built (exit status 2).

    Raises:
        ConfigError: At ``task.q0`` or ``task.qf``: the link and obstacle (or frame and
            half-space, or joint and bound) and the amount.
    """
    for key, q, v, what in _ends(scn):
        _check_collision(scn, key, q, what)
        _check_half_spaces(scn, key, q, what)
        _check_static_torque(scn, key, q, v, what)


def line_clearance(scn: Any, n: int = 41) -> list[dict[str, Any]]:
    """How near the joint-space line from ``task.q0`` to ``task.qf`` comes to each obstacle (``chaosplan check``).

    The line is the solver's default start of an inverse plan; an obstacle it passes through
    (negative ``distance``) is one the plan must go around, one it clears by more than the
    collision margin one the plan can ignore. Coal's signed distances of every robot
    geometry paired with the obstacle, at ``n`` evenly spaced points of the line.

    Returns:
        One entry per obstacle: ``obstacle``, ``distance`` [m] (least over the line),
        ``link`` (the robot link nearest it there), ``s`` (where on the line, 0 the start, 1 the goal).
    """
    if scn.distance is None or not scn.obstacles:
        return []
    names = [p.split(PAIR_SEPARATOR, 1) for p in scn.distance.pair_names]
    obstacles = [o.name for o in scn.obstacles]
    s_line = np.linspace(0.0, 1.0, n)
    d = np.array([np.asarray(scn.distance.distances(scn.q0 + s * (scn.qf - scn.q0)), dtype=float) for s in s_line])
    out = []
    for name in obstacles:
        cols = [k for k, (_, b) in enumerate(names) if b == name]
        if not cols:
            continue
        sub = d[:, cols]
        i, j = np.unravel_index(int(np.argmin(sub)), sub.shape)
        out.append({"obstacle": name, "distance": float(sub[i, j]), "link": _link_of(scn, names[cols[j]][0]), "s": float(s_line[i])})
    return out
