"""What every kind of uncertain parameter shares: the :class:`Kind` interface, its two
families (:class:`FrameKind`, at a frame; :class:`LinkKind`, on a link's own body), the
known :class:`Payload` and the config readers the kinds parse their keys with.

A kind's module (``payload.py``, ``link_mass.py``, ...) imports this one and nothing else
of the package; :mod:`chaosplan.uncertainty.registry` imports the kinds.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from typing import Any, ClassVar, Mapping, Protocol, Sequence

import numpy as np
import pinocchio as pin

from chaosplan.config import eval_number, is_number
from chaosplan.errors import ConfigError, DistributionError, RobotError
from chaosplan.robot import resolve_joint, resolve_link
from chaosplan.uncertainty.effects import JointEffects, Wrench

_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


@dataclass(frozen=True)
class Payload:
    """A rigid body attached at a frame: mass [kg], COM in the frame [m], inertia about the COM [kg m^2]."""

    frame: str
    mass: float
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia: tuple[tuple[float, ...], ...] = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))

    def to_dict(self) -> dict[str, Any]:
        return {"frame": self.frame, "mass": self.mass, "com": list(self.com), "inertia": [list(r) for r in self.inertia]}


def read_vector(value: Any, path: str, n: int = 3) -> tuple[float, ...]:
    try:  # a mapping, a bool or a nested list inside the list is not a vector
        ok = isinstance(value, (list, tuple, np.ndarray)) and all(
            (isinstance(x, numbers.Real) and not isinstance(x, bool)) or (isinstance(x, str) and is_number(x)) for x in value
        )
        arr = np.asarray([eval_number(x) if isinstance(x, str) else x for x in value], dtype=float) if ok else None
    except (TypeError, ValueError, ArithmeticError):
        arr = None
    if arr is None or arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise ConfigError(path, f"expected a list of {n} finite numbers, got {value!r}")
    return tuple(float(x) for x in arr)


def read_inertia(value: Any, path: str) -> tuple[tuple[float, ...], ...]:
    """Rotational inertia from [ixx, iyy, izz] or [ixx, iyy, izz, ixy, ixz, iyz] or a 3x3 list."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(path, f"expected an inertia, got {value!r}") from None
    if arr.shape == (3,):
        arr = np.diag(arr)
    elif arr.shape == (6,):
        ixx, iyy, izz, ixy, ixz, iyz = arr
        arr = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    elif arr.shape != (3, 3):
        raise ConfigError(path, "expected [ixx, iyy, izz], [ixx, iyy, izz, ixy, ixz, iyz] or a 3x3 matrix")
    if not np.allclose(arr, arr.T):
        raise ConfigError(path, "inertia matrix is not symmetric")
    return tuple(tuple(float(x) for x in row) for row in arr)


def read_text(d: Mapping[str, Any], key: str, path: str, what: str) -> str:
    """``d[key]`` as a non-empty string (a name), refused otherwise with its key path."""
    value = d[key]
    if not isinstance(value, str) or not value:
        raise ConfigError(f"{path}.{key}", f"expected {what} (a non-empty string), got {value!r}")
    return value


def read_frame(d: Mapping[str, Any], path: str, default_frame: str | None) -> str:
    """``d["frame"]`` as a frame name; ``default_frame`` where the key is left out (the suggested end effector)."""
    return read_text(d, "frame", path, "a frame name") if "frame" in d or default_frame is None else default_frame


def check_keys(d: Mapping[str, Any], allowed: Sequence[str], required: Sequence[str], path: str) -> None:
    if not isinstance(d, Mapping):
        raise ConfigError(path, f"expected a mapping, got {type(d).__name__}")
    for key in d:
        if key not in allowed:
            raise ConfigError(f"{path}.{key}", f"unknown key; allowed: {', '.join(allowed)}")
    for key in required:
        if key not in d:
            raise ConfigError(f"{path}.{key}", "missing required key")


def read_axis(d: Mapping[str, Any], path: str) -> tuple[float, float, float]:
    """``d["axis"]`` (``x``, ``y``, ``z`` or a 3-vector; default ``x``) as a unit vector."""
    axis = d.get("axis", "x")
    if isinstance(axis, str) and axis not in _AXES:
        raise ConfigError(f"{path}.axis", f"expected x, y, z or a list of 3 finite numbers, got {axis!r}")
    vec = np.array(_AXES[axis] if isinstance(axis, str) else read_vector(axis, f"{path}.axis"))
    if np.linalg.norm(vec) == 0:
        raise ConfigError(f"{path}.axis", "must not be zero")
    return tuple(float(x) for x in vec / np.linalg.norm(vec))  # type: ignore[return-value]


def payload_from_dict(d: Mapping[str, Any], path: str, default_frame: str | None = None) -> Payload:
    """A known (deterministic) payload from its config mapping (no ``frame``: at ``default_frame``, if given)."""
    check_keys(d, ("frame", "mass", "com", "inertia"), ("mass",) if default_frame else ("frame", "mass"), path)
    mass = d["mass"]
    if not isinstance(mass, (int, float)) or isinstance(mass, bool) or not mass > 0:
        raise ConfigError(f"{path}.mass", f"must be a positive number [kg], got {mass!r}")
    frame = read_frame(d, path, default_frame)
    com = read_vector(d.get("com", [0, 0, 0]), f"{path}.com")
    inertia = read_inertia(d.get("inertia", [0, 0, 0]), f"{path}.inertia")
    return Payload(frame=frame, mass=float(mass), com=com, inertia=inertia)  # type: ignore[arg-type]


def link_on_the_world(name: str) -> str:
    """Why an uncertain link mass or COM cannot be on a link fixed to the world."""
    return f"link {name!r} is fixed to the world (no joint moves it): its inertia does not enter the dynamics"


def payload_on_the_world(name: str) -> str:
    """Why a payload cannot be attached at a frame fixed to the world (no joint carries it)."""
    return f"frame {name!r} is fixed to the world (no joint moves it): a payload there would not load the robot; attach it to a link the arm moves"


def is_physically_consistent(mass: float, inertia_com: np.ndarray, tol: float = 1e-12) -> bool:
    """Whether (m, I_C) is a physical rigid body: m > 0, I_C symmetric PSD, triangle inequalities.

    These are the conditions under which the pseudo-inertia matrix is positive
    semidefinite (Wensing, Kim, Slotine 2017).
    """
    if not mass > 0:
        return False
    lam = np.linalg.eigvalsh(0.5 * (inertia_com + inertia_com.T))
    if lam[0] < -tol:
        return False
    a, b, c = lam
    return bool(a + b >= c - tol and a + c >= b - tol and b + c >= a - tol)


@dataclass
class Body:
    """Mass, COM (joint frame) and inertia about the COM of one joint body's own link(s)."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray




class Resolver(Protocol):
    """What a kind sees of :class:`~chaosplan.uncertainty.UncertainInertia` while it finds its place on the model."""

    model: pin.Model
    duration: float | None  # the motion's duration [s] where task.t_f is fixed, else None

    def frame_id(self, name: str) -> int:
        """The id of a payload's frame (refused where no joint moves it)."""

    def payload_frames(self) -> list[str]:
        """The frames payloads are attached at: the uncertain ones (:attr:`Kind.attaches_payload`), then the known ones."""


class Kind:
    """One kind of uncertain scalar parameter: its config keys, its parsing, its record and its effect on the inertias.

    A kind is a class (never instantiated) whose class methods take the parameter
    (:class:`~chaosplan.uncertainty.UncertainParameter`) it describes. The defaults change
    nothing: a kind overrides the hooks of what it changes.

    Attributes:
        name: The ``kind`` key's value in the config and in ``plan.json``.
        keys: The kind's own config keys (after ``name``, ``kind``, ``distribution``), in the order
            the "allowed:" message lists them.
        at_frame: Whether the parameter sits at a frame (``frame`` defaults to the suggested end effector).
        attaches_payload: Whether it attaches a payload body (one a ``payload_com`` may move).
        positive: What must stay > 0 over the distribution's support (``"mass"``, ``"scale factor"``), or None.
        order: Where its change of a link's body comes among the kinds on the same link (lower first).
        effect: Whether it changes the joint effects (:class:`~chaosplan.uncertainty.effects.JointEffects`:
            friction, armature, actuators, wrenches, the start) rather than the inertias.
    """

    name: ClassVar[str] = ""
    keys: ClassVar[tuple[str, ...]] = ()
    at_frame: ClassVar[bool] = False
    attaches_payload: ClassVar[bool] = False
    positive: ClassVar[str | None] = None
    order: ClassVar[int] = 0
    effect: ClassVar[bool] = False

    @classmethod
    def required(cls, default_frame: str | None) -> list[str]:
        """The kind's required keys (after ``name``, ``kind``, ``distribution``)."""
        return []

    @classmethod
    def parse(cls, d: Mapping[str, Any], path: str, default_frame: str | None) -> dict[str, Any]:
        """The keyword fields of the parameter from its (key-checked) mapping ``d`` at ``path``."""
        return {}

    @classmethod
    def to_dict(cls, p: Any) -> dict[str, Any]:
        """The kind's entries of ``plan.json``'s record (after ``name``, ``kind``, ``distribution``)."""
        return {}

    @classmethod
    def resolve(cls, p: Any, ui: Resolver) -> int | None:
        """Where on the model the parameter acts (a joint body, a frame id), checked once; None: nowhere.

        Raises:
            RobotError: A frame or link that does not exist or cannot carry it.
        """
        return None

    @classmethod
    def change_bodies(cls, p: Any, value: float, bodies: list[Body], where: int | None) -> None:
        """Apply ``value`` to the joint bodies' own (m, c, I_C) (``bodies[j - 1]`` is joint ``j``'s)."""

    @classmethod
    def payload(cls, p: Any, value: float) -> tuple[str, float, Any, Any] | None:
        """The payload it attaches at ``value``: ``(frame, mass, com, inertia about the COM)``, or None."""
        return None

    @classmethod
    def payload_shift(cls, p: Any, value: float) -> np.ndarray | None:
        """The displacement [m] of the COM of the payloads at its frame (``where``), or None."""
        return None

    @classmethod
    def change_effects(cls, p: Any, value: float, effects: JointEffects, where: int | None) -> None:
        """Apply ``value`` to one robot's joint effects (``where``: what :meth:`resolve` found)."""

    @classmethod
    def expand(cls, d: Mapping[str, Any], path: str) -> list[dict[str, Any]] | None:
        """The parameters one declaration stands for, as mappings (a process's modes), or None: itself."""
        return None

    @classmethod
    def wrench_slot(cls, p: Any, where: int | None) -> Wrench | None:
        """The external wrench it is a component of, or None."""
        return None

    @classmethod
    def smoothing(cls, p: Any) -> float | None:
        """The Coulomb smoothing velocity it sets at its joint, or None."""
        return None

    @classmethod
    def check_support(cls, p: Any, lo: float, hi: float) -> None:
        """Refuse a support ``[lo, hi]`` that lets :attr:`positive` reach zero."""
        if cls.positive is not None and not lo > 0:
            raise DistributionError(
                f"uncertain parameter {p.name!r}: its {p.distribution.to_dict()['type']} distribution "
                f"allows a {cls.positive} <= 0 (support [{lo:g}, {hi:g}]); use a distribution with positive support "
                "(uniform or beta with low > 0, or gamma with loc > 0)"
            )

    @classmethod
    def check_consistent(cls, p: Any, bodies: list[Body], where: int | None, values: Mapping[str, Any]) -> None:
        """Refuse an unphysical body at the parameter values ``values`` (the bodies there)."""


class FrameKind(Kind):
    """A kind at a frame (``frame``; the suggested end effector where it is left out)."""

    at_frame = True

    @classmethod
    def required(cls, default_frame: str | None) -> list[str]:
        return [] if default_frame else ["frame"]

    @classmethod
    def parse(cls, d: Mapping[str, Any], path: str, default_frame: str | None) -> dict[str, Any]:
        return {"frame": read_frame(d, path, default_frame)}

    @classmethod
    def to_dict(cls, p: Any) -> dict[str, Any]:
        return {"frame": p.frame}

    @classmethod
    def resolve(cls, p: Any, ui: Resolver) -> int | None:
        return ui.frame_id(p.frame or "")


class LinkKind(Kind):
    """A kind on one link's own body (``link``): the joint body whose frame the link is."""

    keys = ("link",)

    @classmethod
    def required(cls, default_frame: str | None) -> list[str]:
        return ["link"]

    @classmethod
    def parse(cls, d: Mapping[str, Any], path: str, default_frame: str | None) -> dict[str, Any]:
        return {"link": read_text(d, "link", path, "a link name")}

    @classmethod
    def to_dict(cls, p: Any) -> dict[str, Any]:
        return {"link": p.link}

    @classmethod
    def resolve(cls, p: Any, ui: Resolver) -> int | None:
        frame = ui.model.frames[resolve_link(ui.model, str(p.link))]
        if frame.parentJoint == 0:
            raise RobotError(f"uncertain parameter {p.name!r}: {link_on_the_world(str(p.link))}")
        if not frame.placement.isIdentity():
            # Links merged into their parent by a fixed joint share the joint body;
            # changing one of them alone is not expressible on the body inertia.
            raise RobotError(
                f"uncertain parameter {p.name!r}: link {p.link!r} is attached by a fixed joint; "
                "declare the uncertainty on the link that carries the moving joint"
            )
        return int(frame.parentJoint)

    @classmethod
    def change_bodies(cls, p: Any, value: float, bodies: list[Body], where: int | None) -> None:
        assert where is not None
        cls.change_body(p, value, bodies[where - 1])

    @classmethod
    def change_body(cls, p: Any, value: float, body: Body) -> None:
        """Apply ``value`` to the link's own body."""

    @classmethod
    def check_consistent(cls, p: Any, bodies: list[Body], where: int | None, values: Mapping[str, Any]) -> None:
        assert where is not None
        b = bodies[where - 1]
        if not is_physically_consistent(b.mass, b.inertia):
            raise DistributionError(
                f"uncertain parameter {p.name!r}: link {p.link!r} becomes physically inconsistent "
                f"(mass {b.mass:g} kg) at parameter values {dict(values)}"
            )


class JointKind(Kind):
    """A kind at one joint (``joint``), of the joint effects: ``where`` is the joint's velocity index."""

    keys = ("joint",)
    effect = True
    #: What must stay >= 0 over the support (``"friction"``, ``"armature"``), or None.
    non_negative: ClassVar[str | None] = None

    @classmethod
    def required(cls, default_frame: str | None) -> list[str]:
        return ["joint"]

    @classmethod
    def parse(cls, d: Mapping[str, Any], path: str, default_frame: str | None) -> dict[str, Any]:
        return {"joint": read_text(d, "joint", path, "a joint name")}

    @classmethod
    def to_dict(cls, p: Any) -> dict[str, Any]:
        return {"joint": p.joint}

    @classmethod
    def resolve(cls, p: Any, ui: Resolver) -> int | None:
        j = resolve_joint(ui.model, str(p.joint), robot=None)
        return int(ui.model.joints[j].idx_v)

    @classmethod
    def check_support(cls, p: Any, lo: float, hi: float) -> None:
        super().check_support(p, lo, hi)
        if cls.non_negative is not None and lo < 0:
            raise DistributionError(
                f"uncertain parameter {p.name!r}: its {p.distribution.to_dict()['type']} distribution allows a negative "
                f"{cls.non_negative} (support [{lo:g}, {hi:g}]); use a distribution with support in [0, inf) "
                "(uniform or beta with low >= 0, or gamma with loc >= 0)"
            )


class JointComponentKind(JointKind):
    """A joint kind with a ``component`` (which of its quantities the parameter is: one of :attr:`components`)."""

    keys = ("joint", "component")
    components: ClassVar[tuple[str, ...]] = ()

    @classmethod
    def required(cls, default_frame: str | None) -> list[str]:
        return ["joint", "component"]

    @classmethod
    def parse(cls, d: Mapping[str, Any], path: str, default_frame: str | None) -> dict[str, Any]:
        return {**super().parse(d, path, default_frame), "component": read_choice(d, "component", path, cls.components)}

    @classmethod
    def to_dict(cls, p: Any) -> dict[str, Any]:
        return {"joint": p.joint, "component": p.component}


def read_choice(d: Mapping[str, Any], key: str, path: str, choices: Sequence[str], default: str | None = None) -> str:
    """``d[key]`` as one of ``choices`` (``default`` where it is left out and a default exists)."""
    if key not in d and default is not None:
        return default
    value = d.get(key)
    if value not in choices:
        raise ConfigError(f"{path}.{key}", f"must be one of {', '.join(choices)}, got {value!r}")
    return str(value)


def read_positive(d: Mapping[str, Any], key: str, path: str, default: float, what: str) -> float:
    """``d[key]`` as a finite number > 0 (``default`` where it is left out)."""
    value = d.get(key, default)
    if isinstance(value, str) and is_number(value):
        value = eval_number(value)
    if not isinstance(value, numbers.Real) or isinstance(value, bool) or not np.isfinite(value) or not value > 0:
        raise ConfigError(f"{path}.{key}", f"must be a finite number > 0 ({what}), got {value!r}")
    return float(value)
