"""Uncertain inertial parameters and their effect on Pinocchio's dynamic parameters.

Every uncertain quantity is a named scalar parameter with a distribution. What a
parameter changes is explicit (docs/design.md, item 2):

``payload``
    A body of uncertain mass attached at a frame: a point mass, or a rigid body
    with a fixed rotational inertia about its own COM. Its inertia is added
    (``pin.Inertia`` addition) to the joint body the frame belongs to.
``link_mass``
    A link's mass; the COM and the rotational inertia *about the COM* are kept.
``link_scale``
    A factor multiplying a link's mass and its rotational inertia together (a
    denser or lighter copy of the same shape).
``com_offset``
    A displacement [m] of a link's COM along an axis of the link frame; mass and
    rotational inertia about the COM are kept.
``payload_com``
    A displacement [m] of a payload's COM along an axis of its frame (e.g. how far
    out along the tool axis the grasped object sits): the payload at ``frame``, an
    uncertain ``payload`` parameter or a known ``robot.payloads`` entry, keeps its mass
    and rotational inertia. Together with an uncertain payload mass the body's
    parameters are bilinear in the two (m c), which the collocation points carry.

The dynamics take, for every body, the 10 dynamic parameters of
``pin.Inertia.toDynamicParameters()`` (m, m c, I about the body frame origin),
stacked body after body. :meth:`UncertainInertia.dynamic_parameters` gives that
vector for one value of the uncertain parameters; evaluated at every
collocation point it gives the per-point parameters of Eq. (34)-(36).

A declaration whose distribution lets a mass reach zero or below, or makes an
inertia physically inconsistent, is refused when it is loaded
(:class:`~chaosplan.errors.DistributionError` naming the parameter).
"""

from __future__ import annotations

import itertools
import numbers
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np
import pinocchio as pin

from chaosplan.config import eval_number, is_number
from chaosplan.errors import ConfigError, DistributionError, RobotError
from chaosplan.robot import resolve_frame, resolve_link
from chaosplan.pce import Distribution, distribution_from_dict

KINDS = ("payload", "link_mass", "link_scale", "com_offset", "payload_com")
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


@dataclass(frozen=True)
class UncertainParameter:
    """One uncertain scalar: what it changes and its distribution.

    Attributes:
        name: Unique name, used in outputs.
        kind: One of ``payload``, ``link_mass``, ``link_scale``, ``com_offset``.
        distribution: The law of the parameter's physical value (kg, factor, or m).
        frame: For ``payload`` and ``payload_com``: the frame the payload is attached at.
        link: For the link kinds: the URDF link.
        axis: For ``com_offset`` and ``payload_com``: unit vector in the link's or the payload's frame.
        com: For ``payload``: COM in the frame [m].
        inertia: For ``payload``: rotational inertia about its COM [kg m^2] (kept fixed).
    """

    name: str
    kind: str
    distribution: Distribution
    frame: str | None = None
    link: str | None = None
    axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia: tuple[tuple[float, ...], ...] = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))

    @property
    def nominal(self) -> float:
        """The value used by a deterministic plan: the distribution's mean."""
        return float(self.distribution.mean)

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"name": self.name, "kind": self.kind, "distribution": self.distribution.to_dict()}
        if self.kind == "payload":
            d.update(frame=self.frame, com=list(self.com), inertia=[list(r) for r in self.inertia])
        elif self.kind == "payload_com":
            d["frame"] = self.frame
        else:
            d["link"] = self.link
        if self.kind in ("com_offset", "payload_com"):
            d["axis"] = list(self.axis)
        return d


def _vector(value: Any, path: str, n: int = 3) -> tuple[float, ...]:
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


def _inertia_matrix(value: Any, path: str) -> tuple[tuple[float, ...], ...]:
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


def _text(d: Mapping[str, Any], key: str, path: str, what: str) -> str:
    """``d[key]`` as a non-empty string (a name), refused otherwise with its key path."""
    value = d[key]
    if not isinstance(value, str) or not value:
        raise ConfigError(f"{path}.{key}", f"expected {what} (a non-empty string), got {value!r}")
    return value


def _frame_of(d: Mapping[str, Any], path: str, default_frame: str | None) -> str:
    """``d["frame"]`` as a frame name; ``default_frame`` where the key is left out (the suggested end effector)."""
    return _text(d, "frame", path, "a frame name") if "frame" in d or default_frame is None else default_frame


def _check_keys(d: Mapping[str, Any], allowed: Sequence[str], required: Sequence[str], path: str) -> None:
    if not isinstance(d, Mapping):
        raise ConfigError(path, f"expected a mapping, got {type(d).__name__}")
    for key in d:
        if key not in allowed:
            raise ConfigError(f"{path}.{key}", f"unknown key; allowed: {', '.join(allowed)}")
    for key in required:
        if key not in d:
            raise ConfigError(f"{path}.{key}", "missing required key")


def payload_from_dict(d: Mapping[str, Any], path: str, default_frame: str | None = None) -> Payload:
    """A known (deterministic) payload from its config mapping (no ``frame``: at ``default_frame``, if given)."""
    _check_keys(d, ("frame", "mass", "com", "inertia"), ("mass",) if default_frame else ("frame", "mass"), path)
    mass = d["mass"]
    if not isinstance(mass, (int, float)) or isinstance(mass, bool) or not mass > 0:
        raise ConfigError(f"{path}.mass", f"must be a positive number [kg], got {mass!r}")
    frame = _frame_of(d, path, default_frame)
    com = _vector(d.get("com", [0, 0, 0]), f"{path}.com")
    inertia = _inertia_matrix(d.get("inertia", [0, 0, 0]), f"{path}.inertia")
    return Payload(frame=frame, mass=float(mass), com=com, inertia=inertia)  # type: ignore[arg-type]


def parameter_from_dict(d: Mapping[str, Any], path: str, default_frame: str | None = None) -> UncertainParameter:
    """An uncertain parameter from its config mapping (keys checked, paths in errors; a payload without ``frame``: at ``default_frame``, if given)."""
    if not isinstance(d, Mapping):
        raise ConfigError(path, "expected a mapping")
    kind = d.get("kind")
    if not isinstance(kind, str) or kind not in KINDS:
        raise ConfigError(f"{path}.kind", f"must be one of {', '.join(KINDS)}, got {kind!r}")
    common = ["name", "kind", "distribution"]
    extra = {"payload": ["frame", "com", "inertia"], "link_mass": ["link"], "link_scale": ["link"], "com_offset": ["link", "axis"],
             "payload_com": ["frame", "axis"]}[kind]
    required = common + (([] if default_frame else ["frame"]) if kind in ("payload", "payload_com") else ["link"])
    _check_keys(d, common + extra, required, path)
    name = _text(d, "name", path, "a parameter name")
    if not isinstance(d["distribution"], Mapping):
        raise ConfigError(f"{path}.distribution", f"expected a mapping (type and its parameters), got {d['distribution']!r}")
    try:
        dist = distribution_from_dict(d["distribution"])
    except DistributionError as exc:
        raise ConfigError(f"{path}.distribution", str(exc)) from None
    kw: dict[str, Any] = {}
    if kind == "payload":
        kw["frame"] = _frame_of(d, path, default_frame)
        kw["com"] = _vector(d.get("com", [0, 0, 0]), f"{path}.com")
        kw["inertia"] = _inertia_matrix(d.get("inertia", [0, 0, 0]), f"{path}.inertia")
    elif kind == "payload_com":
        kw["frame"] = _frame_of(d, path, default_frame)
    else:
        kw["link"] = _text(d, "link", path, "a link name")
    if kind in ("com_offset", "payload_com"):
        axis = d.get("axis", "x")
        if isinstance(axis, str) and axis not in _AXES:
            raise ConfigError(f"{path}.axis", f"expected x, y, z or a list of 3 finite numbers, got {axis!r}")
        vec = np.array(_AXES[axis] if isinstance(axis, str) else _vector(axis, f"{path}.axis"))
        if np.linalg.norm(vec) == 0:
            raise ConfigError(f"{path}.axis", "must not be zero")
        kw["axis"] = tuple(float(x) for x in vec / np.linalg.norm(vec))
    return UncertainParameter(name=name, kind=kind, distribution=dist, **kw)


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
class _Body:
    """Mass, COM (joint frame) and inertia about the COM of one joint body's own link(s)."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray


class UncertainInertia:
    """Maps uncertain-parameter values to the dynamic-parameter vector of a model.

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
        self._link_body = {}
        # Every frame and link name resolved once, by the rule of chaosplan.robot.resolve_frame / resolve_link.
        self._frame_ids: dict[str, int] = {}
        for p in self.parameters:
            if p.kind == "payload":
                self._frame(p.frame or "")
            elif p.kind == "payload_com":
                fid = self._frame(p.frame or "")
                frames = [q.frame for q in parameters if q.kind == "payload"] + [pl.frame for pl in payloads]
                if fid not in {self._frame(str(f)) for f in frames}:
                    raise RobotError(
                        f"uncertain parameter {p.name!r} (payload_com) moves the COM of a payload at frame {p.frame!r}, "
                        f"but no payload is attached there (payload frames: {sorted(set(map(str, frames)))}); declare "
                        "the payload as an uncertain 'payload' parameter or in robot.payloads"
                    )
            else:
                frame = model.frames[resolve_link(model, str(p.link))]
                if frame.parentJoint == 0:
                    raise RobotError(f"uncertain parameter {p.name!r}: {link_on_the_world(str(p.link))}")
                if not frame.placement.isIdentity():
                    # Links merged into their parent by a fixed joint share the joint body;
                    # changing one of them alone is not expressible on the body inertia.
                    raise RobotError(
                        f"uncertain parameter {p.name!r}: link {p.link!r} is attached by a fixed joint; "
                        "declare the uncertainty on the link that carries the moving joint"
                    )
                self._link_body[p.name] = frame.parentJoint
        for pl in self.payloads:
            self._frame(pl.frame)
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

    def _frame(self, name: str) -> int:
        """The frame a payload's frame key names (:func:`chaosplan.robot.resolve_frame`), resolved once."""
        if name not in self._frame_ids:
            fid = resolve_frame(self.model, name)
            if self.model.frames[fid].parentJoint == 0:
                raise RobotError(payload_on_the_world(name))
            self._frame_ids[name] = fid
        return self._frame_ids[name]

    def _bodies(self, theta: np.ndarray) -> list[_Body]:
        """The joint bodies' own (m, c, I_C) with the link parameters applied (payloads not added)."""
        bodies = [_Body(float(i.mass), np.array(i.lever), np.array(i.inertia)) for i in list(self.model.inertias)[1:]]
        # Order matters only between kinds on the same link: mass, then scale, then COM.
        for kind in ("link_mass", "link_scale", "com_offset"):
            for p, value in zip(self.parameters, theta):
                if p.kind != kind:
                    continue
                b = bodies[self._link_body[p.name] - 1]
                if kind == "link_mass":
                    b.mass = float(value)
                elif kind == "link_scale":
                    b.mass *= float(value)
                    b.inertia = b.inertia * float(value)
                else:
                    b.com = b.com + float(value) * np.asarray(p.axis)
        return bodies

    def body_inertias(self, theta: Sequence[float] | np.ndarray) -> list[pin.Inertia]:
        """The inertia of every joint body (1..njoints-1) for parameter values ``theta``."""
        theta = np.asarray(theta, dtype=float).reshape(-1)
        if theta.size != self.n_params:
            raise ValueError(f"expected {self.n_params} parameter values, got {theta.size}")
        out = [pin.Inertia(b.mass, b.com, b.inertia) for b in self._bodies(theta)]
        attachments = [(p.frame, v, p.com, p.inertia) for p, v in zip(self.parameters, theta) if p.kind == "payload"]
        attachments += [(pl.frame, pl.mass, pl.com, pl.inertia) for pl in self.payloads]
        shifts = [(self._frame(str(p.frame)), float(v) * np.asarray(p.axis)) for p, v in zip(self.parameters, theta) if p.kind == "payload_com"]
        for frame, mass, com, inertia in attachments:
            fid = self._frame(str(frame))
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

        Mass-like parameters must have a support bounded away from zero; every
        corner of the box of supports (and the nominal point) must give
        physically consistent bodies and payloads.
        """
        ranges = []
        for p in self.parameters:
            lo, hi = (float(x) for x in p.distribution.support)
            if p.kind in ("payload", "link_mass", "link_scale"):
                if not lo > 0:
                    what = "scale factor" if p.kind == "link_scale" else "mass"
                    raise DistributionError(
                        f"uncertain parameter {p.name!r}: its {p.distribution.to_dict()['type']} distribution "
                        f"allows a {what} <= 0 (support [{lo:g}, {hi:g}]); use a distribution with positive support "
                        "(uniform or beta with low > 0, or gamma with loc > 0)"
                    )
            if not np.isfinite(hi):
                hi = p.nominal + 10 * float(p.distribution.std)
            if not np.isfinite(lo):
                lo = p.nominal - 10 * float(p.distribution.std)
            ranges.append((lo, hi))
        corners = list(itertools.product(*ranges)) if len(ranges) <= 10 else []
        for theta in [tuple(self.nominal)] + corners:
            bodies = self._bodies(np.asarray(theta))
            for p in self.parameters:
                if p.kind == "payload_com":
                    continue  # a point moved: the payload's mass and inertia about its COM are kept
                if p.kind == "payload":
                    if not is_physically_consistent(1.0, np.asarray(p.inertia)):
                        raise DistributionError(f"uncertain parameter {p.name!r}: payload inertia is not physically consistent")
                    continue
                b = bodies[self._link_body[p.name] - 1]
                if not is_physically_consistent(b.mass, b.inertia):
                    raise DistributionError(
                        f"uncertain parameter {p.name!r}: link {p.link!r} becomes physically inconsistent "
                        f"(mass {b.mass:g} kg) at parameter values {dict(zip(self.names, theta))}"
                    )

    def to_dict(self) -> dict[str, Any]:
        """The declaration in SI units (for plan.json)."""
        return {"parameters": [p.to_dict() for p in self.parameters], "payloads": [pl.to_dict() for pl in self.payloads]}
