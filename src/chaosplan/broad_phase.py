r"""Broad phase: only the collision pairs that can matter enter the NLP (``constraints.collision.broad_phase``).

Every (robot shape, obstacle) and self-collision pair is a row of coal queries at every
node and collocation point of the NLP, with its Jacobian and, for strictly convex
shapes, its differenced curvature: on a 7-DOF arm in a workcell that is where the solve
goes. Most pairs never come near: the base link and a shelf across the room.

With ``broad_phase: b`` [m] the NLP gets the pairs whose least distance over the start's
configurations is below ``margin + b``. A pair left out cannot bind the NLP's plan, but
the plan may move towards it; so after the solve every pair is measured on the plan's
configurations (every collocation point's states at the nodes and midpoints, and the
configurations of the configuration form; for inverse plans the joint path on a grid four
times the nodes'), the pairs left out that came within ``margin + b`` are added, and the
NLP is solved again: started from the plan when the plan kept those pairs' margin, else
from the round's own start (a plan through an obstacle it did not see is on the wrong
side of it: on the Panda's shelf such a warm start took 839 iterations, a restart 13).
The loop ends when no pair comes. The plan
returned has every pair within ``b`` of binding in its NLP: those left out are inactive
constraints with slack of at least ``b``, so it is a local optimum of the NLP with every pair.

The start's configurations are the minimum-jerk joint line of every start
(``solver.initial_guess`` and each ``solver.multistart`` entry, offsets included) and a
warm start's joint path where its spline is one (inverse and closed-loop plans). A start
that moves elsewhere (a hybrid swing, a forward start's replay) only costs a round.

Written here rather than taken from coal's broad phase (``coal.DynamicAABBTreeCollisionManager``):
that manager prunes pairs of one configuration by bounding boxes; this one needs the
signed distances along whole paths and plans, which :class:`~chaosplan.collision.SignedDistance`
already computes pair by pair.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from chaosplan.bspline import joint_line
from chaosplan.collision import SignedDistance

#: Inverse plans: the joint path is checked on this many times the nodes' grid.
INVERSE_GRID_FACTOR = 4


def line_configurations(scn: Any) -> np.ndarray:
    """The joint configurations of every start's minimum-jerk line at the nodes, ``(n, nq)``."""
    solver = scn.config.solver
    offsets = [None] + [g.offset for g in (solver.initial_guess, *solver.multistart) if g.offset is not None]
    return np.concatenate([joint_line(scn, scn.s_nodes, off) for off in offsets])


def plan_configurations(scn: Any, planned: Any) -> np.ndarray:
    """The configurations a solved plan's NLP constrained, ``(n, nq)`` (see the module's docstring)."""
    states = planned.states
    if states is None:  # inverse: one joint path for every robot of the family
        t = np.linspace(0.0, planned.plan.t_f, INVERSE_GRID_FACTOR * (len(scn.s_nodes) - 1) + 1)
        return np.asarray(planned.plan.evaluate(t), dtype=float)
    nq = states.q.shape[-1]
    q = np.concatenate([states.q, states.q_mid], axis=1)  # (n_cp, N + N - 1, nq)
    configs = [q.reshape(-1, nq)]
    if q.shape[0] > 1:
        mu, sd = states.mean_std(q)
        a = float(scn.config.constraints.alpha)
        configs += [mu + a * sd, mu - a * sd]
    return np.concatenate(configs)


def least_distances(distance: SignedDistance, configurations: np.ndarray) -> np.ndarray:
    """Every pair's least signed distance [m] over ``configurations`` ``(n, nq)``, ``(n_pairs,)``."""
    return np.min(np.stack([distance.distances(q) for q in configurations]), axis=0)


@dataclass
class BroadPhase:
    """The pairs a run's NLP holds, and how they came (``result.json`` ``broad_phase``).

    Attributes:
        distance: The scenario's evaluator of every pair.
        margin: ``constraints.collision.margin`` [m].
        reach: ``constraints.collision.broad_phase`` [m].
        kept: Which pairs the NLP holds, ``(n_pairs,)`` bool.
        rounds: One entry per solve: the pairs it held, the pairs added after it, its
            iterations and times.
    """

    distance: SignedDistance
    margin: float
    reach: float
    kept: np.ndarray
    rounds: list[dict[str, Any]] = field(default_factory=list)
    _subset: tuple[bytes, SignedDistance | None] | None = field(default=None, repr=False, compare=False)

    @property
    def threshold(self) -> float:
        """``margin + reach`` [m]: a pair nearer than this enters the NLP."""
        return self.margin + self.reach

    @classmethod
    def of(cls, scn: Any, warm_start: Any = None) -> "BroadPhase | None":
        """The broad phase at the start of ``scn``; None when it is off or there are no pairs."""
        reach = scn.config.constraints.collision.broad_phase
        if reach is None or scn.distance is None:
            return None
        margin = float(scn.config.constraints.collision.margin)
        configs = [line_configurations(scn)]
        if warm_start is not None and warm_start.formulation in ("inverse", "closed_loop"):
            path = np.asarray(warm_start.evaluate(scn.s_nodes * warm_start.t_f), dtype=float)
            if path.shape[1] == scn.robot.model.nq:  # a reference of every joint (not a hybrid's actuated ones)
                configs.append(path)
        kept = least_distances(scn.distance, np.concatenate(configs)) < margin + float(reach)
        return cls(scn.distance, margin, float(reach), kept)

    def scenario(self, scn: Any) -> Any:
        """``scn`` with the kept pairs only (None for its evaluator when no pair is kept): the same evaluator while the
        kept pairs are the same (a refinement round that only moves bounds then solves the same NLP,
        :func:`chaosplan.terms.backoff.only_bounds_differ`)."""
        key = self.kept.tobytes()
        if self._subset is None or self._subset[0] != key:
            self._subset = (key, self.distance.subset(np.flatnonzero(self.kept)) if self.kept.any() else None)
        return dataclasses.replace(scn, distance=self._subset[1])

    def update(self, scn: Any, planned: Any, build_time: float) -> tuple[list[str], bool]:
        """Record the round of ``planned`` and add the pairs left out that came near it.

        Returns:
            The added pairs' names, and whether the plan broke one of them (nearer than
            the margin): such a plan is on the wrong side of an obstacle and no start for
            the next round, which then starts where this one did.
        """
        d = least_distances(self.distance, plan_configurations(scn, planned))
        near = ~self.kept & (d < self.threshold)
        broken = bool(np.any(d[near] < self.margin))
        sol = planned.solution
        names = [self.distance.pair_names[k] for k in np.flatnonzero(near)]
        self.rounds.append({
            "pairs": int(self.kept.sum()), "added": names, "broken": broken, "iterations": int(sol.iterations),
            "build_time": float(build_time), "setup_time": float(sol.setup_time), "solve_time": float(sol.solve_time),
            "least_distance_left_out": float(np.min(d[~self.kept])) if (~self.kept).any() else None,
        })
        self.kept |= near
        return names, broken

    def to_dict(self) -> dict[str, Any]:
        """``result.json`` ``broad_phase`` (docs/outputs.md)."""
        names = self.distance.pair_names
        return {
            "reach": self.reach,
            "threshold": self.threshold,
            "pairs_total": int(self.kept.size),
            "pairs_kept": int(self.kept.sum()),
            "kept": [n for n, k in zip(names, self.kept) if k],
            "left_out": [n for n, k in zip(names, self.kept) if not k],
            "rounds": self.rounds,
        }
