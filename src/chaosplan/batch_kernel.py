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

from chaosplan.dynamics import CasadiDynamics, dynamic_parameters

if TYPE_CHECKING:
    from chaosplan.controller import Controller

__all__ = ["BatchKernel", "closed_loop_function", "closed_loop_kernel", "forward_function", "kernel", "parameters"]

#: The start's check: the kernel's accelerations within this of Pinocchio's, relative to 1 + |a|.
AGREE_RTOL = 1e-9
#: How far the check moves the states (rad, rad/s; 1-2 times this, joint by joint): off rest and off the start.
PROBE = 0.3
class BatchKernel:
    """``rhs(x, pi, armature, *terms) -> (dx, tau)`` of one robot, evaluated for a batch at once.

    Args:
        fn: The one-robot function (compiled, or SX for the virtual machine): the state, the dynamic parameters and
            the armature of each robot, then the instant's terms, the same for the whole batch.
        nv: Velocity dimension.
    """

    def __init__(self, fn: ca.Function, nv: int) -> None:
        self.fn, self.nv = fn, int(nv)
        self._maps: dict[int, tuple[object, object]] = {}

    def _map(self, n: int) -> tuple[object, object]:
        if n not in self._maps:
            shared = list(range(3, self.fn.n_in()))  # every input after the robot's own three
            mapped = self.fn.map(f"{self.fn.name()}_{n}", "serial", n, shared, [])
            self._maps[n] = mapped.buffer()  # (buffer, evaluate); the mapped Function lives as long as its buffer
        return self._maps[n]

    def __call__(self, X: np.ndarray, P: np.ndarray, arm: np.ndarray, *terms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``dX`` ``(n, 2 nv)`` and the torques ``(n, nv)`` of the batch ``X`` ``(n, 2 nv)``.

        ``P`` ``(n, n_params)``, ``arm`` ``(n, nv)``: every robot's parameters; ``terms``: the function's other
        inputs (a closed loop's ``ref`` ``(3 nv,)`` (q, v, a), ``ff`` ``(nv,)``, ``kp`` and ``kd`` ``(nv, nv)``
        row-major as numpy holds them; a forward plan's ``tau`` ``(nv,)``).
        """
        n = X.shape[0]
        buf, evaluate = self._map(n)
        dX, tau = np.empty((n, 2 * self.nv)), np.empty((n, self.nv))
        args = [np.ascontiguousarray(a, dtype=float) for a in (X, P, arm, *terms)]
        for i, a in enumerate(args):  # an (n, k) C array is CasADi's (k, n) column-major: one robot a column
            buf.set_arg(i, memoryview(a))
        buf.set_res(0, memoryview(dX))
        buf.set_res(1, memoryview(tau))
        evaluate()
        return dX, tau

    def agrees(self, models: Sequence[pin.Model], X: np.ndarray, torque: Callable[[np.ndarray], np.ndarray],
               P: np.ndarray, arm: np.ndarray, terms: tuple[np.ndarray, ...]) -> bool:
        """Whether the kernel gives every robot's law torque (``torque(X)`` ``(n, nv)``, from Pinocchio) and its
        ``pin.aba`` with the instant's ``terms`` (ref, ff, kp, kd), at ``X`` ``(n, 2 nv)`` moved by :data:`PROBE` (a
        robot at rest under no torque would tell nothing of its inertias and kinematics)."""
        Xp = X + PROBE * np.linspace(1.0, 2.0, X.shape[1])
        applied = torque(Xp)
        dX, tau = self(Xp, P, arm, *terms)
        nv = self.nv
        for i, m in enumerate(models):
            a = pin.aba(m, m.createData(), Xp[i, :nv], Xp[i, nv:], applied[i])
            if not (np.all(np.abs(tau[i] - applied[i]) <= AGREE_RTOL * (1.0 + np.abs(applied[i])))
                    and np.all(np.abs(dX[i, nv:] - a) <= AGREE_RTOL * (1.0 + np.abs(a)))):
                return False
        return True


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


def kernel(fn: ca.Function, nv: int, build: bool) -> BatchKernel:
    """The :class:`BatchKernel` of ``fn``: compiled (``build``: if the kernel cache lacks it; else a cached library), or
    in the virtual machine where there is none."""
    from chaosplan.compiled import compiled

    return BatchKernel(compiled(fn, build) or fn, nv)


def closed_loop_kernel(ctrl: Controller, model: pin.Model, nominal: pin.Model | None, build: bool) -> BatchKernel:
    """The :func:`kernel` of :func:`closed_loop_function`."""
    return kernel(closed_loop_function(ctrl, model, nominal), int(model.nv), build)
