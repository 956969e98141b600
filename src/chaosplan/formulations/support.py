"""What each formulation supports, declared once, as data.

Config validation (:func:`chaosplan.config.parse_config`) reads these declarations to refuse,
by key path, what a formulation does not build (a jerk objective in a hybrid plan, a
``terminal`` section in an inverse one); every formulation object carries its own
(:attr:`chaosplan.formulations.base.Formulation.supports`). The declarations are plain data on the floor of the config, so that the config never
imports a formulation.

A new formulation adds its :class:`Support` to :data:`SUPPORT`; a new objective term adds its name to
:data:`OBJECTIVE_TERMS` and to the declarations of the formulations that build it (the term itself is
one module of :mod:`chaosplan.terms`); a new constraint, section or solver key that only some
formulations take adds its name to theirs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from chaosplan.errors import ConfigError

__all__ = ["OBJECTIVE_TERMS", "SUPPORT", "TERMINAL_TERMS", "UNCERTAINTY_KINDS", "Support", "check_config", "who_supports"]

#: Every ``objective.terms`` key, in the order the config's messages list them (each built by a term of
#: :data:`chaosplan.terms.OBJECTIVES`, or the terminal ones by the terminal conditions).
OBJECTIVE_TERMS = ("time", "effort", "power", "jerk", "terminal_error", "terminal_variance", "tracking")
#: The terms of an uncertain end state (Eq. 44-45): for the formulations that integrate states.
TERMINAL_TERMS = ("terminal_error", "terminal_variance")
#: Every ``uncertainty.parameters[].kind`` (:data:`chaosplan.uncertainty.KINDS`, checked equal by a test): the
#: inertial kinds, which every formulation takes, then the joint effects.
INERTIAL_KINDS = ("payload", "link_mass", "link_scale", "com_offset", "payload_com")
UNCERTAINTY_KINDS = INERTIAL_KINDS + ("joint_friction", "armature", "actuator", "initial_state", "external_wrench",
                                      "sensor_bias", "actuator_noise")
_NO_CONTROLLER = "only a closed-loop plan has a controller to read the encoders"


@dataclass(frozen=True)
class Support:
    """What one formulation builds.

    Attributes:
        objective_terms: ``objective.terms`` it builds.
        constraints: ``constraints`` entries it imposes (``obstacles``, ``half_spaces``).
        sections: Config sections that belong to it (``terminal``, ``transcription``, ``hybrid``, ``controller``).
        solver: ``solver`` keys that mean something for it (``multistart``, ``continuation``, ``effort_start``,
            ``nominal_start``, ``box_curvature``).
        guess: ``solver.initial_guess`` / ``multistart[i]`` keys it reads beyond ``offset``.
        kinds: ``uncertainty.parameters[].kind`` values it models.
        requires: Sections it cannot be built without, with why.
        why: Why a key it refuses means nothing for it (the end of the error message).
    """

    objective_terms: frozenset[str]
    constraints: frozenset[str] = frozenset({"obstacles", "half_spaces"})
    sections: frozenset[str] = frozenset()
    solver: frozenset[str] = frozenset()
    guess: frozenset[str] = frozenset()
    kinds: frozenset[str] = frozenset(UNCERTAINTY_KINDS)
    requires: dict[str, str] = field(default_factory=dict)
    why: dict[str, str] = field(default_factory=dict)


_TERMINAL = frozenset(TERMINAL_TERMS)
_STATES = frozenset({"terminal", "transcription"})

#: Every formulation's declaration, by its config name (the order of the registry).
SUPPORT: dict[str, Support] = {
    "inverse": Support(
        objective_terms=frozenset({"time", "effort", "power", "jerk"}),
        solver=frozenset({"multistart", "effort_start", "nominal_start", "box_curvature"}),
        kinds=frozenset(UNCERTAINTY_KINDS) - {"actuator", "initial_state", "sensor_bias", "actuator_noise"},
        why={"terminal": "an inverse plan meets its end conditions exactly",
             "actuator": "an inverse plan's torques are what each robot needs, not a command a gain could scale",
             "actuator_noise": "an inverse plan's torques are what each robot needs: a disturbance would change them, not the motion",
             "sensor_bias": _NO_CONTROLLER,
             "initial_state": "an inverse plan prescribes q(t) from task.q0; a start that differs is a different plan",
             "transcription": "an inverse plan integrates no ODE",
             "terminal_error": "an inverse plan's end state is deterministic",
             "terminal_variance": "an inverse plan's end state is deterministic"},
    ),
    "forward": Support(
        objective_terms=frozenset({"time", "effort", "power", "jerk"}) | _TERMINAL,
        sections=_STATES,
        kinds=frozenset(UNCERTAINTY_KINDS) - {"sensor_bias"},
        why={"sensor_bias": _NO_CONTROLLER},
    ),
    "hybrid": Support(
        objective_terms=frozenset({"time", "effort", "power"}) | _TERMINAL,
        constraints=frozenset(),
        sections=_STATES | {"hybrid"},
        solver=frozenset({"multistart", "continuation"}),
        guess=frozenset({"amplitude", "cycles", "t_f"}),
        kinds=frozenset(UNCERTAINTY_KINDS) - {"actuator", "sensor_bias", "actuator_noise"},
        why={"actuator": "a hybrid plan's actuated torques are what each robot needs, not a command a gain could scale",
             "actuator_noise": "a hybrid plan's actuated torques are what each robot needs: a disturbance would change them",
             "sensor_bias": _NO_CONTROLLER},
        requires={"hybrid": "formulation 'hybrid' needs a hybrid section naming the actuated (or unactuated) joints"},
    ),
    "closed_loop": Support(
        objective_terms=frozenset({"time", "effort", "power", "tracking"}) | _TERMINAL,
        sections=_STATES | {"hybrid", "controller"},
        solver=frozenset({"continuation"}),
        requires={"controller": "formulation 'closed_loop' needs a controller section (law, kp, kd)"},
    ),
}


assert all(s.objective_terms <= set(OBJECTIVE_TERMS) for s in SUPPORT.values()), "a declared term that no list names"


def who_supports(kind: str, name: str) -> list[str]:
    """The formulations whose declaration lists ``name`` under ``kind`` (a :class:`Support` field)."""
    return [f for f, s in SUPPORT.items() if name in getattr(s, kind)]


def _refuse(path: str, kind: str, name: str, formulation: str) -> ConfigError:
    """``path: only for formulation(s) 'a' and 'b' (why, or: this config is 'x')``."""
    owners = who_supports(kind, name)
    quoted = [f"'{f}'" for f in owners]
    listed = quoted[0] if len(quoted) == 1 else f"{', '.join(quoted[:-1])} and {quoted[-1]}"
    why = SUPPORT[formulation].why.get(name, f"this config is {formulation!r}")
    return ConfigError(path, f"only for formulation{'s' if len(owners) > 1 else ''} {listed} ({why})")


def check_config(cfg: Any) -> None:
    """Refuse, by key path, what ``cfg.formulation`` does not build (its :class:`Support`).

    Raises:
        ConfigError: A missing required section, or a term, constraint, section or solver key
            of another formulation.
    """
    name = cfg.formulation
    s = SUPPORT[name]
    for section, why in s.requires.items():
        if getattr(cfg, section) is None:
            raise ConfigError(section, why)
    for section in ("terminal", "transcription", "hybrid", "controller"):
        if section not in s.sections and section in cfg.model_fields_set and getattr(cfg, section) is not None:
            raise _refuse(section, "sections", section, name)
    for term in cfg.objective.terms:
        if term not in s.objective_terms:
            raise _refuse(f"objective.terms.{term}", "objective_terms", term, name)
    for key in ("obstacles", "half_spaces"):
        if getattr(cfg.constraints, key) and key not in s.constraints:
            raise _refuse(f"constraints.{key}", "constraints", key, name)
    for key in ("multistart", "continuation", "effort_start", "nominal_start", "box_curvature"):
        if key in cfg.solver.model_fields_set and key not in s.solver:
            raise _refuse(f"solver.{key}", "solver", key, name)
    for i, p in enumerate(cfg.uncertainty.parameters):
        kind = p.get("kind") if isinstance(p, dict) else None
        if kind in UNCERTAINTY_KINDS and kind not in s.kinds:
            raise _refuse(f"uncertainty.parameters[{i}].kind", "kinds", kind, name)
    guesses = [("solver.initial_guess", cfg.solver.initial_guess)]
    guesses += [(f"solver.multistart[{i}]", g) for i, g in enumerate(cfg.solver.multistart)]
    for path, guess in guesses:
        for key in sorted(guess.model_fields_set - {"offset"} - s.guess):
            raise _refuse(f"{path}.{key}", "guess", key, name)
