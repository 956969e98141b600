r"""Batched replays: many robots integrated together with DOP853's Runge-Kutta steps on a shared step sequence.

The Monte Carlo validation (:mod:`chaosplan.validation`) replays one plan for N robots
that differ only in their parameters. :func:`chaosplan.integrate.replay_closed_loop` and
:func:`~chaosplan.integrate.replay_forward` integrate one robot at a time with
``scipy.integrate.solve_ivp`` (DOP853): about 3,700 right-hand sides per draw of the UR5
closed loop at 22 us each, of which Pinocchio (``pin.aba`` and the controller's
``pin.rnea``) takes 2.3 us; the rest is Python: three ``scipy.interpolate.BSpline`` calls
for the reference, the controller's small arrays and solve_ivp's own stepping, all paid
once per robot and stage.

Here a batch of robots (a chunk of draws) is integrated at once: the time-dependent terms
(reference, feed-forward, gains; a forward plan's torques) are evaluated once per step for
the whole batch, and cached for the next batch; the controller's arithmetic is one numpy
pass over the batch (:meth:`chaosplan.controller.Controller.torque_batch`); only the
Pinocchio calls remain per robot, and where the robots differ in their inertias and
armature only, not those either: the whole right-hand side is then one call of a
compiled CasADi function for the batch (:mod:`chaosplan.batch_kernel`). A hybrid plan's
batch integrates the unactuated joints' state under the driven joints' spline. The
integrator is the DOP853 method itself (Hairer's explicit Runge-Kutta pair of order 8 with the 5th/3rd-order error estimate, the tableau of
``scipy.integrate._ivp.dop853_coefficients``), stepped from one output time to the next.

**Why an integrator of our own, not scipy's.** ``solve_ivp`` integrates one ODE with a
step-size control of its own. Stacking the batch into one ODE would let one robot's step
control set everybody's steps, measure the error by an RMS over the whole batch (one
robot's error diluted by the others), and make a robot's trajectory depend on which others
share its chunk, none of which suits a Monte Carlo estimate; and solve_ivp's per-step
Python overhead is what is being removed. So the steps here are fixed by the plan and the
output grid, the same for every robot of every chunk (a robot's trajectory is the same in
any batch, up to the order of BLAS's sums), and each step is **checked for every robot by
DOP853's own acceptance test**:
the embedded error estimate, in scipy's norm, at most 1 with the replay's ``rtol`` and
``atol``. A step that fails it for any robot of the batch is taken again as two half
steps for the whole batch (down to :data:`MAX_HALVINGS`; smaller steps only make the
others more accurate); a robot whose step still fails is flagged
(``BatchReplay.ok``) and its caller replays it with the adaptive integrator. Every accepted
trajectory is therefore one the adaptive DOP853 could have produced: each step passed the
test its step control enforces, with steps that land on the output grid instead of being
interpolated to it.

The steps end on every output time and on every point where the right-hand side loses
smoothness (the spline's knots, piecewise-linear gains' kinks), as the adaptive replay
restarts there. A robot's own start (``JointEffects.start``) and effects are its own.

Measured (the UR5 closed loop of ``configs/ur5_closed_loop.yaml``, 401-point grid): 4,872
right-hand sides per robot at 3.5-3.9 us (against 3,730 at 22 us adaptively); the states
differ from the adaptive replay's (rtol = atol = 1e-10) by at most 2e-10, and from an
adaptive replay at 1e-13 by 2e-13: the fixed steps are the more accurate of the two. The
validation checks this on a subset of draws of every run (:mod:`chaosplan.validation`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from chaosplan.batch_kernel import BatchKernel, parameters
from chaosplan.errors import ChaosplanError
from chaosplan.integrate import (_ClosedLoop, _HybridDynamics, _checked_times, _check_nq_equals_nv, _initial_state,
                                 _joint_partition, _passive_arrays, _passive_torque, position_spline, torque_spline)
from chaosplan.plan import Plan
from chaosplan.uncertainty.effects import JointEffects

try:  # the DOP853 tableau (Hairer's coefficients) as scipy ships it; without it the replays stay adaptive
    from scipy.integrate._ivp import dop853_coefficients as _DOP853
except ImportError:  # pragma: no cover - every scipy since 1.4 has it
    _DOP853 = None

__all__ = ["BATCH_AVAILABLE", "MAX_HALVINGS", "BatchReplay", "ClosedLoopBatch", "ForwardBatch", "HybridBatch", "integrate_batch"]

#: Whether the DOP853 tableau could be imported (else :func:`integrate_batch` refuses, and the replays are adaptive).
BATCH_AVAILABLE = _DOP853 is not None
#: A step that fails the acceptance test for some robot is halved at most this often (2^8 sub-steps).
MAX_HALVINGS = 8

if _DOP853 is not None:
    _S = int(_DOP853.N_STAGES)  # 12
    _A = np.asarray(_DOP853.A[:_S, :_S], dtype=float)
    _B = np.asarray(_DOP853.B, dtype=float)
    _C = np.asarray(_DOP853.C[:_S], dtype=float)
    _E3 = np.asarray(_DOP853.E3, dtype=float)
    _E5 = np.asarray(_DOP853.E5, dtype=float)


@dataclass
class BatchReplay:
    """The states of a batch of robots on the output grid.

    Attributes:
        t: Output times [s], ``(n_t,)``.
        x: States ``(n, n_t, nx)`` (positions, then velocities).
        dx: Their time derivatives ``(n, n_t, nx)`` (velocities, then accelerations).
        extra: What the right-hand side reported beside ``dx`` at the output times (the applied torques), ``(n, n_t, k)``.
        ok: ``(n,)``: every step of the robot passed DOP853's acceptance test.
        n_rhs: Right-hand-side evaluations per robot (the same for every robot of the batch).
        n_steps: Accepted steps; ``n_halved``: steps taken again in halves.
    """

    t: np.ndarray
    x: np.ndarray
    dx: np.ndarray
    extra: np.ndarray
    ok: np.ndarray
    n_rhs: int
    n_steps: int
    n_halved: int


class _Dynamics:
    """What :func:`integrate_batch` integrates: ``terms(times)`` (the time-dependent part, shared by the batch) and
    ``rhs(terms, j, t, X, extra) -> (dX, extra)`` for the batch ``X`` ``(n, nx)`` at ``times[j] == t`` (``extra``
    asks for what the right-hand side reports beside ``dX``, at the output times only; else None comes back).

    A subclass gives the right-hand side robot by robot with Pinocchio (:meth:`_pinocchio_rhs`) and, where the batch
    fits a batch kernel (:mod:`chaosplan.batch_kernel`), the instant's inputs of the kernel (:meth:`_kernel_terms`):
    the kernel's ``(dX, extra)`` are then :meth:`_pinocchio_rhs`'s with ``extra``.
    """

    nx: int
    kernel: BatchKernel | None = None
    fits_kernel: bool = False

    def terms(self, times: np.ndarray) -> Any:  # pragma: no cover - interface
        raise NotImplementedError

    def _pinocchio_rhs(self, terms: Any, j: int, t: float, X: np.ndarray, extra: bool) -> tuple[np.ndarray, Any]:  # pragma: no cover
        raise NotImplementedError

    def _kernel_terms(self, terms: Any, j: int) -> tuple[np.ndarray, ...]:  # pragma: no cover - with a kernel only
        raise NotImplementedError

    def _use_kernel(self, kernel: Callable[[], BatchKernel | None] | None, models: Sequence[pin.Model], fits: bool) -> None:
        """Take the batch kernel when asked for (``kernel`` builds it) and the batch ``fits`` it; it is checked against
        :meth:`_pinocchio_rhs` before the first step (:meth:`rhs`)."""
        self.fits_kernel = fits
        self.kernel = kernel() if kernel is not None and fits else None
        self._unchecked = self.kernel is not None
        self.parameters = parameters(models) if self.kernel is not None else None

    @property
    def dynamics(self) -> str:
        """What computed the dynamics: ``pinocchio`` (per robot), or the batch kernel, ``casadi compiled`` or ``casadi
        virtual machine``."""
        if self.kernel is None:
            return "pinocchio"
        return "casadi virtual machine" if self.kernel.fn.is_a("SXFunction") else "casadi compiled"

    def rhs(self, terms: Any, j: int, t: float, X: np.ndarray, extra: bool = False) -> tuple[np.ndarray, Any]:
        if self.kernel is not None:
            shared = self._kernel_terms(terms, j)
            assert self.parameters is not None
            if self._unchecked:  # the first call: the kernel must be Pinocchio's, else Pinocchio it is from here on
                self._unchecked = False
                if not self.kernel.agrees(X, *self.parameters, shared, lambda Y: self._pinocchio_rhs(terms, j, t, Y, True)):
                    self.kernel = None
                    return self._pinocchio_rhs(terms, j, t, X, extra)
            dX, out = self.kernel(X, *self.parameters, *shared)
            return dX, (out if extra else None)
        return self._pinocchio_rhs(terms, j, t, X, extra)


def _error_norms(K: np.ndarray, h: float, X: np.ndarray, Xn: np.ndarray, rtol: float, atol: float) -> np.ndarray:
    """DOP853's error estimate of a step for every robot, in scipy's norm (``DOP853._estimate_error_norm``): ``(n,)``.

    ``K`` ``(13, n, nx)``: the 12 stages and the right-hand side at the step's end.
    """
    scale = atol + rtol * np.maximum(np.abs(X), np.abs(Xn))
    Kf = K.reshape(K.shape[0], -1)
    err5 = (_E5 @ Kf).reshape(X.shape) / scale
    err3 = (_E3 @ Kf).reshape(X.shape) / scale
    e5 = np.sum(err5 * err5, axis=1)
    e3 = np.sum(err3 * err3, axis=1)
    denom = e5 + 0.01 * e3
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(denom > 0, abs(h) * e5 / np.sqrt(np.where(denom > 0, denom, 1.0) * X.shape[1]), 0.0)
    return out


def _step_ends(t_eval: np.ndarray, breaks: np.ndarray, t_start: float, max_step: float) -> np.ndarray:
    """Where the steps end: every output time after ``t_start`` and every break before the last, intervals longer than
    ``max_step`` split evenly."""
    t_end = float(t_eval[-1])
    nodes = np.unique(np.concatenate([[t_start], breaks[(breaks > t_start) & (breaks < t_end)], t_eval[t_eval > t_start]]))
    if not np.isfinite(max_step):
        return nodes
    pieces = [nodes[:1]]
    for a, c in zip(nodes[:-1], nodes[1:]):
        m = max(1, int(np.ceil((c - a) / max_step - 1e-9)))
        pieces.append(a + (c - a) * np.arange(1, m + 1) / m if m > 1 else np.array([c]))
        pieces[-1][-1] = c
    return np.concatenate(pieces)


def integrate_batch(
    dyn: _Dynamics,
    X0: np.ndarray,
    t_eval: np.ndarray,
    breaks: np.ndarray,
    rtol: float,
    atol: float,
    t_start: float = 0.0,
    max_step: float = np.inf,
) -> BatchReplay:
    """Integrate the batch ``X0`` ``(n, nx)`` from ``t_start`` with DOP853 steps that end on every output time and break.

    Args:
        dyn: The batch's right-hand side (:class:`ClosedLoopBatch`, :class:`ForwardBatch`).
        X0: The robots' states at ``t_start``.
        t_eval: Output times, non-decreasing, within ``[t_start, t_f]`` (checked by the caller).
        breaks: Times [s] where the right-hand side loses smoothness (steps end there too).
        rtol, atol: The acceptance test's tolerances (scipy's meaning).
        max_step: Longest step [s] (intervals longer than this are split evenly).

    Returns:
        The :class:`BatchReplay`.
    """
    if _DOP853 is None:
        raise ChaosplanError("the batched replay needs scipy's DOP853 coefficients (scipy.integrate._ivp.dop853_coefficients)")
    X = np.array(X0, dtype=float)
    n, nx = X.shape
    t_eval = np.asarray(t_eval, dtype=float)
    nodes = _step_ends(t_eval, np.asarray(breaks, dtype=float), t_start, max_step)
    slot = np.searchsorted(nodes, t_eval)  # the node of every output time (they are nodes)
    x_out = np.empty((nodes.size, n, nx))
    dx_out = np.empty((nodes.size, n, nx))
    f0, e0 = dyn.rhs(dyn.terms(np.array([nodes[0]])), 0, float(nodes[0]), X, True)
    extra_out = np.empty((nodes.size, n, e0.shape[1]))
    x_out[0], dx_out[0], extra_out[0] = X, f0, e0
    ok = np.ones(n, dtype=bool)
    counts = {"rhs": 1, "steps": 0, "halved": 0}
    K = np.empty((_S + 1, n, nx))
    Kf = K.reshape(_S + 1, n * nx)  # the stages flat: a stage's state is one small matrix product

    def step(a: float, c: float, X: np.ndarray, f: np.ndarray, depth: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The state, derivative and extra at ``c`` from ``(X, f)`` at ``a``: one step, or two halves if it fails the test."""
        h = c - a
        times = np.append(a + _C * h, c)
        times[-2] = c if _C[-1] == 1.0 else times[-2]
        terms = dyn.terms(times)
        K[0] = f
        for s in range(1, _S):
            Xs = X + (h * (_A[s, :s] @ Kf[:s])).reshape(n, nx)
            K[s] = dyn.rhs(terms, s, float(times[s]), Xs)[0]
        Xn = X + (h * (_B @ Kf[:_S])).reshape(n, nx)
        fn, en = dyn.rhs(terms, _S, c, Xn, True)
        K[_S] = fn
        counts["rhs"] += _S
        err = _error_norms(K, h, X, Xn, rtol, atol)
        if np.all(err <= 1.0):
            counts["steps"] += 1
            return Xn, fn, en
        if depth >= MAX_HALVINGS:  # kept, flagged: the caller replays these robots adaptively
            ok[err > 1.0] = False
            counts["steps"] += 1
            return Xn, fn, en
        counts["halved"] += 1
        mid = a + 0.5 * h
        Xm, fm, _ = step(a, mid, X, f, depth + 1)
        return step(mid, c, Xm, fm, depth + 1)

    f = f0
    for k in range(1, nodes.size):
        X, f, e = step(float(nodes[k - 1]), float(nodes[k]), X, f, 0)
        x_out[k], dx_out[k], extra_out[k] = X, f, e
    return BatchReplay(t_eval, x_out[slot].transpose(1, 0, 2).copy(), dx_out[slot].transpose(1, 0, 2).copy(),
                       extra_out[slot].transpose(1, 0, 2).copy(), ok, counts["rhs"], counts["steps"], counts["halved"])


class _TermCache:
    """The time-dependent terms of a plan at a step's stage times, kept for the next batch (every batch takes the same steps)."""

    def __init__(self, compute: Callable[[np.ndarray], Any], size: int = 20000) -> None:
        self.compute, self.size, self.store = compute, size, {}

    def __call__(self, times: np.ndarray) -> Any:
        key = times.tobytes()
        hit = self.store.get(key)
        if hit is None:
            hit = self.compute(times)
            if len(self.store) < self.size:
                self.store[key] = hit
        return hit


def _per_robot(models: Sequence[pin.Model], effects: Sequence[JointEffects | None]) -> tuple[list[Any], bool]:
    """Every robot's ``pin.Data`` and whether any robot has joint effects."""
    return [m.createData() for m in models], any(e is not None for e in effects)


class ForwardBatch(_Dynamics):
    r"""A torque plan's open loop for a batch: :math:`\ddot q_i = \mathrm{ABA}_i(q_i, \dot q_i, \tau(t))` (with each robot's effects).

    ``extra`` is the generalized force ``pin.aba`` took (the plan's torques without effects).
    """

    def __init__(self, plan: Plan, models: Sequence[pin.Model], effects: Sequence[JointEffects | None],
                 cache: _TermCache | None = None, kernel: Callable[[], BatchKernel | None] | None = None) -> None:
        self.nq, self.nv = _check_nq_equals_nv(models[0], "replay_forward")
        if plan.control_points.shape[1] != self.nv:
            raise ChaosplanError(f"the plan has {plan.control_points.shape[1]} torque columns; the model has nv = {self.nv}")
        self.nx = self.nq + self.nv
        self.models, self.effects = list(models), list(effects)
        self.datas, self.any_effects = _per_robot(self.models, self.effects)
        self.terms = cache if cache is not None else forward_terms(plan)
        self._use_kernel(kernel, self.models, not self.any_effects)

    def _kernel_terms(self, terms: Any, j: int) -> tuple[np.ndarray, ...]:
        return (terms[j],)

    def _pinocchio_rhs(self, terms: Any, j: int, t: float, X: np.ndarray, extra: bool) -> tuple[np.ndarray, Any]:
        nq = self.nq
        tau = terms[j]
        Q, V = X[:, :nq], X[:, nq:]
        if not self.any_effects:
            acc = np.array([pin.aba(m, d, q, v, tau) for m, d, q, v in zip(self.models, self.datas, Q, V)])
            return np.concatenate([V, acc], axis=1), (np.broadcast_to(tau, V.shape) if extra else None)
        applied = np.stack([tau if e is None else e.applied(m, d, q, v, tau, t)
                            for m, d, e, q, v in zip(self.models, self.datas, self.effects, Q, V)])
        acc = np.array([pin.aba(m, d, q, v, u) for m, d, q, v, u in zip(self.models, self.datas, Q, V, applied)])
        return np.concatenate([V, acc], axis=1), applied


def forward_terms(plan: Plan) -> _TermCache:
    """The torque plan's :math:`\\tau(t)` at a step's times, cached (one per replayer, shared by its batches)."""
    tau, t_f = torque_spline(plan), float(plan.t_f)
    return _TermCache(lambda times: np.asarray(tau(np.clip(times, 0.0, t_f)), dtype=float))


class ClosedLoopBatch(_Dynamics):
    r"""A closed-loop plan for a batch: :math:`\ddot q_i = \mathrm{ABA}_i(q_i, \dot q_i, \tau(t, q_i, \dot q_i))`.

    The reference, feed-forward (a nominal one included) and gains at a step's times are
    computed once (:func:`closed_loop_terms`); the law is one numpy pass over the batch
    (:meth:`~chaosplan.controller.Controller.torque_batch`), the passive torques and the
    encoders' offsets likewise; ``pin.aba`` (and with joint effects ``JointEffects.applied``)
    per robot. ``extra`` is the torque :meth:`chaosplan.integrate._ClosedLoop.torque` gives
    (the command on the actuated joints, the passive torque on the others).
    """

    def __init__(self, plan: Plan, models: Sequence[pin.Model], effects: Sequence[JointEffects | None],
                 nominal: pin.Model | None, passive: Mapping[str, Mapping[str, float]] | None,
                 cache: _TermCache | None = None, kernel: Callable[[], BatchKernel | None] | None = None) -> None:
        loop = _ClosedLoop(models[0], plan, nominal, passive, effects[0])  # its checks, splines and passive arrays
        self.loop = loop
        self.nq, self.nv = loop.nq, loop.nv
        self.nx = self.nq + self.nv
        self.models, self.effects = list(models), list(effects)
        self.datas, self.any_effects = _per_robot(self.models, self.effects)
        enc = [None if e is None else e.encoder for e in self.effects]
        self.encoder = None if all(x is None or not np.any(x) for x in enc) else np.stack(
            [np.zeros(self.nv) if x is None else np.asarray(x, dtype=float) for x in enc])
        self.nominal = None if nominal is None else (nominal, nominal.createData())
        self.terms = cache if cache is not None else closed_loop_terms(plan, nominal)
        # every joint actuated in model order and no effects: the law's torques go to pin.aba as they are
        self.fused = (not self.any_effects and loop.una.size == 0 and loop.act.size == self.nv
                      and bool(np.all(loop.act == np.arange(self.nv))))
        self._use_kernel(kernel, self.models, self.fused)  # the fused loop in one call for the batch

    @property
    def breaks(self) -> np.ndarray | None:
        return self.loop.breaks

    def torque(self, terms: Any, j: int, X: np.ndarray) -> np.ndarray:
        """The torque of every robot ``(n, nv)`` at ``terms``' ``j``-th time (as :meth:`_ClosedLoop.torque`)."""
        loop, nq = self.loop, self.nq
        Q, V = X[:, :nq], X[:, nq:]
        ref, ff, kp, kd = (terms[0][j], terms[1][j], terms[2][j]), terms[3][j], terms[4][j], terms[5][j]
        read = Q if self.encoder is None else Q + self.encoder
        tau = np.empty((X.shape[0], self.nv))
        tau[:, loop.act] = loop.ctrl.torque_batch(read, V, ref, ff, kp, kd, self.nominal, feedforward_included=True)
        if loop.una.size:
            tau[:, loop.una] = _passive_torque(loop.k, loop.rest, loop.d, Q[:, loop.una], V[:, loop.una])
        return tau

    def _kernel_terms(self, terms: Any, j: int) -> tuple[np.ndarray, ...]:
        return terms[6][j], terms[3][j], terms[4][j], terms[5][j]  # (q, v, a) of the reference, ff, kp, kd

    def _pinocchio_rhs(self, terms: Any, j: int, t: float, X: np.ndarray, extra: bool) -> tuple[np.ndarray, Any]:
        nq = self.nq
        Q, V = X[:, :nq], X[:, nq:]
        models, datas = self.models, self.datas
        if self.fused and not extra:  # the law's rows read inside the pin.aba loop: one Python loop over the batch
            read = Q if self.encoder is None else Q + self.encoder
            rows = self.loop.ctrl.torque_rows(read, V, (terms[0][j], terms[1][j], terms[2][j]), terms[3][j], terms[4][j],
                                              terms[5][j], self.nominal)
            acc = np.array([pin.aba(m, d, q, v, u) for m, d, q, v, u in zip(models, datas, Q, V, rows)])
            return np.concatenate([V, acc], axis=1), None
        tau = self.torque(terms, j, X)
        if not self.any_effects:
            acc = np.array([pin.aba(m, d, q, v, u) for m, d, q, v, u in zip(models, datas, Q, V, tau)])
        else:
            acc = np.array([pin.aba(m, d, q, v, u if e is None else e.applied(m, d, q, v, u, t))
                            for m, d, e, q, v, u in zip(models, datas, self.effects, Q, V, tau)])
        return np.concatenate([V, acc], axis=1), tau


def closed_loop_terms(plan: Plan, nominal: pin.Model | None) -> _TermCache:
    """The closed loop's reference ``(q, v, a)``, whole feed-forward and gains at a step's times, cached.

    The feed-forward includes a nominal one (``pin.rnea`` of the nominal robot along the
    reference): it is the same for every robot, so it is computed here once per time.
    A seventh term, ``(q, v, a)`` side by side, is what :class:`~chaosplan.batch_kernel.BatchKernel` reads.
    """
    if plan.controller is None:
        raise ChaosplanError("replay_closed_loop needs a closed-loop plan (plan.controller is missing)")
    ctrl, t_f = plan.controller, float(plan.t_f)
    from chaosplan.integrate import position_spline

    ref = position_spline(plan)
    splines = (ref, ref.derivative(1), ref.derivative(2))

    def compute(times: np.ndarray) -> tuple[np.ndarray, ...]:
        tc = np.clip(times, 0.0, t_f)
        q, v, a = (np.asarray(s(tc), dtype=float) for s in splines)
        ff = ctrl.spline_feedforward_at(tc, t_f) if ctrl.feedforward is not None else np.zeros((tc.size, ctrl.n_a))
        if ctrl.nominal_feedforward:
            assert nominal is not None
            nom = (nominal, nominal.createData())
            ff = np.stack([ctrl.whole_feedforward(ff[k], (q[k], v[k], a[k]), nom) for k in range(tc.size)])
        if ctrl.n_g == 1:
            kp = np.broadcast_to(ctrl.kp[0], (tc.size, *ctrl.kp.shape[1:]))
            kd = np.broadcast_to(ctrl.kd[0], (tc.size, *ctrl.kd.shape[1:]))
        else:
            kp, kd = ctrl.gains_at(tc, t_f)
        return q, v, a, ff, kp, kd, np.concatenate([q, v, a], axis=1)  # the last: the batch kernel's reference input

    return _TermCache(compute)


class HybridBatch(_Dynamics):
    r"""A hybrid plan for a batch: the driven joints on the plan's spline, the others' state ``(q_u, v_u)`` integrated
    under :math:`M_{uu}\,{}^u\ddot q = {}^u\tau - h_u - M_{ua}\,{}^a\ddot q(t)` (Eq. 15-16), each robot's.

    Robot by robot it is :class:`chaosplan.integrate._HybridDynamics` (``pin.crba``, ``pin.nonLinearEffects``, the
    joint effects, the passive torques), what the adaptive replay integrates. ``extra`` is every joint's torque
    (``pin.rnea`` at the whole acceleration; with effects ``JointEffects.required``), then the unactuated joints'
    accelerations, ``(n, nv + n_u)``.
    """

    def __init__(self, plan: Plan, models: Sequence[pin.Model], effects: Sequence[JointEffects | None],
                 passive: Mapping[str, Mapping[str, float]] | None, cache: _TermCache | None = None,
                 kernel: Callable[[], BatchKernel | None] | None = None) -> None:
        self.nq, self.nv = _check_nq_equals_nv(models[0], "replay_hybrid")
        names, act, una = _joint_partition(models[0], plan)
        spline = position_spline(plan)
        passive_arrays = _passive_arrays(names, una, passive)
        self.robots = [_HybridDynamics(m, spline, act, una, passive_arrays, float(plan.t_f), e) for m, e in zip(models, effects)]
        self.act, self.una, self.n_u = np.asarray(act, dtype=int), np.asarray(una, dtype=int), len(una)
        self.nx = 2 * self.n_u
        self.models, self.effects = list(models), list(effects)
        self.terms = cache if cache is not None else hybrid_terms(plan)
        self._use_kernel(kernel, self.models, all(e is None for e in self.effects))

    def _kernel_terms(self, terms: Any, j: int) -> tuple[np.ndarray, ...]:
        return terms[0][j], terms[1][j], terms[2][j]

    def _pinocchio_rhs(self, terms: Any, j: int, t: float, X: np.ndarray, extra: bool) -> tuple[np.ndarray, Any]:
        n, n_u = X.shape[0], self.n_u
        q, v, a = np.empty(self.nq), np.empty(self.nv), np.zeros(self.nv)
        q[self.act], v[self.act], a[self.act] = terms[0][j], terms[1][j], terms[2][j]
        acc = np.empty((n, n_u))
        out = np.empty((n, self.nv + n_u)) if extra else None
        for i, (dyn, y) in enumerate(zip(self.robots, X)):
            q[self.una], v[self.una] = y[:n_u], y[n_u:]
            acc[i] = dyn.accel_u(q, v, a[self.act])
            if out is not None:
                a[self.una] = acc[i]
                out[i, : self.nv] = dyn.torque(q, v, a)
                out[i, self.nv :] = acc[i]
        return np.concatenate([X[:, n_u:], acc], axis=1), out


def hybrid_terms(plan: Plan) -> _TermCache:
    """The driven joints' ``q, v, a`` of the plan's spline at a step's times, cached (one per replayer)."""
    spline, t_f = position_spline(plan), float(plan.t_f)
    splines = (spline, spline.derivative(1), spline.derivative(2))
    return _TermCache(lambda times: tuple(np.asarray(f(np.clip(times, 0.0, t_f)), dtype=float) for f in splines))


def start_states(q0: np.ndarray, v0: np.ndarray, effects: Sequence[JointEffects | None], nq: int, nv: int) -> np.ndarray:
    """Every robot's start ``(n, nq + nv)``: the plan's, moved by the robot's offsets (:meth:`JointEffects.start`)."""
    rows = []
    for eff in effects:
        q, v = _initial_state(*(eff.start(q0, v0) if eff is not None else (q0, v0)), nq, nv)
        rows.append(np.concatenate([q, v]))
    return np.stack(rows)


def plan_breaks(plan: Plan, extra: np.ndarray | None = None) -> np.ndarray:
    """The plan's interior knots [s] and ``extra`` (e.g. the gains' kinks): where the adaptive replay restarts."""
    t_f = float(plan.t_f)
    knots = plan.spline.knots_seconds(t_f)
    out = knots[(knots > 0.0) & (knots < t_f)]
    return np.unique(out if extra is None else np.concatenate([out, np.asarray(extra, dtype=float)]))


def checked_grid(t_eval: np.ndarray, t_f: float) -> np.ndarray:
    """The output times, checked within ``[0, t_f]`` and non-decreasing (as the adaptive replays check them)."""
    t_eval = np.asarray(t_eval, dtype=float).reshape(-1)
    if t_eval.size == 0:
        raise ChaosplanError("a batched replay needs at least one output time")
    return _checked_times(t_eval, t_f, 0.0)
