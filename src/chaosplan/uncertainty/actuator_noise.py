"""``actuator_noise``: a random torque disturbance at a joint over the motion, as a process (Karhunen-Loeve).

A band-limited torque ripple or a disturbance nobody measured: a zero-mean process :math:`d(t)` of standard
deviation ``std`` [N m] and squared-exponential covariance :math:`\\sigma^2 \\exp(-(t - s)^2 / (2 T_c^2))`
(``correlation_time`` :math:`T_c` [s]) over ``[0, t_f]``, truncated to its first ``modes`` Karhunen-Loeve
modes :math:`d(t) = \\sigma \\sum_k \\sqrt{\\lambda_k} \\phi_k(t) \\xi_k`
(:class:`~chaosplan.uncertainty.effects.NoiseModes`). One declaration is ``modes`` random dimensions,
the standard normal weights :math:`\\xi_k`, named ``NAME[k]`` (no ``distribution`` key: it is the
standard normal). The disturbance acts at the joint like friction: it is not part of what the motor
delivers, so the torque bounds do not include it. For the formulations that integrate the commanded
motion (forward, closed loop); it needs a fixed ``task.t_f`` (the modes span the motion).
"""

from __future__ import annotations

from typing import Any, Mapping

from chaosplan.errors import ConfigError
from chaosplan.uncertainty.base import JointKind, Resolver, check_keys, read_positive, read_text
from chaosplan.uncertainty.effects import JointEffects, noise_modes

#: At most this many modes per process (each is a random dimension).
MAX_MODES = 20


class ActuatorNoise(JointKind):
    """One Karhunen-Loeve mode ``mode`` of the noise process at ``joint`` (a declaration expands into ``modes`` of them)."""

    name = "actuator_noise"
    keys = ("joint", "std", "correlation_time", "modes", "mode")

    @classmethod
    def required(cls, default_frame: str | None) -> list[str]:
        return ["joint", "std", "correlation_time", "modes", "mode"]

    @classmethod
    def expand(cls, d: Mapping[str, Any], path: str) -> list[dict[str, Any]]:
        """The ``modes`` parameters of one declaration (``name``, ``kind``, ``joint``, ``std``, ``correlation_time``, ``modes``)."""
        check_keys(d, ("name", "kind", "joint", "std", "correlation_time", "modes"), ("name", "joint", "std", "correlation_time", "modes"), path)
        name = read_text(d, "name", path, "a parameter name")
        n = d["modes"]
        if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= MAX_MODES:
            raise ConfigError(f"{path}.modes", f"must be an integer in 1..{MAX_MODES} (each mode is a random dimension), got {n!r}")
        normal = {"type": "normal", "mean": 0.0, "std": 1.0}
        return [{**d, "name": f"{name}[{k}]", "mode": k, "distribution": normal} for k in range(n)]

    @classmethod
    def parse(cls, d: Mapping[str, Any], path: str, default_frame: str | None) -> dict[str, Any]:
        return {**super().parse(d, path, default_frame), "std": read_positive(d, "std", path, 1.0, "N m or N"),
                "correlation_time": read_positive(d, "correlation_time", path, 1.0, "s"),
                "modes": int(d["modes"]), "mode": int(d["mode"])}

    @classmethod
    def to_dict(cls, p: Any) -> dict[str, Any]:
        return {"joint": p.joint, "std": p.std, "correlation_time": p.correlation_time, "modes": p.modes, "mode": p.mode}

    @classmethod
    def resolve(cls, p: Any, ui: Resolver) -> int | None:
        if ui.duration is None:
            raise ConfigError("task.t_f", f"uncertain parameter {p.name.split('[')[0]!r} (actuator_noise) needs a fixed final time: "
                              "its Karhunen-Loeve modes span the motion's duration")
        return super().resolve(p, ui)

    @classmethod
    def change_effects(cls, p: Any, value: float, effects: JointEffects, where: int | None) -> None:
        assert where is not None and effects.duration is not None
        effects.noise.append((where, noise_modes(effects.duration, p.correlation_time, p.modes), p.mode, p.std * float(value)))
