r"""Certified plans (``chaosplan certify``): what a plan claims for the family, checked by Monte Carlo and repaired.

A plan's claims are statements about the family of robots its config declares:
:math:`\mu \pm \alpha\sigma` of every bounded quantity inside its bound (Eq. 46, 48,
54), the terminal variance under ``terminal.variance_max`` (Eq. 56), the terminal mean
at the goal (``terminal.hard_mean``) and, with ``constraints.chance``, every constraint
holding with probability at least ``p``. The NLP imposes them on a gPC surrogate built
from a handful of collocation points, at its own time nodes. :func:`certify` checks
each against the truth and repairs what fails:

1. plan (:func:`chaosplan.runner.run_scenario`), with the evaluation grid *fine*:
   ``points_per_interval`` grid times per node interval (at least 401), so every
   bound imposed at the nodes is also checked between them;
2. validate by Monte Carlo (:func:`chaosplan.validation.validate_run`) over ``N`` fresh
   draws of the declared distribution (round ``k`` draws with seed ``seed + k``),
   replayed with Pinocchio on that grid. Each claim gets the verdict of its interval at
   confidence ``C``: ``pass`` when the pessimistic end of the interval satisfies it,
   ``fail`` when even the optimistic one does not, else ``inconclusive``;
3. for every claim that is not ``pass``, change the NLP and re-plan warm-started from
   the previous plan (a config's ``solver.warm_start`` is solved for round 0 only; its
   ``solver.continuation`` stages run again in every round, from the previous plan):

   * a bound (torque per joint, half-space offset, collision margin, joint and
     velocity limit margins, the terminal-variance bound) is tightened by the measured
     excess, the distance from the bound to the pessimistic end of its interval (the
     excess of the estimate plus the interval's half-width), times :data:`BUFFER`;
   * where a node bound holds at the nodes and breaks between them (the surrogate's
     margin on the fine grid below the NLP's node margin), the nodes are doubled
     (``trajectory.n_nodes`` to ``2 n - 1``, at most :data:`MAX_NODE_DOUBLINGS` times)
     and the bound is tightened only by the rest of the excess;
   * where a terminal statistic is off (the terminal mean off the goal, or the gPC
     terminal variance outside its Monte Carlo interval), the transcription is the error
     if the run's own check says so (its NLP states leave the adaptive replay by more than
     ``transcription.tolerance``): the nodes are doubled; otherwise the surrogate is, and
     ``gpc.order`` is raised by one and ``gpc.n_points`` with it (at most
     :data:`MAX_ORDER_RAISES` times);

4. stop when every claim passes, or after ``max_rounds`` rounds, or when a repair is
   impossible (the tightened NLP fails, a bound would close). The claims are always
   checked against the config's own bounds: each round's ``config.yaml`` holds the
   claimed values, ``config_planned.yaml`` the tightened ones the NLP solved.

Every round is a modified copy of the config (a dict rewrite, then
:func:`~chaosplan.config.parse_config`), so the formulations need nothing new.

**Chance constraints** (``constraints.chance: {probability: p, method}``) give
:math:`\alpha` from ``p``. Cantelli's one-sided inequality
:math:`P(X - \mu \ge k\sigma) \le 1 / (1 + k^2)` holds for every distribution with a
variance, so :math:`\mu + \alpha\sigma \le b` with

.. math:: \alpha = \sqrt{p / (1 - p)}

gives :math:`P(X \le b) \ge p` (:func:`chaosplan.pce.statistics.cantelli_alpha`; 4.36 for p = 0.95). ``surrogate``
takes the standardized ``p``-quantile of the first-order gPC surrogate,
:math:`\max_j \max\{(Q_p(\theta_j) - \mu_j)/\sigma_j,\ (\mu_j - Q_{1-p}(\theta_j))/\sigma_j\}`
over the parameters, by their inverse CDFs (:func:`~chaosplan.pce.statistics.surrogate_alpha`; exact for a
quantity affine in one parameter, as an inverse plan's torques are in a payload mass:
1.559 for a uniform law at p = 0.95). The probability each constraint actually holds
is measured here (the rate of draws, with its Clopper-Pearson interval) and reported
beside the target, and a rate whose interval lies below ``p`` is a claim that fails.
"""

from __future__ import annotations

import copy
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import yaml

from chaosplan.config import load_config, parse_config
from chaosplan.errors import ChaosplanError, ConfigError, PlanningError
from chaosplan.output import write_json
from chaosplan.run_writer import write_outputs
from chaosplan.runner import failed_checks, run_folder_config, run_scenario
from chaosplan.scenario import build_scenario
from chaosplan.validation import check_arguments, validate_run, write_validation

__all__ = [
    "BUFFER",
    "K_HALF_WIDTHS",
    "K_PASSING",
    "CERTIFICATE_FORMAT",
    "MAX_NODE_DOUBLINGS",
    "MAX_ORDER_RAISES",
    "Certificate",
    "certify",
    "fine_grid_size",
    "print_certificate",
]

CERTIFICATE_FORMAT = "chaosplan.certificate/1"
#: A bound is tightened by BUFFER times its measured excess where the surrogate cannot be used (:func:`_needed`).
BUFFER = 1.25
#: Where the surrogate agrees with Monte Carlo, the re-planned prediction is kept this many half-widths of the
#: claim's interval inside the claimed bound: the next round's fresh draws move the estimate by about one
#: half-width / 1.96, so it passes with probability about Phi(1.96 (K - 1)) = 97.5 %.
K_HALF_WIDTHS = 2.0
#: A claim that passes is moved (by the surrogate) only where its prediction is less than this many half-widths inside.
K_PASSING = 1.0
#: A tightening is at least this fraction of the bound's scale (so an excess of round-off still moves it).
MIN_STEP = 1e-4
#: How often the nodes may be doubled, and the gPC order raised, in one certification.
MAX_NODE_DOUBLINGS = 2
MAX_ORDER_RAISES = 2
#: Grid times per node interval of the fine grid (at least MIN_GRID times in all).
POINTS_PER_INTERVAL = 8
MIN_GRID = 401
#: The config keys certify tightens; config.yaml of a round holds the claimed (original) values of these.
_TIGHTENED = (
    ("constraints", "torque"),
    ("constraints", "collision", "margin"),
    ("constraints", "half_spaces"),
    ("constraints", "joint_limit_margin"),
    ("constraints", "velocity_limit_margin"),
    ("terminal", "variance_max"),
)


def fine_grid_size(n_nodes: int, points_per_interval: int = POINTS_PER_INTERVAL) -> int:
    """Times of the fine grid: ``m (n_nodes - 1) + 1`` with ``m >= points_per_interval`` per node interval, at least
    :data:`MIN_GRID` in all; the nodes are every m-th time of it."""
    gaps = int(n_nodes) - 1
    m = max(int(points_per_interval), -(-(MIN_GRID - 1) // gaps))
    return m * gaps + 1


# --------------------------------------------------------------------------- #
# Config dicts
# --------------------------------------------------------------------------- #
def _get(d: dict[str, Any], path: Sequence[str], default: Any = None) -> Any:
    for key in path:
        if not isinstance(d, dict) or key not in d:
            return default
        d = d[key]
    return d


def _set(d: dict[str, Any], path: Sequence[str], value: Any) -> None:
    for key in path[:-1]:
        d = d.setdefault(key, {})
    d[path[-1]] = value


def _delete(d: dict[str, Any], path: Sequence[str]) -> None:
    parent = _get(d, path[:-1])
    if isinstance(parent, dict):
        parent.pop(path[-1], None)


def _claimed(planned: dict[str, Any], claims: dict[str, Any]) -> dict[str, Any]:
    """``planned`` with every tightened key back at its claimed value: what the round is validated against."""
    out = copy.deepcopy(planned)
    for path in _TIGHTENED:
        value = _get(claims, path, _MISSING)
        if value is _MISSING:
            _delete(out, path)
        else:
            _set(out, path, copy.deepcopy(value))
    return out


_MISSING = object()


def _floats(x: Any) -> list[float]:
    return [float(v) for v in np.asarray(x, dtype=float).ravel()]


# --------------------------------------------------------------------------- #
# Claims
# --------------------------------------------------------------------------- #
def _claims(report: Any, result: dict[str, Any], chance: Any, tol: float) -> list[dict[str, Any]]:
    """Every claim of the plan with its Monte Carlo verdict (from ``validation.json``), against the claimed bounds."""
    data = report.data
    alpha = float(data["alpha"])
    out: list[dict[str, Any]] = []
    nodes = result.get("margins_nlp") or {}
    grid = result.get("margins_family") or result.get("margins") or {}
    for name, e in data["constraints"]["per_draw"].items():
        node_m, grid_m = nodes.get(name), grid.get(name)
        broken = node_m is not None and grid_m is not None and node_m >= -tol and grid_m < -tol
        rng = e.get("alpha_margin_mc_range")
        claim = {
            "name": name,
            "kind": "bound",
            "statement": f"{name}: {e['nlp_form']} within the bound on the fine grid (alpha = {alpha:.4g})",
            "nlp_form": e["nlp_form"],
            "verdict": e["verdict"],
            "margin_mc": e["alpha_margin_mc"],
            "margin_mc_range": rng,
            "margin_pessimistic": rng[0] if rng is not None else e["alpha_margin_mc"],
            "probability_measured": e["rate"],
            "probability_ci": e["rate_ci"],
            "probability_target": None,
            "probability_cantelli": alpha**2 / (1.0 + alpha**2) if "alpha sigma" in e["nlp_form"] else None,
            "worst_draw_margin": e["worst_margin"],
            "between_nodes": {"node_margin": node_m, "grid_margin": grid_m, "broken": bool(broken)},
        }
        out.append(claim)
        if chance is not None:
            p = float(chance.probability)
            lo, hi = e["rate_ci"]
            m = np.asarray(report.arrays[f"margin:{name}"], dtype=float)
            out.append({
                "name": f"chance:{name}",
                "kind": "chance",
                "statement": f"{name} holds (margin >= -{tol:g} at every grid time) with probability >= {p:g}",
                "verdict": "pass" if lo >= p else ("fail" if hi < p else "inconclusive"),
                "probability_target": p,
                "probability_measured": e["rate"],
                "probability_ci": e["rate_ci"],
                "margin_pessimistic": _chance_quantile(m, p, len(m)),
                "of": name,
            })
    for name, e in data["constraints"]["statistical"].items():
        claim = {"name": name, "kind": "statistical", "statement": e["constraint"], "verdict": e["verdict"]}
        if name == "terminal_variance":
            claim.update(bound=e["bound"], predicted=e["predicted"], mc=e["mc"], ci=e["ci"],
                         margin_pessimistic=e["bound"] - e["ci"][1],
                         surrogate_outside_interval=e["predicted"] is not None and not e["ci"][0] <= e["predicted"] <= e["ci"][1])
        else:
            claim.update(max_abs_mc=e["max_abs_mc"], mc=_floats(e["mc"]), ci_low=_floats(e["ci_low"]), ci_high=_floats(e["ci_high"]))
        out.append(claim)
    return out


def _chance_quantile(margins: np.ndarray, p: float, n: int) -> float:
    """The per-draw worst margin at the rate ``1 - p``, pessimistically: at the lower end of the level's normal interval."""
    level = max(0.0, (1.0 - p) - 1.96 * math.sqrt(p * (1.0 - p) / n))
    return float(np.quantile(margins, level))


# --------------------------------------------------------------------------- #
# Repairs
# --------------------------------------------------------------------------- #
class _Uncertifiable(Exception):
    """A claim whose repair is impossible (a bound would close, the order cannot rise)."""


def _needed(pred: float | None, est: float, pess: float | None, opt: float | None, passing: bool = False,
            gain: float = 0.0) -> tuple[float, str]:
    r"""How much further to tighten a bound whose claim is not ``pass``, and how that was measured.

    With the margins of the claim against its claimed bound (``pred`` the gPC surrogate's on the
    fine grid, ``est`` the Monte Carlo estimate, ``[pess, opt]`` its interval, ``h = est - pess``
    its half-width): where the surrogate lies inside the interval (it is not shown wrong) the
    re-planned prediction is put :data:`K_HALF_WIDTHS` half-widths inside the bound,
    :math:`\Delta = K h - m_{pred}` (free of this round's sampling error, which moves the next
    round's estimate by about h / 1.96); otherwise, or where that asks nothing, by the measured
    excess, :math:`\Delta = B \cdot (-m_{pess})` (:data:`BUFFER`). A claim that passes (``passing``) is moved
    only by the first rule, with :data:`K_PASSING`: where its next round's estimate would more likely fail than not.
    ``gain`` is the margin refined nodes give back (the part broken between the nodes): every margin moves by it.
    """
    if pess is not None and opt is not None and pred is not None and pess - 1e-9 <= pred <= opt + 1e-9:
        d = (K_PASSING if passing else K_HALF_WIDTHS) * max(est - pess, 0.0) - (pred + gain)
        if d > 0.0:
            return d, "surrogate inside the Monte Carlo interval: put K half-widths inside the bound"
    if passing:
        return 0.0, "passes"
    p = (est if pess is None else pess) + gain
    return BUFFER * max(-p, 0.0), "measured excess (Monte Carlo, pessimistic end)"


def _step(delta: float, scale: float) -> float:
    return max(delta, 0.0) + MIN_STEP * max(scale, 1e-3)


def _repairs(
    claims: list[dict[str, Any]],
    planned: dict[str, Any],
    scn: Any,
    scn_claims: Any,
    report: Any,
    result: dict[str, Any],
    state: dict[str, int],
    tol: float,
) -> list[dict[str, Any]]:
    """Change ``planned`` (in place) for every claim that is not ``pass``; the list of changes made.

    ``scn`` is the round's (planned) scenario, ``scn_claims`` the config's own.

    Raises:
        _Uncertifiable: A claim that cannot be repaired (message names it).
    """
    cfg = scn.config
    changes: list[dict[str, Any]] = []
    failing = [c for c in claims if c["verdict"] != "pass"]
    # Between the nodes: double them where a bound broken only there loses more than a quarter half-width
    # (less is cheaper to tighten away).
    def between_part(c: dict[str, Any]) -> float:
        b = c.get("between_nodes") or {}
        return float(b["node_margin"]) - float(b["grid_margin"]) if b.get("broken") else 0.0

    def half_width(c: dict[str, Any]) -> float:
        return max(float(c["margin_mc"]) - float(c["margin_pessimistic"]), 0.0) if c.get("margin_mc") is not None else 0.0

    between = [c for c in failing if c["kind"] == "bound" and between_part(c) > 0.25 * half_width(c)]
    refine = bool(between) and state["node_doublings"] < MAX_NODE_DOUBLINGS
    if refine:
        n = int(cfg.trajectory.n_nodes)
        _set(planned, ("trajectory", "n_nodes"), 2 * n - 1)
        state["node_doublings"] += 1
        changes.append({"claims": [c["name"] for c in between], "key": "trajectory.n_nodes", "from": n, "to": 2 * n - 1,
                        "how": "broken between the nodes: surrogate margin at the nodes "
                               + ", ".join(f"{c['between_nodes']['node_margin']:.3g} and on the fine grid {c['between_nodes']['grid_margin']:.3g}" for c in between)})
    surrogate_wrong = [c for c in failing if c["kind"] == "statistical" and (c["name"] == "terminal_mean" or c.get("surrogate_outside_interval"))]
    # A terminal statistic off: the transcription is the error where the run's own check says so (the NLP's states
    # leave the adaptive replay of its collocation points), then more nodes; else the surrogate, a higher order.
    transcription = (result.get("checks") or {}).get("transcription")
    if surrogate_wrong and transcription is not None and not transcription["passed"] and state["node_doublings"] < MAX_NODE_DOUBLINGS:
        if not refine:
            n = int(cfg.trajectory.n_nodes)
            _set(planned, ("trajectory", "n_nodes"), 2 * n - 1)
            state["node_doublings"] += 1
            refine = True
            changes.append({"claims": [c["name"] for c in surrogate_wrong], "key": "trajectory.n_nodes", "from": n, "to": 2 * n - 1,
                            "how": f"the transcription is the error: {transcription['detail']}"})
        surrogate_wrong = []
    raise_order = bool(surrogate_wrong)
    raised = False
    if raise_order:
        if state["order_raises"] >= MAX_ORDER_RAISES or int(cfg.gpc.order) >= 10:
            if any(c["name"] == "terminal_mean" for c in failing):
                raise _Uncertifiable(f"terminal_mean: the Monte Carlo mean of the terminal state is off the goal "
                                     f"(its interval excludes it) with gpc.order raised to {cfg.gpc.order}")
        else:
            changes.append(_raise_order(planned, scn, [c["name"] for c in failing if c["kind"] == "statistical"]))
            state["order_raises"] += 1
            raised = True
    for c in claims:
        if c["kind"] == "statistical":
            if c in failing and c["name"] == "terminal_variance" and not ((raised or refine) and c.get("surrogate_outside_interval")):  # the new surrogate first
                changes.append(_tighten_variance(planned, scn, c))
            continue
        if c["kind"] == "chance" and c not in failing:
            continue
        # refined nodes remove the part broken between them: the surrogate's margin becomes about the node margin
        gain = between_part(c) if refine and c in between else 0.0
        changes += _tighten_bound(planned, scn, scn_claims, report, result, c, gain, passing=c not in failing)
    return changes


def _raise_order(planned: dict[str, Any], scn: Any, names: list[str]) -> dict[str, Any]:
    """``gpc.order + 1`` with ``gpc.n_points`` scaled as n_b (a perfect n_p-th power for ``roots``)."""
    g = scn.config.gpc
    n_p = scn.inertia.n_params
    order = int(g.order) + 1
    n_b_old, n_b_new = math.comb(n_p + order - 1, n_p), math.comb(n_p + order, n_p)
    n_points_old = int(scn.gpc.n_cp)
    n_points = max(n_b_new, math.ceil(n_points_old * n_b_new / n_b_old))
    if g.rule == "roots":
        root = math.ceil(n_points ** (1.0 / n_p) - 1e-9)
        n_points = root**n_p
    _set(planned, ("gpc", "order"), order)
    _set(planned, ("gpc", "n_points"), n_points)
    return {"claims": names, "key": "gpc.order, gpc.n_points", "from": [int(g.order), n_points_old], "to": [order, n_points],
            "how": "the surrogate is the error (its terminal statistic outside the Monte Carlo interval, or the mean off the goal)"}


def _tighten_variance(planned: dict[str, Any], scn: Any, c: dict[str, Any]) -> dict[str, Any]:
    """``terminal.variance_max``: the surrogate K half-widths under the claimed bound, or by the measured excess."""
    current = float(scn.config.terminal.variance_max)
    pred, bound, mc, (lo, hi) = c.get("predicted"), float(c["bound"]), float(c["mc"]), c["ci"]
    target = bound - K_HALF_WIDTHS * (hi - mc)
    if pred is not None and lo <= pred <= hi and pred > target:
        new = min(current, float(pred)) - float(pred) + target
        how = "surrogate inside the Monte Carlo interval: put K half-widths under the bound"
    else:
        start = min(current, float(pred)) if pred is not None else current
        new = start - BUFFER * max(hi - bound, 0.0)
        how = "measured excess (Monte Carlo, upper end of the interval)"
    new -= MIN_STEP * bound
    if new <= 0.0:
        raise _Uncertifiable(f"terminal_variance: Monte Carlo {mc:.4g} [{lo:.4g}, {hi:.4g}] against the bound {bound:g}; "
                             f"the tightened bound would be {new:.3g} <= 0")
    _set(planned, ("terminal", "variance_max"), new)
    return {"claims": ["terminal_variance"], "key": "terminal.variance_max", "from": current, "to": new, "how": how}


def _tighten_bound(planned: dict[str, Any], scn: Any, scn_claims: Any, report: Any, result: dict[str, Any],
                   c: dict[str, Any], gain: float, passing: bool = False) -> list[dict[str, Any]]:
    """Tighten the NLP's form of the per-draw constraint of claim ``c`` (``gain``: margin the refined nodes give back).

    A claim that passes (``passing``) is tightened only where its surrogate is less than K half-widths inside
    (:func:`_needed`); none of it is returned then.
    """
    name = c.get("of", c["name"])
    cons, claimed = scn.config.constraints, scn_claims.config.constraints
    if name in ("torque_upper", "torque_lower"):
        change = _tighten_torque(planned, scn, report, result, c, name, gain, passing)
        return [change] if change is not None else []
    if name.startswith("half_space["):
        i = int(name[len("half_space["):name.index("]")])
        old, shift, scale, key = float(cons.half_spaces[i].offset), float(cons.half_spaces[i].offset - claimed.half_spaces[i].offset), 1.0, f"constraints.half_spaces[{i}].offset"
    elif name == "collision":
        old, shift, scale, key = float(cons.collision.margin), float(cons.collision.margin - claimed.collision.margin), 0.1, "constraints.collision.margin"
    elif name in ("joint_limits", "velocity_limits"):
        attr = "joint_limit_margin" if name == "joint_limits" else "velocity_limit_margin"
        old, key = float(getattr(cons, attr)), f"constraints.{attr}"
        shift, scale = old - float(getattr(claimed, attr)), 1.0
    else:
        raise _Uncertifiable(f"{c['name']}: no repair known for this constraint")
    delta, how = _delta_of(c, result, name, shift, gain, passing)
    if passing and delta <= MIN_STEP * scale:
        return []
    new = old + _step(delta, scale)
    if name.startswith("half_space["):
        hs = _get(planned, ("constraints", "half_spaces"))[i]
        new = max(new, float(hs.get("offset", 0.0)))  # a bound and its chance claim: the larger tightening, not the sum
        hs["offset"] = new
    else:
        new = max(new, float(_get(planned, tuple(key.split(".")), 0.0)))
        _set(planned, tuple(key.split(".")), new)
    return [{"claims": [c["name"]], "key": key, "from": old, "to": new, "how": how}]


def _delta_of(c: dict[str, Any], result: dict[str, Any], name: str, shift: float, gain: float, passing: bool = False) -> tuple[float, str]:
    """:func:`_needed` for a claim whose NLP bound is its claimed one moved by ``shift`` (the surrogate's margin is the planned one + shift)."""
    if c["kind"] == "chance":
        return BUFFER * max(-float(c["margin_pessimistic"]), 0.0), "the per-draw margin at the rate 1 - p (Monte Carlo)"
    planned_m = (result.get("margins_family") or result.get("margins") or {}).get(name)
    pred = None if planned_m is None else float(planned_m) + shift
    rng = c.get("margin_mc_range")
    return _needed(pred, float(c["margin_mc"]), rng[0] if rng else None, rng[1] if rng else None, passing, gain)


def _tighten_torque(planned: dict[str, Any], scn: Any, report: Any, result: dict[str, Any], c: dict[str, Any], name: str,
                    gain: float, passing: bool = False) -> dict[str, Any] | None:
    """Per joint from the bands of ``validation.npz`` (gPC ``pred_tau_*``, Monte Carlo ``mc_tau_*``), else every bounded joint alike."""
    upper = name == "torque_upper"
    lo, hi = np.array(scn.tau_lower, dtype=float), np.array(scn.tau_upper, dtype=float)  # what the round solved
    cur_lo, cur_hi = lo.copy(), hi.copy()
    done = _get(planned, ("constraints", "torque"))  # this round's repairs so far (the other side; this bound's other claim)
    if isinstance(done, dict) and all(isinstance(done.get(k), list) and len(done[k]) == lo.size for k in ("lower", "upper")):
        cur_lo, cur_hi = np.array(done["lower"], dtype=float), np.array(done["upper"], dtype=float)
    a = report.arrays
    claimed = np.asarray(a["tau_upper" if upper else "tau_lower"], dtype=float)
    alpha = float(report.data["alpha"])
    old = (hi if upper else lo).copy()
    if c["kind"] == "bound" and "pred_tau_mean" in a and a["pred_tau_mean"].shape[1] == claimed.size:
        sgn = 1.0 if upper else -1.0

        def margin(mean: np.ndarray, sd: np.ndarray) -> np.ndarray:  # per joint, against the claimed bound
            return np.min(sgn * (claimed - mean) - alpha * sd, axis=0)

        pred = margin(a["pred_tau_mean"], a["pred_tau_std"])
        gains = np.zeros(claimed.size)
        n_t, n_nodes = a["pred_tau_mean"].shape[0], int(scn.config.trajectory.n_nodes)
        if gain > 0 and (n_t - 1) % (n_nodes - 1) == 0:  # per joint: the surrogate's margin at the nodes, less on the grid
            at_nodes = slice(None, None, (n_t - 1) // (n_nodes - 1))
            gains = margin(a["pred_tau_mean"][at_nodes], a["pred_tau_std"][at_nodes]) - pred
        elif gain > 0:
            gains[:] = gain
        est = margin(a["mc_tau_mean"], a["mc_tau_std"])
        pess = margin(a["mc_tau_mean_high"] if upper else a["mc_tau_mean_low"], a["mc_tau_std_high"])
        opt = margin(a["mc_tau_mean_low"] if upper else a["mc_tau_mean_high"], a["mc_tau_std_low"])
        moves, hows = [], set()
        for j in range(claimed.size):
            d, how = _needed(float(pred[j]), float(est[j]), float(pess[j]), float(opt[j]), passing or pess[j] >= -1e-6, float(gains[j]))
            if pess[j] >= -1e-6 and d <= MIN_STEP * abs(float(claimed[j])):
                d = 0.0
            if not np.isfinite(claimed[j]) or (pess[j] >= -1e-6 and d <= 0.0):
                moves.append(0.0)
                continue
            moves.append(_step(d, abs(float(claimed[j]))))
            hows.add(how)
        move, how = np.array(moves), "; ".join(sorted(hows)) + " (per joint)"
    else:
        finite = np.isfinite(claimed)
        shift = float(np.min(np.abs(old[finite] - claimed[finite]))) if finite.any() else 0.0
        d, how = _delta_of(c, result, name, shift, gain, passing)
        if passing and d <= 0.0:
            return None
        move = np.where(finite, _step(d, float(np.max(np.abs(claimed[finite]))) if finite.any() else 1.0), 0.0)
    if not np.any(move > 0):
        return None
    # a bound and its chance claim: the larger tightening, not the sum
    new = np.minimum(old - move, cur_hi) if upper else np.maximum(old + move, cur_lo)
    if np.any((new <= cur_lo) if upper else (new >= cur_hi)):
        raise _Uncertifiable(f"{name}: the tightened torque bounds would close ({_floats(new)} against {_floats(cur_lo if upper else cur_hi)})")
    torque = {"lower": _floats(cur_lo), "upper": _floats(cur_hi)}
    torque["upper" if upper else "lower"] = _floats(new)
    _set(planned, ("constraints", "torque"), torque)
    return {"claims": [c["name"]], "key": f"constraints.torque.{'upper' if upper else 'lower'}", "from": _floats(old), "to": _floats(new), "how": how}


# --------------------------------------------------------------------------- #
# The loop
# --------------------------------------------------------------------------- #
@dataclass
class Certificate:
    """The outcome of :func:`certify`: ``data`` is ``certificate.json``; ``certified`` whether every claim passed."""

    folder: Path
    data: dict[str, Any]
    written: list[Path] = field(default_factory=list)

    @property
    def certified(self) -> bool:
        return bool(self.data["certified"])

    @property
    def reason(self) -> str | None:
        return self.data["reason"]


def _write_yaml(path: Path, data: dict[str, Any], header: str) -> Path:
    from chaosplan.output import atomic_write

    text = header + yaml.safe_dump(data, sort_keys=False, default_flow_style=None)
    atomic_write(path, lambda fh: fh.write(text))
    return path


def _say(progress: TextIO | None, text: str) -> None:
    if progress is not None:
        progress.write(text + "\n")
        progress.flush()


def certify(
    config: str | Path,
    out_dir: str | Path,
    samples: int,
    confidence: float = 0.95,
    max_rounds: int = 4,
    seed: int = 0,
    engine: Any = None,
    progress: TextIO | None = None,
    points_per_interval: int = POINTS_PER_INTERVAL,
    plots: bool = False,
    html: bool = False,
    tol: float = 1e-6,
) -> Certificate:
    """Plan, validate by Monte Carlo, tighten what fails and re-plan, until every claim passes (module docstring).

    Writes ``out_dir/round_<k>/`` (a run folder, its ``validation.*`` and ``config_planned.yaml``)
    for every round, the last round's plan into ``out_dir`` itself and ``certificate.json`` last.

    Args:
        config: The config file.
        out_dir: Output folder (created).
        samples: Monte Carlo draws per round (at least 10).
        confidence: Coverage of every interval, in (0, 1).
        max_rounds: Rounds at most (each a solve and a validation), >= 1.
        seed: Round ``k`` draws with ``seed + k``.
        engine: Where the draws run (:func:`chaosplan.distributed.open_engine`); default here.
        progress: Stream for the round lines (None: silent).
        points_per_interval: Fine-grid times per node interval.
        plots, html: Also write the final plan's plots / ``plan.html`` into ``out_dir``.
        tol: A margin >= -tol counts as satisfied.

    Returns:
        The :class:`Certificate` (``certified`` False with a ``reason`` naming the claims when not).

    Raises:
        ConfigError: A bad config or argument. PlanningError: the config itself does not solve.
    """
    _check_certify_arguments(samples, confidence, max_rounds, points_per_interval)
    t_start = time.perf_counter()
    cfg0, base = load_config(config)
    scn0 = build_scenario(cfg0, base)
    if not scn0.inertia.n_params:
        raise ConfigError("uncertainty.parameters", "certify needs a declared distribution to draw robots from")
    claims_cfg = run_folder_config(scn0)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    job = _Job(cfg0=cfg0, scn0=scn0, base=base, claims_cfg=claims_cfg, out=out, samples=samples,
               confidence=confidence, max_rounds=max_rounds, seed=seed, engine=engine, progress=progress,
               points_per_interval=points_per_interval, tol=tol)
    rounds, final, reason = _rounds(job)
    assert final is not None  # round 0 either solved or raised
    res, report, claims, folder = final
    certified = reason is None and all(c["verdict"] == "pass" for c in claims)
    written = _write_certified(job, res, report, folder, plots, html)
    data = _certificate_data(job, config, rounds, final, certified, reason)
    data["seconds_total"] = time.perf_counter() - t_start
    written.append(write_json(out / "certificate.json", data))
    return Certificate(out, data, written)


@dataclass
class _Job:
    """What every round of one certification shares: the config's claims and the arguments of :func:`certify`.

    One record handed to the round helpers, instead of a dozen arguments each.
    ``claims_cfg`` is the config the claims are checked against (the config's own
    bounds, :func:`chaosplan.runner.run_folder_config` of ``scn0``).
    """

    cfg0: Any
    scn0: Any
    base: Path
    claims_cfg: dict[str, Any]
    out: Path
    samples: int
    confidence: float
    max_rounds: int
    seed: int
    engine: Any
    progress: TextIO | None
    points_per_interval: int
    tol: float


@dataclass
class _Round:
    """One round as it goes: its config and scenario (replaced when the run doubles the nodes) and its fine grid.

    The solve updates it in place, so a failed solve's record names the config that
    was being solved (the refined one when the failure came after the refinement).
    """

    k: int
    folder: Path
    t0: float
    cfg: Any = None
    scn: Any = None
    n_grid: int = 0
    refined_nodes: dict[str, Any] | None = None


def _check_certify_arguments(samples: int, confidence: float, max_rounds: int, points_per_interval: int) -> None:
    """Reject bad arguments before anything is solved (the draws and confidence as ``chaosplan validate`` does)."""
    check_arguments(samples, confidence, 1)
    if isinstance(max_rounds, bool) or not isinstance(max_rounds, int) or max_rounds < 1:
        raise ChaosplanError(f"--max-rounds must be an integer >= 1, got {max_rounds!r}")
    if isinstance(points_per_interval, bool) or not isinstance(points_per_interval, int) or points_per_interval < 1:
        raise ChaosplanError(f"points_per_interval must be an integer >= 1, got {points_per_interval!r}")


def _rounds(job: _Job) -> tuple[list[dict[str, Any]], tuple[Any, Any, list[dict[str, Any]], Path] | None, str | None]:
    """The rounds of plan, validate and repair: ``(rounds, final, reason)``.

    ``rounds`` are ``certificate.json``'s records; ``final`` is ``(RunResult, report,
    claims, folder)`` of the last validated round; ``reason`` says why the loop stopped
    short of every claim passing (None when it did not). Round 0's own ConfigError or
    PlanningError propagates: the config itself is at fault, not a repair.
    """
    planned = copy.deepcopy(job.claims_cfg)
    state = {"node_doublings": 0, "order_raises": 0}
    rounds: list[dict[str, Any]] = []
    warm = None
    final = None  # (RunResult, report, claims, folder)
    reason: str | None = None
    for k in range(job.max_rounds):
        rnd = _Round(k=k, folder=job.out / f"round_{k}", t0=time.perf_counter())
        try:
            rnd.cfg = parse_config(planned, f"round {k}")
            rnd.scn = build_scenario(rnd.cfg, job.base)
        except ConfigError as exc:
            if k == 0:
                raise
            reason = f"the repairs of round {k - 1} give a config that does not validate ({exc}): " + _names(rounds[-1]["adjustments"])
            break
        try:
            res = _solve_round(job, rnd, planned, warm)
        except PlanningError as exc:
            if k == 0:
                raise
            reason = (f"the tightened problem of round {k} cannot be solved ({exc}): "
                      + _names(rounds[-1]["adjustments"]) + " cannot be certified")
            rounds.append({"round": k, "folder": rnd.folder.name, "status": "solver_failed", "message": str(exc),
                           "config_planned": _summary_config(rnd.cfg)})
            break
        record, report, claims = _validate_round(job, rnd, planned, res)
        rounds.append(record)
        final = (res, report, claims, rnd.folder)
        reason, repaired = _repair_round(job, rnd, record, claims, planned, report, res, state)
        if not repaired:
            break
        warm = res.plan
        record["seconds"] = time.perf_counter() - rnd.t0
    return rounds, final, reason


def _solve_round(job: _Job, rnd: _Round, planned: dict[str, Any], warm: Any) -> Any:
    """Solve a round's NLP on the fine grid, warm-started from the previous plan; its :class:`RunResult`.

    Where the run's own refinement doubled the nodes (a grid too coarse for its
    back-offs), the round takes its nodes (``planned`` and ``rnd`` are updated) and is
    solved again from its plan on a fine grid that holds them.

    Raises:
        PlanningError: A solve failed.
    """
    cfg = rnd.cfg
    rnd.n_grid = fine_grid_size(cfg.trajectory.n_nodes, job.points_per_interval)
    _say(job.progress, f"chaosplan: certify round {rnd.k}: solving ({cfg.trajectory.n_nodes} nodes, gPC order "
                       f"{cfg.gpc.order}, fine grid {rnd.n_grid} times)")
    res = run_scenario(rnd.scn, n_grid=rnd.n_grid, warm_start=warm)
    if len(res.scenario.s_nodes) == cfg.trajectory.n_nodes:
        return res
    rnd.refined_nodes = {"from": int(cfg.trajectory.n_nodes), "to": len(res.scenario.s_nodes),
                         "failed_solves": res.result["refinement"]["failed_solves"]}
    _set(planned, ("trajectory", "n_nodes"), len(res.scenario.s_nodes))
    rnd.cfg = parse_config(planned, f"round {rnd.k}")
    rnd.scn = build_scenario(rnd.cfg, job.base)
    rnd.n_grid = fine_grid_size(rnd.cfg.trajectory.n_nodes, job.points_per_interval)
    _say(job.progress, f"  the run doubled the nodes to {rnd.cfg.trajectory.n_nodes}: solving again from its plan "
                       f"(fine grid {rnd.n_grid} times)")
    return run_scenario(rnd.scn, n_grid=rnd.n_grid, warm_start=res.plan)


def _validate_round(job: _Job, rnd: _Round, planned: dict[str, Any], res: Any) -> tuple[dict[str, Any], Any, list[dict[str, Any]]]:
    """Write a solved round's folder, validate its plan by Monte Carlo and judge its claims: ``(record, report, claims)``.

    The folder's ``config.yaml`` holds the claimed values (what the plan is validated
    against), ``config_planned.yaml`` the tightened ones its NLP solved.
    """
    k, folder, cfg = rnd.k, rnd.folder, rnd.cfg
    write_outputs(res, folder, plots=False, html=False)
    _write_yaml(folder / "config_planned.yaml", planned,
                f"# The config the NLP of certify round {k} solved (bounds tightened; docs/outputs.md, certificate.json).\n")
    claimed = _claimed(planned, job.claims_cfg)
    _write_yaml(folder / "config.yaml", claimed,
                f"# The claims the plan of certify round {k} is validated against: the config's own bounds, with the\n"
                "# round's nodes and gPC (the NLP solved config_planned.yaml; see docs/outputs.md).\n")
    _say(job.progress, f"  {res.result['objective']['name']} = {res.result['objective']['value']:.6g}, t_f = {res.plan.t_f:.4f} s; "
                       f"validating over {job.samples} draws (seed {job.seed + k})")
    report = validate_run(folder, job.samples, seed=job.seed + k, confidence=job.confidence, engine=job.engine, tol=job.tol)
    write_validation(report, plots=False)
    claims = _claims(report, res.result, job.cfg0.constraints.chance, job.tol)
    record = {
        "round": k,
        "folder": folder.name,
        "status": "solved",
        "solver_status": res.result["status"],
        "seed": job.seed + k,
        "n_samples": int(job.samples),
        "objective": res.result["objective"]["value"],
        "t_f": float(res.plan.t_f),
        "iterations": res.result["iterations"],
        "solve_time": res.result["solve_time"],
        "n_nodes": int(cfg.trajectory.n_nodes),
        "n_grid": int(rnd.n_grid),
        "checks_failed": failed_checks(res.result),
        "refined_nodes": rnd.refined_nodes,
        "config_planned": _summary_config(cfg),
        "verdicts": {c["name"]: c["verdict"] for c in claims},
        "adjustments": [],
    }
    for c in claims:
        _say(job.progress, f"  {c['name']:28s} {c['verdict']:12s}" + (f" margin {c['margin_pessimistic']: .4g}" if c.get("margin_pessimistic") is not None else "")
             + (" (broken between nodes)" if c.get("between_nodes", {}).get("broken") else ""))
    return record, report, claims


def _repair_round(job: _Job, rnd: _Round, record: dict[str, Any], claims: list[dict[str, Any]], planned: dict[str, Any],
                  report: Any, res: Any, state: dict[str, int]) -> tuple[str | None, bool]:
    """After a validated round: stop, or repair ``planned`` for the next round. ``(reason, repaired)``.

    Stops (``repaired`` False) when every claim passes (``reason`` None), at the last
    round, when a repair is impossible or when there is none; the round's ``seconds``
    are recorded where it stops (the caller records them after a repair).
    """
    failing = [c for c in claims if c["verdict"] != "pass"]
    if not failing:
        record["seconds"] = time.perf_counter() - rnd.t0
        return None, False
    if rnd.k == job.max_rounds - 1:
        record["seconds"] = time.perf_counter() - rnd.t0
        return f"after {job.max_rounds} rounds, " + "; ".join(_why(c) for c in failing), False
    try:
        record["adjustments"] = _repairs(claims, planned, rnd.scn, job.scn0, report, res.result, state, job.tol)
    except _Uncertifiable as exc:
        record["seconds"] = time.perf_counter() - rnd.t0
        return f"cannot be certified: {exc}", False
    for a in record["adjustments"]:
        _say(job.progress, f"  -> {a['key']}: {a['from']} -> {a['to']} ({a['how']})")
    if not record["adjustments"]:
        return "no repair for " + "; ".join(_why(c) for c in failing), False
    return None, True


def _write_certified(job: _Job, res: Any, report: Any, folder: Path, plots: bool, html: bool) -> list[Path]:
    """Write the last validated round's plan into the output folder, with its planned and claimed configs and validation."""
    out = job.out
    written = write_outputs(res, out, plots=plots, html=html)
    planned_final = yaml.safe_load((folder / "config_planned.yaml").read_text())
    written.append(_write_yaml(out / "config_planned.yaml", planned_final, "# The config the certified (last validated) plan's NLP solved.\n"))
    written.append(_write_yaml(out / "config.yaml", yaml.safe_load((folder / "config.yaml").read_text()),
                               "# The claims the plan is certified against (certificate.json; docs/outputs.md).\n"))
    written += write_validation(report, folder=out, plots=False)
    return written


def _certificate_data(job: _Job, config: str | Path, rounds: list[dict[str, Any]], final: tuple[Any, Any, list[dict[str, Any]], Path],
                      certified: bool, reason: str | None) -> dict[str, Any]:
    """``certificate.json``'s content, all but ``seconds_total`` (the caller adds it, last, once everything is written)."""
    res, report, claims, _ = final
    cfg0, chance = job.cfg0, job.cfg0.constraints.chance
    first = rounds[0]
    last = rounds[-1] if rounds[-1]["status"] == "solved" else rounds[-2]
    return {
        "format": CERTIFICATE_FORMAT,
        "name": cfg0.name,
        "config": str(Path(config)),
        "formulation": cfg0.formulation,
        "mode": cfg0.mode,
        "certified": certified,
        "status": "certified" if certified else "uncertified",
        "reason": reason,
        "confidence": float(job.confidence),
        "n_samples": int(job.samples),
        "seed": int(job.seed),
        "seed_of_certificate": last["seed"],
        "certified_round": last["round"],
        "alpha": float(report.data["alpha"]),
        "chance": None if chance is None else {"probability": float(chance.probability), "method": chance.method,
                                                 "alpha": float(job.scn0.alpha)},
        "grid": {"n_grid": last["n_grid"], "n_nodes": last["n_nodes"], "points_per_interval": int(job.points_per_interval),
                 "spacing": "uniform over [0, t_f]; the nodes are every (n_grid - 1) / (n_nodes - 1)-th time"},
        "objective": {"name": res.result["objective"]["name"], "before": first["objective"], "after": last["objective"],
                      "relative_change": (last["objective"] - first["objective"]) / abs(first["objective"]) if first["objective"] else None},
        "t_f": {"before": first["t_f"], "after": last["t_f"]},
        "claims": claims,
        "rounds": rounds,
    }


def _names(adjustments: list[dict[str, Any]]) -> str:
    names = sorted({n for a in adjustments for n in a["claims"]})
    return "claim" + ("s " if len(names) != 1 else " ") + ", ".join(names) if names else "no claim"


def _why(c: dict[str, Any]) -> str:
    m = c.get("margin_pessimistic")
    return f"{c['name']} is {c['verdict']}" + (f" (pessimistic margin {m:.4g})" if m is not None else "")


def _summary_config(cfg: Any) -> dict[str, Any]:
    """The tightened values a round's NLP solved (what ``config_planned.yaml`` changes)."""
    c = cfg.constraints
    return {
        "torque": {"lower": c.torque.lower, "upper": c.torque.upper},
        "collision_margin": float(c.collision.margin),
        "half_space_offsets": [float(h.offset) for h in c.half_spaces],
        "joint_limit_margin": float(c.joint_limit_margin),
        "velocity_limit_margin": float(c.velocity_limit_margin),
        "variance_max": cfg.terminal.variance_max,
        "n_nodes": int(cfg.trajectory.n_nodes),
        "gpc": {"order": int(cfg.gpc.order), "n_points": cfg.gpc.n_points},
    }


def print_certificate(cert: Certificate, stream: TextIO = sys.stderr) -> None:
    """The few lines ``chaosplan certify`` ends with."""
    d = cert.data
    o = d["objective"]
    stream.write(f"chaosplan: {d['name']}: {d['status']} after {len(d['rounds'])} round(s) at {100 * d['confidence']:g} % from "
                 f"{d['n_samples']} draws (seed {d['seed_of_certificate']}), fine grid {d['grid']['n_grid']} times "
                 f"({d['grid']['n_nodes']} nodes); {o['name']} {o['before']:.6g} -> {o['after']:.6g}, "
                 f"t_f {d['t_f']['before']:.4f} -> {d['t_f']['after']:.4f} s\n")
    for c in d["claims"]:
        prob = f", holds in {100 * c['probability_measured']:.2f} % [{100 * c['probability_ci'][0]:.2f}, {100 * c['probability_ci'][1]:.2f}]" \
            if c.get("probability_measured") is not None else ""
        target = f" (target {100 * c['probability_target']:g} %)" if c.get("probability_target") is not None else ""
        stream.write(f"  {c['name']:28s} {c['verdict']}{prob}{target}\n")
