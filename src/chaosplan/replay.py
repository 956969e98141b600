"""How one robot follows a plan, independently of the NLP: one replayer per formulation.

A replayer takes the robot of one parameter value (``UncertainInertia.model_at(theta)``, and its joint
effects ``UncertainInertia.effects_at(theta)`` where an effect kind is declared) and returns its positions, velocities, accelerations and torques on a time grid,
with Pinocchio's numeric algorithms (``pin.rnea`` for inverse plans) or an adaptive
integrator (DOP853 of ``pin.aba`` for forward plans, of ``pin.crba`` and
``pin.nonLinearEffects`` for hybrid plans, of ``pin.aba`` under the plan's controller for
closed-loop plans). Evaluation runs the replayer over the
collocation points (:mod:`chaosplan.evaluation`), Monte Carlo validation over draws of
the declared distribution (:mod:`chaosplan.validation`); the formulation registry
(:data:`chaosplan.formulations.FORMULATIONS`) names each formulation's replayer.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import pinocchio as pin

from chaosplan.batch_kernel import BatchKernel, closed_loop_function, forward_function, hybrid_function, kernel
from chaosplan.errors import ChaosplanError, ConfigError
from chaosplan.integrate import _joint_partition, _passive_arrays, replay_closed_loop, replay_forward, replay_hybrid
from chaosplan.integrate_batch import (
    BATCH_AVAILABLE,
    ClosedLoopBatch,
    ForwardBatch,
    HybridBatch,
    checked_grid,
    closed_loop_terms,
    forward_terms,
    hybrid_terms,
    integrate_batch,
    plan_breaks,
    start_states,
)
from chaosplan.plan import Plan
from chaosplan.uncertainty.effects import JointEffects, start_of

__all__ = ["BatchOutcome", "DrawReplay", "Replayer", "closed_loop_replayer", "controller_nominal", "forward_replayer", "hybrid_replayer", "inverse_replayer"]

#: Tolerances of the adaptive replays that serve as the reference of evaluation (DOP853).
REPLAY_RTOL = 1e-10
REPLAY_ATOL = 1e-10


@dataclass
class DrawReplay:
    """One robot following the plan, on the replayer's grid.

    Attributes:
        q: Joint positions ``(n_t, nq)`` [rad or m].
        v: Joint velocities ``(n_t, nv)``.
        tau: Joint torques ``(n_t, nv)`` [N m] (actuated and, for a passive joint, the passive torque).
        n_rhs: Dynamics evaluations the replay used (0 for a closed-form replay).
        a: Joint accelerations ``(n_t, nv)`` where the replay knows them, else None.
    """

    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    n_rhs: int = 0
    a: np.ndarray | None = None


@dataclass
class BatchOutcome:
    """A batch of robots replayed together (:attr:`Replayer.replay_batch`).

    Attributes:
        draws: One :class:`DrawReplay` per robot, in order.
        adaptive: The robots (indices in the batch) some step of which failed DOP853's acceptance test even after
            :data:`~chaosplan.integrate_batch.MAX_HALVINGS` halvings: replayed with the adaptive ``replay`` instead.
        n_steps: Accepted steps of the batch; ``n_halved``: steps taken again in halves.
        dynamics: What computed the batch's dynamics: ``pinocchio`` (robot by robot), ``casadi compiled`` or
            ``casadi virtual machine`` (:mod:`chaosplan.batch_kernel`).
    """

    draws: list[DrawReplay]
    adaptive: list[int]
    n_steps: int = 0
    n_halved: int = 0
    dynamics: str = "pinocchio"


@dataclass
class Replayer:
    """How a formulation's plan is replayed for one robot.

    Attributes:
        replay: ``replay(model, effects=None) -> DrawReplay`` for the robot of one draw (read, not modified) and its
            joint effects (:class:`~chaosplan.uncertainty.effects.JointEffects`, None: none).
        configuration_uncertain: Whether ``q(t)`` depends on the robot (forward and hybrid
            plans). When False the geometry is evaluated once and shared by every robot.
        method: One line for the reports (what was integrated, with what).
        settings: Tolerances and the like, for the reports.
        torque_deterministic: Whether the torques are the plan's own, the same for every robot
            (forward plans).
        replay_batch: ``replay_batch(robots, kernel=False) -> BatchOutcome`` for a sequence of ``(model, effects)``:
            the robots integrated together (:mod:`chaosplan.integrate_batch`: DOP853's steps on the output grid, each
            checked by DOP853's acceptance test for every robot), None where the formulation has no batched replay.
            ``kernel``: where the batch allows it (its robots differ in inertias and armature only, no joint
            effects), its dynamics in one call of a compiled CasADi function (:mod:`chaosplan.batch_kernel`).
        batch_method: One line for the reports on the batched replay.
        prepare_batch: Build now what ``replay_batch(robots, kernel=True)`` would build for its first batch (the
            batch kernel, where the family's batches can use it), so that processes forked afterwards inherit it.
    """

    replay: Callable[..., DrawReplay]
    configuration_uncertain: bool
    method: str
    settings: dict[str, Any] = field(default_factory=dict)
    torque_deterministic: bool = False
    replay_batch: Callable[..., BatchOutcome] | None = None
    batch_method: str = ""
    prepare_batch: Callable[[], None] = lambda: None


def inverse_replayer(scn: Any, plan: Plan, t: np.ndarray, rtol: float = REPLAY_RTOL, atol: float = REPLAY_ATOL) -> Replayer:
    """Replayer of an inverse plan (quantity ``q``): ``pin.rnea`` of each robot along the one q(t).

    The configuration is deterministic (Eq. 50): every robot follows the spline, and
    only its torques depend on the robot. ``rtol``/``atol`` are unused (no ODE).
    """
    if plan.quantity != "q":
        raise ConfigError("plan.json", f"an inverse plan must parameterise q, it gives {plan.quantity!r}")
    q, v, a = (plan.evaluate(t, k) for k in range(3))

    def replay(model: pin.Model, effects: JointEffects | None = None) -> DrawReplay:
        data = model.createData()
        if effects is None:
            tau = np.stack([pin.rnea(model, data, q[k], v[k], a[k]).copy() for k in range(t.size)])
        else:  # what the motors must deliver: friction added, the wrenches' share taken off
            tau = np.stack([effects.required(model, data, q[k], v[k], a[k]) for k in range(t.size)])
        return DrawReplay(q, v, tau, 0, a)

    return Replayer(replay, False, "pin.rnea along the plan's q(t) (deterministic configuration)")


def forward_replayer(scn: Any, plan: Plan, t: np.ndarray, rtol: float = REPLAY_RTOL, atol: float = REPLAY_ATOL) -> Replayer:
    """Replayer of a forward plan (quantity ``tau``): adaptive integration of ``pin.aba`` (DOP853) from ``plan.q0``, ``plan.v0``."""
    if plan.quantity != "tau":
        raise ConfigError("plan.json", f"a forward plan must parameterise tau, it gives {plan.quantity!r}")
    tau = plan.evaluate(t)  # (n_t, nv), the deterministic input
    q0, v0 = plan.initial_state(scn)

    def replay(model: pin.Model, effects: JointEffects | None = None) -> DrawReplay:
        r = replay_forward(model, plan, *start_of(effects, q0, v0), t, rtol=rtol, atol=atol, effects=effects)
        # the torques the motors deliver for the plan's commands (the commands themselves without actuator effects)
        return DrawReplay(r.q, r.v, tau if effects is None else effects.delivered(tau), r.n_rhs)

    terms = forward_terms(plan)  # tau(t) at the steps' stage times, shared by every batch
    batch_kernel, prepare_batch = _kernel_once(scn, lambda: forward_function(scn.inertia.model),
                                               lambda m, e: ForwardBatch(plan, [m], [e], terms))

    def replay_batch(robots: Sequence[tuple[pin.Model, JointEffects | None]], kernel: bool = False) -> BatchOutcome:
        models, effects = [m for m, _ in robots], [e for _, e in robots]
        dyn = ForwardBatch(plan, models, effects, terms, batch_kernel if kernel else None)
        grid = checked_grid(t, float(plan.t_f))
        r = integrate_batch(dyn, start_states(q0, v0, effects, dyn.nq, dyn.nv), grid, plan_breaks(plan), rtol, atol)
        draws = [DrawReplay(r.x[i, :, : dyn.nq].copy(), r.x[i, :, dyn.nq :].copy(),
                            tau if effects[i] is None else effects[i].delivered(tau), r.n_rhs) for i in range(len(models))]
        return _adaptive_where_needed(draws, r.ok, robots, replay, r.n_steps, r.n_halved, dyn.dynamics)

    return Replayer(
        replay, True, "scipy solve_ivp DOP853 of pin.aba under the plan's torques (chaosplan.integrate.replay_forward)",
        {"rtol": rtol, "atol": atol}, torque_deterministic=not any(p.kind == "actuator" for p in scn.inertia.parameters),
        replay_batch=replay_batch if BATCH_AVAILABLE else None, prepare_batch=prepare_batch,
        batch_method="DOP853 steps on the output grid over a batch of draws, pin.aba per draw or the batch's ABA in one "
                     "compiled CasADi call (replay.batch.dynamics), every step checked by "
                     "DOP853's acceptance test (chaosplan.integrate_batch.ForwardBatch)",
    )


def _kernel_once(scn: Any, function: Callable[[], Any], batch: Callable[[pin.Model, JointEffects | None], Any]
                 ) -> tuple[Callable[[], BatchKernel | None], Callable[[], None]]:
    """A replayer's batch kernel, built on first use and kept: ``(get, prepare)``. ``prepare`` builds it at once if a
    batch of the nominal robot (``batch(model, effects)``) would use it, the family's batches then doing so too.
    A compiler that fails leaves the batches to Pinocchio (None), with a note: the validation never asked for it."""
    kernels: list[BatchKernel | None] = []
    prepared: list[bool] = []

    def get() -> BatchKernel | None:
        if not kernels:
            try:
                kernels.append(kernel(function(), build=True))
            except ChaosplanError as exc:  # compiled.compiled: the compiler's own message
                print(f"chaosplan: note: the batch kernel did not compile, Pinocchio replays the draws: {exc}", file=sys.stderr)
                kernels.append(None)
        return kernels[0]

    def prepare() -> None:
        if not prepared:
            prepared.append(True)
            if batch(*scn.inertia.robot_at(scn.inertia.nominal)).fits_kernel:
                get()

    return get, prepare


def _adaptive_where_needed(draws: list[DrawReplay], ok: Any, robots: Sequence[tuple[pin.Model, JointEffects | None]],
                           replay: Callable[..., DrawReplay], n_steps: int, n_halved: int,
                           dynamics: str = "pinocchio") -> BatchOutcome:
    """The batch's replays, those of the robots whose steps failed the acceptance test replaced by the adaptive replay's."""
    again = [i for i, good in enumerate(ok) if not good]
    for i in again:
        draws[i] = replay(*robots[i])
    return BatchOutcome(draws, again, n_steps, n_halved, dynamics)


def hybrid_replayer(scn: Any, plan: Plan, t: np.ndarray, rtol: float = REPLAY_RTOL, atol: float = REPLAY_ATOL) -> Replayer:
    """Replayer of a hybrid plan: the driven joints follow the spline, the others are integrated (DOP853).

    :func:`chaosplan.integrate.replay_hybrid` with ``pin.crba``/``pin.nonLinearEffects``
    and the plan's passive torques; the actuated torques come from ``pin.rnea`` with
    the integrated accelerations, so they are uncertain too.
    """
    if plan.quantity != "q":
        raise ConfigError("plan.json", f"a hybrid plan must parameterise q of its driven joints, it gives {plan.quantity!r}")
    q0, v0 = plan.initial_state(scn)
    passive = plan.passive_torques(scn)

    def replay(model: pin.Model, effects: JointEffects | None = None) -> DrawReplay:
        r = replay_hybrid(model, plan, *start_of(effects, q0, v0), t, passive=passive, rtol=rtol, atol=atol, effects=effects)
        return DrawReplay(r.q, r.v, r.tau, r.n_rhs, r.a)

    terms = hybrid_terms(plan)  # the driven joints' q, v, a at the steps' stage times, shared by every batch
    names, act, una = _joint_partition(scn.inertia.model, plan)
    batch_kernel, prepare_batch = _kernel_once(
        scn, lambda: hybrid_function(scn.inertia.model, act, una, _passive_arrays(names, una, passive)),
        lambda m, e: HybridBatch(plan, [m], [e], passive, terms))

    def replay_batch(robots: Sequence[tuple[pin.Model, JointEffects | None]], kernel: bool = False) -> BatchOutcome:
        models, effects = [m for m, _ in robots], [e for _, e in robots]
        dyn = HybridBatch(plan, models, effects, passive, terms, batch_kernel if kernel else None)
        grid = checked_grid(t, float(plan.t_f))
        starts, act_i, una_i = start_states(q0, v0, effects, dyn.nq, dyn.nv), dyn.act, dyn.una
        r = integrate_batch(dyn, np.concatenate([starts[:, una_i], starts[:, dyn.nq + una_i]], axis=1), grid,
                            plan_breaks(plan), rtol, atol)
        q_a, v_a, a_a = terms.compute(grid)  # the driven joints on the grid
        draws = []
        for i in range(len(models)):
            q, v, a = np.empty((grid.size, dyn.nq)), np.empty((grid.size, dyn.nv)), np.empty((grid.size, dyn.nv))
            q[:, act_i], v[:, act_i], a[:, act_i] = q_a, v_a, a_a
            q[:, una_i], v[:, una_i], a[:, una_i] = r.x[i, :, : dyn.n_u], r.x[i, :, dyn.n_u :], r.extra[i, :, dyn.nv :]
            draws.append(DrawReplay(q, v, r.extra[i, :, : dyn.nv].copy(), r.n_rhs, a))
        return _adaptive_where_needed(draws, r.ok, robots, replay, r.n_steps, r.n_halved, dyn.dynamics)

    return Replayer(
        replay, True,
        "scipy solve_ivp DOP853 of the unactuated joints (pin.crba, pin.nonLinearEffects) under the plan's driven-joint "
        "spline, torques by pin.rnea (chaosplan.integrate.replay_hybrid)",
        {"rtol": rtol, "atol": atol},
        replay_batch=replay_batch if BATCH_AVAILABLE else None, prepare_batch=prepare_batch,
        batch_method="DOP853 steps on the output grid over a batch of draws, the unactuated joints' equation by pin.crba "
                     "and pin.nonLinearEffects per draw or the batch's in one compiled CasADi call (replay.batch.dynamics), "
                     "every step checked by DOP853's acceptance test (chaosplan.integrate_batch.HybridBatch)",
    )


def controller_nominal(scn: Any, plan: Plan) -> pin.Model | None:
    """The nominal robot a closed-loop plan's controller uses (computed torque, nominal feed-forward), else None: the nominal
    inertias (``Scenario.pi_nominal``, what the NLP's law takes), without the joint effects' armature."""
    if plan.controller is None or not plan.controller.needs_nominal:
        return None
    return scn.inertia.model_at(scn.inertia.nominal, armature=False)


def closed_loop_replayer(scn: Any, plan: Plan, t: np.ndarray, rtol: float = REPLAY_RTOL, atol: float = REPLAY_ATOL) -> Replayer:
    """Replayer of a closed-loop plan: each robot runs the plan's controller (DOP853 of ``pin.aba``).

    :func:`chaosplan.integrate.replay_closed_loop`; the torques are the ones the controller
    applies to that robot's state, so they are uncertain. A ``computed_torque`` controller
    uses the nominal robot of the plan's uncertainty declaration.
    """
    if plan.controller is None:
        raise ConfigError("plan.json", "a closed-loop plan must carry its controller")
    q0, v0 = plan.initial_state(scn)
    passive = plan.passive_torques(scn)
    nominal = controller_nominal(scn, plan)

    def replay(model: pin.Model, effects: JointEffects | None = None) -> DrawReplay:
        r = replay_closed_loop(model, plan, *start_of(effects, q0, v0), t, nominal, passive, rtol=rtol, atol=atol, effects=effects)
        return DrawReplay(r.q, r.v, r.tau, r.n_rhs, r.a)

    terms = closed_loop_terms(plan, nominal)  # reference, feed-forward and gains at the steps' stage times, shared by every batch
    batch_kernel, prepare_batch = _kernel_once(
        scn, lambda: closed_loop_function(plan.controller, scn.inertia.model, nominal),
        lambda m, e: ClosedLoopBatch(plan, [m], [e], nominal, passive, terms))

    def replay_batch(robots: Sequence[tuple[pin.Model, JointEffects | None]], kernel: bool = False) -> BatchOutcome:
        models, effects = [m for m, _ in robots], [e for _, e in robots]
        dyn = ClosedLoopBatch(plan, models, effects, nominal, passive, terms, batch_kernel if kernel else None)
        grid = checked_grid(t, float(plan.t_f))
        r = integrate_batch(dyn, start_states(q0, v0, effects, dyn.nq, dyn.nv), grid, plan_breaks(plan, dyn.breaks), rtol, atol)
        nq = dyn.nq
        draws = []
        for i, eff in enumerate(effects):
            tau = r.extra[i] if eff is None else np.stack([eff.delivered(x) for x in r.extra[i]])  # as the motors deliver it
            draws.append(DrawReplay(r.x[i, :, :nq].copy(), r.x[i, :, nq:].copy(), tau, r.n_rhs, r.dx[i, :, nq:].copy()))
        return _adaptive_where_needed(draws, r.ok, robots, replay, r.n_steps, r.n_halved, dyn.dynamics)

    return Replayer(
        replay, True, f"scipy solve_ivp DOP853 of pin.aba under the plan's {plan.controller.law} controller (chaosplan.integrate.replay_closed_loop)",
        {"rtol": rtol, "atol": atol},
        replay_batch=replay_batch if BATCH_AVAILABLE else None, prepare_batch=prepare_batch,
        batch_method=f"DOP853 steps on the output grid over a batch of draws under the plan's {plan.controller.law} controller, "
                     "pin.aba per draw or the batch's law and ABA in one compiled CasADi call (replay.batch.dynamics), every step "
                     "checked by DOP853's acceptance test (chaosplan.integrate_batch.ClosedLoopBatch)",
    )
