"""``trajectories.npz``: the one definition of the file, as a typed record.

:class:`Trajectories` is what a run's evaluation measured on its time grid (the
plan replayed with Pinocchio, independently of the NLP), for every formulation.
The evaluators build it (:meth:`Trajectories.from_arrays` takes the dicts they
produce), :meth:`Trajectories.to_npz` writes it, and every reader (the plots, the
viewer, the Monte Carlo validation, through :mod:`chaosplan.run_folder`) reads it
back with :meth:`Trajectories.from_npz`, which checks it: a required array
missing, an array nobody defines, a shape that does not fit the others or an
array of the wrong formulation is an error naming the file and the array.

The file's arrays are the record's fields under the same names, except the two
groups: ``tip_<x>`` is ``Trajectories.tip.<x>`` (:class:`TipPath`) and
``nlp_<x>`` is ``Trajectories.nlp.<x>`` (:class:`NlpTrajectories`). Text fields
are stored as numpy unicode arrays (0-d for one string), ``alpha`` as a 0-d
float64, everything else as float64 arrays: the file is what the evaluators wrote
before this record existed, key for key and dtype for dtype (README, "Output
files", ``trajectories.npz``).
"""

from __future__ import annotations

import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from chaosplan.errors import ChaosplanError
from chaosplan.output import write_npz

__all__ = [
    "FORMULATIONS",
    "KEYS",
    "NlpTrajectories",
    "REQUIRED_KEYS",
    "TipPath",
    "Trajectories",
    "TrajectoriesError",
]

#: The formulations whose arrays this record defines.
FORMULATIONS = ("inverse", "forward", "hybrid", "closed_loop")


class TrajectoriesError(ChaosplanError, ValueError):
    """A ``trajectories.npz`` (or the arrays for one) does not fit :class:`Trajectories`.

    Attributes:
        source: The file (or ``"trajectories"`` for arrays in memory).
        key: The array at fault, when there is one.
        detail: What is wrong, without the source.
    """

    def __init__(self, source: str, detail: str, key: str | None = None) -> None:
        self.source, self.detail, self.key = source, detail, key
        super().__init__(f"{source}: {detail}")

    def at(self, source: str) -> TrajectoriesError:
        """The same error, said of ``source``."""
        return TrajectoriesError(source, self.detail, self.key)


# --------------------------------------------------------------------------- #
# The arrays: kind and shape of each key
# --------------------------------------------------------------------------- #
# Shape symbols: n_t (len t), nq (columns of q), nv (len joint_names), N (len nlp_t),
# "3" (x, y, z), "*" (any size: a count of points that may be 0, or n_params).
_FLOAT, _NUMBER, _TEXT, _TEXTS = "float", "number", "text", "texts"

_SPEC: dict[str, tuple[str, tuple[str, ...]]] = {
    # required, every formulation
    "formulation": (_TEXT, ()),
    "mode": (_TEXT, ()),
    "t": (_FLOAT, ("n_t",)),
    "q": (_FLOAT, ("n_t", "nq")),
    "qdot": (_FLOAT, ("n_t", "nv")),
    "q_mean": (_FLOAT, ("n_t", "nq")),
    "q_std": (_FLOAT, ("n_t", "nq")),
    "qdot_mean": (_FLOAT, ("n_t", "nv")),
    "qdot_std": (_FLOAT, ("n_t", "nv")),
    "tau_nominal": (_FLOAT, ("n_t", "nv")),
    "tau_mean": (_FLOAT, ("n_t", "nv")),
    "tau_std": (_FLOAT, ("n_t", "nv")),
    "tau_points": (_FLOAT, ("*", "n_t", "nv")),
    "theta_points": (_FLOAT, ("*", "*")),
    "parameter_names": (_TEXTS, ("*",)),
    "alpha": (_NUMBER, ()),
    "tau_lower": (_FLOAT, ("nv",)),
    "tau_upper": (_FLOAT, ("nv",)),
    "joint_names": (_TEXTS, ("nv",)),
    "q_goal": (_FLOAT, ("nq",)),
    # optional (see _GROUPS)
    "qddot": (_FLOAT, ("n_t", "nv")),
    "tau": (_FLOAT, ("n_t", "nv")),
    "q_points": (_FLOAT, ("*", "n_t", "nq")),
    "qdot_points": (_FLOAT, ("*", "n_t", "nv")),
    "q_samples": (_FLOAT, ("*", "n_t", "nq")),
    "actuated": (_TEXTS, ("*",)),
    "tip_frame": (_TEXT, ()),
    "tip_nominal": (_FLOAT, ("n_t", "3")),
    "tip_mean": (_FLOAT, ("n_t", "3")),
    "tip_std": (_FLOAT, ("n_t", "3")),
    "tip_points": (_FLOAT, ("*", "n_t", "3")),
    "nlp_t": (_FLOAT, ("N",)),
    "nlp_q_points": (_FLOAT, ("*", "N", "nq")),
    "nlp_qdot_points": (_FLOAT, ("*", "N", "nv")),
    "nlp_q_mean": (_FLOAT, ("N", "nq")),
    "nlp_q_std": (_FLOAT, ("N", "nq")),
    "nlp_qdot_mean": (_FLOAT, ("N", "nv")),
    "nlp_qdot_std": (_FLOAT, ("N", "nv")),
    "nlp_tau_points": (_FLOAT, ("*", "N", "nv")),
    "nlp_tau_mean": (_FLOAT, ("N", "nv")),
    "nlp_tau_std": (_FLOAT, ("N", "nv")),
    "q_ref": (_FLOAT, ("n_t", "nq")),
    "qdot_ref": (_FLOAT, ("n_t", "nv")),
    "qddot_ref": (_FLOAT, ("n_t", "nv")),
    "tau_ff": (_FLOAT, ("n_t", "*")),
}

#: Every key of ``trajectories.npz``, in the order :meth:`Trajectories.arrays` gives them.
KEYS: tuple[str, ...] = tuple(_SPEC)
#: The keys every ``trajectories.npz`` holds, whatever the formulation.
REQUIRED_KEYS: tuple[str, ...] = KEYS[: KEYS.index("q_goal") + 1]

_TIP_KEYS = ("tip_frame", "tip_nominal", "tip_mean", "tip_std", "tip_points")
_NLP_KEYS = ("nlp_t", "nlp_q_points", "nlp_qdot_points", "nlp_q_mean", "nlp_q_std", "nlp_qdot_mean", "nlp_qdot_std")
_NLP_TAU_KEYS = ("nlp_tau_points", "nlp_tau_mean", "nlp_tau_std")
_REFERENCE_KEYS = ("q_ref", "qdot_ref", "qddot_ref", "tau_ff")

# The optional groups: keys present all together or not at all; the formulations that
# write them; whether those always do (else: only sometimes, see the rule below).
_ALL = frozenset(FORMULATIONS)
_GROUPS: dict[str, tuple[tuple[str, ...], frozenset[str], bool]] = {
    "qddot": (("qddot",), frozenset({"inverse", "hybrid", "closed_loop"}), True),
    "tau": (("tau",), frozenset({"forward", "hybrid", "closed_loop"}), True),
    "points": (("q_points", "qdot_points"), frozenset({"forward", "hybrid", "closed_loop"}), True),
    "tip": (_TIP_KEYS, frozenset({"forward", "hybrid", "closed_loop"}), True),
    "actuated": (("actuated",), frozenset({"hybrid", "closed_loop"}), True),
    "nlp": (_NLP_KEYS, frozenset({"forward", "hybrid", "closed_loop"}), False),  # with the NLP's states
    "nlp_tau": (_NLP_TAU_KEYS, frozenset({"hybrid", "closed_loop"}), False),  # with nlp, always for hybrid and closed_loop
    "reference": (_REFERENCE_KEYS, frozenset({"closed_loop"}), True),
    "q_samples": (("q_samples",), _ALL, False),  # never written by 'chaosplan run'
}
assert set(REQUIRED_KEYS) | {k for keys, _, _ in _GROUPS.values() for k in keys} == set(KEYS)


# --------------------------------------------------------------------------- #
# The record
# --------------------------------------------------------------------------- #
@dataclass(eq=False)
class TipPath:
    """World position of one frame along the grid (``tip_*`` of ``trajectories.npz``; forward and hybrid).

    Attributes:
        frame: The frame (``tip_frame``): ``terminal.frame``, else the model's last frame.
        nominal: The nominal robot's position ``(n_t, 3)`` [m] (``tip_nominal``).
        mean: Its gPC mean over the declared distribution ``(n_t, 3)`` [m] (``tip_mean``;
            the nominal robot's without a distribution).
        std: Its gPC standard deviation ``(n_t, 3)`` [m] (``tip_std``; zeros without one).
        points: Its position for every collocation point's robot ``(n_cp, n_t, 3)`` [m]
            (``tip_points``; n_cp = 0 without a distribution).
    """

    frame: str
    nominal: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    points: np.ndarray


@dataclass(eq=False)
class NlpTrajectories:
    """The states the NLP itself found, at its nodes (``nlp_*``; forward and hybrid, with the NLP's states).

    What ``result.json``'s transcription error compares with the adaptive replays.

    Attributes:
        t: The NLP's node times ``(N,)`` [s] (``nlp_t``).
        q_points: Joint positions per NLP collocation point ``(n_cp, N, nq)`` [rad | m]
            (``nlp_q_points``; one point, the nominal robot, when deterministic).
        qdot_points: Joint velocities ``(n_cp, N, nv)`` [rad/s | m/s] (``nlp_qdot_points``).
        q_mean: Their gPC mean ``(N, nq)`` (``nlp_q_mean``).
        q_std: Their gPC standard deviation ``(N, nq)`` (``nlp_q_std``).
        qdot_mean: ``(N, nv)`` (``nlp_qdot_mean``).
        qdot_std: ``(N, nv)`` (``nlp_qdot_std``).
        tau_points: Hybrid only (None otherwise): the torques the NLP computed per point
            ``(n_cp, N, nv)`` [N m] (``nlp_tau_points``; an unactuated joint's column
            is its passive torque).
        tau_mean: Hybrid only: their gPC mean ``(N, nv)`` [N m] (``nlp_tau_mean``).
        tau_std: Hybrid only: their gPC standard deviation ``(N, nv)`` [N m] (``nlp_tau_std``).
    """

    t: np.ndarray
    q_points: np.ndarray
    qdot_points: np.ndarray
    q_mean: np.ndarray
    q_std: np.ndarray
    qdot_mean: np.ndarray
    qdot_std: np.ndarray
    tau_points: np.ndarray | None = None
    tau_mean: np.ndarray | None = None
    tau_std: np.ndarray | None = None


@dataclass(eq=False)
class Trajectories:
    """What a run's evaluation measured on its time grid: the contents of ``trajectories.npz``.

    Shapes: n_t grid times (401 by default), nv joints (``joint_names``), nq
    configuration coordinates (the columns of ``q``; nq = nv for the robots
    chaosplan supports), n_cp collocation points (may be 0: no distribution
    declared, or a formulation that does not write per-point values there),
    n_params uncertain parameters, N NLP nodes. Angles in rad, lengths in m,
    torques in N m (forces in N for a prismatic joint), times in s.

    Required (every formulation writes them):

    Attributes:
        formulation: ``"inverse"``, ``"forward"``, ``"hybrid"`` or ``"closed_loop"``.
        mode: ``"uncertain"`` or ``"deterministic"`` (what the plan was made for).
        t: Time grid ``(n_t,)`` [s], at least 2 times.
        q: The nominal robot's joint positions ``(n_t, nq)`` [rad | m]: the planned
            ones (inverse), its adaptive replay (forward), the driven joints' spline
            with the unactuated joints integrated (hybrid).
        qdot: Its joint velocities ``(n_t, nv)`` [rad/s | m/s].
        q_mean: gPC mean of the joint positions over the declared distribution
            ``(n_t, nq)`` (inverse: the configuration is deterministic, = ``q``).
        q_std: Their gPC standard deviation ``(n_t, nq)`` (inverse: zeros).
        qdot_mean: gPC mean of the joint velocities ``(n_t, nv)``.
        qdot_std: Their gPC standard deviation ``(n_t, nv)``.
        tau_nominal: The nominal robot's joint torques ``(n_t, nv)`` [N m].
        tau_mean: gPC mean of the torques ``(n_t, nv)`` [N m] (forward: the
            deterministic input; hybrid: an unactuated joint's entries are its passive torque).
        tau_std: Their gPC standard deviation ``(n_t, nv)`` [N m] (forward: zeros).
        tau_points: The torque of every collocation point's robot ``(n_cp, n_t, nv)``
            [N m] (forward: empty, ``(0, n_t, nv)``).
        theta_points: The uncertain parameters at the collocation points
            ``(n_cp, n_params)`` [SI] (``(0, 0)`` without a distribution).
        parameter_names: Their names ``(n_params,)``.
        alpha: The :math:`\\alpha` of the :math:`\\mu \\pm \\alpha \\sigma` bounds (a number).
        tau_lower: Lower torque bounds ``(nv,)`` [N m] (may be -inf).
        tau_upper: Upper torque bounds ``(nv,)`` [N m] (may be +inf).
        joint_names: The joints, in the model's order ``(nv,)``.
        q_goal: The goal configuration ``task.qf`` ``(nq,)`` [rad | m].

    Optional (None when absent; the rule: each is written by the formulations named,
    always unless said otherwise, and by no other; a group's arrays come together):

    Attributes:
        qddot: Inverse, hybrid and closed-loop: the nominal robot's joint accelerations ``(n_t, nv)``
            [rad/s^2 | m/s^2].
        tau: Forward, hybrid and closed-loop: the planned torques ``(n_t, nv)`` [N m] (forward: the
            deterministic input; hybrid and closed-loop: the nominal robot's).
        q_points: Forward, hybrid and closed-loop, with ``qdot_points``: every collocation point's
            replayed joint positions ``(n_cp, n_t, nq)`` [rad | m] (what the viewer's
            ghosts follow).
        qdot_points: Their velocities ``(n_cp, n_t, nv)``.
        tip: Forward, hybrid and closed-loop: the ``tip_*`` arrays, :class:`TipPath`.
        actuated: Hybrid: the joints the spline drives; closed-loop: the joints the controller drives ``(n_a,)``.
        nlp: Forward, hybrid and closed-loop, when the NLP's states were recorded (a solved run
            always records them): the ``nlp_*`` arrays, :class:`NlpTrajectories`
            (with ``tau_*`` for hybrid and closed-loop runs, and only for them).
        q_ref: Closed-loop, with ``qdot_ref``, ``qddot_ref``, ``tau_ff``: the controller's
            reference ``(n_t, nq)`` [rad | m] (the plan's spline).
        qdot_ref: Its velocity ``(n_t, nv)``.
        qddot_ref: Its acceleration ``(n_t, nv)``.
        tau_ff: The feed-forward torque of the actuated joints ``(n_t, n_a)`` [N m] (zeros without one).
        q_samples: Any formulation, never written by ``chaosplan run``: the joint
            positions of Monte Carlo draws ``(n_s, n_t, nq)`` [rad | m], drawn by the
            viewer like ``q_points`` when ``q_points`` is absent.
    """

    formulation: str
    mode: str
    t: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    q_mean: np.ndarray
    q_std: np.ndarray
    qdot_mean: np.ndarray
    qdot_std: np.ndarray
    tau_nominal: np.ndarray
    tau_mean: np.ndarray
    tau_std: np.ndarray
    tau_points: np.ndarray
    theta_points: np.ndarray
    parameter_names: tuple[str, ...]
    alpha: float
    tau_lower: np.ndarray
    tau_upper: np.ndarray
    joint_names: tuple[str, ...]
    q_goal: np.ndarray
    qddot: np.ndarray | None = None
    tau: np.ndarray | None = None
    q_points: np.ndarray | None = None
    qdot_points: np.ndarray | None = None
    tip: TipPath | None = None
    actuated: tuple[str, ...] | None = None
    nlp: NlpTrajectories | None = None
    q_samples: np.ndarray | None = None
    q_ref: np.ndarray | None = None
    qdot_ref: np.ndarray | None = None
    qddot_ref: np.ndarray | None = None
    tau_ff: np.ndarray | None = None

    def __post_init__(self) -> None:
        _check(self.arrays(), "trajectories")

    # -- reading and writing ------------------------------------------------ #
    @classmethod
    def from_arrays(cls, arrays: Mapping[str, Any], source: str = "trajectories") -> Trajectories:
        """The record of a mapping of ``trajectories.npz`` keys to arrays (an evaluator's dict, a loaded npz).

        Args:
            arrays: Key -> array (or a number, or a string for a text field).
            source: What the arrays are, for the error messages (a file name).

        Raises:
            TrajectoriesError: An unknown key (every one is named), a required key
                missing, an incomplete group, a key of another formulation, an array
                of the wrong kind or shape; the message names ``source`` and the key.
        """
        values = {str(k): v for k, v in arrays.items()}
        _check(values, source)
        a = {k: _convert(k, v) for k, v in values.items()}

        def opt(key: str) -> Any:
            return a.get(key)

        tip = TipPath(**{k.removeprefix("tip_"): a[k] for k in _TIP_KEYS}) if "tip_frame" in a else None
        nlp = None
        if "nlp_t" in a:
            nlp = NlpTrajectories(**{k.removeprefix("nlp_"): a[k] for k in _NLP_KEYS},
                                  **{k.removeprefix("nlp_"): opt(k) for k in _NLP_TAU_KEYS})
        try:
            return cls(
                **{k: a[k] for k in REQUIRED_KEYS},
                qddot=opt("qddot"), tau=opt("tau"), q_points=opt("q_points"), qdot_points=opt("qdot_points"),
                tip=tip, actuated=opt("actuated"), nlp=nlp, q_samples=opt("q_samples"),
                **{k: opt(k) for k in _REFERENCE_KEYS},
            )
        except TrajectoriesError as exc:  # checked already: a safety net that names the source
            raise exc.at(source) from None

    @classmethod
    def from_npz(cls, path: str | Path) -> Trajectories:
        """Read and check a ``trajectories.npz``.

        Raises:
            TrajectoriesError: The file cannot be read, or its arrays do not fit
                (:meth:`from_arrays`); the message names the file and the array.
        """
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as npz:
                arrays = {k: npz[k] for k in npz.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise TrajectoriesError(str(path), f"cannot read the file ({exc})") from None
        return cls.from_arrays(arrays, source=str(path))

    def arrays(self) -> dict[str, Any]:
        """The ``trajectories.npz`` arrays, key -> numpy array, as the evaluators write them (absent fields left out)."""
        out: dict[str, Any] = {}
        for key in KEYS:
            value = self._value(key)
            if value is not None:
                out[key] = _to_numpy(key, value)
        return out

    def to_npz(self, path: str | Path) -> Path:
        """Write ``trajectories.npz`` (compressed, atomically: a temporary file renamed into place)."""
        return write_npz(path, self.arrays())

    def _value(self, key: str) -> Any:
        if key.startswith("tip_"):
            return None if self.tip is None else getattr(self.tip, key.removeprefix("tip_"))
        if key.startswith("nlp_"):
            return None if self.nlp is None else getattr(self.nlp, key.removeprefix("nlp_"))
        return getattr(self, key)

    # -- reading conveniences ----------------------------------------------- #
    @property
    def n_t(self) -> int:
        """Number of grid times."""
        return int(self.t.shape[0])

    @property
    def uncertain_configuration(self) -> bool:
        """Whether the joint positions differ between the robots of the family (``q_std`` anywhere > 0)."""
        return bool(np.any(self.q_std > 0.0))

    def band(self, name: str) -> tuple[np.ndarray, np.ndarray] | None:
        """``(mean, std)`` of ``name`` in ``tau``, ``q``, ``qdot``, ``tip``; None for ``tip`` when absent."""
        if name == "tip":
            return None if self.tip is None else (self.tip.mean, self.tip.std)
        if name not in ("tau", "q", "qdot"):
            raise KeyError(f"no band {name!r}; the bands are tau, q, qdot, tip")
        return getattr(self, f"{name}_mean"), getattr(self, f"{name}_std")


# --------------------------------------------------------------------------- #
# Checking and converting
# --------------------------------------------------------------------------- #
def _convert(key: str, value: Any) -> Any:
    """An array of the file as the record's field type (str, tuple of str, float, float array)."""
    kind = _SPEC[key][0]
    a = np.asarray(value)
    if kind == _TEXT:
        return str(a.item())
    if kind == _TEXTS:
        return tuple(str(x) for x in a.reshape(-1))
    if kind == _NUMBER:
        return float(a)
    return np.asarray(a, dtype=float)


def _to_numpy(key: str, value: Any) -> Any:
    """A field as the file stores it: 0-d / 1-d unicode arrays for text, float64 otherwise."""
    kind = _SPEC[key][0]
    if kind == _TEXT:
        return np.array(str(value))
    if kind == _TEXTS:
        return np.array([str(x) for x in value], dtype=str)
    if kind == _NUMBER:
        return np.float64(value)
    return np.asarray(value, dtype=float)


def _check(arrays: Mapping[str, Any], source: str) -> None:
    """Check keys, kinds, shapes and the formulation rule of ``arrays``; raise :class:`TrajectoriesError`."""
    unknown = sorted(k for k in arrays if k not in _SPEC)
    if unknown:
        raise TrajectoriesError(
            source,
            f"unknown array{'s' if len(unknown) > 1 else ''} {', '.join(map(repr, unknown))}: not "
            f"{'a trajectories.npz field' if len(unknown) == 1 else 'trajectories.npz fields'} "
            "(chaosplan.trajectories.Trajectories defines them)",
            unknown[0],
        )
    for key in REQUIRED_KEYS:
        if key not in arrays:
            have = ", ".join(sorted(arrays)) or "(none)"
            raise TrajectoriesError(source, f"no array {key!r}, which every trajectories.npz holds (it has: {have})", key)
    for key, value in arrays.items():
        _check_kind(key, value, source)
    formulation = str(np.asarray(arrays["formulation"]).item())
    if formulation not in FORMULATIONS:
        raise TrajectoriesError(source, f"'formulation' is {formulation!r}; expected one of {', '.join(FORMULATIONS)}", "formulation")
    for group, (keys, writers, always) in _GROUPS.items():
        present = [k for k in keys if k in arrays]
        if present and len(present) < len(keys):
            missing = [k for k in keys if k not in arrays]
            raise TrajectoriesError(source, f"{', '.join(map(repr, present))} without {', '.join(map(repr, missing))} "
                                    "(they come together)", missing[0])
        if present and formulation not in writers:
            raise TrajectoriesError(source, f"{keys[0]!r} in a {formulation!r} trajectories.npz: only the "
                                    f"{' and '.join(sorted(writers))} formulation{'s' if len(writers) > 1 else ''} write it", keys[0])
        required = always or (group == "nlp_tau" and "nlp_t" in arrays)
        if not present and required and formulation in writers:
            raise TrajectoriesError(source, f"no array {keys[0]!r}, which every {formulation!r} trajectories.npz holds", keys[0])
    if "nlp_tau_points" in arrays and "nlp_t" not in arrays:
        raise TrajectoriesError(source, "'nlp_tau_points' without 'nlp_t' (the NLP's torques come with its states)", "nlp_t")
    _check_shapes(arrays, source)


def _check_kind(key: str, value: Any, source: str) -> None:
    kind = _SPEC[key][0]
    a = np.asarray(value)
    if kind in (_TEXT, _TEXTS):
        if a.dtype.kind != "U":
            raise TrajectoriesError(source, f"array {key!r} holds {a.dtype} values, expected text", key)
        if kind == _TEXT and a.ndim != 0:
            raise TrajectoriesError(source, f"array {key!r} has shape {a.shape}, expected one string (shape ())", key)
        return
    if a.dtype.kind not in "biuf":
        raise TrajectoriesError(source, f"array {key!r} holds {a.dtype} values, expected numbers", key)
    if kind == _NUMBER and a.ndim != 0:
        raise TrajectoriesError(source, f"array {key!r} has shape {a.shape}, expected a number (shape ())", key)


def _check_shapes(arrays: Mapping[str, Any], source: str) -> None:
    shapes = {k: np.shape(v) for k, v in arrays.items()}
    sizes: dict[str, int] = {"3": 3}
    for symbol, key, axis in (("n_t", "t", 0), ("nq", "q", 1), ("nv", "joint_names", 0), ("N", "nlp_t", 0)):
        if key in shapes and len(shapes[key]) > axis:
            sizes[symbol] = shapes[key][axis]
    for key, shape in shapes.items():
        want = _SPEC[key][1]
        if len(shape) != len(want) or any(s != "*" and sizes.get(s, n) != n for s, n in zip(want, shape)):
            expected = "(" + ", ".join(s if s in ("*", "3") else f"{s}={sizes[s]}" if s in sizes else s for s in want) + ")"
            raise TrajectoriesError(source, f"array {key!r} has shape {shape}, expected {expected}", key)
    if sizes["n_t"] < 2:
        raise TrajectoriesError(source, f"the time grid 't' has {sizes['n_t']} times, at least 2 needed", "t")
    n_cp, n_params = shapes["theta_points"]
    if n_cp > 0 and n_params != shapes["parameter_names"][0]:
        raise TrajectoriesError(source, f"'theta_points' has {n_params} columns but 'parameter_names' names "
                                f"{shapes['parameter_names'][0]} parameters", "theta_points")
