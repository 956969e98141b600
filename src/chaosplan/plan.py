"""The portable plan: what a user replays with nothing but a B-spline evaluator.

``plan.json`` holds the formulation, t_f, the spline's degree, its knots in
seconds, the control points, the quantity the spline parameterises (``q`` for
an inverse-dynamics or hybrid plan, ``tau`` for a forward one), the joint names in
order, the joints the spline drives (``driven_joints``: its columns; a hybrid plan
drives only the actuated joints, the others move passively), the robot and the
uncertainty declaration with every distribution's parameters in SI units, the
initial state ``q0``, ``v0`` every robot starts from, and (hybrid plans) the
``passive`` spring/damper torques of the unactuated joints, and (closed-loop plans) the
``controller`` every robot runs: its law, gains and feed-forward
(:class:`chaosplan.controller.Controller`): everything a replay needs. A closed-loop
plan's spline is the reference :math:`q_{ref}(t)` of every joint.
A plan written without ``driven_joints`` drives every joint; one written without
``q0``/``v0`` (before they were recorded) is replayed from its config's ``task``.
Replaying it needs only ``scipy.interpolate.BSpline(knots, control_points, degree)``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from chaosplan.bspline import ClampedBSpline
from chaosplan.controller import Controller
from chaosplan.errors import ConfigError

PLAN_FORMAT = "chaosplan.plan/1"


class ScenarioLike(Protocol):
    """What a plan reads of the scenario it is made for (:class:`chaosplan.scenario.Scenario` is one).

    Spelled out here so that the plan, a record below the scenario, names no module above it.
    """

    @property
    def config(self) -> Any: ...  # the validated RunConfig: mode, robot.urdf, robot.locked_joints

    @property
    def robot(self) -> Any: ...  # joint_names

    @property
    def spline(self) -> ClampedBSpline: ...

    @property
    def inertia(self) -> Any: ...  # to_dict(): the uncertainty declaration

    @property
    def q0(self) -> np.ndarray: ...

    @property
    def v0(self) -> np.ndarray: ...

    @property
    def hybrid(self) -> Any: ...  # None, or the split whose passive_dict() the plan records


@dataclass
class Plan:
    """A solved plan.

    Attributes:
        formulation: ``"inverse"`` (Eq. 18/50), ``"forward"`` (Eq. 17/43), ``"hybrid"`` (Eq. 19/55) or
            ``"closed_loop"`` (the reference of a tracking controller, :mod:`chaosplan.formulations.closed_loop`).
        mode: ``"deterministic"`` or ``"uncertain"``.
        quantity: What the spline parameterises: ``"q"`` (joint positions, rad or m) or ``"tau"`` (torques, N m).
        joint_names: The robot's joints, in the model's order.
        degree: B-spline degree.
        control_points: (n_ctrl, n_joints).
        t_f: Duration [s].
        robot: The robot name as configured (``planar_2link``, ``erd:ur5``, a path).
        uncertainty: The uncertainty declaration (SI units).
        locked_joints: Joints locked in the model, with their values.
        driven_joints: The joints the spline drives, in the order of its columns; None
            (the default, and plans written without the field): every joint of
            ``joint_names``. A hybrid plan drives the actuated joints only.
        q0: Initial joint positions ``(nq,)`` of every robot's replay; None: unknown (older plans).
        v0: Initial joint velocities ``(nv,)``; None: unknown.
        passive: Passive torques of unactuated joints, ``{joint: {stiffness, rest, damping}}``
            (N m/rad, rad, N m s/rad): tau = -k (q - q_rest) - d qdot.
        controller: The tracking controller of a closed-loop plan (None otherwise).
    """

    formulation: str
    mode: str
    quantity: str
    joint_names: list[str]
    degree: int
    control_points: np.ndarray
    t_f: float
    robot: str
    uncertainty: dict[str, Any] = field(default_factory=dict)
    locked_joints: dict[str, float] = field(default_factory=dict)
    driven_joints: list[str] | None = None
    q0: np.ndarray | None = None
    v0: np.ndarray | None = None
    passive: dict[str, dict[str, float]] = field(default_factory=dict)
    controller: Controller | None = None

    def initial_state(self, scn: "ScenarioLike | None" = None) -> tuple[np.ndarray, np.ndarray]:
        """``(q0, v0)`` of a replay: the plan's own, else (an older plan) the scenario's.

        Raises:
            ConfigError: The plan records no initial state and no scenario is given.
        """
        if self.q0 is not None and self.v0 is not None:
            return np.asarray(self.q0, dtype=float), np.asarray(self.v0, dtype=float)
        if scn is None:
            raise ConfigError("q0", "the plan records no initial state (written before chaosplan recorded it); give its scenario")
        return scn.q0, scn.v0

    def passive_torques(self, scn: "ScenarioLike | None" = None) -> dict[str, dict[str, float]]:
        """The passive torques of a replay: the plan's own, else (an older plan) the scenario's."""
        if self.passive or self.q0 is not None or scn is None or scn.hybrid is None:
            return dict(self.passive)
        return scn.hybrid.passive_dict()

    @property
    def driven(self) -> list[str]:
        """The joints the spline's columns drive, in order (every joint when ``driven_joints`` is None)."""
        return list(self.joint_names) if self.driven_joints is None else list(self.driven_joints)

    @property
    def driven_indices(self) -> list[int]:
        """Indices of :attr:`driven` in ``joint_names``.

        Raises:
            ConfigError: A driven joint is not one of ``joint_names``.
        """
        out = []
        for name in self.driven:
            if name not in self.joint_names:
                raise ConfigError("driven_joints", f"joint {name!r} is not one of the plan's joints {list(self.joint_names)}")
            out.append(list(self.joint_names).index(name))
        return out

    @property
    def spline(self) -> ClampedBSpline:
        return ClampedBSpline(self.degree, self.control_points.shape[0])

    def evaluate(self, t: np.ndarray, derivative: int = 0) -> np.ndarray:
        """The planned quantity (or its time derivative) at times ``t`` [s]: (len(t), n_joints)."""
        return self.spline.evaluate(self.control_points, np.clip(t, 0.0, self.t_f), self.t_f, derivative)

    @classmethod
    def from_scenario(
        cls, scn: "ScenarioLike", formulation: str, quantity: str, P: np.ndarray, t_f: float, driven_joints: list[str] | None = None,
        controller: Controller | None = None,
    ) -> "Plan":
        """A plan of ``scn``'s robot: control points ``P`` (n_ctrl, n_driven), duration ``t_f`` [s]."""
        cfg = scn.config
        return cls(
            formulation=formulation,
            mode=cfg.mode,
            quantity=quantity,
            joint_names=scn.robot.joint_names,
            degree=scn.spline.degree,
            control_points=np.asarray(P, dtype=float),
            t_f=float(t_f),
            robot=cfg.robot.urdf,
            uncertainty=scn.inertia.to_dict(),
            locked_joints=dict(cfg.robot.locked_joints),
            driven_joints=None if driven_joints is None else list(driven_joints),
            q0=np.asarray(scn.q0, dtype=float),
            v0=np.asarray(scn.v0, dtype=float),
            passive=scn.hybrid.passive_dict() if scn.hybrid is not None else {},
            controller=controller,
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": PLAN_FORMAT,
            "formulation": self.formulation,
            "mode": self.mode,
            "quantity": self.quantity,
            "joint_names": list(self.joint_names),
            "driven_joints": self.driven,
            "t_f": self.t_f,
            "degree": self.degree,
            "knots": self.spline.knots_seconds(self.t_f).tolist(),
            "control_points": self.control_points.tolist(),
            "robot": self.robot,
            "locked_joints": dict(self.locked_joints),
            "uncertainty": self.uncertainty,
            "q0": None if self.q0 is None else np.asarray(self.q0, dtype=float).tolist(),
            "v0": None if self.v0 is None else np.asarray(self.v0, dtype=float).tolist(),
            "passive": dict(self.passive),
            "controller": None if self.controller is None else self.controller.to_dict(self.t_f),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Plan":
        try:
            if d.get("format") != PLAN_FORMAT:
                raise ConfigError("format", f"not a chaosplan plan (expected {PLAN_FORMAT!r}, got {d.get('format')!r})")
            return cls(
                formulation=d["formulation"],
                mode=d["mode"],
                quantity=d["quantity"],
                joint_names=list(d["joint_names"]),
                degree=int(d["degree"]),
                control_points=np.asarray(d["control_points"], dtype=float),
                t_f=float(d["t_f"]),
                robot=d["robot"],
                uncertainty=d.get("uncertainty", {}),
                locked_joints=d.get("locked_joints", {}),
                driven_joints=None if d.get("driven_joints") is None else list(d["driven_joints"]),
                q0=None if d.get("q0") is None else np.asarray(d["q0"], dtype=float),
                v0=None if d.get("v0") is None else np.asarray(d["v0"], dtype=float),
                passive={k: {n: float(x) for n, x in v.items()} for k, v in (d.get("passive") or {}).items()},
                controller=None if d.get("controller") is None else Controller.from_dict(d["controller"], list(d["joint_names"])),
            )
        except KeyError as exc:
            raise ConfigError(str(exc.args[0]), "missing from plan") from None

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> "Plan":
        return cls.from_dict(json.loads(Path(path).read_text()))
