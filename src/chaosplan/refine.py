"""Keeping a plan's promises between the NLP's nodes, and saying what sets its optimum.

The NLP imposes its constraints at its time nodes (joint and velocity limits of inverse
plans, and forward plans' torques, on spline control points: by the convex hull those hold
everywhere). The evaluation (:mod:`chaosplan.evaluation`) measures every claim on a dense
grid with Pinocchio and coal. :func:`dense_breaks` lists the hard constraints broken there
by more than :data:`DENSE_TOL`; :func:`tightened` backs the NLP's bound of each off by
:data:`SAFETY` times its excess (per joint, collision pair or half-space frame,
:class:`~chaosplan.terms.backoff.Backoffs`), and :func:`chaosplan.runner.run_scenario`
solves again from the plan, at most :data:`REFINE_ROUNDS` times. The claims themselves
never move: the dense grid is always checked against the configured bounds.

:func:`active_constraints` reads IPOPT's multipliers of the final solve: a constraint
group with non-zero multipliers is what holds the optimum (for a time-optimal plan, what
sets ``t_f``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from chaosplan.terms.backoff import Backoffs
from chaosplan.transcription import STATE_VARIABLES

#: Refinement solves after the first one, at most.
REFINE_ROUNDS = 4
#: If the back-offs do not converge in REFINE_ROUNDS, the nodes are doubled (and the back-offs start again) this often.
MAX_NODE_DOUBLINGS = 1
#: A hard constraint broken on the dense grid by more than this (in its unit: N m, m, rad, rad/s) is refined, and
#: fails the run if it still is after the last round. The NLP's own constraint tolerance is far below it.
DENSE_TOL = 1e-6
#: A bound is backed off by SAFETY times the excess measured on the dense grid (the next plan's own
#: between-node excess is about the same again; a factor above 1 converges from the safe side).
SAFETY = 1.5
#: The dense grid has at least this many times, whatever grid the run writes (``n_grid``).
MIN_DENSE_GRID = 401
#: ... and at least this many times per node interval. 4 missed a torque peak between its times: an xArm7
#: time-optimal plan held its bound on the 401-point grid and broke it by 1.5e-3 N m on a 1001-point one; a
#: sampled maximum misses the true one by about f'' h^2 / 8, 16x less at a quarter of the spacing.
POINTS_PER_INTERVAL = 16
#: A collision pair broken on the dense grid by more than this [m], or by more than the collision margin itself, passes
#: through its obstacle between the nodes (a UR5 plan's wrist: 8 cm through a 4 cm sphere); backing the bound off at
#: the nodes does not move the path out (the back-off made that NLP infeasible at its first node).
DEEP_COLLISION = 0.005
#: The unit of each group's margin, for messages.
UNITS = {"torque_upper": "N m", "torque_lower": "N m", "joint_limits": "rad", "velocity_limits": "rad/s", "collision": "m"}
#: Where each group is in its place's name.
WHAT = {"torque": "joint", "torque_upper": "joint", "torque_lower": "joint", "joint_limits": "joint", "velocity_limits": "joint",
        "collision": "pair"}


def dense_grid_size(n_grid: int, n_nodes: int) -> int:
    """The dense grid of the check: at least :data:`MIN_DENSE_GRID` times and :data:`POINTS_PER_INTERVAL` per node interval, with the run's own
    ``n_grid`` times among its own (``m (n_grid - 1) + 1``), so no margin the run writes is below the checked one."""
    need = max(MIN_DENSE_GRID, POINTS_PER_INTERVAL * (int(n_nodes) - 1) + 1)
    gaps = max(int(n_grid) - 1, 1)
    return -(-(need - 1) // gaps) * gaps + 1


def unit(group: str) -> str:
    """The unit of a group's margin (half-spaces: m)."""
    return UNITS.get(group, "m")


def dense_breaks(places: dict[str, list[dict[str, Any]]], tol: float = DENSE_TOL) -> list[dict[str, Any]]:
    """Every joint, pair and frame of a hard constraint broken on the dense grid by more than ``tol``.

    Args:
        places: :attr:`chaosplan.evaluation.Evaluation.places` of the claimed margins.

    Returns:
        ``{constraint, name, margin, t}`` per broken entry, worst first.
    """
    out = [{"constraint": group, **p} for group, entries in places.items() for p in entries if p["margin"] < -tol]
    return sorted(out, key=lambda b: b["margin"])


def passes_through(breaks: list[dict[str, Any]], collision_margin: float) -> dict[str, Any] | None:
    """The worst collision break deeper than :data:`DEEP_COLLISION` and the margin (None when there is none)."""
    depth = max(DEEP_COLLISION, float(collision_margin))
    return next((b for b in breaks if b["constraint"] == "collision" and -b["margin"] > depth), None)


def tightened(backoffs: Backoffs, breaks: list[dict[str, Any]], safety: float = SAFETY) -> Backoffs:
    """``backoffs`` with each broken entry's bound backed off by ``safety`` times its excess (plus :data:`DENSE_TOL`)."""
    for b in breaks:
        backoffs = backoffs.added(b["constraint"], b["name"], safety * -b["margin"] + DENSE_TOL)
    return backoffs


def describe_break(b: dict[str, Any]) -> str:
    """One broken entry: ``collision pair tool0|sphere by 1.3e-04 m at t = 0.213 s``."""
    group = b["constraint"]
    what = WHAT.get(group, "frame")
    return f"{group} ({what} {b['name']}) broken by {-b['margin']:.3g} {unit(group)} at t = {b['t']:.4g} s"


def hard_margins(margins: dict[str, float], places: dict[str, list[dict[str, Any]]]) -> dict[str, float]:
    """The worst dense-grid margin of every hard constraint group (the groups of ``places``)."""
    return {g: float(margins[g]) for g in places if g in margins}


#: The NLP groups that are claims of the plan (not definitions, lifts or epigraphs), by prefix.
_CLAIM_PREFIXES = ("torque", "joint_limits", "velocity_limits", "actuated_joint_limits", "actuated_velocity_limits",
                   "collision", "half_space[", "terminal")


def active_constraints(problem: Any, sol: Any, rel: float = 1e-6, state_joints: list[str] | None = None) -> list[dict[str, Any]]:
    """The constraint groups and variable bounds that hold the optimum, by IPOPT's multipliers.

    A constraint is active when its multiplier exceeds ``rel`` times the largest one (and at
    least 1e-9): IPOPT's multipliers of inactive constraints are of the order of its barrier
    parameter over the slack, far below that. Auxiliary groups (definitions, lifts,
    epigraphs) are left out, and so are variables fixed by their bounds (a transcription's
    start state: a given, not a constraint). With ``state_joints`` (the joints whose ``(q, v)`` are the state rows:
    every joint of a forward or closed-loop plan, a hybrid plan's unactuated ones), the states' bounds are the joint
    and velocity limits they are: one entry each, ``name`` ``joint_limits`` or ``velocity_limits``, ``joints`` the
    joints at their bound.

    Returns:
        ``{kind: "constraint" | "bound", name, count, weight}`` per active group or variable,
        ``count`` the active rows and ``weight`` the sum of their |multipliers|, largest first.
    """
    lam_g, lam_x = getattr(sol, "lam_g", None), getattr(sol, "lam_x", None)
    if lam_g is None or lam_x is None:
        return []
    scale = max(float(np.max(np.abs(lam_g), initial=0.0)), float(np.max(np.abs(lam_x), initial=0.0)))
    thr = max(rel * scale, 1e-9)
    out = []
    for name, sl in problem.group_slices.items():
        if not name.startswith(_CLAIM_PREFIXES) or ":definition" in name or ":epigraph" in name:
            continue
        lam = np.abs(lam_g[sl])
        n = int(np.sum(lam > thr))
        if n:
            out.append({"kind": "constraint", "name": name, "count": n, "weight": float(lam[lam > thr].sum())})
    lower, upper = problem.unpack(np.asarray(problem.lbx, dtype=float)), problem.unpack(np.asarray(problem.ubx, dtype=float))
    states: dict[str, dict[str, Any]] = {}
    for name, lam in problem.unpack(np.abs(lam_x)).items():
        if name.startswith(("sigma", "power_slack")):  # epigraph variables' own bounds (sigma >= 0) are not claims
            continue
        lam = np.where(np.asarray(lower[name]) == np.asarray(upper[name]), 0.0, np.asarray(lam))  # fixed: a given
        if state_joints and name in STATE_VARIABLES and lam.ndim == 2 and lam.shape[0] == 2 * len(state_joints):
            _add_state_bounds(states, lam, thr, state_joints)
            continue
        lam = lam.reshape(-1)
        n = int(np.sum(lam > thr))
        if n:
            out.append({"kind": "bound", "name": name, "count": n, "weight": float(lam[lam > thr].sum())})
    return sorted(out + list(states.values()), key=lambda a: -a["weight"])


def _add_state_bounds(states: dict[str, dict[str, Any]], lam: np.ndarray, thr: float, joint_names: list[str]) -> None:
    """The active bounds of a state variable's rows ``(2 nv, ...)`` (q, then v) as joint and velocity limits, summed
    into ``states`` (the nodes' and the midpoints' variables alike)."""
    nv = len(joint_names)
    for kind, rows in (("joint_limits", lam[:nv]), ("velocity_limits", lam[nv:])):
        hit = rows > thr
        if not hit.any():
            continue
        entry = states.setdefault(kind, {"kind": "bound", "name": kind, "count": 0, "weight": 0.0, "joints": []})
        entry["count"] += int(hit.sum())
        entry["weight"] += float(rows[hit].sum())
        entry["joints"] += [j for j, r in zip(joint_names, hit) if r.any() and j not in entry["joints"]]


def binding_places(group: str, places: dict[str, list[dict[str, Any]]], near: float = 1e-5) -> list[str]:
    """The joints, pairs or frames of an NLP group that sit on its bound on the dense grid (margin within ``near``),
    else the worst one."""
    key = group.removeprefix("actuated_")
    entries = places.get("torque_upper", []) + places.get("torque_lower", []) if key == "torque" else places.get(key, [])
    if not entries:
        return []
    on = [p["name"] for p in entries if abs(p["margin"]) <= near]
    return list(dict.fromkeys(on or [min(entries, key=lambda p: p["margin"])["name"]]))


def say_why(active: list[dict[str, Any]], places: dict[str, list[dict[str, Any]]], time_optimal: bool) -> str:
    """One line: what sets t_f (or holds the optimum) and where, from :func:`active_constraints`."""
    if not active:
        return "no constraint is active: the optimum is interior (set by the objective alone)"
    parts = []
    for a in active[:3]:
        if a["kind"] == "bound":
            if a.get("joints"):  # a state's bounds: the joint or velocity limits of these joints
                parts.append(f"{a['name']} of joint {', '.join(a['joints'][:3])} (the states' bounds, {a['count']} active)")
            else:
                parts.append(f"the bounds of variable {a['name']} ({a['count']} active)")
            continue
        where = binding_places(a["name"], places)
        what = WHAT.get(a["name"].removeprefix("actuated_"), "frame")
        at = f" of {what} {', '.join(where[:3])}" if where else ""
        parts.append(f"{a['name']}{at}, active at {a['count']} rows")
    head = "t_f set by " if time_optimal else "the optimum held by "
    return head + "; ".join(parts)


def _effort_excess(scn: Any, entries: list[dict[str, Any]], upper: bool) -> float:
    """How far the worst joint of a torque group is beyond its URDF effort limit (<= 0: within it) [N m]."""
    names, effort = list(scn.robot.joint_names), np.asarray(scn.robot.model.effortLimit, dtype=float)
    bound = scn.tau_upper if upper else -scn.tau_lower
    worst = -np.inf
    for p in entries:
        j = names.index(p["name"])
        if effort[j] > 0:
            worst = max(worst, (bound[j] - p["margin"]) - effort[j])  # |tau| reached, less the effort limit
    return float(worst)


def margin_notes(scn: Any, ev: Any, tol: float = DENSE_TOL) -> dict[str, str]:
    """What every claimed margin means (``result.json`` ``margin_notes``, the margin lines of ``chaosplan run``).

    ``holds``; ``on its bound`` (within :data:`DENSE_TOL`-scale of zero: an uncertain plan's Monte Carlo
    validation cannot decide it, ``chaosplan certify`` can); ``inside the safety margin`` (the configured
    margin is eaten into, the physical limit holds: a collision distance between 0 and
    ``constraints.collision.margin``, a joint or velocity inside the URDF's limit but not by
    ``constraints.joint_limit_margin`` / ``velocity_limit_margin``, a torque beyond ``constraints.torque`` but
    within the URDF's effort limit); ``physical limit broken`` (a distance below 0, a frame beyond its
    half-space, a torque beyond the effort limit, a joint beyond its URDF limit).
    """
    cons = scn.config.constraints
    insets = {"collision": float(cons.collision.margin), "joint_limits": float(cons.joint_limit_margin),
              "velocity_limits": float(cons.velocity_limit_margin)}
    out = {}
    for group, entries in ev.places.items():
        value = min((p["margin"] for p in entries), default=np.inf)
        if value > 10 * tol:
            out[group] = "holds"
        elif value >= -tol:
            statistical = scn.uncertain and (group.startswith("torque") or scn.config.formulation != "inverse")
            out[group] = "on its bound" + (" (Monte Carlo cannot decide it: chaosplan certify)" if statistical else "")
        elif group in insets:
            out[group] = "inside the safety margin" if value + insets[group] >= 0 else "physical limit broken"
        elif group.startswith("torque"):
            out[group] = ("physical limit broken" if _effort_excess(scn, entries, group == "torque_upper") > tol
                          else "inside the safety margin")
        else:
            out[group] = "physical limit broken"
    return out
