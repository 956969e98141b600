"""A validated run config turned into the objects a formulation needs.

:func:`build_scenario` loads the robot, builds its CasADi dynamics, the uncertain
inertia model, the polynomial-chaos collocation, the B-spline and the constraint
data, checking every name and size against the robot. ``chaosplan check`` stops
here; ``chaosplan run`` goes on to build and solve the NLP.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np

from chaosplan.bspline import ClampedBSpline, quadrature_weights
from chaosplan.collision import Obstacle, SelfCollisionPairs, SignedDistance, self_collision_pairs
from chaosplan.controller import ControllerSpec, controller_from_config
from chaosplan.scene import Scene, scenes_from_config
from chaosplan.config import RunConfig
from chaosplan.dynamics import CasadiDynamics
from chaosplan.dynamics.effects import point_dynamics
from chaosplan.errors import ChaosplanError, ConfigError, RobotError, not_found
from chaosplan.pce import Collocation, PolynomialChaosBasis, collocation_points, tensor_quadrature
from chaosplan.pce.statistics import chance_alpha
from chaosplan.preflight import check_ends
from chaosplan.robot import Robot, find_srdf, load_robot, resolve_joint, resolve_link, suggested_end_effector_frame
from chaosplan.terms import Collision, HalfSpace, TerminalConditions
from chaosplan.terms.backoff import Backoffs
from chaosplan.uncertainty import UncertainInertia, link_on_the_world, parameters_from_dict, payload_from_dict, payload_on_the_world


#: Above this many points a tensor Gauss rule (``gpc.quadrature_points`` ** n_params) gives way to a scrambled
#: Sobol' rule of this many points with equal weights (13 dimensions of 16 points would be 6.6e15).
MAX_TENSOR_QUADRATURE = 4096
#: The most collocation points a default tensor rule may have (gpc.n_points' own limit).
MAX_COLLOCATION_POINTS = 10000


@dataclass
class GpcSetup:
    """The LSCM of Sec. 4 for the declared parameters.

    Attributes:
        collocation: Basis, points, collocation matrix A (Eq. 40), projector A# (Eq. 41).
        pi_points: What every collocation point's dynamics take (``UncertainInertia.point_parameters_at``):
            the dynamic parameters and, with effect kinds, the effect vector, (n_cp, n_pi [+ n_e]).
        pi_coeffs: Their gPC coefficients A# pi_points, (n_b, n_pi [+ n_e]). Because RNEA is
            linear in pi (and in the effects), the torque coefficients at a node are Y(q, v, a) pi_coeffs^T.
    """

    collocation: Collocation
    pi_points: np.ndarray
    pi_coeffs: np.ndarray

    @property
    def n_b(self) -> int:
        return self.collocation.n_b

    @property
    def n_cp(self) -> int:
        return self.collocation.n_cp

    def to_dict(self, cfg_gpc: Any) -> dict[str, Any]:
        return {
            "order": self.collocation.basis.order,
            "q_norm": self.collocation.basis.q_norm,
            "n_b": self.n_b,
            "n_cp": self.n_cp,
            "rule": cfg_gpc.rule,
            "seed": cfg_gpc.seed,
            "condition_number": float(self.collocation.condition_number),
        }


@dataclass
class HybridSplit:
    r"""The actuated/unactuated partition of the joints (``formulation: hybrid``, Eq. 15-16).

    Attributes:
        actuated: Indices (into the model's ``v``) of the actuated joints, in model order.
        unactuated: Indices of the unactuated joints, in model order.
        joint_names: Every joint's name, in model order.
        stiffness: Passive spring constant of every unactuated joint [N m/rad], ``(n_u,)``.
        rest: Spring rest angle [rad], ``(n_u,)``.
        damping: Passive damping [N m s/rad], ``(n_u,)``.

    The unactuated joints' torque is
    :math:`{}^u\tau = -k \odot ({}^u q - q_{rest}) - d \odot {}^u\dot q` (zero when undeclared).
    """

    actuated: np.ndarray
    unactuated: np.ndarray
    joint_names: list[str]
    stiffness: np.ndarray
    rest: np.ndarray
    damping: np.ndarray

    @property
    def actuated_names(self) -> list[str]:
        return [self.joint_names[i] for i in self.actuated]

    @property
    def unactuated_names(self) -> list[str]:
        return [self.joint_names[i] for i in self.unactuated]

    def passive_torque(self, q_u: Any, v_u: Any) -> Any:
        r""":math:`-k (q_u - q_{rest}) - d\,\dot q_u` of the unactuated joints: numpy ``(..., n_u)`` arrays,
        or CasADi ``(n_u, 1)`` expressions."""
        if isinstance(q_u, (ca.SX, ca.MX)):
            return -ca.DM(self.stiffness) * (q_u - ca.DM(self.rest)) - ca.DM(self.damping) * v_u
        return -self.stiffness * (q_u - self.rest) - self.damping * v_u

    def passive_dict(self) -> dict[str, dict[str, float]]:
        """The passive torques as ``{joint: {stiffness, rest, damping}}`` (what :func:`chaosplan.integrate.replay_hybrid` takes)."""
        return {
            self.joint_names[j]: {"stiffness": float(k), "rest": float(r), "damping": float(d)}
            for j, k, r, d in zip(self.unactuated, self.stiffness, self.rest, self.damping)
            if k != 0.0 or d != 0.0
        }


def _hybrid_split(cfg: RunConfig, names: list[str], robot: Robot | None = None) -> HybridSplit | None:
    """Validate the ``hybrid`` section against the robot's joint names (joint keys: :func:`chaosplan.robot.resolve_joint`)."""
    h = cfg.hybrid
    if cfg.formulation not in ("hybrid", "closed_loop") or h is None:
        return None
    available = ", ".join(names)
    for key, listed in (("actuated", h.actuated), ("unactuated", h.unactuated)):
        for i, name in enumerate(listed or []):
            if robot is not None:
                resolve_joint(robot.model, name, f"hybrid.{key}[{i}]")
            elif name not in names:
                raise ConfigError(f"hybrid.{key}[{i}]", f"joint {name!r} not found; the robot's joints: {available}")
        if listed is not None and len(set(listed)) != len(listed):
            raise ConfigError(f"hybrid.{key}", f"lists a joint twice: {listed}")
    if h.actuated is not None and h.unactuated is not None:
        both = set(h.actuated) & set(h.unactuated)
        if both:
            raise ConfigError("hybrid", f"joints {sorted(both)} are listed as both actuated and unactuated")
        missing = set(names) - set(h.actuated) - set(h.unactuated)
        if missing:
            raise ConfigError("hybrid", f"joints {sorted(missing)} are neither actuated nor unactuated (list every joint, or give one list)")
    if h.actuated is not None:
        act = [i for i, n in enumerate(names) if n in h.actuated]
    else:
        act = [i for i, n in enumerate(names) if n not in (h.unactuated or [])]
    una = [i for i in range(len(names)) if i not in act]
    if not act:
        raise ConfigError("hybrid.unactuated" if h.actuated is None else "hybrid.actuated", "every joint is unactuated: nothing drives the robot (use formulation 'forward' for torque plans)")
    if not una:
        hint = "omit the hybrid section (every joint is then actuated)" if cfg.formulation == "closed_loop" else "use formulation 'inverse'"
        raise ConfigError("hybrid.actuated" if h.actuated is not None else "hybrid.unactuated", f"every joint is actuated: {hint}")
    una_names = [names[i] for i in una]
    for name in h.passive:
        if robot is not None:
            resolve_joint(robot.model, name, f"hybrid.passive.{name}")
        if name not in una_names:
            raise ConfigError(f"hybrid.passive.{name}", f"not an unactuated joint; the unactuated joints: {', '.join(una_names)}")
    pas = [h.passive.get(names[i]) for i in una]
    return HybridSplit(
        actuated=np.asarray(act, dtype=int),
        unactuated=np.asarray(una, dtype=int),
        joint_names=list(names),
        stiffness=np.array([0.0 if p is None else float(p.stiffness) for p in pas]),
        rest=np.array([0.0 if p is None else float(p.rest) for p in pas]),
        damping=np.array([0.0 if p is None else float(p.damping) for p in pas]),
    )


@dataclass(frozen=True)
class Guess:
    """One start of the joint path (``solver.initial_guess`` or a ``solver.multistart`` entry), resolved.

    Attributes:
        label: ``initial_guess`` or ``multistart[i]`` (the record in ``result.json``'s ``starts``).
        offset: ``offset * sin(pi s)^2`` added to the joint line, per joint; None: none.
        amplitude: Hybrid pumping amplitude per joint [rad]; None: none.
        cycles: Hybrid pumping cycles over [0, t_f].
        t_f: The start's final time [s]; None: ``task.t_f.initial``.
    """

    label: str
    offset: np.ndarray | None
    amplitude: np.ndarray | None = None
    cycles: float = 1.0
    t_f: float | None = None


@dataclass(frozen=True)
class TerminalError:
    """``terminal.error`` (``q``, ``q_qdot`` or ``frame``) and its frame, resolved."""

    kind: str
    frame: str | None
    hard_mean: bool | str  # True, False or "error" (terminal.hard_mean)
    variance_max: float | None


@dataclass
class Scenario:
    """Everything a formulation needs, validated."""

    config: RunConfig
    base_dir: Path
    robot: Robot
    dynamics: CasadiDynamics
    inertia: UncertainInertia
    gpc: GpcSetup | None
    spline: ClampedBSpline
    s_nodes: np.ndarray  # (n_nodes,) normalised time of the constraint/quadrature nodes
    w_nodes: np.ndarray  # (n_nodes,) quadrature weights on [0, 1]
    q0: np.ndarray
    qf: np.ndarray
    v0: np.ndarray
    vf: np.ndarray
    tau_lower: np.ndarray  # [N m] per joint
    tau_upper: np.ndarray
    obstacles: list[Obstacle]
    distance: SignedDistance | None
    pi_nominal: np.ndarray  # dynamic parameters of the nominal robot
    p_nominal: np.ndarray = field(default_factory=lambda: np.zeros(0))  # what its point dynamics take (pi, effects)
    hybrid: HybridSplit | None = None  # the actuated/unactuated split (formulation 'hybrid' only)
    half_spaces: list[HalfSpace] = field(default_factory=list)  # unit normals, resolved once
    joint_weights: np.ndarray = field(default_factory=lambda: np.zeros(0))  # z_i of Eq. (51)-(53), (nv,)
    state_lower: np.ndarray = field(default_factory=lambda: np.zeros(0))  # bounds on x = (q, v), (2 nv,); -inf: none
    state_upper: np.ndarray = field(default_factory=lambda: np.zeros(0))
    self_collision: SelfCollisionPairs | None = None  # the robot's own pairs in ``distance`` (constraints.self_collision)
    scenes: list[Scene] = field(default_factory=list)  # constraints.scene; their obstacles are in ``obstacles`` too
    controller: ControllerSpec | None = None  # the tracking controller (formulation 'closed_loop' only)
    # How far inside the claimed bounds the NLP imposes them (the dense-grid refinement of
    # chaosplan.runner.run_scenario; none at first): the builds read chaosplan.terms.backoff's helpers.
    backoffs: Backoffs = field(default_factory=Backoffs)
    # Stop a solve after this many stalled iterations (chaosplan.acceptable.IterateRecorder): the runner sets it on
    # the attempts a retry follows (chaosplan.runner._refine_with_retries); None: never.
    stall_window: int | None = None

    @cached_property
    def point_dynamics(self) -> Any:
        """The dynamics every planning point is evaluated with: :attr:`dynamics`, or with the joint effects
        (:class:`chaosplan.dynamics.effects.EffectDynamics`) where an effect kind is declared; they take the
        second array of :attr:`planning_points`."""
        return point_dynamics(self.dynamics, self.inertia.layout)

    @property
    def uncertain(self) -> bool:
        """Whether the plan is made for the family of robots (Eq. 50) rather than the nominal one (Eq. 18)."""
        return self.config.mode == "uncertain"

    @property
    def nv(self) -> int:
        return self.robot.model.nv

    @property
    def free_time(self) -> bool:
        return not isinstance(self.config.task.t_f, float)

    @property
    def t_f_initial(self) -> float:
        t_f = self.config.task.t_f
        return float(t_f) if isinstance(t_f, float) else float(t_f.initial)

    @property
    def t_f_bounds(self) -> tuple[float, float] | None:
        """``(lower, upper)`` of a free final time [s], None when it is fixed."""
        t_f = self.config.task.t_f
        return None if isinstance(t_f, float) else (float(t_f.lower), float(t_f.upper))

    @property
    def objective_terms(self) -> dict[str, float]:
        """The objective's terms and weights (``objective.terms``)."""
        return dict(self.config.objective.terms)

    @property
    def terminal(self) -> TerminalConditions:
        """The terminal constraint and objective terms of forward and hybrid plans (Eq. 43-45, 56)."""
        t, terms = self.config.terminal, self.config.objective.terms
        return TerminalConditions(t.hard_mean, t.variance_max, terms.get("terminal_error"), terms.get("terminal_variance"))

    @cached_property
    def collision(self) -> Collision | None:
        """The collision term (coal distances to the obstacles and of the self-collision pairs, margin, form), None without either."""
        if self.distance is None:
            return None
        c = self.config.constraints.collision
        return Collision(self.distance, float(c.margin), c.form, self.alpha)

    @property
    def n_fixed_end(self) -> int:
        """Control points fixed at each end of a joint spline by the hard end conditions (Eq. 19)."""
        return 3 if self.config.trajectory.zero_end_acceleration else 2

    def end_control_points(self, t_f: Any, joints: Any = None) -> tuple[Any, Any]:
        """Head and tail control points of a joint spline from the end conditions (Eq. 19), for ``joints`` (default all).

        Numpy arrays for a numeric ``t_f``, CasADi expressions for a symbolic one.
        """
        idx = slice(None) if joints is None else joints
        zero = 0.0 if self.config.trajectory.zero_end_acceleration else None
        ends = self.spline.end_control_points(self.q0[idx], self.v0[idx], self.qf[idx], self.vf[idx], t_f, a0=zero, af=zero)
        if isinstance(t_f, (ca.SX, ca.MX)):
            return ends.head, ends.tail
        return np.asarray(ends.head, dtype=float), np.asarray(ends.tail, dtype=float)

    @property
    def solver_options(self) -> dict[str, Any]:
        """The keyword arguments of :meth:`chaosplan.nlp.Problem.solve` from ``solver`` (the barrier update is the
        formulation's: :meth:`chaosplan.formulations.base.Formulation.solver_options`)."""
        s = self.config.solver
        return {
            "max_iter": s.max_iter,
            "tol": s.tol,
            "acceptable_tol": s.acceptable_tol,
            "print_level": s.print_level,
            "linear_solver": s.linear_solver,
            "stall_window": self.stall_window,
        }

    @cached_property
    def guesses(self) -> list[Guess]:
        """``solver.initial_guess`` then every ``solver.multistart`` entry, resolved."""
        s = self.config.solver
        given = [("initial_guess", s.initial_guess)] + [(f"multistart[{i}]", g) for i, g in enumerate(s.multistart)]
        return [Guess(label, _array_or_none(g.offset), _array_or_none(g.amplitude), float(g.cycles),
                      None if g.t_f is None else float(g.t_f)) for label, g in given]

    @property
    def guess_set(self) -> bool:
        """Whether ``solver.initial_guess`` was written in the config (not left at its default)."""
        return "initial_guess" in self.config.solver.model_fields_set

    @property
    def continuation(self) -> list[float]:
        """``solver.continuation``: the spread fractions solved before the full one."""
        return [float(f) for f in self.config.solver.continuation]

    @property
    def warm_start_label(self) -> str:
        """The start's label of a warm-started solve: ``warm_start:<solver.warm_start>`` (or ``:plan`` from the API)."""
        return f"warm_start:{self.config.solver.warm_start or 'plan'}"

    @property
    def effort_start_setting(self) -> str:
        """``solver.effort_start``: ``auto``, ``on`` or ``off``."""
        return self.config.solver.effort_start

    @property
    def compile(self) -> str:
        """``solver.compile``: the per-node kernels compiled and cached (``on``), when cached (``auto``), never (``off``)."""
        return self.config.solver.compile

    @property
    def pivot_order_setting(self) -> int | str:
        """``solver.mumps_pivot_order`` as written (``auto``: the formulation chooses, :meth:`Formulation.pivot_order`)."""
        return self.config.solver.mumps_pivot_order

    @property
    def mu_setting(self) -> str:
        """``solver.mu_strategy`` as written (``auto``: the formulation chooses, :meth:`Formulation.mu_strategy`)."""
        return self.config.solver.mu_strategy

    @property
    def terminal_error(self) -> TerminalError:
        """``terminal``: the terminal error's kind and frame, the hard mean and the variance bound."""
        t = self.config.terminal
        return TerminalError(t.error, None if t.frame is None else str(t.frame), t.hard_mean,
                             None if t.variance_max is None else float(t.variance_max))

    @property
    def alpha(self) -> float:
        """The number of standard deviations of the statistical constraints (Eq. 48, 54)."""
        return float(self.config.constraints.alpha)

    @property
    def planning_points(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The robots a plan is made for: parameter values ``(n_cp, n_params)``, their dynamic
        parameters ``(n_cp, n_pi)`` and the LSCM projector ``(n_b, n_cp)``.

        The collocation points for an uncertain plan; the nominal robot (projector ``[[1]]``) otherwise.
        """
        if self.uncertain:
            assert self.gpc is not None
            coll = self.gpc.collocation
            return np.asarray(coll.physical_points, dtype=float), np.asarray(self.gpc.pi_points, dtype=float), np.asarray(coll.projector)
        return self.inertia.nominal[None, :], self.p_nominal[None, :], np.ones((1, 1))

    def spread_points(self, spread: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:attr:`planning_points` with the parameters moved to ``nominal + spread * (theta_k - nominal)``
        (``solver.continuation``: a fraction of the declared spread)."""
        thetas, pis, proj = self.planning_points
        if spread == 1.0 or thetas.shape[0] == 1:
            return thetas, pis, proj
        nominal = np.asarray(self.inertia.nominal, dtype=float)
        thetas = nominal + float(spread) * (thetas - nominal)
        return thetas, np.asarray(self.inertia.point_parameters_at(thetas), dtype=float), proj

    @cached_property
    def quadrature(self) -> tuple[np.ndarray, np.ndarray]:
        """The rule of the nonlinear statistics (E|tau qdot|) over the declared distribution: the basis at
        its points ``(n_q, n_b)`` and its weights ``(n_q,)`` (``gpc.quadrature_points`` per dimension);
        ``[[1]], [1]`` without a distribution."""
        if self.gpc is None:
            return np.ones((1, 1)), np.ones(1)
        basis = self.gpc.collocation.basis
        n = self.config.gpc.quadrature_points
        if n ** basis.n_params > MAX_TENSOR_QUADRATURE:  # many dimensions: a scrambled Sobol' rule, equal weights
            xi = collocation_points(basis.distributions, MAX_TENSOR_QUADRATURE, "sobol", self.config.gpc.seed)
            return np.asarray(basis.evaluate(xi), dtype=float), np.full(MAX_TENSOR_QUADRATURE, 1.0 / MAX_TENSOR_QUADRATURE)
        xi, w = tensor_quadrature(basis.distributions, n)
        return np.asarray(basis.evaluate(xi), dtype=float), np.asarray(w, dtype=float)

    @property
    def planning_quadrature(self) -> tuple[np.ndarray, np.ndarray]:
        """:attr:`quadrature` for the robots a plan is made for: ``[[1]], [1]`` for a deterministic plan."""
        return self.quadrature if self.uncertain else (np.ones((1, 1)), np.ones(1))

    def planning_pi_coeffs(self) -> np.ndarray:
        """gPC coefficients of pi the NLP plans with: (n_b, n_pi); one row (the nominal robot) if deterministic."""
        if self.uncertain:
            assert self.gpc is not None
            return self.gpc.pi_coeffs
        return self.p_nominal[None, :]

    def planning_starts(self, spread: float = 1.0) -> np.ndarray:
        """Every planning point's start state ``(n_cp, 2 nv)``: ``(q0, v0)`` plus its ``initial_state`` offsets
        (at :meth:`spread_points`' ``spread``)."""
        thetas = self.spread_points(spread)[0]
        return np.concatenate([self.q0, self.v0])[None, :] + self.inertia.start_offsets_at(thetas)


def _array_or_none(values: Sequence[float] | None) -> np.ndarray | None:
    return None if values is None else np.asarray(values, dtype=float)


def _vector(values: list[float] | None, n: int, path: str, default: float = 0.0, joints: Sequence[str] = ()) -> np.ndarray:
    """A per-joint list as an array; of the wrong length, refused naming the joints in planning order."""
    if values is None:
        return np.full(n, default)
    if len(values) != n:
        order = (f": {', '.join(joints)} (chaosplan inspect lists them; a gripper's joints are removed by "
                 "robot.locked_joints)") if joints else ""
        raise ConfigError(path, f"expected {n} values, one per planned joint{order}, got {len(values)}")
    return np.asarray(values, dtype=float)


def build_scenario(cfg: RunConfig, base_dir: str | Path = ".") -> Scenario:
    """Turn a validated config into a :class:`Scenario`.

    Raises:
        ConfigError: A size or value that does not fit the robot (with its key path).
        RobotError: A robot, frame, link or joint that does not exist.
        DistributionError: An unphysical uncertainty declaration.
    """
    base_dir = Path(base_dir)
    package_dirs = [str(base_dir / d) for d in cfg.robot.package_dirs]  # an absolute d stays d
    robot = load_robot(cfg.robot.urdf, base_dir=base_dir, locked_joints=cfg.robot.locked_joints, package_dirs=package_dirs)
    model = robot.model
    if model.nq != model.nv:
        raise RobotError(f"robot {robot.name!r} has nq={model.nq} != nv={model.nv}; only joints with one coordinate per DoF are supported")
    dynamics = CasadiDynamics(model)
    nv = model.nv

    cfg, inertia = _uncertain_inertia(cfg, robot)
    gpc = _gpc_setup(cfg, inertia) if inertia.parameters else None

    tr = cfg.trajectory
    spline = ClampedBSpline(tr.degree, tr.n_ctrl)
    s_nodes, w_nodes = quadrature_weights(tr.n_nodes)

    task = cfg.task
    q0 = _vector(task.q0, nv, "task.q0", joints=robot.joint_names)
    qf = _vector(task.qf, nv, "task.qf", joints=robot.joint_names)
    v0 = _vector(task.v0, nv, "task.v0", joints=robot.joint_names)
    vf = _vector(task.vf, nv, "task.vf", joints=robot.joint_names)
    n_fixed = 4 + (2 if tr.zero_end_acceleration else 0)
    if tr.n_ctrl <= n_fixed:
        raise ConfigError("trajectory.n_ctrl", f"must exceed the {n_fixed} control points fixed by the end conditions")
    if not isinstance(task.t_f, float) and not task.t_f.lower < task.t_f.upper:
        raise ConfigError("task.t_f", "lower must be below upper")

    tau_lower, tau_upper = _torque_bounds(cfg, model)

    _check_against_robot(cfg, robot)
    obstacles, scenes, self_pairs, distance = _collision_setup(cfg, robot, base_dir, q0, qf)
    hybrid = _hybrid_split(cfg, list(robot.joint_names), robot)
    _check_effect_joints(cfg, inertia, hybrid)
    state_lower, state_upper = _state_bounds(cfg, model)
    _check_end_states(robot, state_lower, state_upper, q0, v0, qf, vf)
    controller = None if cfg.controller is None else controller_from_config(
        cfg, list(robot.joint_names), hybrid.actuated if hybrid is not None else np.arange(nv))

    scn = Scenario(
        config=cfg,
        base_dir=base_dir,
        robot=robot,
        dynamics=dynamics,
        inertia=inertia,
        gpc=gpc,
        spline=spline,
        s_nodes=s_nodes,
        w_nodes=w_nodes,
        q0=q0,
        qf=qf,
        v0=v0,
        vf=vf,
        tau_lower=tau_lower,
        tau_upper=tau_upper,
        obstacles=obstacles,
        distance=distance,
        pi_nominal=inertia.dynamic_parameters(inertia.nominal),
        p_nominal=inertia.point_parameters_at(inertia.nominal)[0],
        hybrid=hybrid,
        half_spaces=[
            HalfSpace(i, np.asarray(hs.normal, dtype=float) / np.linalg.norm(hs.normal), float(hs.offset), tuple(hs.frames))
            for i, hs in enumerate(cfg.constraints.half_spaces)
        ],
        joint_weights=_vector(cfg.objective.joint_weights, nv, "objective.joint_weights", 1.0, robot.joint_names),
        state_lower=state_lower,
        state_upper=state_upper,
        self_collision=self_pairs,
        scenes=scenes,
        controller=controller,
    )
    check_ends(scn)  # a start or goal in collision, beyond a half-space or not holdable at rest: refused before any NLP
    return scn


def _uncertain_inertia(cfg: RunConfig, robot: Robot) -> tuple[RunConfig, UncertainInertia]:
    """The payloads and uncertain parameters resolved against the robot, their inertia model, and the config with
    ``constraints.alpha`` derived from ``constraints.chance`` when given (config.yaml keeps ``chance`` alone)."""
    model = robot.model
    ee = suggested_end_effector_frame(model)  # where a payload without a frame goes (chaosplan inspect says so)
    payloads = [payload_from_dict(p, f"robot.payloads[{i}]", ee) for i, p in enumerate(cfg.robot.payloads)]
    # One declaration may stand for several parameters (a noise process's modes): each keeps its declaration's key path.
    declared = [(f"uncertainty.parameters[{i}]", q) for i, d in enumerate(cfg.uncertainty.parameters)
                for q in parameters_from_dict(d, f"uncertainty.parameters[{i}]", ee)]
    params, paths = [q for _, q in declared], [path for path, _ in declared]
    _resolve_names(cfg, robot, payloads, params, paths)
    duration = cfg.task.t_f if isinstance(cfg.task.t_f, float) else None
    inertia = UncertainInertia(model, params, payloads, duration, paths, cfg.uncertainty.correlation)
    if cfg.mode == "uncertain" and not params:
        raise ConfigError("uncertainty.parameters", "mode 'uncertain' needs at least one uncertain parameter")
    if cfg.constraints.chance is not None:
        cons = cfg.constraints.model_copy()
        object.__setattr__(cons, "alpha", chance_alpha(cfg.constraints.chance, [p.distribution for p in params]))  # not "set"
        cfg = cfg.model_copy(update={"constraints": cons})
    return cfg, inertia


def _check_effect_joints(cfg: RunConfig, inertia: UncertainInertia, hybrid: HybridSplit | None) -> None:
    """Refuse a joint effect on a joint where it means nothing: a start offset of a joint whose motion a hybrid
    plan prescribes, an actuator of a joint with no motor (unactuated)."""
    if hybrid is None:
        return
    names = list(inertia.model.names)[1:]
    actuated = {names[i] for i in hybrid.actuated}
    for source, p in zip(inertia.sources, inertia.parameters):
        path = f"{source}.joint"
        if p.kind == "initial_state" and cfg.formulation == "hybrid" and p.joint in actuated:
            raise ConfigError(path, f"joint {p.joint!r} is actuated: a hybrid plan prescribes its motion from task.q0 "
                              "(an uncertain start is for the unactuated joints, which it integrates)")
        if p.kind in ("actuator", "actuator_noise") and p.joint not in actuated:
            raise ConfigError(path, f"joint {p.joint!r} is unactuated: it has no motor whose gain or bias could be uncertain")


def _collision_setup(cfg: RunConfig, robot: Robot, base_dir: Path, q0: np.ndarray,
                     qf: np.ndarray) -> tuple[list[Obstacle], list[Scene], SelfCollisionPairs | None, SignedDistance | None]:
    """The obstacles (configured and of ``constraints.scene``, names unique), the scenes, the robot's own pairs
    and the signed distances of both (None without either)."""
    obstacles = [Obstacle.from_dict(o, f"constraints.obstacles[{i}]", base_dir) for i, o in enumerate(cfg.constraints.obstacles)]
    scenes = scenes_from_config(cfg.constraints.scene, base_dir)
    obstacles += [o for sc in scenes for o in sc.obstacles]
    names = [o.name for o in obstacles]
    if len(set(names)) != len(names):
        dupes = sorted({n for n in names if names.count(n) > 1})
        raise ConfigError("constraints.obstacles", f"obstacle names must be unique (scene obstacles included), got {', '.join(dupes)} twice")
    distance = None
    self_pairs = _self_collision_pairs(cfg, robot, base_dir, q0, qf)
    if obstacles or (self_pairs is not None and self_pairs.kept):
        distance = SignedDistance(robot.model, robot.collision_model, obstacles, cfg.constraints.collision.geometries,
                                  self_pairs=self_pairs.kept if self_pairs is not None else ())
    return obstacles, scenes, self_pairs, distance


def _self_collision_pairs(cfg: RunConfig, robot: Robot, base_dir: Path, q0: np.ndarray, qf: np.ndarray) -> SelfCollisionPairs | None:
    """``constraints.self_collision``: the robot's own pairs (SRDF or default rule), None when off."""
    sc = cfg.constraints.self_collision
    if not sc.enabled:
        return None
    if sc.srdf == "auto":
        srdf = find_srdf(robot.urdf_path)
    elif sc.srdf == "none":
        srdf = None
    else:
        srdf = Path(sc.srdf) if Path(sc.srdf).is_absolute() else base_dir / sc.srdf
        if not srdf.is_file():
            raise ConfigError("constraints.self_collision.srdf", f"SRDF file {str(srdf)!r} not found")
    try:
        return self_collision_pairs(robot.model, robot.collision_model, srdf, [q0, qf], float(cfg.constraints.collision.margin))
    except RobotError as exc:
        raise ConfigError("constraints.self_collision.srdf", str(exc)) from None


def _check_against_robot(cfg: RunConfig, robot: Robot) -> None:
    """Per-joint vectors of the right size and frame names that exist (with their key paths)."""
    nv = robot.model.nv
    if cfg.objective.joint_weights is not None:
        _vector(cfg.objective.joint_weights, nv, "objective.joint_weights", joints=robot.joint_names)
    for i, hs in enumerate(cfg.constraints.half_spaces):
        if len(hs.normal) != 3 or np.linalg.norm(hs.normal) == 0:
            raise ConfigError(f"constraints.half_spaces[{i}].normal", "expected a non-zero 3-vector")
        for j, frame in enumerate(hs.frames):
            robot.frame_id(frame, f"constraints.half_spaces[{i}].frames[{j}]")
    if cfg.terminal.frame is not None:
        robot.frame_id(cfg.terminal.frame, "terminal.frame")
    geometries = [g.name for g in robot.collision_model.geometryObjects]
    for i, name in enumerate(cfg.constraints.collision.geometries or []):
        if name not in geometries:
            mine = [g.name for g in robot.collision_model.geometryObjects if robot.model.frames[g.parentFrame].name == name]
            hint = f" (the shapes of link {name!r}: {', '.join(mine)})" if mine else ""
            raise ConfigError(f"constraints.collision.geometries[{i}]", not_found("collision geometry", name, geometries) + hint)
    starts = [("solver.initial_guess", cfg.solver.initial_guess)]
    starts += [(f"solver.multistart[{i}]", g) for i, g in enumerate(cfg.solver.multistart)]
    for path, g in starts:
        for key in ("offset", "amplitude"):
            if getattr(g, key) is not None:
                _vector(getattr(g, key), nv, f"{path}.{key}", joints=robot.joint_names)


def _resolve_names(cfg: RunConfig, robot: Robot, payloads: list[Any], params: list[Any], paths: list[str] | None = None) -> None:
    """Resolve the frame, link and joint names of the payloads and uncertain parameters once, with their key paths.

    By the rule of :func:`chaosplan.robot.resolve_frame` (and :func:`~chaosplan.robot.resolve_link`),
    which every later consumer applies to the same names (``robot.locked_joints`` are resolved when the
    robot loads, the half-spaces', ``terminal.frame`` and ``hybrid`` in :func:`_check_against_robot`
    and :func:`_hybrid_split`).

    Raises:
        ConfigError: A name that is missing or ambiguous, naming the key path and the candidates.
    """
    paths = paths if paths is not None else [f"uncertainty.parameters[{i}]" for i in range(len(params))]  # each parameter's declaration
    frames = [(f"robot.payloads[{i}].frame", pl.frame) for i, pl in enumerate(payloads)]
    frames += [(f"{path}.frame", p.frame) for path, p in zip(paths, params) if p.frame is not None]
    for path, name in frames:
        if robot.model.frames[robot.frame_id(name, path)].parentJoint == 0:
            raise ConfigError(path, payload_on_the_world(name))
    for source, p in zip(paths, params):
        if p.link is not None:
            path = f"{source}.link"
            if robot.model.frames[resolve_link(robot.model, p.link, path, robot.name)].parentJoint == 0:
                raise ConfigError(path, link_on_the_world(str(p.link)))
        if p.joint is not None:
            resolve_joint(robot.model, p.joint, f"{source}.joint", robot.name)


def _gpc_setup(cfg: RunConfig, inertia: UncertainInertia) -> GpcSetup:
    """The LSCM of the declared parameters: basis, collocation points, dynamic parameters and their coefficients."""
    basis = PolynomialChaosBasis(inertia.distributions, cfg.gpc.order, cfg.gpc.q_norm, inertia.mixing)
    if cfg.gpc.rule == "roots" and cfg.gpc.n_points is None and (cfg.gpc.order + 1) ** basis.n_params > MAX_COLLOCATION_POINTS:
        raise ConfigError("gpc.rule", f"the tensor roots of {basis.n_params} random dimensions at order {cfg.gpc.order} are "
                          f"{cfg.gpc.order + 1}^{basis.n_params} = {(cfg.gpc.order + 1) ** basis.n_params} points (at most "
                          f"{MAX_COLLOCATION_POINTS}): use rule sobol or halton (3 n_b = {3 * basis.n_b} points), a lower order "
                          "or gpc.q_norm < 1")
    try:
        coll = Collocation.from_rule(basis, cfg.gpc.rule, cfg.gpc.n_points, cfg.gpc.seed)
    except ChaosplanError as exc:
        raise ConfigError("gpc", str(exc)) from None
    pi_points = inertia.point_parameters_at(coll.physical_points)
    pi_coeffs = np.asarray(coll.coefficients(pi_points))
    # Parameters that do not vary have higher coefficients of pure round-off (1e-17);
    # zero them so they do not bloat the regressor products of the NLP.
    pi_coeffs[1:][np.abs(pi_coeffs[1:]) <= 1e-12 * max(1.0, float(np.abs(pi_points).max()))] = 0.0
    return GpcSetup(coll, pi_points, pi_coeffs)


def _torque_bounds(cfg: RunConfig, model: Any) -> tuple[np.ndarray, np.ndarray]:
    """``constraints.torque``, per joint [N m]; a joint not given takes the URDF's effort limit (none: unbounded)."""
    nv = model.nv
    lim = cfg.constraints.torque
    effort = np.asarray(model.effortLimit, dtype=float)
    joints = [str(n) for n in list(model.names)[1:]]
    tau_lower = _vector(lim.lower, nv, "constraints.torque.lower", np.nan, joints)
    tau_upper = _vector(lim.upper, nv, "constraints.torque.upper", np.nan, joints)
    tau_upper = np.where(np.isnan(tau_upper), np.where(effort > 0, effort, np.inf), tau_upper)
    tau_lower = np.where(np.isnan(tau_lower), -tau_upper, tau_lower)
    if np.any(tau_lower >= tau_upper):
        raise ConfigError("constraints.torque", f"lower bounds {tau_lower} must be below upper bounds {tau_upper}")
    return tau_lower, tau_upper


def _check_end_states(robot: Robot, lower: np.ndarray, upper: np.ndarray, *ends: np.ndarray) -> None:
    """An end condition outside the joint or velocity limits the plan is held to makes the NLP
    infeasible before it starts: refuse it, naming the key, the joint and the limits."""
    nv = robot.model.nv
    for key, x, lo, hi in zip(("task.q0", "task.v0", "task.qf", "task.vf"), ends,
                              (lower[:nv], lower[nv:]) * 2, (upper[:nv], upper[nv:]) * 2):
        bad = np.flatnonzero((x < lo - 1e-12) | (x > hi + 1e-12))
        if bad.size:
            i = int(bad[0])
            what = "constraints.joint_limits" if key.endswith(("q0", "qf")) else "constraints.velocity_limits"
            raise ConfigError(f"{key}[{i}]", f"{x[i]:g} of joint {robot.joint_names[i]!r} is outside its limits "
                              f"[{lo[i]:g}, {hi[i]:g}] ({what}, with its margin)")


def _state_bounds(cfg: RunConfig, model: Any) -> tuple[np.ndarray, np.ndarray]:
    """Bounds on ``x = (q, v)`` from the model's joint and velocity limits (as configured), ``(2 nv,)`` each."""
    nv = model.nv
    lo, hi = np.full(2 * nv, -np.inf), np.full(2 * nv, np.inf)
    if cfg.constraints.joint_limits:
        ql, qu = np.asarray(model.lowerPositionLimit, dtype=float), np.asarray(model.upperPositionLimit, dtype=float)
        keep = np.isfinite(ql) & np.isfinite(qu) & (ql < qu)
        m = float(cfg.constraints.joint_limit_margin)  # the NLP's limits this far inside the URDF's (certify)
        if np.any(ql[keep] + m >= qu[keep] - m):
            raise ConfigError("constraints.joint_limit_margin", f"{m:g} closes a joint's range (URDF limits {ql[keep]} .. {qu[keep]})")
        lo[:nv][keep], hi[:nv][keep] = ql[keep] + m, qu[keep] - m
    if cfg.constraints.velocity_limits:
        vmax = np.asarray(model.velocityLimit, dtype=float)
        keep = np.isfinite(vmax) & (vmax > 0)
        m = float(cfg.constraints.velocity_limit_margin)
        if np.any(vmax[keep] <= m):
            raise ConfigError("constraints.velocity_limit_margin", f"{m:g} closes a joint's velocity range (URDF limits {vmax[keep]})")
        lo[nv:][keep], hi[nv:][keep] = -vmax[keep] + m, vmax[keep] - m
    return lo, hi
