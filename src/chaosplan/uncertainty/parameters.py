"""The uncertain parameter (:class:`UncertainParameter`) and its config reader, kind by kind through the registry."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from chaosplan.errors import ConfigError, DistributionError
from chaosplan.pce import Distribution, distribution_from_dict
from chaosplan.uncertainty.base import check_keys, read_text
from chaosplan.uncertainty.registry import KINDS


@dataclass(frozen=True)
class UncertainParameter:
    """One uncertain scalar: what it changes and its distribution.

    Attributes:
        name: Unique name, used in outputs.
        kind: One of :data:`~chaosplan.uncertainty.KINDS` (``payload``, ``link_mass``, ..., ``external_wrench``).
        distribution: The law of the parameter's physical value (kg, factor, or m).
        frame: For ``payload`` and ``payload_com``: the frame the payload is attached at.
        link: For the link kinds: the URDF link.
        axis: For ``com_offset`` and ``payload_com``: unit vector in the link's or the payload's frame.
        com: For ``payload``: COM in the frame [m].
        inertia: For ``payload``: rotational inertia about its COM [kg m^2] (kept fixed).
        joint: For the joint kinds (``joint_friction``, ``armature``, ``actuator``, ``initial_state``): the joint.
        component: Which quantity of the kind: ``viscous``/``coulomb``, ``gain``/``bias``, ``q``/``v``, ``force``/``torque``.
        smoothing: For Coulomb friction: the smoothing velocity of its sign function [rad/s or m/s].
        reference: For ``external_wrench``: ``world`` or ``local`` axes.
        std, correlation_time, modes, mode: For ``actuator_noise``: the process's std [N m], correlation time [s],
            number of modes, and which mode the parameter is.
    """

    name: str
    kind: str
    distribution: Distribution
    frame: str | None = None
    link: str | None = None
    axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia: tuple[tuple[float, ...], ...] = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    joint: str | None = None
    component: str | None = None
    smoothing: float | None = None
    reference: str | None = None
    std: float | None = None
    correlation_time: float | None = None
    modes: int | None = None
    mode: int | None = None

    @property
    def nominal(self) -> float:
        """The value used by a deterministic plan: the distribution's mean."""
        return float(self.distribution.mean)

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"name": self.name, "kind": self.kind, "distribution": self.distribution.to_dict()}
        d.update(KINDS[self.kind].to_dict(self))
        return d


def parameters_from_dict(d: Mapping[str, Any], path: str, default_frame: str | None = None) -> list[UncertainParameter]:
    """The parameters one declaration stands for: itself, or a process's modes (``actuator_noise``)."""
    kind = d.get("kind") if isinstance(d, Mapping) else None
    expanded = KINDS[kind].expand(d, path) if isinstance(kind, str) and kind in KINDS else None
    if expanded is None:
        return [parameter_from_dict(d, path, default_frame)]
    return [parameter_from_dict(e, path, default_frame) for e in expanded]


def parameter_from_dict(d: Mapping[str, Any], path: str, default_frame: str | None = None) -> UncertainParameter:
    """An uncertain parameter from its config mapping (keys checked, paths in errors; a payload without ``frame``: at ``default_frame``, if given)."""
    if not isinstance(d, Mapping):
        raise ConfigError(path, "expected a mapping")
    kind = d.get("kind")
    if not isinstance(kind, str) or kind not in KINDS:
        raise ConfigError(f"{path}.kind", f"must be one of {', '.join(KINDS)}, got {kind!r}")
    spec = KINDS[kind]
    common = ["name", "kind", "distribution"]
    check_keys(d, common + list(spec.keys), common + spec.required(default_frame), path)
    name = read_text(d, "name", path, "a parameter name")
    if not isinstance(d["distribution"], Mapping):
        raise ConfigError(f"{path}.distribution", f"expected a mapping (type and its parameters), got {d['distribution']!r}")
    try:
        dist = distribution_from_dict(d["distribution"])
    except DistributionError as exc:
        raise ConfigError(f"{path}.distribution", str(exc)) from None
    return UncertainParameter(name=name, kind=kind, distribution=dist, **spec.parse(d, path, default_frame))
