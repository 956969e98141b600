"""The uncertain parameters' effect on Pinocchio's dynamic parameters and on the joint effects (:class:`UncertainInertia`)."""

from __future__ import annotations

import itertools
from typing import Any, Sequence

import numpy as np
import pinocchio as pin

from chaosplan.errors import ConfigError, DistributionError, RobotError
from chaosplan.pce import Distribution
from chaosplan.robot import resolve_frame
from chaosplan.uncertainty.base import Body, Payload, payload_on_the_world
from chaosplan.uncertainty.correlation import mixing_matrix
from chaosplan.uncertainty.effects import EffectLayout, JointEffects, Wrench
from chaosplan.uncertainty.joint_friction import DEFAULT_SMOOTHING
from chaosplan.uncertainty.parameters import UncertainParameter
from chaosplan.uncertainty.registry import KINDS


class UncertainInertia:
    """Maps uncertain-parameter values to the dynamic-parameter vector of a model and to its joint effects.

    Every parameter's kind (:data:`~chaosplan.uncertainty.KINDS`) says where it acts
    (:meth:`~chaosplan.uncertainty.base.Kind.resolve`, once) and what it changes there: the
    inertias (:meth:`dynamic_parameters`, :meth:`model_at`) or, for the effect kinds (friction,
    armature, actuators, the start, wrenches), the :class:`~chaosplan.uncertainty.effects.JointEffects`
    of :meth:`effects_at` (None where no parameter is of those kinds: the robot as its URDF says).

    Args:
        model: The robot's Pinocchio model (not modified).
        parameters: The uncertain parameters (may be empty: a deterministic robot).
        payloads: Known payloads, always attached.
        duration: The motion's duration [s] where it is fixed (what an ``actuator_noise`` process spans), else None.
        sources: Each parameter's config key path (for messages; default ``uncertainty.parameters[i]``).
        correlation: ``uncertainty.correlation``'s groups of correlated normal parameters
            (:mod:`chaosplan.uncertainty.correlation`); empty: independent parameters.

    Raises:
        RobotError: A frame or link that does not exist (the message lists those that do).
        DistributionError: A distribution whose support allows a mass <= 0 or an
            inconsistent inertia; the message names the parameter.
    """

    def __init__(self, model: pin.Model, parameters: Sequence[UncertainParameter] = (), payloads: Sequence[Payload] = (),
                 duration: float | None = None, sources: Sequence[str] | None = None, correlation: Sequence[Any] = ()) -> None:
        self.model = model
        self.duration = duration
        self.parameters = list(parameters)
        self.sources = list(sources) if sources is not None else [f"uncertainty.parameters[{i}]" for i in range(len(self.parameters))]
        self.payloads = list(payloads)
        names = [p.name for p in self.parameters]
        if len(set(names)) != len(names):
            raise ConfigError("uncertainty.parameters", f"parameter names must be unique, got {names}")
        # Every frame and link name resolved once, by the rule of chaosplan.robot.resolve_frame / resolve_link.
        self._frame_ids: dict[str, int] = {}
        self._where: dict[str, int | None] = {}
        for p in self.parameters:
            self._where[p.name] = KINDS[p.kind].resolve(p, self)
        for pl in self.payloads:
            self.frame_id(pl.frame)
        self.layout = self._effect_layout() if any(KINDS[p.kind].effect for p in self.parameters) else None
        self.correlation = list(correlation)
        independent = [p.name for p in self.parameters if p.kind == "actuator_noise"]  # a process's modes are independent by construction
        self.mixing = mixing_matrix(self.correlation, self.names, self.distributions, independent=independent)
        self._check_support()

    def _effect_layout(self) -> EffectLayout:
        """The wrench slots (in declaration order) and every joint's Coulomb smoothing (one per joint)."""
        slots: list[Wrench] = []
        smoothing = np.full(self.model.nv, DEFAULT_SMOOTHING)
        set_by: dict[int, tuple[str, float]] = {}
        for p in self.parameters:
            where = self._where[p.name]
            slot = KINDS[p.kind].wrench_slot(p, where)
            if slot is not None and slot not in slots:
                slots.append(slot)
            eps = KINDS[p.kind].smoothing(p)
            if eps is not None and where is not None:
                if where in set_by and set_by[where][1] != eps:
                    raise ConfigError("uncertainty.parameters", f"parameters {set_by[where][0]!r} and {p.name!r} give joint {p.joint!r} "
                                      f"two Coulomb smoothings ({set_by[where][1]:g} and {eps:g}); one joint has one")
                set_by[where] = (p.name, eps)
                smoothing[where] = eps
        return EffectLayout(self.model.nv, smoothing, tuple(slots))

    @property
    def starts_uncertain(self) -> bool:
        """Whether a parameter moves the start state (kind ``initial_state``)."""
        return any(p.kind == "initial_state" for p in self.parameters)

    def effects_at(self, theta: Sequence[float] | np.ndarray) -> JointEffects | None:
        """The joint effects of the robot at parameter values ``theta`` (None: no effect kind declared)."""
        if self.layout is None:
            return None
        theta = np.asarray(theta, dtype=float).reshape(-1)
        eff = JointEffects.neutral(self.model.nv, self.layout.smoothing, list(self.layout.slots), self.duration)
        for p, value in zip(self.parameters, theta):
            KINDS[p.kind].change_effects(p, value, eff, self._where[p.name])
        return eff

    def effect_vectors_at(self, thetas: np.ndarray) -> np.ndarray:
        """The CasADi dynamics' effect vectors ``e`` (:class:`EffectLayout`) at several values: ``(n, layout.n)``."""
        assert self.layout is not None
        layout = self.layout
        return np.stack([layout.vector(self.effects_at(t)) for t in np.atleast_2d(np.asarray(thetas, dtype=float))])  # type: ignore[arg-type]

    def encoder_offsets_at(self, thetas: np.ndarray) -> np.ndarray | None:
        """The positions' encoder offsets ``(n, nv)`` at several values (None without ``sensor_bias``)."""
        if not any(p.kind == "sensor_bias" for p in self.parameters):
            return None
        return np.stack([e.encoder for e in (self.effects_at(t) for t in np.atleast_2d(np.asarray(thetas, dtype=float)))])  # type: ignore[union-attr]

    def disturbances_at(self, thetas: np.ndarray, t: np.ndarray) -> np.ndarray | None:
        """The actuator noise ``(n, len(t), nv)`` [N m] at several values and times (None without ``actuator_noise``)."""
        if not any(p.kind == "actuator_noise" for p in self.parameters):
            return None
        return np.stack([e.disturbance(t) for e in (self.effects_at(th) for th in np.atleast_2d(np.asarray(thetas, dtype=float)))])  # type: ignore[union-attr]

    def start_offsets_at(self, thetas: np.ndarray) -> np.ndarray:
        """The start-state offsets ``(dq0, dv0)`` at several values: ``(n, 2 nv)`` (zeros without ``initial_state``)."""
        thetas = np.atleast_2d(np.asarray(thetas, dtype=float))
        if not self.starts_uncertain:
            return np.zeros((thetas.shape[0], 2 * self.model.nv))
        return np.stack([np.concatenate([e.dq0, e.dv0]) for e in (self.effects_at(t) for t in thetas)])  # type: ignore[union-attr]

    @property
    def n_params(self) -> int:
        return len(self.parameters)

    @property
    def names(self) -> list[str]:
        return [p.name for p in self.parameters]

    @property
    def distributions(self) -> list[Distribution]:
        return [p.distribution for p in self.parameters]

    def draw(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` draws of the parameters ``(n, n_params)`` from the declared law (correlated groups through :attr:`mixing`)."""
        if self.mixing is None:
            return np.stack([d.sample(n, rng) for d in self.distributions], axis=1)
        xi = np.stack([d.sample_standard(n, rng) for d in self.distributions], axis=1) @ self.mixing.T
        return np.stack([d.to_physical(xi[:, k]) for k, d in enumerate(self.distributions)], axis=1)

    @property
    def nominal(self) -> np.ndarray:
        """The parameters' means: the robot a deterministic plan is made for."""
        return np.array([p.nominal for p in self.parameters], dtype=float)

    def frame_id(self, name: str) -> int:
        """The frame a payload's frame key names (:func:`chaosplan.robot.resolve_frame`), resolved once."""
        if name not in self._frame_ids:
            fid = resolve_frame(self.model, name)
            if self.model.frames[fid].parentJoint == 0:
                raise RobotError(payload_on_the_world(name))
            self._frame_ids[name] = fid
        return self._frame_ids[name]

    def payload_frames(self) -> list[str]:
        """The frames payloads are attached at: the uncertain ones, then the known ones."""
        return [str(q.frame) for q in self.parameters if KINDS[q.kind].attaches_payload] + [pl.frame for pl in self.payloads]

    def _bodies(self, theta: np.ndarray) -> list[Body]:
        """The joint bodies' own (m, c, I_C) with the link parameters applied (payloads not added)."""
        bodies = [Body(float(i.mass), np.array(i.lever), np.array(i.inertia)) for i in list(self.model.inertias)[1:]]
        # Order matters only between kinds on the same link (Kind.order; a stable sort keeps the declaration's order).
        for p, value in sorted(zip(self.parameters, theta), key=lambda pv: KINDS[pv[0].kind].order):
            KINDS[p.kind].change_bodies(p, value, bodies, self._where[p.name])
        return bodies

    def body_inertias(self, theta: Sequence[float] | np.ndarray) -> list[pin.Inertia]:
        """The inertia of every joint body (1..njoints-1) for parameter values ``theta``."""
        theta = np.asarray(theta, dtype=float).reshape(-1)
        if theta.size != self.n_params:
            raise ValueError(f"expected {self.n_params} parameter values, got {theta.size}")
        out = [pin.Inertia(b.mass, b.com, b.inertia) for b in self._bodies(theta)]
        attachments: list[Any] = [a for p, v in zip(self.parameters, theta) if (a := KINDS[p.kind].payload(p, v)) is not None]
        attachments += [(pl.frame, pl.mass, pl.com, pl.inertia) for pl in self.payloads]
        shifts = [(self._where[p.name], d) for p, v in zip(self.parameters, theta) if (d := KINDS[p.kind].payload_shift(p, v)) is not None]
        for frame, mass, com, inertia in attachments:
            fid = self.frame_id(str(frame))
            f = self.model.frames[fid]
            com = np.asarray(com, dtype=float) + sum((d for fr, d in shifts if fr == fid), np.zeros(3))
            local = pin.Inertia(float(mass), com, np.asarray(inertia, dtype=float))
            out[f.parentJoint - 1] = out[f.parentJoint - 1] + f.placement.act(local)
        return out

    def dynamic_parameters(self, theta: Sequence[float] | np.ndarray) -> np.ndarray:
        """Stacked dynamic parameters ``pi`` (10 per body) for parameter values ``theta``."""
        return np.concatenate([I.toDynamicParameters() for I in self.body_inertias(theta)])

    def dynamic_parameters_at(self, thetas: np.ndarray) -> np.ndarray:
        """``pi`` at several parameter values: (n_points, n_params) -> (n_points, 10 n_bodies)."""
        thetas = np.atleast_2d(np.asarray(thetas, dtype=float))
        return np.stack([self.dynamic_parameters(t) for t in thetas])

    def point_parameters_at(self, thetas: np.ndarray) -> np.ndarray:
        """What the CasADi dynamics of a point take (:func:`chaosplan.dynamics.effects.point_dynamics`): ``pi``,
        then the effect vector ``e`` where an effect kind is declared: ``(n_points, n_pi [+ layout.n])``."""
        pis = self.dynamic_parameters_at(thetas)
        return pis if self.layout is None else np.hstack([pis, self.effect_vectors_at(thetas)])

    def model_at(self, theta: Sequence[float] | np.ndarray, armature: bool = True) -> pin.Model:
        """A copy of the model with the inertias and (``armature``) the armature for ``theta`` (for Pinocchio's numeric
        algorithms; without the armature: the model a computed-torque controller knows, the URDF's joints).

        The other joint effects (friction, actuators, wrenches, the start) are :meth:`effects_at`'s.
        """
        return self._model(theta, self.effects_at(theta) if armature else None)

    def _model(self, theta: Sequence[float] | np.ndarray, effects: JointEffects | None) -> pin.Model:
        """A copy of the model with the inertias for ``theta`` and the armature of ``effects``."""
        model = self.model.copy()
        for i, inertia in enumerate(self.body_inertias(theta), start=1):
            model.inertias[i] = inertia
        if effects is not None and np.any(effects.armature_delta):
            model.armature = np.asarray(model.armature, dtype=float) + effects.armature_delta
        return model

    def actuator_ranges(self, uncertain: bool, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Every joint's actuator gain and bias over the family: ``(k_min, k_max, beta_min, beta_max)``, ``(nv,)`` each.

        Over each ``actuator`` parameter's support where it is bounded, else over its values at ``points``
        (the planning points, ``(n, n_params)``); the nominal values for a deterministic plan (``uncertain``
        False). Gains multiply and biases add, so the extremes are those of the factors and terms.
        """
        nv = self.model.nv
        k_lo, k_hi, b_lo, b_hi = np.ones(nv), np.ones(nv), np.zeros(nv), np.zeros(nv)
        for i, p in enumerate(self.parameters):
            if p.kind != "actuator":
                continue
            j = int(self._where[p.name])  # type: ignore[arg-type]
            lo, hi = (float(x) for x in p.distribution.support)
            if not uncertain:
                lo = hi = p.nominal
            elif not (np.isfinite(lo) and np.isfinite(hi)):
                lo, hi = float(np.min(points[:, i])), float(np.max(points[:, i]))
            if p.component == "gain":
                k_lo[j], k_hi[j] = k_lo[j] * lo, k_hi[j] * hi
            else:
                b_lo[j], b_hi[j] = b_lo[j] + lo, b_hi[j] + hi
        return k_lo, k_hi, b_lo, b_hi

    def robot_at(self, theta: Sequence[float] | np.ndarray) -> tuple[pin.Model, JointEffects | None]:
        """:meth:`model_at` and :meth:`effects_at` (computed once): what a replayer takes for the robot at ``theta``."""
        effects = self.effects_at(theta)
        return self._model(theta, effects), effects

    def _check_support(self) -> None:
        """Refuse a declaration whose support reaches an unphysical body.

        Mass-like parameters (:attr:`Kind.positive`) must have a support bounded away from
        zero; every corner of the box of supports (and the nominal point) must give
        physically consistent bodies and payloads (:meth:`Kind.check_consistent`).
        """
        ranges = []
        for p, source in zip(self.parameters, self.sources):
            lo, hi = (float(x) for x in p.distribution.support)
            try:
                KINDS[p.kind].check_support(p, lo, hi)
            except DistributionError as exc:  # with its declaration's key path
                raise DistributionError(f"{source}.distribution: {exc}") from None
            if KINDS[p.kind].effect:  # no body changes: only its nominal value enters the corners
                ranges.append((p.nominal, p.nominal))
                continue
            if not np.isfinite(hi):
                hi = p.nominal + 10 * float(p.distribution.std)
            if not np.isfinite(lo):
                lo = p.nominal - 10 * float(p.distribution.std)
            ranges.append((lo, hi))
        varying = sum(lo != hi for lo, hi in ranges)
        corners = list(itertools.product(*(sorted({lo, hi}) for lo, hi in ranges))) if varying <= 10 else []
        for theta in [tuple(self.nominal)] + corners:
            bodies = self._bodies(np.asarray(theta))
            for p in self.parameters:
                KINDS[p.kind].check_consistent(p, bodies, self._where[p.name], dict(zip(self.names, theta)))

    def to_dict(self) -> dict[str, Any]:
        """The declaration in SI units (for plan.json)."""
        out = {"parameters": [p.to_dict() for p in self.parameters], "payloads": [pl.to_dict() for pl in self.payloads],
               "dimension": self.n_params}
        return {**out, "correlation": self.correlation} if self.correlation else out
