r"""The tracking controller of closed-loop plans (``formulation: closed_loop``).

A real arm never runs a torque plan open loop: it tracks a reference with a
controller, and every robot of the family runs the same controller. A closed-loop
plan is the reference :math:`q_{ref}(t)` (a B-spline of every joint), the feed-forward
:math:`\tau_{ff}(t)` (a B-spline of the actuated joints, or zero) and the gains; the
torque each robot applies depends on its own state :math:`(q, \dot q)`:

* ``pd``: :math:`\tau_a = \tau_{ff}(t) + K_p(t)\,(q_{ref} - q) + K_d(t)\,(\dot q_{ref} - \dot q)`,
  :math:`K_p, K_d \in \mathbb{R}^{n_a \times n_v}` (a diagonal gain per actuated joint, or
  full-state feedback: a row per actuated joint over every joint's error, as LQR-style
  stabilisation of an underactuated robot does);
* ``computed_torque`` (every joint actuated):
  :math:`\tau = \tau_{ff}(t) + \mathrm{RNEA}_{\hat\pi}(q, \dot q,\ \ddot q_{ref} + K_p e + K_d \dot e)`
  with the **nominal** model's inverse dynamics :math:`\hat\pi` (what the controller
  knows); only the nominal robot tracks exactly, the family's error is what the gains
  must keep small.

The feed-forward is a spline (decision variables), zero, or ``nominal``: the nominal
model's inverse dynamics along the reference, :math:`\tau_{ff} = \mathrm{RNEA}_{\hat\pi}(q_{ref}, \dot q_{ref}, \ddot q_{ref})`
(the nominal robot then tracks the reference exactly, and the reference is the motion).

Unactuated joints get their passive torque :math:`-k (q - q_{rest}) - d\,\dot q` (the
``hybrid`` section). Gains are constant or piecewise linear in time between
``gain_points`` equally spaced values (:meth:`Controller.gain_weights`).

:class:`Controller` is the numeric form (replay, export, ``plan.json``);
:func:`torque_function` the symbolic one of the NLP (the same law, checked against each
other in the tests). What depends on the law (its torque in both forms, their derivatives,
its config checks, its feed-forward start) is its class in :mod:`chaosplan.laws`
(registry :data:`~chaosplan.laws.LAWS`; adding a law: that package's docstring).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
import pinocchio as pin

from chaosplan.bspline import ClampedBSpline
from chaosplan.errors import ConfigError
from chaosplan.laws import LAWS, Law

__all__ = ["LAWS", "Controller", "controller_from_config", "gain_weights", "torque_function"]


def gain_weights(s: np.ndarray, n_g: int) -> np.ndarray:
    """Weights ``(len(s), n_g)`` of the gain values at normalised times ``s`` in [0, 1]: linear
    interpolation between ``n_g`` equally spaced points (hat functions; ones for ``n_g = 1``)."""
    s = np.clip(np.asarray(s, dtype=float).reshape(-1), 0.0, 1.0)
    if n_g == 1:
        return np.ones((s.size, 1))
    nodes = np.linspace(0.0, 1.0, n_g)
    return np.maximum(0.0, 1.0 - np.abs(s[:, None] - nodes[None, :]) * (n_g - 1))


@dataclass
class Controller:
    """A tracking controller with its gains (and feed-forward), as ``plan.json`` records it.

    Attributes:
        law: ``pd`` or ``computed_torque``.
        joint_names: Every joint, in model order (the columns of the gains).
        actuated: Indices of the actuated joints (the rows of the gains and the feed-forward's columns).
        kp: Position gains at the ``n_g`` gain points, ``(n_g, n_a, nv)`` (N m/rad for ``pd``, 1/s^2 for ``computed_torque``).
        kd: Velocity gains, ``(n_g, n_a, nv)`` (N m s/rad, or 1/s).
        feedforward: Control points of :math:`\\tau_{ff}` ``(n_ff, n_a)`` [N m] of a clamped B-spline of
            ``degree`` over [0, t_f]; None: zero (or ``nominal_feedforward``).
        degree: The feed-forward spline's degree.
        nominal_feedforward: :math:`\\tau_{ff}` is the nominal model's ``pin.rnea`` along the reference.
    """

    law: str
    joint_names: list[str]
    actuated: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    feedforward: np.ndarray | None = None
    degree: int = 5
    nominal_feedforward: bool = False

    @property
    def law_class(self) -> type[Law]:
        """The law's class (:data:`chaosplan.laws.LAWS`)."""
        return LAWS[self.law]

    @property
    def needs_nominal(self) -> bool:
        """Whether the law uses the nominal model (computed torque, or the nominal feed-forward)."""
        return self.law_class.needs_nominal or self.nominal_feedforward

    @property
    def n_a(self) -> int:
        return int(self.actuated.size)

    @property
    def nv(self) -> int:
        return len(self.joint_names)

    @property
    def n_g(self) -> int:
        return int(self.kp.shape[0])

    def gains_at(self, t: np.ndarray, t_f: float) -> tuple[np.ndarray, np.ndarray]:
        """``K_p``, ``K_d`` at times ``t`` [s], ``(len(t), n_a, nv)`` each."""
        w = gain_weights(np.asarray(t, dtype=float) / t_f, self.n_g)
        return np.einsum("tg,gij->tij", w, self.kp), np.einsum("tg,gij->tij", w, self.kd)

    def feedforward_at(self, t: np.ndarray, t_f: float, reference: tuple[np.ndarray, ...] | None = None, nominal: pin.Model | None = None) -> np.ndarray:
        """:math:`\\tau_{ff}` at times ``t`` [s], ``(len(t), n_a)`` [N m].

        A nominal feed-forward needs the reference there (``(q, v, a)``, ``(len(t), nv)`` each) and the nominal model.
        """
        t = np.asarray(t, dtype=float).reshape(-1)
        out = self.spline_feedforward_at(t, t_f)
        if self.nominal_feedforward:
            if reference is None or nominal is None:
                raise ConfigError("controller.feedforward", "a nominal feed-forward needs the reference and the nominal model")
            data = nominal.createData()
            for k, (q, v, a) in enumerate(zip(*reference)):
                out[k] += pin.rnea(nominal, data, q, v, a)[self.actuated]
        return out

    def spline_feedforward_at(self, t: np.ndarray, t_f: float) -> np.ndarray:
        """The spline part of :math:`\\tau_{ff}` at times ``t`` [s], ``(len(t), n_a)`` [N m] (zeros without a spline)."""
        t = np.asarray(t, dtype=float).reshape(-1)
        if self.feedforward is None:
            return np.zeros((t.size, self.n_a))
        spl = ClampedBSpline(self.degree, self.feedforward.shape[0])
        return spl.evaluate(self.feedforward, np.clip(t, 0.0, t_f), t_f, 0)

    def _require_nominal(self, nominal: tuple[pin.Model, Any] | None) -> None:
        if self.needs_nominal and nominal is None:
            raise ConfigError("controller", f"the {self.law} law{' with a nominal feed-forward' if self.nominal_feedforward else ''} needs the nominal model")

    def whole_feedforward(self, ff: np.ndarray, ref: tuple[np.ndarray, np.ndarray, np.ndarray],
                           nominal: tuple[pin.Model, Any] | None) -> np.ndarray:
        """``ff`` plus, with a nominal feed-forward, the nominal robot's inverse dynamics along the reference."""
        if not self.nominal_feedforward:
            return ff
        assert nominal is not None
        return ff + pin.rnea(nominal[0], nominal[1], ref[0], ref[1], ref[2])[self.actuated]

    def torque(self, q: np.ndarray, v: np.ndarray, ref: tuple[np.ndarray, np.ndarray, np.ndarray], ff: np.ndarray,
               kp: np.ndarray, kd: np.ndarray, nominal: tuple[pin.Model, Any] | None = None) -> np.ndarray:
        """The actuated torques ``(n_a,)`` [N m] of a robot in state ``(q, v)`` at one instant.

        Args:
            ref: ``(q_ref, v_ref, a_ref)`` at that instant, ``(nv,)`` each.
            ff: The feed-forward there, ``(n_a,)``; ``kp``, ``kd``: the gains there, ``(n_a, nv)``.
            nominal: ``(model, data)`` of the nominal robot (``computed_torque`` only).
        """
        self._require_nominal(nominal)
        return self.law_class.torque(q, v, ref, self.whole_feedforward(ff, ref, nominal), kp, kd, self.actuated, nominal)

    def torque_batch(self, Q: np.ndarray, V: np.ndarray, ref: tuple[np.ndarray, np.ndarray, np.ndarray], ff: np.ndarray,
                     kp: np.ndarray, kd: np.ndarray, nominal: tuple[pin.Model, Any] | None = None,
                     feedforward_included: bool = False) -> np.ndarray:
        """:meth:`torque` of a batch of robots at one instant: states ``Q``, ``V`` ``(n, nv)``, torques ``(n, n_a)`` [N m].

        The law's arithmetic is one numpy pass over the batch (:meth:`chaosplan.laws.Law.torque_batch`);
        what needs Pinocchio (computed torque's ``pin.rnea``) stays per robot. ``feedforward_included``:
        ``ff`` is the whole feed-forward, a nominal one already added (it is the same for every robot:
        :func:`chaosplan.integrate_batch.closed_loop_terms` computes it once per time).
        """
        self._require_nominal(nominal)
        ff = ff if feedforward_included else self.whole_feedforward(ff, ref, nominal)
        return self.law_class.torque_batch(np.asarray(Q, dtype=float), np.asarray(V, dtype=float), ref, ff, kp, kd,
                                           self.actuated, nominal)

    def torque_rows(self, Q: np.ndarray, V: np.ndarray, ref: tuple[np.ndarray, np.ndarray, np.ndarray], ff: np.ndarray,
                    kp: np.ndarray, kd: np.ndarray, nominal: tuple[pin.Model, Any] | None = None) -> Iterable[np.ndarray]:
        """:meth:`torque_batch` robot by robot, each row computed as it is read (:meth:`chaosplan.laws.Law.torque_rows`);
        ``ff`` is the whole feed-forward (a nominal one included)."""
        self._require_nominal(nominal)
        return self.law_class.torque_rows(Q, V, ref, ff, kp, kd, self.actuated, nominal)

    def torque_derivatives(self, q: np.ndarray, v: np.ndarray, ref: tuple[np.ndarray, np.ndarray, np.ndarray],
                           kp: np.ndarray, kd: np.ndarray, nominal: tuple[pin.Model, Any] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``d tau_a/d q``, ``d tau_a/d v`` ``(n_a, nv)`` each of :meth:`torque` (the feed-forward does not depend on the state)."""
        return self.law_class.derivatives(q, v, ref, kp, kd, self.actuated, nominal)

    def to_dict(self, t_f: float) -> dict[str, Any]:
        """``plan.json``'s ``controller``: law, joints, gains at their times [s], feed-forward spline on its knots [s]."""
        ff: Any = None
        if self.nominal_feedforward:
            ff = "nominal"
        elif self.feedforward is not None:
            spl = ClampedBSpline(self.degree, self.feedforward.shape[0])
            ff = {"degree": self.degree, "knots": spl.knots_seconds(t_f).tolist(), "control_points": self.feedforward.tolist()}
        return {
            "law": self.law,
            "actuated_joints": [self.joint_names[i] for i in self.actuated],
            "gain_times": (np.linspace(0.0, t_f, self.n_g) if self.n_g > 1 else np.zeros(1)).tolist(),
            "kp": self.kp.tolist(),
            "kd": self.kd.tolist(),
            "feedforward": ff,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any], joint_names: list[str]) -> "Controller":
        """The controller of ``plan.json`` (checked against the plan's joints).

        Raises:
            ConfigError: A missing field, an unknown law or joint, or gains of the wrong shape.
        """
        try:
            law, act_names, kp, kd, ff = d["law"], list(d["actuated_joints"]), np.asarray(d["kp"], float), np.asarray(d["kd"], float), d.get("feedforward")
        except KeyError as exc:
            raise ConfigError(f"controller.{exc.args[0]}", "missing from plan") from None
        if law not in LAWS:
            raise ConfigError("controller.law", f"unknown law {law!r}; known: {', '.join(LAWS)}")
        missing = [n for n in act_names if n not in joint_names]
        if missing:
            raise ConfigError("controller.actuated_joints", f"joints {missing} are not among the plan's joints {joint_names}")
        act = np.array([joint_names.index(n) for n in act_names], dtype=int)
        for key, K in (("kp", kp), ("kd", kd)):
            if K.ndim != 3 or K.shape[1:] != (act.size, len(joint_names)) or not np.all(np.isfinite(K)):
                raise ConfigError(f"controller.{key}", f"must be finite gains of shape (n_g, {act.size}, {len(joint_names)}), got {K.shape}")
        if kp.shape[0] != kd.shape[0]:
            raise ConfigError("controller.kd", f"has {kd.shape[0]} gain points, kp has {kp.shape[0]}")
        P, degree = None, 5
        if ff == "nominal":
            return cls(law, list(joint_names), act, kp, kd, None, degree, nominal_feedforward=True)
        if isinstance(ff, str):
            raise ConfigError("controller.feedforward", f"unknown feed-forward {ff!r}: a spline {{degree, knots, control_points}}, 'nominal' or null")
        if ff is not None:
            P, degree = np.asarray(ff["control_points"], dtype=float), int(ff["degree"])
            if P.ndim != 2 or P.shape[1] != act.size or not np.all(np.isfinite(P)):
                raise ConfigError("controller.feedforward.control_points", f"must be finite, (n_ff, {act.size}), got {P.shape}")
        return cls(law, list(joint_names), act, kp, kd, P, degree)


# --------------------------------------------------------------------------- from the config


def _gain_matrix(spec: Any, key: str, act: np.ndarray, nv: int) -> tuple[np.ndarray, np.ndarray]:
    """A gain ``(n_a, nv)`` from ``controller.kp``/``kd`` and the mask of its entries (diagonal or full)."""
    n_a = act.size
    rows = list(spec)
    if rows and all(isinstance(r, (list, tuple)) for r in rows):
        K = np.asarray(rows, dtype=float)
        if K.shape != (n_a, nv):
            raise ConfigError(f"controller.{key}", f"a gain matrix needs {n_a} rows (actuated joints) of {nv} columns (every joint), got {K.shape}")
        return K, np.ones((n_a, nv), dtype=bool)
    if any(isinstance(r, (list, tuple)) for r in rows):
        raise ConfigError(f"controller.{key}", "mixes numbers and rows: give one number per actuated joint, or a matrix")
    if len(rows) != n_a:
        raise ConfigError(f"controller.{key}", f"needs one gain per actuated joint ({n_a}), got {len(rows)}")
    K, mask = np.zeros((n_a, nv)), np.zeros((n_a, nv), dtype=bool)
    K[np.arange(n_a), act] = np.asarray(rows, dtype=float)
    mask[np.arange(n_a), act] = True
    return K, mask


@dataclass
class ControllerSpec:
    """The validated ``controller`` section: the law, the start gains, which entries are free, their bounds.

    Attributes:
        law: ``pd`` or ``computed_torque``.
        actuated: Indices of the actuated joints.
        kp: The given gains ``(n_a, nv)`` (fixed, or the decision variables' start); ``kd`` likewise.
        kp_mask: The entries that are gains (diagonal, or every entry of a matrix); ``kd_mask`` likewise.
        optimize: Whether the gains are decision variables.
        kp_bounds: ``(lower, upper)`` of every free entry of ``kp`` (``optimize`` only); ``kd_bounds`` likewise.
        gain_points: The number of gain values in time.
        feedforward: Whether :math:`\\tau_{ff}` is a spline (decision variables).
        nominal_feedforward: Whether :math:`\\tau_{ff}` is the nominal model's inverse dynamics along the reference.
    """

    law: str
    actuated: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    kp_mask: np.ndarray
    kd_mask: np.ndarray
    optimize: bool
    kp_bounds: tuple[float, float] | None
    kd_bounds: tuple[float, float] | None
    gain_points: int
    feedforward: bool
    nominal_feedforward: bool = False

    @property
    def law_class(self) -> type[Law]:
        """The law's class (:data:`chaosplan.laws.LAWS`)."""
        return LAWS[self.law]

    def given_gains(self) -> tuple[np.ndarray, np.ndarray]:
        """The given ``kp``, ``kd`` at every gain point (constant in time), ``(n_g, n_a, nv)`` each."""
        return np.repeat(self.kp[None], self.gain_points, axis=0), np.repeat(self.kd[None], self.gain_points, axis=0)

    def controller(self, joint_names: list[str], kp: np.ndarray | None = None, kd: np.ndarray | None = None,
                   feedforward: np.ndarray | None = None, degree: int = 5) -> Controller:
        """The numeric controller with gains ``(n_g, n_a, nv)`` (default: the given ones, constant)."""
        given = self.given_gains()
        kp = given[0] if kp is None else kp
        kd = given[1] if kd is None else kd
        return Controller(self.law, list(joint_names), self.actuated, kp, kd, feedforward if self.feedforward else None, degree,
                          self.nominal_feedforward)


def controller_from_config(cfg: Any, joint_names: list[str], actuated: np.ndarray) -> ControllerSpec:
    """The controller of ``cfg.controller`` for a robot of ``joint_names`` with ``actuated`` joints.

    Raises:
        ConfigError: Gains of the wrong shape, start gains outside their bounds, or
            ``computed_torque`` on an underactuated robot.
    """
    c = cfg.controller
    nv = len(joint_names)
    act = np.asarray(actuated, dtype=int)
    LAWS[c.law].check(c.feedforward, act.size, nv)
    if c.feedforward == "nominal" and act.size != nv:
        raise ConfigError("controller.feedforward", "nominal (inverse dynamics along the reference) needs every joint actuated; use spline or zero")
    kp, kp_mask = _gain_matrix(c.kp, "kp", act, nv)
    kd, kd_mask = _gain_matrix(c.kd, "kd", act, nv)
    kp_b = kd_b = None
    if c.optimize_gains:
        kp_b, kd_b = (float(c.kp_bounds.lower), float(c.kp_bounds.upper)), (float(c.kd_bounds.lower), float(c.kd_bounds.upper))
        for key, K, mask, (lo, hi) in (("kp", kp, kp_mask, kp_b), ("kd", kd, kd_mask, kd_b)):
            if np.any(K[mask] < lo) or np.any(K[mask] > hi):
                raise ConfigError(f"controller.{key}", f"the start gains must lie within {key}_bounds [{lo:g}, {hi:g}]")
    return ControllerSpec(c.law, act, kp, kd, kp_mask, kd_mask, bool(c.optimize_gains), kp_b, kd_b, int(c.gain_points),
                          c.feedforward == "spline", c.feedforward == "nominal")


# --------------------------------------------------------------------------- symbolic


def torque_function(spec: ControllerSpec, dynamics: Any, pi_nominal: np.ndarray) -> ca.Function:
    r"""``controller_torque(x, ref, ff, kp, kd) -> tau_a``: the law in CasADi (SX).

    ``x = (q, v)`` ``(2 nv,)``; ``ref = (q_ref, v_ref, a_ref)`` ``(3 nv,)``; ``ff`` ``(n_a,)``;
    ``kp``, ``kd`` the gains column-major flattened, ``(n_a nv,)``. ``computed_torque`` uses
    the nominal dynamic parameters ``pi_nominal`` (what the controller knows).
    """
    nv, n_a = dynamics.nv, spec.actuated.size
    x, ref = ca.SX.sym("x", 2 * nv), ca.SX.sym("ref", 3 * nv)
    ff, kp, kd = ca.SX.sym("ff", n_a), ca.SX.sym("kp", n_a * nv), ca.SX.sym("kd", n_a * nv)
    Kp, Kd = ca.reshape(kp, n_a, nv), ca.reshape(kd, n_a, nv)
    q, v = x[:nv], x[nv:]
    act = [int(i) for i in spec.actuated]
    ff_all = ff + dynamics.rnea(ref[:nv], ref[nv : 2 * nv], ref[2 * nv :], ca.DM(pi_nominal))[act] if spec.nominal_feedforward else ff
    tau = LAWS[spec.law].symbolic(q, v, (ref[:nv], ref[nv : 2 * nv], ref[2 * nv :]), ff_all, Kp, Kd, act, dynamics, pi_nominal)
    return ca.Function("controller_torque", [x, ref, ff, kp, kd], [tau], ["x", "ref", "ff", "kp", "kd"], ["tau_a"])
