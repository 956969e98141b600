r"""The dynamics of a whole batch of robots in one call of a compiled CasADi function.

The batched replays (:mod:`chaosplan.integrate_batch`) evaluate the time-dependent terms
once per step for the batch, but the dynamics robot by robot: a closed loop's
``pin.rnea`` (the controller's) and ``pin.aba`` (the robot's), a forward plan's
``pin.aba``. Through Python these cost 4.1 us a robot on the UR5 (2.5 and 1.5 us), most
of it the bindings' handling of the arguments, and they are what a Monte Carlo
validation spends its time on (4,873 right-hand sides a draw of
``configs/ur5_closed_loop.yaml``).

Here the right-hand side is one SX function of the state, the robot's dynamic parameters
and armature, and the instant's terms: a closed loop's reference, feed-forward and gains
(its law's :meth:`~chaosplan.laws.base.Law.symbolic`, the one the NLP uses, then
:meth:`~chaosplan.dynamics.CasadiDynamics.aba_expr`), a forward plan's torques. It is
compiled once (:func:`chaosplan.compiled.compiled`, kept in the kernel cache), mapped
over the batch with the instant's terms shared, and called through
``Function.buffer``: numpy's memory in and out, no conversion. Measured on the UR5
closed loop, a chunk of 63 draws: 6.6 ms a draw against 28.4 ms robot by robot with
Pinocchio (1.4 us a robot and right-hand side, everything included); the same function
in CasADi's virtual machine takes 27 us. Without a C compiler the virtual machine runs
it, with the same numbers bit for bit (:mod:`chaosplan.compiled`), so a worker's result
does not depend on its compiler; the validation asks for the kernel only where the
process that hands out the draws has a compiler (``ReplaySpec.kernels``), as the virtual
machine is five times slower than Pinocchio.

Why not Pinocchio's own batches: ``pinocchio.abaInParallel`` runs one model (a pool's
copies of it) over many states; the robots of a Monte Carlo batch are different models.

It applies where the batch's robots differ from each other in their inertias and
armature only and take the plan's torque as it is: no joint effects, and for a closed
loop every joint actuated in the model's order
(:attr:`chaosplan.integrate_batch.ClosedLoopBatch.fused`). What holds it to Pinocchio:
before a batch's first step the function is checked against the law and ``pin.aba`` for
every robot, at its start moved off rest (:meth:`BatchKernel.agrees`; a batch that
disagrees is replayed with Pinocchio), and the validation's checked draws compare whole
batched replays with the adaptive replay of Pinocchio's dynamics.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np
import pinocchio as pin

from chaosplan.compiled import compiled
from chaosplan.dynamics import CasadiDynamics, dynamic_parameters

if TYPE_CHECKING:
    from chaosplan.controller import Controller

__all__ = ["BatchKernel", "closed_loop_function", "forward_function", "hybrid_function", "kernel", "parameters"]

#: The first step's check: the kernel's outputs within this of Pinocchio's, relative to 1 + |value|.
AGREE_RTOL = 1e-9
#: How far the check moves the states (rad, rad/s; 1-2 times this, joint by joint): off rest and off the start.
PROBE = 0.3


class BatchKernel:
    """``rhs(x, pi, armature, *terms) -> (dx, extra)`` of one robot, evaluated for a batch at once.

    Args:
        fn: The one-robot function (compiled, or SX for the virtual machine): the state, the dynamic parameters and
            the armature of each robot, then the instant's terms, the same for the whole batch.
    """

    def __init__(self, fn: ca.Function) -> None:
        self.fn = fn
        self._maps: dict[int, tuple[object, object]] = {}

    def _map(self, n: int) -> tuple[object, object]:
        if n not in self._maps:
            shared = list(range(3, self.fn.n_in()))  # every input after the robot's own three
            mapped = self.fn.map(f"{self.fn.name()}_{n}", "serial", n, shared, [])
            self._maps[n] = mapped.buffer()  # (buffer, evaluate); the mapped Function lives as long as its buffer
        return self._maps[n]

    def __call__(self, X: np.ndarray, P: np.ndarray, arm: np.ndarray, *terms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The function's two outputs for the batch ``X`` ``(n, nx)``: ``dX`` ``(n, nx)`` and what the right-hand
        side reports beside it ``(n, k)`` (the torques; a hybrid plan's also the unactuated accelerations).

        ``P`` ``(n, n_params)``, ``arm`` ``(n, nv)``: every robot's parameters; ``terms``: the function's other
        inputs (a closed loop's ``ref`` ``(3 nv,)`` (q, v, a), ``ff`` ``(nv,)``, ``kp`` and ``kd`` ``(nv, nv)``
        row-major as numpy holds them; a forward plan's ``tau`` ``(nv,)``; a hybrid plan's driven ``q, v, a``).
        """
        n = X.shape[0]
        buf, evaluate = self._map(n)
        dX, out = np.empty((n, self.fn.size1_out(0))), np.empty((n, self.fn.size1_out(1)))
        args = [np.ascontiguousarray(a, dtype=float) for a in (X, P, arm, *terms)]
        for i, a in enumerate(args):  # an (n, k) C array is CasADi's (k, n) column-major: one robot a column
            buf.set_arg(i, memoryview(a))
        buf.set_res(0, memoryview(dX))
        buf.set_res(1, memoryview(out))
        evaluate()
        return dX, out

    def agrees(self, X: np.ndarray, P: np.ndarray, arm: np.ndarray, terms: tuple[np.ndarray, ...],
               reference: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]) -> bool:
        """Whether the kernel gives ``reference(X)`` (Pinocchio's ``(dX, extra)``, robot by robot) with the
        instant's ``terms``, at ``X`` ``(n, nx)`` moved by :data:`PROBE` (a robot at rest under no torque would tell
        nothing of its inertias and kinematics), to :data:`AGREE_RTOL` relative to 1 + the value."""
        Xp = X + PROBE * np.linspace(1.0, 2.0, X.shape[1])
        want = reference(Xp)
        got = self(Xp, P, arm, *terms)
        return all(bool(np.all(np.abs(g - w) <= AGREE_RTOL * (1.0 + np.abs(w)))) for g, w in zip(got, want))


def parameters(models: Sequence[pin.Model]) -> tuple[np.ndarray, np.ndarray]:
    """Every robot's dynamic parameters ``(n, n_params)`` and armature ``(n, nv)``: the kernel's per-robot inputs."""
    return (np.stack([dynamic_parameters(m) for m in models]),
            np.stack([np.asarray(m.armature, dtype=float) for m in models]))


def closed_loop_function(ctrl: Controller, model: pin.Model, nominal: pin.Model | None) -> ca.Function:
    """``closed_loop_rhs_<law>(x, pi, armature, ref, ff, kp, kd) -> (dx, tau)``: ``ctrl``'s law on one robot of
    ``model``'s kinematics (every joint actuated, ``nq == nv``), in SX.

    ``nominal``: the model the law knows (``computed_torque``); its dynamic parameters and armature are constants of
    the function. ``kp`` and ``kd`` are the ``(nv, nv)`` gains flattened row-major (numpy's order).
    """
    nv = int(model.nv)
    robot = CasadiDynamics(model)
    x, pi, arm = ca.SX.sym("x", 2 * nv), ca.SX.sym("pi", robot.n_params), ca.SX.sym("armature", nv)
    ref, ff = ca.SX.sym("ref", 3 * nv), ca.SX.sym("ff", nv)
    kp, kd = ca.SX.sym("kp", nv * nv), ca.SX.sym("kd", nv * nv)
    q, v = x[:nv], x[nv:]
    known = CasadiDynamics(nominal) if nominal is not None else robot
    pi_known = dynamic_parameters(nominal) if nominal is not None else robot.default_pi
    # row-major gains read column-major are their transposes
    tau = ctrl.law_class.symbolic(q, v, (ref[:nv], ref[nv:2 * nv], ref[2 * nv:]), ff, ca.reshape(kp, nv, nv).T,
                                  ca.reshape(kd, nv, nv).T, list(range(nv)), known, pi_known)
    acc = robot.aba_expr(q, v, tau, pi, arm)
    return ca.Function(f"closed_loop_rhs_{ctrl.law}", [x, pi, arm, ref, ff, kp, kd], [ca.vertcat(v, acc), tau],
                       ["x", "pi", "armature", "ref", "ff", "kp", "kd"], ["dx", "tau"])


def forward_function(model: pin.Model) -> ca.Function:
    """``forward_rhs(x, pi, armature, tau) -> (dx, tau)``: the open loop of one robot of ``model``'s kinematics under
    the torques ``tau`` (``nq == nv``), in SX; the second output is ``tau`` itself."""
    nv = int(model.nv)
    robot = CasadiDynamics(model)
    x, pi, arm, tau = ca.SX.sym("x", 2 * nv), ca.SX.sym("pi", robot.n_params), ca.SX.sym("armature", nv), ca.SX.sym("tau", nv)
    acc = robot.aba_expr(x[:nv], x[nv:], tau, pi, arm)
    return ca.Function("forward_rhs", [x, pi, arm, tau], [ca.vertcat(x[nv:], acc), tau],
                       ["x", "pi", "armature", "tau"], ["dx", "tau_out"])


def hybrid_function(model: pin.Model, act: Sequence[int], una: Sequence[int],
                    passive: tuple[np.ndarray, np.ndarray, np.ndarray]) -> ca.Function:
    r"""``hybrid_rhs(y, pi, armature, q_a, v_a, a_a) -> (dy, [tau; a_u])``: one robot of ``model``'s kinematics under
    a hybrid plan, in SX. ``y = (q_u, v_u)`` the unactuated joints' state; ``q_a, v_a, a_a`` the driven joints' motion.

    :math:`M_{uu} a_u = \tau_u - h_u - M_{ua} a_a` with the passive torque :math:`\tau_u = -k (q_u - r) - d v_u`
    (``passive`` = ``(k, r, d)``), :math:`M` and :math:`h` read off the RNEA (affine in the acceleration: its Jacobian
    is :math:`M`, its value at zero :math:`h`); ``tau`` is every joint's RNEA torque at the whole acceleration.
    """
    nv, n_u = int(model.nv), len(una)
    robot = CasadiDynamics(model)
    y, pi, arm = ca.SX.sym("y", 2 * n_u), ca.SX.sym("pi", robot.n_params), ca.SX.sym("armature", nv)
    qa, va, aa = (ca.SX.sym(name, len(act)) for name in ("q_a", "v_a", "a_a"))
    q, v, a = ca.SX.zeros(nv), ca.SX.zeros(nv), ca.SX.sym("a", nv)
    q[list(act)], q[list(una)] = qa, y[:n_u]
    v[list(act)], v[list(una)] = va, y[n_u:]
    tau_of_a = robot.rnea_expr(q, v, a, pi, with_armature=False) + arm * a
    M = ca.jacobian(tau_of_a, a)
    h = ca.substitute(tau_of_a, a, ca.SX.zeros(nv))
    k, r, d = (ca.DM(np.asarray(x, dtype=float)) for x in passive)
    force = -k * (y[:n_u] - r) - d * y[n_u:] - h[list(una)] - M[list(una), list(act)] @ aa
    a_u = ca.solve(M[list(una), list(una)], force)
    a_full = ca.SX.zeros(nv)
    a_full[list(act)], a_full[list(una)] = aa, a_u
    tau = ca.substitute(tau_of_a, a, a_full)
    return ca.Function("hybrid_rhs", [y, pi, arm, qa, va, aa], [ca.vertcat(y[n_u:], a_u), ca.vertcat(tau, a_u)],
                       ["y", "pi", "armature", "q_a", "v_a", "a_a"], ["dy", "tau_and_a_u"])


def kernel(fn: ca.Function, build: bool) -> BatchKernel:
    """The :class:`BatchKernel` of ``fn``: compiled (``build``: if the kernel cache lacks it; else a cached library), or
    in the virtual machine where there is none."""
    return BatchKernel(compiled(fn, build) or fn)
