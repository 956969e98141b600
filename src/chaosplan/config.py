"""YAML run configurations: schema, validation and loading.

A config is validated completely before anything is solved: unknown keys and
wrong values are refused with the dotted path of the key
(:class:`~chaosplan.errors.ConfigError`), the robot is loaded, every frame,
link and joint named is looked up, and the uncertainty declaration is checked
for physical consistency. The schema is written with pydantic (``extra="forbid"``
rejects unknown keys); its error locations become the key paths.

Angles may be written as numbers or as arithmetic on ``pi`` (``"pi/6"``,
``"-2*pi/3"``).

Every number must be finite: NaN and infinity (YAML ``.nan``, ``.inf``, or an
expression such as ``"1e400"``) are refused by name wherever they appear, also in
the free-form sections (``robot.payloads``, ``uncertainty.parameters``,
``constraints.obstacles``), with one exception: a torque bound may be infinite on
its own side (``constraints.torque.upper: [10, .inf]``, ``lower: [-10, -.inf]``: no
bound on that joint). Two checks do this: :func:`parse_config` walks the mapping
before the schema sees it (:func:`_refuse_non_finite`), and the schema itself
refuses them (``allow_inf_nan=False`` on every model) for models built from Python.
"""

from __future__ import annotations

import ast
import math
import numbers
import operator
from pathlib import Path
from typing import Annotated, Any, Literal, Mapping, Optional, Union

import yaml
from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field, ValidationError, field_validator, model_validator
from pydantic.types import AllowInfNan

from chaosplan.errors import ChaosplanError, ConfigError
from chaosplan.formulations.support import OBJECTIVE_TERMS, TERMINAL_TERMS, check_config

_OPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv, ast.Pow: operator.pow}


def is_number(value: Any) -> bool:
    """Whether a config leaf is a number: an int or float (not a bool), or an expression such as ``pi/6``."""
    if isinstance(value, bool):
        return False
    if isinstance(value, (int, float)):
        return True
    if isinstance(value, str):
        try:
            eval_number(value)
        except (SyntaxError, ValueError, ArithmeticError):
            return False
        return True
    return False


def eval_number(text: str) -> float:
    """Evaluate arithmetic on numbers and ``pi`` without ``eval``; the result must be a finite real number."""

    def ev(node: ast.AST) -> float:
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
            return float(node.value)
        if isinstance(node, ast.Name) and node.id == "pi":
            return math.pi
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            v = ev(node.operand)
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.BinOp) and type(node.op) in _OPS:
            return _OPS[type(node.op)](ev(node.left), ev(node.right))
        raise ValueError(f"not a number or an expression in pi: {text!r}")

    tree = ast.parse(text, mode="eval")
    try:
        value = ev(tree)
    except OverflowError:  # 10.0**400
        raise ArithmeticError(f"{text!r} overflows") from None
    except ZeroDivisionError:
        raise ArithmeticError(f"{text!r} divides by zero") from None
    if not isinstance(value, float) or not math.isfinite(value):  # complex: (-1)**0.5; inf: 1e400, 1e200*1e200
        raise ArithmeticError(f"{text!r} is not a finite real number")
    return value


def _number(value: Any) -> Any:
    if isinstance(value, str):
        try:
            return eval_number(value)
        except ArithmeticError as exc:  # OverflowError (10.0**400), a non-finite or complex result
            raise ValueError(f"must be a finite number: {exc}") from None
        except (SyntaxError, ValueError, RecursionError):
            raise ValueError(f"not a number or an expression in pi: {value!r}") from None
    return value


Number = Annotated[float, BeforeValidator(_number)]

#: Where a config may hold an infinite number, and of which sign (list indices left out):
#: a torque bound of ``.inf`` (``-.inf``) is no bound on that joint. Everywhere else
#: every number must be finite, and NaN is refused everywhere.
INFINITY_ALLOWED: dict[tuple[str, ...], float] = {
    ("constraints", "torque", "upper"): math.inf,
    ("constraints", "torque", "lower"): -math.inf,
}


def _bound_of_sign(infinity: float) -> Any:
    """A torque bound: a finite number, or the infinity ``infinity`` (no bound)."""

    def check(value: float) -> float:
        if math.isnan(value) or (math.isinf(value) and value != infinity):
            raise ValueError(f"must be a finite number or {'+' if infinity > 0 else '-'}infinity (no bound), got {value}")
        return value

    return Annotated[float, AllowInfNan(True), BeforeValidator(_number), AfterValidator(check)]


UpperBound = _bound_of_sign(math.inf)
LowerBound = _bound_of_sign(-math.inf)


class _Strict(BaseModel):
    # allow_inf_nan=False: every float of the schema is finite unless a field says otherwise (the torque bounds).
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class RobotConfig(_Strict):
    """``robot``: which URDF, joints locked, known payloads."""

    urdf: str = Field(description="robots/ name, erd:NAME, or a URDF path relative to the config file")
    locked_joints: dict[str, Number] = Field(default_factory=dict)
    payloads: list[dict[str, Any]] = Field(default_factory=list, description="known payloads: frame, mass, com, inertia")
    package_dirs: list[str] = Field(
        default_factory=list, description="more folders to find package://NAME mesh packages in, relative to the config file"
    )


class FreeTime(_Strict):
    """``task.t_f`` when the final time is a decision variable."""

    free: Literal[True]
    initial: Number = Field(gt=0)
    lower: Number = Field(default=0.05, gt=0)
    upper: Number = Field(default=100.0, gt=0)

    @model_validator(mode="after")
    def _order(self) -> "FreeTime":
        if not self.lower <= self.initial <= self.upper:
            raise ValueError("need lower <= initial <= upper")
        return self


class TaskConfig(_Strict):
    """``task``: start and goal, final time."""

    q0: list[Number]
    qf: list[Number]
    v0: Optional[list[Number]] = None
    vf: Optional[list[Number]] = None
    t_f: Union[Annotated[float, Field(gt=0), BeforeValidator(_number)], FreeTime]


class TrajectoryConfig(_Strict):
    """``trajectory``: the B-spline and the time nodes where constraints are imposed."""

    # The upper limits are far beyond what an NLP can hold; they refuse a size whose arrays alone would not fit in memory.
    degree: int = Field(default=5, ge=2, le=9)
    n_ctrl: int = Field(default=12, ge=4, le=1000)
    n_nodes: int = Field(default=61, ge=5, le=10001, description="time nodes (odd: composite Simpson quadrature)")
    zero_end_acceleration: bool = False


class GpcConfig(_Strict):
    """``gpc``: the polynomial-chaos expansion and collocation (Sec. 4)."""

    order: int = Field(default=2, ge=1, le=10)
    q_norm: float = Field(default=1.0, gt=0.0, le=1.0, description="hyperbolic truncation (sum i_k^q)^(1/q) <= order; 1: total order")
    n_points: Optional[int] = Field(default=None, ge=1, le=10000, description="n_cp; default 3 n_b")
    rule: Literal["roots", "hammersley", "halton", "sobol", "random"] = "roots"
    seed: int = 0
    quadrature_points: int = Field(default=16, ge=2, le=100, description="per dimension, for nonlinear statistics")


class UncertaintyConfig(_Strict):
    """``uncertainty``: the uncertain parameters (validated by chaosplan.uncertainty)."""

    parameters: list[dict[str, Any]] = Field(default_factory=list)
    correlation: list[dict[str, Any]] = Field(default_factory=list, description="groups of correlated normal parameters")




class ObjectiveConfig(_Strict):
    """``objective``: a weighted sum of terms (Eq. 20-23 deterministic, 51-53 uncertain).

    ``terminal_error`` (J_S1, Eq. 44) and ``terminal_variance`` (J_S2, Eq. 45) are for
    ``formulation: forward`` and ``hybrid`` only; what the terminal error is, is set in ``terminal``.
    """

    terms: dict[str, Number] = Field(description="term -> weight; the terms are chaosplan.formulations.support.OBJECTIVE_TERMS")
    joint_weights: Optional[list[Number]] = Field(default=None, description="z_i of Eq. (51)-(53)")

    @model_validator(mode="after")
    def _nonempty(self) -> "ObjectiveConfig":
        if not self.terms:
            raise ValueError(f"needs at least one term of {', '.join(OBJECTIVE_TERMS)}")
        for name, weight in self.terms.items():
            if name not in OBJECTIVE_TERMS:
                raise ConfigError(f"objective.terms.{name}", f"unknown term {name!r}; known: {', '.join(OBJECTIVE_TERMS)}")
            if weight < 0:  # a negative weight would maximise the term
                raise ConfigError(f"objective.terms.{name}", f"must be a weight >= 0, got {weight}")
        if self.joint_weights is not None and any(z < 0 for z in self.joint_weights):
            raise ConfigError("objective.joint_weights", f"must be weights >= 0, got {self.joint_weights}")
        return self


class TorqueBounds(_Strict):
    """Per-joint torque bounds [N m]; a missing list is the URDF's effort limit, ``.inf`` (``-.inf``) no bound."""

    lower: Optional[list[LowerBound]] = None
    upper: Optional[list[UpperBound]] = None


class CollisionConfig(_Strict):
    margin: Number = 0.0
    geometries: Optional[list[str]] = None
    form: Literal["configuration", "distance"] = Field(
        default="configuration",
        description=(
            "forward, uncertain: 'configuration' keeps the distance of the configurations mu_q +/- alpha sigma_q "
            "(every joint shifted together) >= margin, the paper's Eq. (49); 'distance' keeps "
            "mu_d - alpha sigma_d >= margin, the statistics of the distance over the collocation points"
        ),
    )
    broad_phase: Optional[Number] = Field(
        default=None,
        gt=0,
        description=(
            "[m] only the pairs that come within margin + broad_phase of the start's configurations enter the NLP; "
            "after the solve every pair is checked on the plan's configurations, and those that came within that "
            "distance are added and the NLP solved again (from the plan, or from the same start when the plan went "
            "through one of them), until none comes (result.json broad_phase); "
            "null (default): every pair"
        ),
    )


class SelfCollisionConfig(_Strict):
    """``constraints.self_collision``: the robot's own collision pairs at least ``constraints.collision.margin`` apart."""

    enabled: bool = False
    srdf: str = Field(
        default="auto",
        description=(
            "which pairs: 'auto' the robot's SRDF if one is found beside its URDF (../srdf/<name>.srdf, as "
            "example-robot-data ships them), else the default rule; a path (relative to the config) to an SRDF whose "
            "disable_collisions are removed; 'none' the default rule (all pairs minus adjacent links)"
        ),
    )


class HalfSpace(_Strict):
    """Keep frame positions in ``normal . p >= offset`` (the wall, Eq. 54)."""

    frames: list[str]
    normal: list[Number]
    offset: Number = 0.0

    @field_validator("normal")
    @classmethod
    def _nonzero_3_vector(cls, normal: list[float]) -> list[float]:
        if len(normal) != 3 or not any(normal):
            raise ValueError("expected a non-zero 3-vector")
        return normal


class ScenePose(_Strict):
    """Where a scene URDF's root link is in the world."""

    position: list[Number] = Field(default_factory=lambda: [0.0, 0.0, 0.0])
    rpy: list[Number] = Field(default_factory=lambda: [0.0, 0.0, 0.0])

    @field_validator("position", "rpy")
    @classmethod
    def _3_vector(cls, v: list[float]) -> list[float]:
        if len(v) != 3:
            raise ValueError("expected 3 numbers")
        return v


class SceneConfig(_Strict):
    """``constraints.scene``: a static URDF whose links' collision geometry becomes obstacles (:mod:`chaosplan.scene`)."""

    urdf: str
    name: Optional[str] = None
    pose: ScenePose = Field(default_factory=ScenePose)


class ChanceConfig(_Strict):
    r"""``constraints.chance``: the constraints stated as probabilities; alpha is derived (:mod:`chaosplan.certify`).

    ``cantelli``: :math:`\alpha = \sqrt{p / (1 - p)}` (Cantelli's one-sided bound, any distribution);
    ``surrogate``: the standardized p-quantile of the first-order gPC surrogate of every parameter
    (exact for a quantity affine in one parameter), the largest over the parameters.
    """

    probability: Number = Field(gt=0, lt=1, description="p: each constraint holds with probability >= p")
    method: Literal["cantelli", "surrogate"] = "cantelli"


class ConstraintsConfig(_Strict):
    alpha: Number = Field(default=1.0, ge=0, description="mu +/- alpha sigma (Eq. 48, 54)")
    chance: Optional[ChanceConfig] = None
    torque: TorqueBounds = Field(default_factory=TorqueBounds)
    joint_limits: bool = True
    velocity_limits: bool = True
    joint_limit_margin: Number = Field(default=0.0, ge=0, description="[rad or m] the NLP keeps q this far inside the URDF limits")
    velocity_limit_margin: Number = Field(default=0.0, ge=0, description="[rad/s or m/s] the NLP keeps qdot this far inside the URDF limits")
    obstacles: list[dict[str, Any]] = Field(default_factory=list)
    scene: Union[SceneConfig, list[SceneConfig], None] = None
    collision: CollisionConfig = Field(default_factory=CollisionConfig)
    self_collision: SelfCollisionConfig = Field(default_factory=SelfCollisionConfig)
    half_spaces: list[HalfSpace] = Field(default_factory=list)

    @model_validator(mode="after")
    def _alpha_or_chance(self) -> "ConstraintsConfig":
        if self.chance is not None and "alpha" in self.model_fields_set:
            raise ConfigError("constraints.alpha", "is derived from constraints.chance: give one of them")
        return self


class TerminalConfig(_Strict):
    r"""``terminal``: how a forward or hybrid plan reaches its goal (Eq. 43-45, 55-56).

    The terminal error is :math:`e(t_f) = y(t_f) - y_f` with ``error`` choosing
    :math:`y`: ``q`` (joint positions [rad]), ``q_qdot`` (positions and velocities)
    or ``frame`` (the world position [m] of ``frame``, target its position at
    ``task.qf``). For ``formulation: hybrid`` ``q`` and ``q_qdot`` are the
    *unactuated* joints' :math:`{}^u q(t_f)` (and :math:`{}^u\dot q(t_f)`) against
    ``task.qf`` (``task.vf``): the actuated joints meet their end conditions exactly
    (hard, Eq. 19), so their error is identically zero. ``terminal_error`` (J_S1) is :math:`\|E[e]\|^2`, ``terminal_variance``
    (J_S2) and ``variance_max`` (Eq. 56) are on :math:`\sum_i \mathrm{Var}[e_i]`.
    """

    hard_mean: Union[Literal["error"], bool] = Field(
        default=True,
        description="true: E[q(t_f)] = qf and E[qdot(t_f)] = vf as equality constraints; 'error': E[e(t_f)] = 0 of "
                    "terminal.error (with error 'frame' the frame's mean position at its goal, the joints free)",
    )
    error: Literal["q", "q_qdot", "frame"] = "q"
    frame: Optional[str] = Field(default=None, description="the output frame for error 'frame'; also the frame whose terminal std is reported")
    variance_max: Optional[Number] = Field(default=None, gt=0, description="sum_i Var[e_i(t_f)] <= variance_max (Eq. 56)")

    @model_validator(mode="after")
    def _frame_given(self) -> "TerminalConfig":
        if self.error == "frame" and not self.frame:
            raise ValueError("error 'frame' needs terminal.frame (e.g. tip)")
        return self


class TranscriptionConfig(_Strict):
    """``transcription``: how a forward (or hybrid) plan's ODEs enter the NLP; ``formulation: forward`` and ``hybrid``.

    Hermite-Simpson collocation in separated form on the ``trajectory.n_nodes`` nodes
    (states at the nodes and the interval midpoints). ``tolerance`` is the largest
    :math:`|q_{NLP} - q_{adaptive}|` [rad] accepted between the NLP's states and an
    adaptive integration (DOP853, rtol = atol = 1e-10) of the same torques, at every
    collocation point's robot and every node and midpoint.
    """

    tolerance: Number = Field(default=1e-3, gt=0)


class InitialGuess(_Strict):
    r"""The initial guess of the joint path, :math:`s = t / t_f \in [0, 1]`.

    Minimum-jerk joint-space line plus ``offset * sin(pi s)^2`` (keeps the 2-link
    elbow off its singularity); for ``formulation: hybrid`` also a pumping term
    ``amplitude * sin(pi s) * sin(2 pi cycles s)`` (swing-up) on the actuated
    joints, and ``t_f`` the start of a free final time (default ``task.t_f.initial``).
    Per-joint lists have one entry per robot joint; a hybrid plan uses only the
    actuated joints' entries.
    """

    offset: Optional[list[Number]] = None
    amplitude: Optional[list[Number]] = Field(default=None, description="hybrid: pumping amplitude per joint [rad]")
    cycles: Number = Field(default=1.0, ge=0, description="hybrid: number of pumping cycles over [0, t_f]")
    t_f: Optional[Number] = Field(default=None, gt=0, description="hybrid: initial final time [s] of this start (free t_f)")


def _yaml_switch(value: Any) -> Any:
    """YAML 1.1 reads an unquoted ``on`` / ``off`` (and ``yes`` / ``no``) as a boolean: take it as the word meant."""
    return ("on" if value else "off") if isinstance(value, bool) else value


#: An ``auto`` / ``on`` / ``off`` setting, written quoted or not.
Switch = Annotated[Literal["auto", "on", "off"], BeforeValidator(_yaml_switch)]


class SolverConfig(_Strict):
    max_iter: int = Field(default=3000, ge=1)
    tol: Number = Field(default=1e-8, gt=0)
    acceptable_tol: Number = Field(default=1e-6, gt=0)
    print_level: int = Field(default=0, ge=0, le=12)
    linear_solver: str = "mumps"
    mumps_pivot_order: Union[Literal["auto"], Annotated[int, Field(ge=0, le=7)]] = Field(
        default="auto",
        description=(
            "IPOPT's mumps_pivot_order with linear_solver 'mumps': the fill-reducing ordering of the KKT matrix, 0 AMD, "
            "2 AMF, 4 PORD, 5 METIS, 6 QAMD, 7 MUMPS's own choice (IPOPT's default). 'auto': AMD for inverse and "
            "closed-loop plans (MUMPS's choice took 1.3-3 times its time in the search direction of the uncertain arms' "
            "NLPs), 7 for forward and hybrid ones (where another ordering's round-off led two bundled plans elsewhere)"
        ),
    )
    initial_guess: InitialGuess = Field(default_factory=InitialGuess)
    compile: Switch = Field(
        default="auto",
        description=(
            "the per-node kernels (forward and closed-loop plans, inverse plans of more than 4 joints) as C compiled by the system's compiler and cached on disk "
            "(CHAOSPLAN_CACHE): 'on' compiles what the cache lacks (about a minute for a 7-DOF arm's kernels, once), "
            "'auto' uses the compiled kernels when the cache holds them and otherwise builds them in the background on another "
            "core (-O0, then -O1 once the solve has gone on for 20 s) while the solve starts in CasADi's virtual machine, switching to each library once it is "
            "written (the same numbers bit for bit), 'off' never; without a C compiler the kernels run in CasADi's virtual machine"
        ),
    )
    mu_strategy: Literal["auto", "monotone", "adaptive"] = Field(
        default="auto",
        description=(
            "IPOPT's barrier update; 'adaptive' helps the forward NLP with coal distance constraints; 'auto': adaptive "
            "for inverse NLPs of more than 4 joints (6-7 DOF arms), monotone otherwise"
        ),
    )
    effort_start: Switch = Field(
        default="auto",
        description=(
            "inverse plans with a free t_f and a time term: start from the effort-optimal plan at t_f = task.t_f.initial, "
            "solved first (from initial_guess, same constraints); a time-optimal NLP started on a straight joint line can "
            "end in a slow local optimum (the planar arm: t_f 1.70 s against 1.25). 'auto': for robots of at most 4 joints "
            "when solver.initial_guess is not set (on 6-7 DOF arms it found the same t_f at 1.5-4x the time); a failed "
            "effort solve falls back to initial_guess"
        ),
    )
    nominal_start: Switch = Field(
        default="auto",
        description=(
            "uncertain inverse plans: plan the nominal robot first (mode deterministic, the same constraints) and start "
            "the uncertain NLP from its plan. 'on': always; 'auto': when the uncertain plan as configured fails (IPOPT, or "
            "its dense-grid check after the refinement); 'off': never"
        ),
    )
    box_curvature: Switch = Field(
        default="auto",
        description=(
            "inverse plans of arms (per-node kernels) with box obstacles: give IPOPT the curvature of the robot-box "
            "distances too (by differences; a box's distance is not twice differentiable where the witness features change, so "
            "it is left out by default). 'auto': when the plan fails without it (and without solver.nominal_start's retry); "
            "'on': always; 'off': never"
        ),
    )
    multistart: list[InitialGuess] = Field(
        default_factory=list,
        description="inverse and hybrid: further starts after initial_guess; every start is solved and the converged one of least objective is kept",
    )
    continuation: list[Annotated[float, Field(gt=0, lt=1)]] = Field(
        default_factory=list,
        description=(
            "hybrid and closed_loop, uncertain: increasing fractions of the declared spread; every start is solved first with the "
            "collocation points moved to nominal + fraction * (point - nominal), each stage starting from the last"
        ),
    )
    warm_start: Optional[str] = Field(
        default=None,
        description=(
            "a config file (relative to this one, same formulation, robot and hybrid split) solved first; "
            "its plan (and for forward and hybrid plans every point's states driven by it) starts this NLP "
            "instead of initial_guess/multistart"
        ),
    )


class PassiveTorque(_Strict):
    r"""A passive joint torque :math:`\tau_u = -k (q - q_{rest}) - d\,\dot q` (spring and damper)."""

    stiffness: Number = Field(default=0.0, ge=0, description="k [N m/rad]")
    rest: Number = Field(default=0.0, description="q_rest [rad]")
    damping: Number = Field(default=0.0, ge=0, description="d [N m s/rad]")


class HybridConfig(_Strict):
    """``hybrid``: which joints are actuated (``formulation: hybrid``, Eq. 15-16, 19, 55).

    Give ``actuated`` or ``unactuated`` (or both, as a partition of the robot's joints).
    Unactuated joints get zero input torque, or the ``passive`` torque declared for
    them (keyed by joint name). Names are checked against the robot when the
    scenario is built.
    """

    actuated: Optional[list[str]] = None
    unactuated: Optional[list[str]] = None
    passive: dict[str, PassiveTorque] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _given(self) -> "HybridConfig":
        if self.actuated is None and self.unactuated is None:
            raise ValueError("needs 'actuated' or 'unactuated' (a list of joint names)")
        return self


class GainBounds(_Strict):
    """Elementwise bounds of decision-variable gains (``controller.kp_bounds``, ``kd_bounds``)."""

    lower: Number
    upper: Number

    @model_validator(mode="after")
    def _ordered(self) -> "GainBounds":
        if self.lower > self.upper:
            raise ValueError(f"lower ({self.lower:g}) is above upper ({self.upper:g})")
        return self


GainSpec = Union[list[Number], list[list[Number]]]


class ControllerConfig(_Strict):
    r"""``controller``: the tracking controller of ``formulation: closed_loop`` (every robot of the family runs it).

    ``law: pd``: :math:`\tau_a = \tau_{ff}(t) + K_p(t)\,(q_{ref}(t) - q) + K_d(t)\,(\dot q_{ref}(t) - \dot q)`
    on the actuated joints (gains in N m/rad, N m s/rad). ``law: computed_torque`` (every joint
    actuated): :math:`\tau = \tau_{ff} + \mathrm{RNEA}_{nominal}(q, \dot q, \ddot q_{ref} + K_p e + K_d \dot e)`,
    the nominal model's inverse dynamics (gains in 1/s^2, 1/s). ``kp``/``kd``: one number per
    actuated joint (a diagonal gain on that joint's own error), or a matrix with a row per
    actuated joint and a column per joint (full-state feedback, e.g. of an underactuated robot).
    """

    law: Literal["pd", "computed_torque"] = "pd"
    kp: GainSpec
    kd: GainSpec
    feedforward: Literal["spline", "zero", "nominal"] = Field(
        default="spline",
        description="tau_ff: a B-spline of trajectory.n_ctrl control points, zero, or the nominal model's inverse dynamics along the reference",
    )
    optimize_gains: bool = Field(default=False, description="the gains are decision variables (kp/kd their start) within kp_bounds/kd_bounds")
    kp_bounds: Optional[GainBounds] = None
    kd_bounds: Optional[GainBounds] = None
    gain_points: int = Field(default=1, ge=1, le=50, description="1: constant gains; n >= 2: linear in time between n equally spaced points")

    @model_validator(mode="after")
    def _bounds_given(self) -> "ControllerConfig":
        if self.optimize_gains:
            for key in ("kp_bounds", "kd_bounds"):
                if getattr(self, key) is None:
                    raise ConfigError(f"controller.{key}", "is needed with optimize_gains: true (elementwise {lower, upper} of the gains)")
        else:
            for key in ("kp_bounds", "kd_bounds", "gain_points"):
                if key in self.model_fields_set:
                    raise ConfigError(f"controller.{key}", "only with optimize_gains: true (fixed gains are given by kp and kd)")
        return self


class RunConfig(_Strict):
    """A whole run."""

    name: str = "run"
    description: str = ""
    robot: RobotConfig
    formulation: Literal["inverse", "forward", "hybrid", "closed_loop"] = "inverse"
    mode: Literal["deterministic", "uncertain"] = "uncertain"
    uncertainty: UncertaintyConfig = Field(default_factory=UncertaintyConfig)
    gpc: GpcConfig = Field(default_factory=GpcConfig)
    task: TaskConfig
    trajectory: TrajectoryConfig = Field(default_factory=TrajectoryConfig)
    objective: ObjectiveConfig
    constraints: ConstraintsConfig = Field(default_factory=ConstraintsConfig)
    solver: SolverConfig = Field(default_factory=SolverConfig)
    terminal: TerminalConfig = Field(default_factory=TerminalConfig)
    transcription: TranscriptionConfig = Field(default_factory=TranscriptionConfig)
    hybrid: Optional[HybridConfig] = None
    controller: Optional[ControllerConfig] = None


def _check_formulation(cfg: RunConfig) -> None:
    """What ``cfg.formulation`` does not build, refused by key path (its declaration,
    :data:`chaosplan.formulations.support.SUPPORT`), and the rules that join two sections."""
    check_config(cfg)
    if cfg.solver.nominal_start == "on" and (cfg.mode != "uncertain" or cfg.solver.warm_start is not None):
        raise ConfigError("solver.nominal_start", "'on' plans the nominal robot first for an uncertain plan without a solver.warm_start")
    if cfg.solver.effort_start == "on" and (isinstance(cfg.task.t_f, float) or "time" not in cfg.objective.terms):
        raise ConfigError("solver.effort_start", "'on' needs a free task.t_f and a time term in objective.terms")
    if "time" in cfg.objective.terms and isinstance(cfg.task.t_f, float):
        raise ConfigError("objective.terms.time", "a time objective needs a free final time (task.t_f: {free: true, ...})")
    if cfg.formulation != "inverse" and not cfg.terminal.hard_mean and "terminal_error" not in cfg.objective.terms:
        raise ConfigError("terminal.hard_mean", "is false and the objective has no terminal_error term: nothing asks the plan to reach task.qf")


def key_path(loc: tuple[Any, ...]) -> str:
    """The dotted key path of a location in a config: ``("task", "qf", 1)`` -> ``task.qf[1]`` (the form of ConfigError paths)."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif str(part).startswith(("function-", "constrained-", "float", "FreeTime", "json-or-python", "[key]")):
            continue  # pydantic's names for union members, not keys
        else:
            out += f".{part}" if out else str(part)
    return out


def _refuse_non_finite(data: Any, loc: tuple[Any, ...] = ()) -> None:
    """Refuse every NaN and every infinity not in :data:`INFINITY_ALLOWED`, with its key path.

    Walks the whole mapping, the free-form sections (payloads, uncertainty
    parameters, obstacles) included, before the schema validates it.

    Raises:
        ConfigError: At the first non-finite number, e.g. ``task.qf[1]: must be a finite number, got nan``.
    """
    if isinstance(data, Mapping):
        for key, value in data.items():
            _refuse_non_finite(value, (*loc, key))
    elif isinstance(data, (list, tuple)):
        for i, value in enumerate(data):
            _refuse_non_finite(value, (*loc, i))
    elif isinstance(data, numbers.Real) and not isinstance(data, numbers.Integral):
        value = float(data)
        if math.isfinite(value):
            return
        allowed = INFINITY_ALLOWED.get(tuple(str(k) for k in loc if not isinstance(k, int)))
        if allowed is not None and value == allowed:
            return
        if allowed is not None and not math.isnan(value):
            raise ConfigError(key_path(loc), f"must be a finite number or {'+' if allowed > 0 else '-'}infinity (no bound), got {value}")
        raise ConfigError(key_path(loc), f"must be a finite number, got {value}")


def parse_config(data: Any, source: str = "config") -> RunConfig:
    """Validate a config mapping against the schema.

    Raises:
        ConfigError: With the dotted key path of the first problem found.
    """
    if not isinstance(data, Mapping):
        raise ConfigError("", f"{source}: the top level must be a mapping of keys, got {type(data).__name__}")
    _refuse_non_finite(data)
    try:
        cfg = RunConfig.model_validate(dict(data))
    except ValidationError as exc:
        errs = exc.errors()
        # Prefer the most specific message among union alternatives.
        err = max(errs, key=lambda e: (len(e["loc"]), not e["type"].endswith("_type")))
        msg = err["msg"]
        if err["type"] == "extra_forbidden":
            msg = "unknown key"
        elif err["type"] == "value_error" and "error" in err.get("ctx", {}):
            msg = str(err["ctx"]["error"])  # our own validators' message, without pydantic's "Value error, "
        raise ConfigError(key_path(tuple(err["loc"])), msg) from None
    _check_formulation(cfg)
    return cfg


def load_config(source: str | Path | Mapping[str, Any], base_dir: str | Path | None = None) -> tuple[RunConfig, Path]:
    """Read and validate a config; returns it with the folder its relative paths are taken from.

    Args:
        source: A YAML file, or the config itself as a mapping (what the file would hold),
            for the Python API: ``load_config({"name": ..., "robot": ..., ...}, base_dir=...)``.
        base_dir: The folder relative paths in the config (``robot.urdf``, ``solver.warm_start``)
            are taken from; default the config file's folder, or the current folder for a mapping.

    Returns:
        ``(config, base_dir)``: the same for a mapping as for a file holding it.

    Raises:
        ConfigError: The file is missing, is not YAML, or does not validate.
    """
    if isinstance(source, Mapping):
        base = Path(base_dir if base_dir is not None else ".").resolve()
        return parse_config(source), base
    if not isinstance(source, (str, Path)):
        raise ConfigError("", f"expected a config file or a mapping, got {type(source).__name__}")
    path = Path(source)
    if not path.is_file():
        raise ConfigError("", f"config file {str(path)!r} not found")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        problem = getattr(exc, "problem", None) or " ".join(str(exc).split())
        raise ConfigError("", f"{path} is not valid YAML{where}: {problem}") from None
    base = Path(base_dir).resolve() if base_dir is not None else path.resolve().parent
    return parse_config(data, str(path)), base


__all__ = ["RunConfig", "load_config", "parse_config", "ChaosplanError", "INFINITY_ALLOWED", "OBJECTIVE_TERMS", "TERMINAL_TERMS"]
