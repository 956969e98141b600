"""The uncertain parameters' effect on Pinocchio's dynamic parameters (:class:`UncertainInertia`)."""

from __future__ import annotations

import itertools
from typing import Any, Sequence

import numpy as np
import pinocchio as pin

from chaosplan.errors import ConfigError, RobotError
from chaosplan.pce import Distribution
from chaosplan.robot import resolve_frame
from chaosplan.uncertainty.base import Body, Payload, payload_on_the_world
from chaosplan.uncertainty.parameters import UncertainParameter
from chaosplan.uncertainty.registry import KINDS


class UncertainInertia:
    """Maps uncertain-parameter values to the dynamic-parameter vector of a model.

    Every parameter's kind (:data:`~chaosplan.uncertainty.KINDS`) says where it acts
    (:meth:`~chaosplan.uncertainty.base.Kind.resolve`, once) and what it changes there.

    Args:
        model: The robot's Pinocchio model (not modified).
        parameters: The uncertain parameters (may be empty: a deterministic robot).
        payloads: Known payloads, always attached.

    Raises:
        RobotError: A frame or link that does not exist (the message lists those that do).
        DistributionError: A distribution whose support allows a mass <= 0 or an
            inconsistent inertia; the message names the parameter.
    """

    def __init__(self, model: pin.Model, parameters: Sequence[UncertainParameter] = (), payloads: Sequence[Payload] = ()) -> None:
        self.model = model
        self.parameters = list(parameters)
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
        self._check_support()

    @property
    def n_params(self) -> int:
        return len(self.parameters)

    @property
    def names(self) -> list[str]:
        return [p.name for p in self.parameters]

    @property
    def distributions(self) -> list[Distribution]:
        return [p.distribution for p in self.parameters]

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

    def model_at(self, theta: Sequence[float] | np.ndarray) -> pin.Model:
        """A copy of the model with the inertias for ``theta`` (for Pinocchio's numeric algorithms)."""
        model = self.model.copy()
        for i, inertia in enumerate(self.body_inertias(theta), start=1):
            model.inertias[i] = inertia
        return model

    def _check_support(self) -> None:
        """Refuse a declaration whose support reaches an unphysical body.

        Mass-like parameters (:attr:`Kind.positive`) must have a support bounded away from
        zero; every corner of the box of supports (and the nominal point) must give
        physically consistent bodies and payloads (:meth:`Kind.check_consistent`).
        """
        ranges = []
        for p in self.parameters:
            lo, hi = (float(x) for x in p.distribution.support)
            KINDS[p.kind].check_support(p, lo, hi)
            if not np.isfinite(hi):
                hi = p.nominal + 10 * float(p.distribution.std)
            if not np.isfinite(lo):
                lo = p.nominal - 10 * float(p.distribution.std)
            ranges.append((lo, hi))
        corners = list(itertools.product(*ranges)) if len(ranges) <= 10 else []
        for theta in [tuple(self.nominal)] + corners:
            bodies = self._bodies(np.asarray(theta))
            for p in self.parameters:
                KINDS[p.kind].check_consistent(p, bodies, self._where[p.name], dict(zip(self.names, theta)))

    def to_dict(self) -> dict[str, Any]:
        """The declaration in SI units (for plan.json)."""
        return {"parameters": [p.to_dict() for p in self.parameters], "payloads": [pl.to_dict() for pl in self.payloads]}
