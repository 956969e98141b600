#!/usr/bin/env python
r"""Benchmark of chaosplan on 7-DOF and 6-DOF arms (issue 10), beside peer solvers in the same run.

Every case runs in its own child process (this script with ``--one CASE``), so that its
peak memory is its own; the parent watches the child's resident memory and stops it at
``--max-gb`` (default 6 GB, "memory cap"), and stops it at ``--timeout`` seconds (default
600, "timeout"). For every case the table gives: the end-to-end wall time (from starting
the child process to its result, imports included), chaosplan's build (the NLP), setup
(CasADi's exact Jacobian and Hessian, ``nlpsol``) and solve (IPOPT) times, the IPOPT
iterations, the peak resident memory, the objective, t_f, the worst margin of the plan's
own replay (``result.json``'s ``margins``), the transcription error of forward plans
(NLP states against an adaptive integration) and the status. A case stopped early says
in which phase it was (the child streams chaosplan's progress into its log).

Cases (``--list`` prints them with their sizes and peers):

* arms: the Panda of example-robot-data (fingers locked at 0, payload at
  ``panda_hand_tcp``) and the UR5 (``erd:ur5``, payload at ``tool0``), each
  - inverse (the joint path is planned) and time-optimal (free t_f), or forward (the
    torques are planned) and effort-optimal in t_f = 2 s, gravity on, the URDF's torque
    limits;
  - deterministic (planned for the 2 kg mean payload) or uncertain (payload
    U(mean 2 kg, std 0.8 kg); inverse: gPC order 2, n_cp = 3; forward: order 1, n_cp = 3);
  - obstacle-free, or with a 0.12 m sphere between start and goal and the half-space
    z >= 0.1 m on the hand (``_obst``). The sphere stands where the joint-space line
    from start to goal sweeps the arm through it (0.085 m deep for the Panda, 0.11 m for
    the UR5), the start and goal configurations are clear of it; the obstacle-free rows
    report how far their plan stays from it ("sphere" column: negative = the
    obstacle-free plan goes through the sphere, so the obstacle matters).
  - ``panda_fwd_jog_unc``: ``configs/panda_jog_forward_uncertain.yaml``, a 0.3 s open-loop
    jog of the Panda for the payload family (gPC order 3 on 8 points), the forward uncertain
    7-DOF plan that an open-loop plan can meet (the 2 s ones do not converge).
* planar (the 2-link arm of ``robots/planar_2link.urdf``, 1 kg point payload at ``tip``,
  horizontal plane, |tau| <= 10 N m, (pi/6, pi/6) -> (-pi/6, -pi/6)):
  - ``p0``: effort-optimal forward plan in 1.5 s;
  - ``p0_t``: its time-optimal twin (inverse plan, free t_f; best known t_f 1.2431 s);
  - ``p0_u``: payload U(mean 1, std 0.5), forward, effort-optimal, hard mean terminal
    state, Sum Var q(t_f) <= 1 rad^2.

Peers (each also in a child process of its own, after the chaosplan case): Crocoddyl
``SolverBoxFDDP`` (RK4, N = 100, terminal state penalty, the URDF's torque limits as its
box) for the deterministic forward cases of the Panda, the UR5 and ``p0``; a hand-written
CasADi/IPOPT direct multiple shooting (RK4, N = 100, zero-order-hold torques, closed-form
dynamics) for ``p0``, ``p0_t`` (time-optimal) and ``p0_u`` (a 100-draw scenario NLP). Their
formulations are written after the team's peer scripts (``crocoddyl_panda.py``,
``crocoddyl_p0.py``, ``casadi_p0u.py``, ``common.py``), which are not part of the project:
everything they do is written out here. The ratio table divides chaosplan's figures by
each peer's: end-to-end wall time, solve time and objective (effort [(N m)^2 s], or t_f).

Crocoddyl on the arms, two rows per case: ``:crocoddyl`` solves the problem chaosplan
solves as far as Crocoddyl allows: the URDF's joint position and velocity limits, which
chaosplan imposes as hard bounds, are a running cost, a quadratic barrier on x = (q, v)
(``ActivationModelQuadraticBarrier`` with the bounds (lowerPositionLimit, -velocityLimit)
.. (upperPositionLimit, velocityLimit)) of weight 1e4 (``LIMIT_WEIGHT``);
``:crocoddyl_nolimits`` has none, so the difference shows. Both report how far their
nodes break the limits (``q_limit_violation`` [rad], ``v_limit_violation`` [rad/s],
``v_over_limit`` = max |v| / v_max, the "worst margin" column) and their terminal error
|x(t_f) - x_f| (column "x_f err"). Both also face chaosplan's replay check (``_peer_replay``,
needs scipy in the peer's venv): their zero-order-hold torques integrated open loop by
DOP853 at 1e-10 against their own shooting states (column "transcr", judged against
chaosplan's default tolerance 1e-3 rad), the same over one interval, and the open-loop gain.

Before it reports anything a Crocoddyl peer checks its dynamics: the ``xout`` of its
``DifferentialActionModelFreeFwdDynamics`` must equal ``pin.aba`` of the same model (1e-8
relative) at q0 with v = 0, tau = 0 and at 5 random states. A crocoddyl built against
another Pinocchio than the one it runs with fails that: crocoddyl 3.2.1's wheels are built
against Pinocchio 4.0.0, pip pairs them with pin / libpinocchio 4.1.0, and with those the
arm dynamics lose gravity (P0 is horizontal: not affected). Such a row says so in one line
(status "wrong dynamics") and enters no ratio. The peer environment that works is a venv
with ``pip install crocoddyl==3.2.1 pin==4.0.0 libpinocchio==4.0.0 scipy``, passed as
``--peer-python VENV/bin/python``: the Crocoddyl children run with that interpreter and
do not import chaosplan (the parent resolves the URDF, the locked joints, chaosplan's joint
names and limits, and passes them in a spec file). Without crocoddyl there the rows are
skipped with one line. Crocoddyl is also the optional extra ``bench`` (``pip install -e
.[bench]``), which with today's pin 4.1 gives the wrong dynamics above.

The children run with ``OMP_NUM_THREADS=1`` (``--threads``), like the peers' own
like-for-like setting. Timings are one run on a noisy machine: compare the ratios of one
run; iteration counts and objectives are reproducible.

Usage::

    python scripts/benchmark_arms.py --list
    python scripts/benchmark_arms.py --quick                     # a few minutes
    python scripts/benchmark_arms.py --json rows.json            # everything (long)
    python scripts/benchmark_arms.py --case panda_fwd_effort_det --timeout 300
    python scripts/benchmark_arms.py --case ur5_fwd_effort_det --peer-python VENV/bin/python

The exit status is 1 if a chaosplan case did not solve (failed status, timeout or memory
cap) unless ``--allow-fail``.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import platform
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

REPO = Path(__file__).resolve().parents[1]
SPAWN_ENV = "CHAOSPLAN_BENCH_SPAWN_TIME"  # time.time() when the parent started the child

# ---------------------------------------------------------------------------- problem data

PAYLOAD_MEAN, PAYLOAD_STD = 2.0, 0.8  # [kg], the issue's U(mean 2, std 0.8) = U[0.614, 3.386]
T_FORWARD = 2.0  # [s], the forward effort-optimal arm cases
LIMIT_WEIGHT = 1.0e4  # the Crocoddyl arm peer's running barrier on the URDF's joint position and velocity limits
JOG_CONFIG = "panda_jog_forward_uncertain.yaml"  # the open-loop 7-DOF uncertain forward case (configs/)
TRANSCRIPTION_TOLERANCE = 1.0e-3  # [rad], chaosplan's default transcription.tolerance, applied to the peers' replays


@dataclass(frozen=True)
class Arm:
    """One arm: its robot, payload frame, start and goal, and the obstacle of the ``_obst`` cases."""

    key: str
    urdf: str
    frame: str
    q0: tuple[float, ...]
    qf: tuple[float, ...]
    sphere_center: tuple[float, float, float]
    sphere_radius: float = 0.12
    locked_joints: dict[str, float] = field(default_factory=dict)
    hand_z_min: float = 0.1  # half-space: the payload frame keeps z >= this [m]


#: Panda: from the "ready" pose to the goal of crocoddyl_panda.py (a 1.6 rad turn of the base joint; the hand
#: sweeps an arc around the base at z ~ 0.5 m). The sphere stands on that arc: the joint-space line passes the
#: hand 0.085 m deep through it; start and goal are 0.082 m and 0.148 m clear of it.
PANDA = Arm(
    key="panda",
    urdf="erd:panda",
    frame="panda_hand_tcp",
    q0=(0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785),
    qf=(1.6, -0.3, 0.0, -1.9, 0.0, 1.6, 0.785),
    sphere_center=(0.30, 0.30, 0.50),
    locked_joints={"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0},
)

#: UR5: forearm horizontal, wrist down; the base turns by pi (-pi/4 -> 3 pi/4) while shoulder, elbow and the
#: last wrist joint move too (the tool sweeps from (0.42, -0.27, 0.43) to (-0.27, 0.12, 0.38) around the base).
#: The sphere stands on the way: the joint-space line passes the wrist 0.11 m deep through it; start and goal
#: are 0.087 m and 0.23 m clear of it.
UR5 = Arm(
    key="ur5",
    urdf="erd:ur5",
    frame="tool0",
    q0=(-math.pi / 4, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0),
    qf=(3 * math.pi / 4, -2 * math.pi / 3, 2 * math.pi / 3, -math.pi / 2, -math.pi / 2, math.pi / 2),
    sphere_center=(0.20, 0.35, 0.42),
)

ARMS = {a.key: a for a in (PANDA, UR5)}

# P0 (common.py of the anchors): l1 = l2 = 1 m, uniform 1 kg rods, 1 kg point payload at the tip.
P0_Q0, P0_QF, P0_TF, P0_UMAX = (math.pi / 6, math.pi / 6), (-math.pi / 6, -math.pi / 6), 1.5, 10.0
P0_MP_HALF_WIDTH = 0.866  # payload U[1 - 0.866, 1 + 0.866]: mean 1, std 0.5
P0_T_BEST = 1.2431  # [s], best known t_f of P0-T (anchors README)


def _payload_parameter(frame: str, mean: float, std: float) -> dict[str, Any]:
    return {"name": "payload_mass", "kind": "payload", "frame": frame, "distribution": {"type": "uniform", "mean": mean, "std": std}}


def arm_config(arm: Arm, formulation: str, mode: str, obstacle: bool) -> dict[str, Any]:
    """The chaosplan config of one arm case (schema: docs/config.md; cf. scripts/real_arms.py)."""
    name = f"{arm.key}_{'inv_time' if formulation == 'inverse' else 'fwd_effort'}_{'unc' if mode == 'uncertain' else 'det'}"
    name += "_obst" if obstacle else ""
    cfg: dict[str, Any] = {
        "name": name,
        "robot": {"urdf": arm.urdf},
        "formulation": formulation,
        "mode": mode,
        "task": {"q0": list(arm.q0), "qf": list(arm.qf)},
        "constraints": {"alpha": 1.0},  # torque bounds: the URDF's effort limits (the default)
    }
    if arm.locked_joints:
        cfg["robot"]["locked_joints"] = dict(arm.locked_joints)
    if formulation == "inverse":
        cfg["task"]["t_f"] = {"free": True, "initial": 2.0, "lower": 0.3, "upper": 5.0}
        cfg["trajectory"] = {"degree": 5, "n_ctrl": 12, "n_nodes": 61}
        cfg["objective"] = {"terms": {"time": 1.0}}
        # deterministic: planned for the mean payload, evaluated over the distribution
        cfg["uncertainty"] = {"parameters": [_payload_parameter(arm.frame, PAYLOAD_MEAN, PAYLOAD_STD)]}
        cfg["gpc"] = {"order": 2, "n_points": 3, "rule": "roots"}
    else:
        cfg["task"]["t_f"] = T_FORWARD
        cfg["trajectory"] = {"degree": 5, "n_ctrl": 16, "n_nodes": 61}
        cfg["objective"] = {"terms": {"effort": 1.0}}
        cfg["terminal"] = {"hard_mean": True, "error": "q", "frame": arm.frame}
        if mode == "uncertain":
            cfg["uncertainty"] = {"parameters": [_payload_parameter(arm.frame, PAYLOAD_MEAN, PAYLOAD_STD)]}
            cfg["gpc"] = {"order": 1, "n_points": 3, "rule": "roots"}
        else:  # the issue's forward case: a known 2 kg payload
            cfg["robot"]["payloads"] = [{"frame": arm.frame, "mass": PAYLOAD_MEAN}]
    if obstacle:
        cfg["constraints"]["obstacles"] = [
            {"name": "sphere", "shape": "sphere", "radius": arm.sphere_radius, "position": list(arm.sphere_center)}
        ]
        cfg["constraints"]["collision"] = {"margin": 0.0}
        cfg["constraints"]["half_spaces"] = [{"frames": [arm.frame], "normal": [0, 0, 1], "offset": arm.hand_z_min}]
    return cfg


def p0_config(kind: str) -> dict[str, Any]:
    """P0 (forward effort, 1.5 s), P0-T (inverse, time-optimal) and P0-U (forward, uncertain payload, Var <= 1).

    The settings of configs/pick_place_forward_effort*.yaml and pick_place_inverse_time_deterministic.yaml
    without their post and wall (the benchmark problems have neither).
    """
    cfg: dict[str, Any] = {
        "name": kind,
        "robot": {"urdf": "planar_2link"},
        "task": {"q0": list(P0_Q0), "qf": list(P0_QF), "t_f": P0_TF},
        "constraints": {"alpha": 1.0, "torque": {"lower": [-P0_UMAX] * 2, "upper": [P0_UMAX] * 2}},
        "solver": {"initial_guess": {"offset": [-0.5, 1.5]}},
    }
    if kind == "p0_t":
        cfg.update(formulation="inverse", mode="deterministic")
        cfg["robot"]["payloads"] = [{"frame": "tip", "mass": 1.0}]
        cfg["task"]["t_f"] = {"free": True, "initial": 2.5, "lower": 0.3, "upper": 5.0}
        # The default start (solver.effort_start), no hand-set guess; 45 control points: the spline's best
        # is within 0.2 % of the peer's 1.2431 s (14 of them: 7 %).
        del cfg["solver"]
        cfg["trajectory"] = {"degree": 5, "n_ctrl": 45, "n_nodes": 121}
        cfg["objective"] = {"terms": {"time": 1.0}}
        return cfg
    cfg["formulation"] = "forward"
    cfg["objective"] = {"terms": {"effort": 1.0}}
    cfg["transcription"] = {"tolerance": 1.0e-3}
    cfg["solver"]["mu_strategy"] = "adaptive"
    if kind == "p0":
        cfg["mode"] = "deterministic"
        cfg["robot"]["payloads"] = [{"frame": "tip", "mass": 1.0}]
        cfg["trajectory"] = {"degree": 5, "n_ctrl": 16, "n_nodes": 61}
        cfg["terminal"] = {"hard_mean": True, "error": "q", "frame": "tip"}
    else:  # p0_u
        cfg["mode"] = "uncertain"
        cfg["uncertainty"] = {"parameters": [_payload_parameter("tip", 1.0, 0.5)]}
        cfg["gpc"] = {"order": 4, "n_points": 15, "rule": "roots"}
        cfg["trajectory"] = {"degree": 5, "n_ctrl": 16, "n_nodes": 81}
        cfg["terminal"] = {"hard_mean": True, "error": "q", "frame": "tip", "variance_max": 1.0}
        cfg["solver"]["max_iter"] = 1500
    return cfg


# ---------------------------------------------------------------------------- cases


@dataclass
class Case:
    """One row of the benchmark: a chaosplan config, or a peer's problem (``problem``: the chaosplan case it twins)."""

    name: str
    tool: str  # "chaosplan" | "crocoddyl" | "casadi"
    problem: str
    spec: dict[str, Any]
    quick: bool = False
    description: str = ""
    config: str | None = None  # a bundled config (configs/), read when the case runs: its spec then is {}


def _build_cases() -> dict[str, Case]:
    cases: dict[str, Case] = {}

    def add(case: Case) -> None:
        cases[case.name] = case

    quick_arm = {"ur5_inv_time_det", "ur5_fwd_effort_det"}
    for arm in (PANDA, UR5):
        for formulation in ("inverse", "forward"):
            for mode in ("deterministic", "uncertain"):
                for obstacle in (False, True):
                    cfg = arm_config(arm, formulation, mode, obstacle)
                    desc = (
                        f"{arm.key}, {'inverse time-optimal' if formulation == 'inverse' else 'forward effort-optimal 2 s'}, "
                        f"{mode}{', sphere + half-space' if obstacle else ''}"
                    )
                    add(Case(cfg["name"], "chaosplan", cfg["name"], cfg, quick=cfg["name"] in quick_arm, description=desc))
                    if formulation == "forward" and mode == "deterministic" and not obstacle:
                        add(Case(f"{cfg['name']}:crocoddyl", "crocoddyl", cfg["name"], {"kind": "arm", "arm": arm.key, "limits": True},
                                 quick=cfg["name"] in quick_arm,
                                 description=f"{arm.key}: Crocoddyl BoxFDDP, RK4, N = 100, limit barrier (weight {LIMIT_WEIGHT:g})"))
                        add(Case(f"{cfg['name']}:crocoddyl_nolimits", "crocoddyl", cfg["name"],
                                 {"kind": "arm", "arm": arm.key, "limits": False}, quick=cfg["name"] in quick_arm,
                                 description=f"{arm.key}: Crocoddyl BoxFDDP, RK4, N = 100, no position / velocity limits"))
    # The issue's "forward-dynamics uncertain plan for a 7-DOF arm" that an open-loop plan can meet: the 2 s cases
    # above do not converge with the payload family; a 0.3 s jog does, within its replay check. Read when it runs:
    # the peers' interpreter (--peer-python) builds these cases too, and need not have yaml.
    add(Case("panda_fwd_jog_unc", "chaosplan", "panda_fwd_jog_unc", {}, config=JOG_CONFIG,
             description=f"panda, forward effort-optimal 0.3 s jog, uncertain, gPC order 3 on 8 points (configs/{JOG_CONFIG})"))
    add(Case("p0", "chaosplan", "p0", p0_config("p0"), quick=True, description="P0: 2-link, forward effort-optimal 1.5 s"))
    add(Case("p0:crocoddyl", "crocoddyl", "p0", {"kind": "p0"}, quick=True, description="P0: Crocoddyl BoxFDDP, RK4, N = 100"))
    add(Case("p0:casadi", "casadi", "p0", {"K": 1, "min_time": False, "var_max": None}, quick=True,
             description="P0: CasADi multiple shooting, RK4, N = 100"))
    add(Case("p0_t", "chaosplan", "p0_t", p0_config("p0_t"), quick=True, description="P0-T: 2-link, inverse time-optimal"))
    add(Case("p0_t:casadi", "casadi", "p0_t", {"K": 1, "min_time": True, "var_max": None}, quick=True,
             description="P0-T: CasADi multiple shooting, RK4, N = 100, free t_f"))
    add(Case("p0_u", "chaosplan", "p0_u", p0_config("p0_u"), quick=True,
             description="P0-U: 2-link, forward, payload U(1, 0.5), hard mean, Sum Var q(t_f) <= 1"))
    add(Case("p0_u:casadi", "casadi", "p0_u", {"K": 100, "min_time": False, "var_max": 1.0}, quick=True,
             description="P0-U: CasADi scenario NLP, 100 stratified draws, RK4, N = 100"))
    return cases


CASES = _build_cases()

# ---------------------------------------------------------------------------- child: chaosplan


class _StampedStream:
    """chaosplan's progress lines (NLP size, one line per IPOPT iteration) with the time since the spawn, into stderr.

    The parent reads them back from the child's log when it stops a case, to say how far it got.
    """

    def __init__(self, t_spawn: float) -> None:
        self.t_spawn = t_spawn
        self._buf = ""

    def write(self, s: str) -> int:
        self._buf += s
        while "\n" in self._buf:
            line, self._buf = self._buf.split("\n", 1)
            sys.stderr.write(f"[{time.time() - self.t_spawn:9.2f} s] {line}\n")
        sys.stderr.flush()
        return len(s)

    def flush(self) -> None:
        sys.stderr.flush()


def _sphere_clearance(res: Any, arm: Arm) -> float:
    """Least signed distance [m] between a plan's motion and the sphere of the arm's ``_obst`` cases.

    The motion the NLP planned: the joint path of an inverse plan (401 grid points), the NLP's own states of a
    forward plan (every node and collocation point; its adaptive replay may depart from them, see "transcr").
    Negative for an obstacle-free plan: it goes through the sphere, so the obstacle matters; for an ``_obst`` plan
    the NLP's own clearance (its replayed one is ``margins['collision']``).
    """
    import coal
    import numpy as np
    import pinocchio as pin

    robot = res.scenario.robot
    model, gmodel = robot.model, robot.collision_model
    data, gdata = model.createData(), gmodel.createData()
    sphere = coal.Sphere(arm.sphere_radius)
    placement = coal.Transform3s(np.eye(3), np.asarray(arm.sphere_center, dtype=float))
    arrays = res.evaluation.arrays
    if res.result.get("formulation") == "forward" and "nlp_q_points" in arrays:
        q_path = np.asarray(arrays["nlp_q_points"], dtype=float).reshape(-1, model.nq)
    else:
        q_path = np.asarray(arrays["q"], dtype=float)
    best = math.inf
    for q in q_path:
        pin.updateGeometryPlacements(model, data, gmodel, gdata, q)
        for i, g in enumerate(gmodel.geometryObjects):
            m = gdata.oMg[i]
            d = coal.distance(g.geometry, coal.Transform3s(m.rotation, m.translation), sphere, placement,
                              coal.DistanceRequest(), coal.DistanceResult())
            best = min(best, float(d))
    return best


def run_chaosplan(case: Case, t_spawn: float, progress: bool) -> dict[str, Any]:
    import chaosplan

    row: dict[str, Any] = {"import_time": time.time() - t_spawn}
    if case.config is not None:
        import yaml

        spec = yaml.safe_load((REPO / "configs" / case.config).read_text())
    else:
        spec = copy.deepcopy(case.spec)
    spec.setdefault("solver", {})["compile"] = os.environ.get("CHAOSPLAN_BENCH_COMPILE", "auto")  # --compile
    reach = os.environ.get("CHAOSPLAN_BENCH_BROAD_PHASE")  # --broad-phase
    if reach and spec.get("constraints", {}).get("obstacles"):
        spec["constraints"].setdefault("collision", {})["broad_phase"] = float(reach)
    try:
        res = chaosplan.solve(spec, progress=_StampedStream(t_spawn) if progress else None)
    except chaosplan.PlanningError as exc:
        row.update(status=exc.status, success=False, iterations=exc.iterations,
                   note=f"IPOPT failed, worst violation {exc.max_violation:.3g}")
        return row
    except chaosplan.ChaosplanError as exc:
        row.update(status="error", success=False, note=f"{type(exc).__name__}: {exc}"[:300])
        return row
    t_result = time.time() - t_spawn
    r = res.result
    worst = min(((k, v) for k, v in (r.get("margins") or {}).items() if v is not None), key=lambda kv: kv[1], default=(None, math.nan))
    row.update(
        status=r["status"],
        success=bool(r.get("success", True)),
        wall_child=t_result,
        build_time=r.get("build_time"),
        start_time=r.get("start_time"),
        setup_time=r.get("setup_time"),
        solve_time=r.get("solve_time"),
        iterations=r.get("iterations"),
        objective=r["objective"]["value"],
        objective_name=r["objective"]["name"],
        objective_terms=r["objective"].get("terms"),
        t_f=r.get("t_f"),
        worst_margin_name=worst[0],
        worst_margin=worst[1],
        n_variables=(r.get("nlp") or {}).get("n_variables"),
        n_constraints=(r.get("nlp") or {}).get("n_constraints"),
        symbolic=(r.get("nlp") or {}).get("symbolic"),
        compiled_kernels=(r.get("nlp") or {}).get("compiled_kernels"),
    )
    bp = r.get("broad_phase")
    if bp is not None:
        row.update(pairs_kept=bp["pairs_kept"], pairs_total=bp["pairs_total"], broad_phase_rounds=len(bp["rounds"]))
    # the rest of the wall time: imports, scenario, the replays of the evaluation
    tr = r.get("transcription")
    if tr is not None:
        row.update(transcription_error=tr.get("max_abs_q_error"), within_tolerance=bool(tr.get("within_tolerance")),
                   transcription_tolerance=tr.get("tolerance"))
    failed = [name for name, c in (r.get("checks") or {}).items() if not c.get("passed")]
    if failed:  # IPOPT converged, but the plan fails the run's own checks: not a success (runner.run_checks)
        row["note"] = "check failed: " + "; ".join(f"{n} ({r['checks'][n].get('detail', '')})" for n in failed)
    elif tr is not None and not row["within_tolerance"]:
        row["note"] = f"replay departs from the NLP's states by {tr.get('max_abs_q_error'):.3g} rad"
    if r.get("peak_memory_mb") is not None:
        row["peak_memory_mb_chaosplan"] = r["peak_memory_mb"]
    row["margins"], row["margins_family"] = r.get("margins"), r.get("margins_family")
    arm = ARMS.get(case.name.split("_", 1)[0])
    if arm is not None:
        row["sphere_clearance"] = _sphere_clearance(res, arm)
    return row


# ---------------------------------------------------------------------------- child: Crocoddyl peers
#
# A Crocoddyl child may run in another interpreter (--peer-python) where chaosplan is not installed: it imports
# crocoddyl, pinocchio and numpy only, and takes the robot (URDF file, locked joints, joint names, limits) from the
# spec the parent resolved with chaosplan (peer_spec).

#: The peer environment that works: crocoddyl 3.2.1's wheels are built against Pinocchio 4.0.0, and pip pairs them
#: with the newest pin / libpinocchio (4.1.0), whose ABI differs (Crocoddyl then computes the dynamics without gravity).
CROCODDYL_FIX = ("a venv with `pip install crocoddyl==3.2.1 pin==4.0.0 libpinocchio==4.0.0 scipy`, passed as "
                 "--peer-python VENV/bin/python")
#: Peer statuses that enter no ratio: the peer did not run on the problem (or ran on wrong dynamics).
PEER_UNUSABLE = ("skipped", "wrong dynamics", "wrong model", "error")


class _PeerModelError(Exception):
    """The peer's model of a robot is not chaosplan's (other joints)."""


def _peer_versions() -> dict[str, str]:
    """Versions of the peer's packages: pip's, or the module's ``__version__`` for a module pip does not know."""
    import importlib
    import importlib.metadata as md

    out: dict[str, str] = {}
    for dist, module in (("crocoddyl", "crocoddyl"), ("libcrocoddyl", None), ("pin", "pinocchio"), ("libpinocchio", None),
                         ("numpy", "numpy")):
        try:
            out[dist] = md.version(dist)
        except md.PackageNotFoundError:
            if module is not None:
                try:
                    out[dist] = str(importlib.import_module(module).__version__)
                except (ImportError, AttributeError):
                    pass
    return out


def _versions_text(versions: dict[str, str]) -> str:
    return ", ".join(f"{k} {versions[k]}" for k in ("crocoddyl", "libcrocoddyl", "pin", "libpinocchio") if k in versions)


def _bounds(values: list[float | None], default: float) -> Any:
    """A bound vector of the spec (None: unbounded) as numpy, None replaced by ``default``."""
    import numpy as np

    return np.array([default if x is None else float(x) for x in values])


def _peer_model(spec: dict[str, Any]) -> Any:
    """The peer's Pinocchio model: the spec's URDF, its locked joints, the payload point mass at its frame.
    Its joints must be those of chaosplan's model (``joint_names``, resolved by the parent)."""
    import numpy as np
    import pinocchio as pin

    full = pin.buildModelFromUrdf(spec["urdf"])
    locked = spec.get("locked_joints") or {}
    if locked:
        q_ref = pin.neutral(full)
        ids = []
        for joint, value in locked.items():
            jid = full.getJointId(joint)
            q_ref[full.joints[jid].idx_q] = value
            ids.append(jid)
        model = pin.buildReducedModel(full, ids, q_ref)
    else:
        model = full
    names = [str(n) for n in list(model.names)[1:]]
    if names != list(spec["joint_names"]) or model.nq != model.nv:
        raise _PeerModelError(f"the peer's model of {spec['urdf']} has the joints {names} (nq {model.nq}, nv {model.nv}), "
                              f"chaosplan's {spec['joint_names']}")
    f = model.frames[model.getFrameId(spec["payload_frame"])]
    model.inertias[f.parentJoint] = model.inertias[f.parentJoint] + f.placement.act(
        pin.Inertia(float(spec["payload_mass"]), np.zeros(3), np.zeros((3, 3))))
    return model


def _check_dynamics(model: Any, state: Any, act: Any, spec: dict[str, Any], n_random: int = 5, rtol: float = 1e-8) -> str | None:
    """None if Crocoddyl's forward dynamics are Pinocchio's, else the one line that says why the peer is not run.

    The ``xout`` of a ``DifferentialActionModelFreeFwdDynamics`` (no cost) must equal ``pin.aba`` of the same model,
    to ``rtol`` relative to max(1, |aba|), at q0 with v = 0, tau = 0 and at ``n_random`` random states and torques within
    the limits (seeded). A crocoddyl built against another Pinocchio than the one imported here reads the model with
    another layout: crocoddyl 3.2.1 (built against 4.0.0) with pin 4.1.0 loses gravity (xout ~ 1e-310 at v = 0).
    """
    import crocoddyl
    import numpy as np
    import pinocchio as pin

    nv = model.nv
    dam = crocoddyl.DifferentialActionModelFreeFwdDynamics(state, act, crocoddyl.CostModelSum(state, act.nu))
    dad, data = dam.createData(), model.createData()
    rng = np.random.default_rng(0)
    q_lo, q_hi = _bounds(spec["q_lower"], -math.pi), _bounds(spec["q_upper"], math.pi)
    v_max, tau_max = _bounds(spec["v_max"], 1.0), _bounds(spec["tau_max"], 1.0)
    points = [("v = 0, tau = 0", np.array(spec["q0"], dtype=float), np.zeros(nv), np.zeros(nv))]
    points += [("a random state", rng.uniform(q_lo, q_hi), rng.uniform(-v_max, v_max), rng.uniform(-tau_max, tau_max))
               for _ in range(n_random)]
    worst, where, lost_gravity = 0.0, "", False
    for label, q, v, tau in points:
        dam.calc(dad, np.r_[q, v], tau)
        a_croc = np.array(dad.xout, dtype=float)
        a_pin = np.array(pin.aba(model, data, q, v, tau), dtype=float)
        err = float(np.linalg.norm(a_croc - a_pin)) / max(1.0, float(np.linalg.norm(a_pin)))
        if not err <= worst:  # also NaN
            worst, where = err, label
        if label.startswith("v = 0") and np.linalg.norm(a_croc) < 1e-6 * np.linalg.norm(a_pin):
            lost_gravity = True
    if worst <= rtol:
        return None
    versions = _peer_versions()
    built = " (crocoddyl 3.2.1 is built against Pinocchio 4.0.0)" if versions.get("crocoddyl") == "3.2.1" else ""
    return (f"skipped: Crocoddyl's forward dynamics are not pin.aba's (relative error {worst:.2g} at {where}"
            + (", where Crocoddyl's acceleration is ~0: no gravity" if lost_gravity else "")
            + f") with {_versions_text(versions)}: a crocoddyl built against another Pinocchio{built}. Fix: {CROCODDYL_FIX}")


def _limit_margins(X: Any, spec: dict[str, Any]) -> dict[str, Any]:
    """How far a peer's states (the shooting nodes) keep within the joint position and velocity limits chaosplan
    imposes: margins as chaosplan's (min over nodes and joints of the distance to the bound; negative: violated),
    the violations [rad, rad/s] and max |v| / v_max."""
    import numpy as np

    nv = len(spec["joint_names"])
    q, v = X[:, :nv], X[:, nv:]
    q_lo, q_hi = _bounds(spec["q_lower"], -np.inf), _bounds(spec["q_upper"], np.inf)
    v_max = _bounds(spec["v_max"], np.inf)
    margins: dict[str, float] = {}
    keep = np.isfinite(q_lo) & np.isfinite(q_hi)
    if keep.any():
        margins["joint_limits"] = float(np.min(np.minimum(q[:, keep] - q_lo[keep], q_hi[keep] - q[:, keep])))
    keep_v = np.isfinite(v_max)
    if keep_v.any():
        margins["velocity_limits"] = float(np.min(v_max[keep_v] - np.abs(v[:, keep_v])))
    worst = min(margins.items(), key=lambda kv: kv[1], default=(None, math.nan))
    return {"margins": margins, "margins_family": "the peer's shooting nodes", "worst_margin_name": worst[0],
            "worst_margin": worst[1],
            "q_limit_violation": max(0.0, -margins.get("joint_limits", 0.0)),
            "v_limit_violation": max(0.0, -margins.get("velocity_limits", 0.0)),
            "v_over_limit": float(np.max(np.abs(v[:, keep_v]) / v_max[keep_v])) if keep_v.any() else math.nan}


def _peer_replay(model: Any, x0: Any, U: Any, X: Any, T: float) -> dict[str, Any]:
    """What chaosplan's replay check says of a peer's plan: its zero-order-hold torques ``U`` (N x nv) integrated
    open loop from ``x0`` by scipy's DOP853 at chaosplan's replay tolerances (rtol = atol = 1e-10), against the
    peer's own shooting states ``X`` (N + 1 x 2 nv): ``replay_q_error`` [rad], the largest |q_peer - q_replay| at the
    nodes (chaosplan's ``max_abs_q_error``); ``replay_q_step_error`` [rad], the same over one interval from the
    peer's own node state (the peer's transcription error, chaosplan's ``max_abs_q_step_error``); and
    ``open_loop_gain``, ||dx(T)/dx(0)||_2 of the replayed motion (the variational equation with Pinocchio's ABA
    derivatives, as chaosplan's ``forward_transition``); ``replay_q_spread`` [rad], how far that replay is from a
    second one at rtol = atol = 1e-13 (whether the replay itself is determined to the tolerance, however large
    the gain). Empty in an interpreter without scipy."""
    import numpy as np
    import pinocchio as pin

    try:
        from scipy.integrate import solve_ivp
    except ImportError:
        return {}
    nv, data = model.nv, model.createData()
    top = np.hstack([np.zeros((nv, nv)), np.eye(nv)])
    h = T / len(U)

    def f(x: Any, u: Any) -> Any:
        return np.r_[x[nv:], pin.aba(model, data, x[:nv], x[nv:], u)]

    def f_phi(x: Any, u: Any) -> Any:  # the state and, beside it, the variational equation of dx/dx0
        n = 2 * nv
        da_dq, da_dv, _ = pin.computeABADerivatives(model, data, x[:nv], x[nv:n], u)
        phi = x[n:].reshape(n, n)
        return np.r_[f(x[:n], u), (np.vstack([top, np.hstack([da_dq, da_dv])]) @ phi).reshape(-1)]

    def step(rhs: Any, x: Any, i: int, tol: float = 1e-10) -> Any:
        sol = solve_ivp(lambda t, y: rhs(y, U[i]), (i * h, (i + 1) * h), x, method="DOP853", rtol=tol, atol=tol)
        return sol.y[:, -1]

    z, fine, err, step_err, spread = np.r_[x0, np.eye(2 * nv).reshape(-1)], np.array(x0, dtype=float), 0.0, 0.0, 0.0
    for i in range(len(U)):
        z, fine = step(f_phi, z, i), step(f, fine, i, 1e-13)
        err = max(err, float(np.max(np.abs(z[:nv] - X[i + 1, :nv]))))
        spread = max(spread, float(np.max(np.abs(z[:nv] - fine[:nv]))))
        step_err = max(step_err, float(np.max(np.abs(step(f, X[i], i)[:nv] - X[i + 1, :nv]))))
    return {"replay_q_error": err, "replay_q_step_error": step_err, "replay_q_spread": spread,
            "open_loop_gain": float(np.linalg.norm(z[2 * nv:].reshape(2 * nv, 2 * nv), 2))}


def _crocoddyl_trace(solver: Any, dt: float, xf: Any, t_start: float) -> list[tuple[float, float, float]]:
    """Attach a callback that records (seconds since t_start, effort sum dt |u|^2, |x_N - x_f|) after every iteration."""
    import crocoddyl
    import numpy as np

    trace: list[tuple[float, float, float]] = []

    class _Trace(crocoddyl.CallbackAbstract):  # type: ignore[misc]
        def __call__(self, s: Any) -> None:
            U = np.array(s.us)
            trace.append((time.perf_counter() - t_start, float(np.sum(dt * np.sum(U**2, 1))), float(np.linalg.norm(np.array(s.xs[-1]) - xf))))

    solver.setCallbacks([_Trace()])
    return trace


def _within_1pct(trace: list[tuple[float, float, float]]) -> dict[str, Any]:
    """The first iterate whose effort is within 1 % of the last one's and whose terminal error is below 1e-3
    (or the last one's): a solver stopped by th_stop or max_iter has often had its answer long before."""
    if not trace:
        return {}
    _, e_last, err_last = trace[-1]
    for k, (t, e, err) in enumerate(trace):
        if abs(e - e_last) <= 0.01 * abs(e_last) and err <= max(1e-3, err_last):
            return {"solve_time_1pct": t, "iterations_1pct": k + 1, "objective_1pct": e}
    return {}


def _first_note(first: dict[str, Any]) -> str:
    if not first:
        return ""
    return (f"; within 1 % of its final effort ({first['objective_1pct']:.4g}) after {first['iterations_1pct']} iterations, "
            f"{first['solve_time_1pct']:.2f} s")


def _crocoddyl_solve(spec: dict[str, Any], *, T: float, N: int, w_terminal: float, th_stop: float,
                     limits: bool, quasi_static: bool, replay: bool = False) -> tuple[dict[str, Any], Any]:
    """One Crocoddyl peer: FwdDynamics + RK4 (N steps over T), BoxFDDP with the spec's torque bounds, running cost
    2 * 0.5 |u|^2 dt (= sum dt |u|^2), terminal state penalty ``w_terminal``, warm start on the joint-space line
    (quasi-static torques, or zero), th_stop, at most 1000 iterations; ``limits``: plus the running barrier on the
    joint position and velocity limits (weight LIMIT_WEIGHT). It checks its dynamics against pin.aba first
    (_check_dynamics). Returns the row and the torques (None if it did not run)."""
    import crocoddyl
    import numpy as np

    t0 = time.perf_counter()
    versions = _peer_versions()
    try:
        model = _peer_model(spec)
    except _PeerModelError as exc:
        return {"status": "wrong model", "success": False, "note": str(exc), "peer_versions": versions}, None
    nv = model.nv
    q0, qf = np.array(spec["q0"], dtype=float), np.array(spec["qf"], dtype=float)
    x0, xf = np.r_[q0, np.zeros(nv)], np.r_[qf, np.zeros(nv)]
    tau_max = _bounds(spec["tau_max"], np.inf)
    state = crocoddyl.StateMultibody(model)
    act = crocoddyl.ActuationModelFull(state)
    bad = _check_dynamics(model, state, act, spec)
    if bad is not None:
        return {"status": "wrong dynamics", "success": False, "note": bad, "peer_versions": versions}, None
    # the barrier is 0 inside [lb, ub] and 0.5 |x - bound|^2 outside; an unbounded coordinate gets a bound it never meets
    lb = np.r_[_bounds(spec["q_lower"], -1e10), -_bounds(spec["v_max"], 1e10)]
    ub = np.r_[_bounds(spec["q_upper"], 1e10), _bounds(spec["v_max"], 1e10)]

    def iam(terminal: bool) -> Any:
        costs = crocoddyl.CostModelSum(state, act.nu)
        if terminal:
            costs.addCost("x", crocoddyl.CostModelResidual(state, crocoddyl.ResidualModelState(state, xf, act.nu)), w_terminal)
        else:
            costs.addCost("u", crocoddyl.CostModelResidual(state, crocoddyl.ResidualModelControl(state, act.nu)), 2.0)
            if limits:
                barrier = crocoddyl.ActivationModelQuadraticBarrier(crocoddyl.ActivationBounds(lb, ub))
                costs.addCost("limits", crocoddyl.CostModelResidual(
                    state, barrier, crocoddyl.ResidualModelState(state, np.zeros(2 * nv), act.nu)), LIMIT_WEIGHT)
        m = crocoddyl.IntegratedActionModelRK(crocoddyl.DifferentialActionModelFreeFwdDynamics(state, act, costs),
                                              crocoddyl.RKType.four, 0.0 if terminal else T / N)
        m.u_lb, m.u_ub = -tau_max, tau_max
        return m

    solver = crocoddyl.SolverBoxFDDP(crocoddyl.ShootingProblem(x0, [iam(False)] * N, iam(True)))
    t1 = time.perf_counter()
    trace = _crocoddyl_trace(solver, T / N, xf, t1)
    xs = [x0 + s * (xf - x0) for s in np.linspace(0, 1, N + 1)]
    us = list(solver.problem.quasiStatic(xs[:-1])) if quasi_static else [np.zeros(nv)] * N
    solver.th_stop = th_stop
    ok = solver.solve(xs, us, 1000, False)
    t2 = time.perf_counter()
    X, U = np.array(solver.xs), np.array(solver.us)
    term_err = float(np.linalg.norm(X[-1] - xf))
    first = _within_1pct(trace)
    lim = _limit_margins(X, spec)
    rep = _peer_replay(model, x0, U, X, T) if replay else {}
    if rep:  # the "transcr" and "ok" columns, judged as chaosplan judges its forward plans (transcription.tolerance)
        rep.update(transcription_error=rep["replay_q_error"], transcription_tolerance=TRANSCRIPTION_TOLERANCE,
                   within_tolerance=rep["replay_q_error"] <= TRANSCRIPTION_TOLERANCE)
    note = (f"|x(t_f) - x_f| = {term_err:.2e}, max|tau|/limit = {float(np.max(np.abs(U) / tau_max)):.3f}, limits broken by "
            f"{lim['q_limit_violation']:.3g} rad and {lim['v_limit_violation']:.3g} rad/s (max |v|/v_max "
            f"{lim['v_over_limit']:.3g}) at its nodes")
    if rep:
        note += (f"; its torques replayed open loop (DOP853, 1e-10) end {rep['replay_q_error']:.3g} rad from its states "
                 f"({rep['replay_q_step_error']:.3g} rad over one interval; {rep['replay_q_spread']:.3g} rad from its replay at "
                 f"1e-13), open-loop gain {rep['open_loop_gain']:.3g}")
    row = dict(status="converged" if ok else "not converged", success=bool(ok), build_time=t1 - t0, solve_time=t2 - t1,
               iterations=int(solver.iter), objective=float(np.sum(T / N * np.sum(U**2, 1))), objective_name="effort",
               t_f=T, terminal_error=term_err, cost=float(solver.cost), limits=limits,
               limit_weight=LIMIT_WEIGHT if limits else None, peer_versions=versions, dynamics_check="passed",
               **lim, **rep, **first, note=note + _first_note(first))
    return row, U


def _crocoddyl_arm(spec: dict[str, Any]) -> dict[str, Any]:
    """After the peer script crocoddyl_panda.py: FwdDynamics + RK4, N = 100 over 2 s, the URDF's torque limits as
    BoxFDDP's bounds, 2 kg payload at the payload frame, cost 2 * 0.5 |u|^2 dt (= sum dt |u|^2), terminal state
    penalty 1e6, quasi-static (gravity-compensating) warm start on the joint-space line, th_stop 1e-9, at most 1000
    iterations. With ``limits`` (the ``:crocoddyl`` rows) the URDF's joint position and velocity limits, which
    chaosplan imposes as hard bounds, are a running cost: a quadratic barrier on x = (q, v) with the bounds
    (lowerPositionLimit, -velocityLimit) .. (upperPositionLimit, velocityLimit), weight LIMIT_WEIGHT = 1e4
    (``CostModelResidual(state, ActivationModelQuadraticBarrier(ActivationBounds(lb, ub)), ResidualModelState(state,
    0, nu))``); the ``:crocoddyl_nolimits`` rows have none. Either row reports how far its nodes break the limits."""
    return _crocoddyl_solve(spec, T=T_FORWARD, N=100, w_terminal=1e6, th_stop=1e-9, limits=bool(spec["limits"]),
                            quasi_static=True, replay=True)[0]


def _crocoddyl_p0(spec: dict[str, Any]) -> dict[str, Any]:
    """After the peer script crocoddyl_p0.py: FwdDynamics + RK4, N = 100, dt = 0.015, BoxFDDP with |tau| <= 10,
    terminal state via a quadratic penalty wT = 1e8, straight-line state / zero torque warm start, th_stop 1e-12,
    no state limits (P0's plans do not meet them). The arm is robots/planar_2link.urdf with the 1 kg payload added
    at ``tip`` (the anchors' p0_arm.urdf)."""
    import numpy as np

    row, U = _crocoddyl_solve(spec, T=P0_TF, N=100, w_terminal=1e8, th_stop=1e-12, limits=False, quasi_static=False)
    if U is not None:
        t = np.linspace(0, P0_TF, len(U) + 1)
        row["objective"] = _p0_effort(t, U)
        row["resim_error"] = _p0_resim(t, U)
    return row


def run_crocoddyl(case: Case, spec: dict[str, Any] | None) -> dict[str, Any]:
    """A Crocoddyl peer, in whatever interpreter runs this child (``--peer-python``); ``spec``: the parent's peer_spec."""
    try:
        import crocoddyl  # noqa: F401
    except ImportError as exc:
        return {"status": "skipped", "success": False,
                "note": f"crocoddyl cannot be imported by {sys.executable} ({exc}); fix: {CROCODDYL_FIX}"}
    if spec is None:
        return {"status": "error", "success": False, "note": "no peer spec (the parent passes it with --spec)"}
    return _crocoddyl_p0(spec) if spec["kind"] == "p0" else _crocoddyl_arm(spec)


def peer_spec(case: Case) -> dict[str, Any]:
    """What a Crocoddyl child needs, resolved here in the parent with chaosplan (the child may run in an interpreter
    without it): the URDF file (chaosplan.robot.resolve_robot), the locked joints, chaosplan's joint names, the
    payload, q0 / qf, and the limits chaosplan imposes (those of chaosplan's model: joint position limits where
    finite, velocity limits where positive, torque limits; None: unbounded)."""
    import numpy as np

    from chaosplan.robot import load_robot

    spec = dict(case.spec)
    if spec["kind"] == "p0":
        name, locked, frame, mass, q0, qf = "planar_2link", {}, "tip", 1.0, P0_Q0, P0_QF
    else:
        arm = ARMS[spec["arm"]]
        name, locked, frame, mass, q0, qf = arm.urdf, dict(arm.locked_joints), arm.frame, PAYLOAD_MEAN, arm.q0, arm.qf
    robot = load_robot(name, locked_joints=locked or None, check_visual_meshes=False)
    model = robot.model
    ql, qu = np.asarray(model.lowerPositionLimit, dtype=float), np.asarray(model.upperPositionLimit, dtype=float)
    keep = np.isfinite(ql) & np.isfinite(qu) & (ql < qu)
    vmax = np.asarray(model.velocityLimit, dtype=float)
    effort = np.asarray(model.effortLimit, dtype=float)
    tau = [P0_UMAX] * model.nv if spec["kind"] == "p0" else [float(e) if e > 0 else None for e in effort]
    spec.update(urdf=str(robot.urdf_path), locked_joints=locked, joint_names=robot.joint_names, payload_frame=frame,
                payload_mass=mass, q0=list(q0), qf=list(qf),
                q_lower=[float(a) if k else None for a, k in zip(ql, keep)],
                q_upper=[float(b) if k else None for b, k in zip(qu, keep)],
                v_max=[float(v) if math.isfinite(v) and v > 0 else None for v in vmax], tau_max=tau)
    return spec


# ---------------------------------------------------------------------------- child: CasADi peers of P0


def _p0_xdot(x: Any, u: Any, mp: Any = 1.0, ca: Any = None) -> Any:
    """xdot of the P0 arm (as the peer scripts' common.py: arm_xdot). numpy, or casadi with ca=casadi."""
    import numpy as np

    cos, sin = (ca.cos, ca.sin) if ca else (np.cos, np.sin)
    q2, v1, v2 = x[1], x[2], x[3]
    i2 = 1.0 / 3.0 + mp  # link-2 (+payload) inertia about joint 2
    h = 0.5 + mp  # l1 * (m2 lc2 + mp l2)
    c2, s2 = cos(q2), sin(q2)
    m11 = 1.0 / 3.0 + i2 + (1.0 + mp) + 2 * h * c2
    m12 = i2 + h * c2
    m22 = i2
    r1 = u[0] + h * s2 * (2 * v1 * v2 + v2 * v2)
    r2 = u[1] - h * s2 * v1 * v1
    det = m11 * m22 - m12 * m12
    a1 = (m22 * r1 - m12 * r2) / det
    a2 = (m11 * r2 - m12 * r1) / det
    out = [v1, v2, a1, a2]
    return ca.vertcat(*out) if ca else np.array(out)


def _p0_effort(t: Any, U: Any) -> float:
    """Exact integral of |tau|^2 of zero-order-hold torques U (N x 2) on the grid t (common.py: effort, 'zoh')."""
    import numpy as np

    h = np.diff(t)
    return float(np.sum(h * np.sum(U[: len(h)] ** 2, axis=1)))


def _p0_resim(t: Any, U: Any, mp: float = 1.0) -> float:
    """|x(t_f) - x_f| of the zero-order-hold torques on the continuous dynamics, DOP853 rtol 1e-11 (common.py: resim);
    in an interpreter without scipy (a --peer-python venv), 200 RK4 steps per interval instead."""
    import numpy as np

    x = np.r_[P0_Q0, 0.0, 0.0]
    try:
        from scipy.integrate import solve_ivp
    except ImportError:
        solve_ivp = None
    for i in range(len(t) - 1):
        if solve_ivp is not None:
            x = solve_ivp(lambda s, y, i=i: _p0_xdot(y, U[i], mp), (t[i], t[i + 1]), x, method="DOP853", rtol=1e-11,
                          atol=1e-12).y[:, -1]
            continue
        h = (t[i + 1] - t[i]) / 200
        for _ in range(200):
            k1 = _p0_xdot(x, U[i], mp)
            k2 = _p0_xdot(x + h / 2 * k1, U[i], mp)
            k3 = _p0_xdot(x + h / 2 * k2, U[i], mp)
            k4 = _p0_xdot(x + h * k3, U[i], mp)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return float(np.linalg.norm(x - np.r_[P0_QF, 0.0, 0.0]))


def run_casadi_p0(case: Case) -> dict[str, Any]:
    """After the peer script casadi_p0u.py: direct multiple shooting, one RK4 step per interval, N = 100,
    zero-order-hold torques, closed-form dynamics; K payload scenarios (stratum midpoints of U[1 - 0.866, 1 + 0.866])
    share one torque trajectory, the mean terminal state is pinned to x_f through lifted running sums, and with
    ``var_max`` the scenarios' Sum Var q(t_f) is bounded; ``min_time``: t_f is the objective (P0-T). The RK4 step is
    JIT-compiled with gcc when gcc is found (as the anchor does by default)."""
    import casadi as ca
    import numpy as np

    K, min_time, var_max = int(case.spec["K"]), bool(case.spec["min_time"]), case.spec["var_max"]
    N = 100
    X0, XF = np.r_[P0_Q0, 0.0, 0.0], np.r_[P0_QF, 0.0, 0.0]
    t0 = time.perf_counter()
    x, u, mp, h = ca.SX.sym("x", 4), ca.SX.sym("u", 2), ca.SX.sym("mp"), ca.SX.sym("h")
    f = lambda z: _p0_xdot(z, u, mp, ca)  # noqa: E731
    k1 = f(x)
    k2 = f(x + h / 2 * k1)
    k3 = f(x + h / 2 * k2)
    k4 = f(x + h * k3)
    use_jit = shutil.which("gcc") is not None
    jit = {"jit": True, "compiler": "shell", "jit_options": {"flags": ["-O2"]}} if use_jit else {}
    F = ca.Function("F", [x, u, mp, h], [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)], dict(jit, der_options=jit))

    U = ca.MX.sym("U", 2, N)
    X = ca.MX.sym("X", 4, (N + 1) * K)  # time-major: column i*K + k is x_i of scenario k
    S = ca.MX.sym("S", 4, K)  # running sums S_k = x_N^0 + ... + x_N^k
    T = ca.MX.sym("T") if min_time else P0_TF
    rep = ca.DM(ca.Sparsity.triplet(N, N * K, list(np.repeat(np.arange(N), K)), list(range(N * K))), 1.0)
    payloads = 1.0 - P0_MP_HALF_WIDTH + (np.arange(K) + 0.5) * 2 * P0_MP_HALF_WIDTH / K if K > 1 else np.array([1.0])
    mps = np.tile(payloads, N)[None, :]
    gap = X[:, K:] - F.map(N * K)(X[:, : N * K], ca.mtimes(U, rep), mps, T / N)
    xT = X[:, N * K:]
    run = ca.horzcat(S[:, 0] - xT[:, 0], S[:, 1:] - S[:, :-1] - xT[:, 1:])
    g = ca.vertcat(ca.vec(gap), ca.vec(run), S[:, -1] / K - XF)
    ng_eq = g.numel()
    if var_max is not None:
        g = ca.vertcat(g, ca.sumsqr(xT[:2, :] - XF[:2, None]) / K)
    J = T if min_time else T / N * ca.sumsqr(U)
    w = ca.vertcat(ca.vec(U), ca.vec(X), ca.vec(S), T if min_time else ca.MX(0, 1))
    s = np.linspace(0, 1, N + 1)
    Xg = np.repeat(X0[:, None] + s * (XF - X0)[:, None], K, axis=1)
    Xlo, Xhi = np.full(Xg.shape, -np.inf), np.full(Xg.shape, np.inf)
    Xlo[:, :K] = Xhi[:, :K] = X0[:, None]
    Sg = np.cumsum(np.tile(XF[:, None], (1, K)), axis=1)
    lbx = np.r_[np.full(2 * N, -P0_UMAX), Xlo.ravel("F"), np.full(4 * K, -np.inf)]
    ubx = np.r_[np.full(2 * N, P0_UMAX), Xhi.ravel("F"), np.full(4 * K, np.inf)]
    w0 = np.r_[np.zeros(2 * N), Xg.ravel("F"), Sg.ravel("F")]
    if min_time:
        lbx, ubx, w0 = np.r_[lbx, 0.1], np.r_[ubx, 5.0], np.r_[w0, P0_TF]
    opts = {"ipopt.tol": 1e-6, "ipopt.constr_viol_tol": 1e-8, "ipopt.max_iter": 3000, "ipopt.print_level": 0,
            "ipopt.sb": "yes", "print_time": False}
    nlp = ca.nlpsol("nlp", "ipopt", {"x": w, "f": J, "g": g}, opts)
    lbg, ubg = np.zeros(g.numel()), np.zeros(g.numel())
    if var_max is not None:
        lbg[ng_eq:], ubg[ng_eq:] = -np.inf, var_max
    t1 = time.perf_counter()
    sol = nlp(x0=w0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    t2 = time.perf_counter()
    st = nlp.stats()
    z = np.array(sol["x"]).ravel()
    Uo = z[: 2 * N].reshape(N, 2)
    Xs = z[2 * N: 2 * N + 4 * K * (N + 1)].reshape((N + 1) * K, 4)
    tf = float(z[-1]) if min_time else P0_TF
    t = np.linspace(0, tf, N + 1)
    xTo = Xs[N * K:]
    row = dict(status=st["return_status"], success=bool(st["success"]), build_time=t1 - t0, solve_time=t2 - t1,
               iterations=int(st["iter_count"]), objective=tf if min_time else _p0_effort(t, Uo),
               objective_name="time" if min_time else "effort", effort=_p0_effort(t, Uo), t_f=tf,
               terminal_error=float(np.linalg.norm(xTo.mean(0) - XF)), n_variables=int(z.size), n_constraints=int(g.numel()),
               jit=use_jit)
    if K == 1:
        row["resim_error"] = _p0_resim(t, Uo)
        row["note"] = f"re-simulated |x(t_f) - x_f| = {row['resim_error']:.2e}"
    else:
        var = float(np.sum(np.var(xTo[:, :2], axis=0)))
        row["terminal_variance"] = var
        row["note"] = f"{K} draws, Sum Var q(t_f) = {var:.3g} rad^2"
    return row


# ---------------------------------------------------------------------------- child entry point


def child_main(name: str, out: Path, progress: bool, spec_file: Path | None = None) -> int:
    t_spawn = float(os.environ.get(SPAWN_ENV, time.time()))
    case = CASES[name]
    spec = json.loads(spec_file.read_text()) if spec_file is not None else None
    runner: dict[str, Callable[[], dict[str, Any]]] = {
        "chaosplan": lambda: run_chaosplan(case, t_spawn, progress),
        "crocoddyl": lambda: run_crocoddyl(case, spec),
        "casadi": lambda: run_casadi_p0(case),
    }
    row = runner[case.tool]()
    row.setdefault("wall_child", time.time() - t_spawn)
    row["plan_time"] = plan_time(row)
    ru = resource.getrusage(resource.RUSAGE_SELF)
    row["cpu_time"] = ru.ru_utime + ru.ru_stime  # less sensitive than the wall time to the other loads of the machine
    row["peak_rss_gb_self"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # ru_maxrss is in KiB on Linux
    out.write_text(json.dumps(row, default=_json_default))
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)  # the NLP's memory is the kernel's to free: do not charge its teardown to the case


def _json_default(o: Any) -> Any:
    try:
        return float(o)
    except (TypeError, ValueError):
        return str(o)


# ---------------------------------------------------------------------------- parent: run one case in a child


def _proc_status(pid: int) -> dict[str, int]:
    """VmRSS and VmHWM [KiB] of a process (empty once it is gone)."""
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return {}
    out = {}
    for line in text.splitlines():
        key, _, value = line.partition(":")
        if key in ("VmRSS", "VmHWM"):
            out[key] = int(value.split()[0])
    return out


def _phase_times(log: str) -> dict[str, Any]:
    """Build, setup and solve times [s] read back from the child's stamped progress (for a case without a result:
    stopped, or IPOPT failed). The iteration lines carry the seconds since the solver set-up started, so the first
    one is the setup time (plus one evaluation) and the last minus the first the IPOPT time so far."""
    out: dict[str, Any] = {}
    first = last = None
    n_iter = 0
    for line in log.splitlines():
        body = line.split("] ", 1)[1].strip() if "] " in line else ""
        if body.startswith("NLP:") and "built in" in body:
            out["build_time"] = float(body.split("built in", 1)[1].split()[0])
            nums = body.split("NLP:", 1)[1].split()
            out["n_variables"], out["n_constraints"] = int(nums[0]), int(nums[2])
        elif body.startswith("iter ") and "[" in body:
            t = float(body.rsplit("[", 1)[1].split()[0])
            first = t if first is None else first
            last = t
            n_iter += 1
    if first is not None:
        out["setup_time"] = first
        out["solve_time"] = last - first
        out["iterations_seen"] = n_iter
    return out


def _how_far(log: str) -> str:
    """From the child's stamped progress: the phase the case was in, for a case stopped early."""
    nlp_line, last_iter = None, None
    for line in log.splitlines():
        if "NLP:" in line:
            nlp_line = line
        elif "] " in line and line.split("] ", 1)[1].lstrip().startswith("iter "):
            last_iter = line
    if nlp_line is None:
        return "while building the NLP"
    stamp = nlp_line.split("]")[0].strip("[ s")
    size = nlp_line.split("NLP:", 1)[1].split("(")[0].strip()
    if last_iter is None:
        return f"in CasADi's setup (NLP built at {stamp} s: {size})"
    it = last_iter.split("iter", 1)[1].split()[0]
    it_stamp = last_iter.split("]")[0].strip("[ s")
    setup = _phase_times(log).get("setup_time")
    return f"in IPOPT, past iteration {it} at {it_stamp} s (NLP built at {stamp} s: {size}; setup {setup:.1f} s)"


def run_in_child(case: Case, timeout: float, max_gb: float, threads: int, progress: bool, logdir: Path,
                 peer_python: str | None = None) -> dict[str, Any]:
    """Run one case in a child process (this script with ``--one``); a Crocoddyl case with ``peer_python`` (default:
    this interpreter) and the robot resolved here (peer_spec, in ``--spec``)."""
    out = logdir / f"{case.name.replace(':', '__')}.json"
    log = logdir / f"{case.name.replace(':', '__')}.log"
    out.unlink(missing_ok=True)
    python = sys.executable
    extra: list[str] = []
    if case.tool == "crocoddyl":
        spec_file = logdir / f"{case.name.replace(':', '__')}.spec.json"
        spec_file.write_text(json.dumps(peer_spec(case), indent=1))
        extra = ["--spec", str(spec_file)]
        python = peer_python or sys.executable
    env = dict(os.environ)
    env[SPAWN_ENV] = repr(time.time())
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        env[var] = str(threads)
    cmd = [python, str(Path(__file__).resolve()), "--one", case.name, "--out", str(out), *extra]
    if not progress:
        cmd.append("--no-progress")
    load_before = os.getloadavg()[0]
    t0 = time.time()
    with open(log, "w") as logf:
        proc = subprocess.Popen(cmd, stdout=logf, stderr=subprocess.STDOUT, cwd=logdir, env=env, start_new_session=True)
    limit_kib = max_gb * 2**20
    peak_kib, stopped = 0, None
    while proc.poll() is None:
        st = _proc_status(proc.pid)
        peak_kib = max(peak_kib, st.get("VmHWM", 0), st.get("VmRSS", 0))
        if st.get("VmRSS", 0) > limit_kib:
            stopped = "memory cap"
        elif time.time() - t0 > timeout:
            stopped = "timeout"
        if stopped:
            try:
                os.killpg(proc.pid, signal.SIGKILL)  # the child's own process group (its gcc, if any)
            except ProcessLookupError:
                pass
            proc.wait()
            break
        time.sleep(0.1)
    wall = time.time() - t0
    row: dict[str, Any] = {"case": case.name, "tool": case.tool, "problem": case.problem, "wall": wall,
                           "load_before": load_before, "load_after": os.getloadavg()[0]}
    log_text = log.read_text(errors="replace") if log.exists() else ""
    phases = _phase_times(log_text) if case.tool == "chaosplan" else {}
    if stopped:
        row.update(status=stopped, success=False, peak_rss_gb=peak_kib / 2**20, **phases, times_from_log=bool(phases),
                   note=(f"stopped at {max_gb:g} GB RSS " if stopped == "memory cap" else f"stopped after {timeout:g} s ")
                   + (_how_far(log_text) if case.tool == "chaosplan" else ""))
        return row
    if not out.exists():
        tail = " | ".join(log_text.strip().splitlines()[-3:])
        row.update(status="crashed", success=False, peak_rss_gb=peak_kib / 2**20,
                   note=f"exit status {proc.returncode}: {tail[-300:]}")
        return row
    row.update(json.loads(out.read_text()))
    row["peak_rss_gb"] = max(row.pop("peak_rss_gb_self", 0.0), peak_kib / 2**20)
    missing = {k: v for k, v in phases.items() if row.get(k) is None}
    if not row.get("success") and any(k in missing for k in ("build_time", "setup_time", "solve_time")):
        row.update(missing, times_from_log=True)  # IPOPT failed: its times only in the progress log
    return row


# ---------------------------------------------------------------------------- parent: tables


def _f(x: Any, spec: str) -> str:
    if x is None or isinstance(x, str):
        return "-" if x is None else x
    if isinstance(x, bool):
        return "yes" if x else "NO"
    return format(x, spec) if math.isfinite(float(x)) else "-"


COLUMNS = [
    ("case", 39, lambda r: r["case"]),
    ("status", 18, lambda r: str(r.get("status"))[:18]),
    ("wall", 7, lambda r: _f(r.get("wall"), ".1f")),
    ("cpu", 7, lambda r: _f(r.get("cpu_time"), ".1f")),
    ("build", 6, lambda r: _f(r.get("build_time"), ".1f")),
    ("start", 6, lambda r: _f(r.get("start_time"), ".2f")),
    ("setup", 6, lambda r: _f(r.get("setup_time"), ".1f") + ("~" if r.get("times_from_log") and r.get("setup_time") is not None else "")),
    ("solve", 7, lambda r: _f(r.get("solve_time"), ".2f") + ("~" if r.get("times_from_log") and r.get("solve_time") is not None else "")),
    ("iter", 5, lambda r: _f(r.get("iterations", r.get("iterations_seen")), "d")),
    ("GB", 5, lambda r: _f(r.get("peak_rss_gb"), ".2f")),
    ("objective", 10, lambda r: _f(r.get("objective"), ".5g")),
    ("t_f", 6, lambda r: _f(r.get("t_f"), ".4f")),
    ("worst margin", 26, lambda r: "-" if r.get("worst_margin_name") is None else f"{r['worst_margin_name'][:16]} {r['worst_margin']:.2g}"),
    ("transcr", 8, lambda r: _f(r.get("transcription_error"), ".1e")),
    ("x_f err", 7, lambda r: _f(r.get("terminal_error"), ".1e")),
    ("ok", 3, lambda r: _f(r.get("within_tolerance"), "")),
    ("sphere", 7, lambda r: _f(r.get("sphere_clearance"), ".3f")),
    ("pairs", 9, lambda r: f"{r['pairs_kept']}/{r['pairs_total']}:{r['broad_phase_rounds']}" if r.get("pairs_total") else "-"),
    ("load", 5, lambda r: _f(r.get("load_before"), ".1f")),
]


def format_table(rows: list[dict[str, Any]]) -> str:
    head = " ".join(f"{name:>{w}s}" if i else f"{name:{w}s}" for i, (name, w, _) in enumerate(COLUMNS))
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(" ".join(f"{fn(r):>{w}s}" if i else f"{fn(r):{w}s}" for i, (_, w, fn) in enumerate(COLUMNS)))
    notes = [f"  {r['case']}: {r['note']}" for r in rows if r.get("note")]
    if notes:
        lines += ["", "notes:", *notes]
    return "\n".join(lines)


def plan_time(row: dict[str, Any]) -> float | None:
    """Seconds to the plan: build, start, setup and solve (a peer: its build and solve), None without build or solve."""
    if not all(isinstance(row.get(k), (int, float)) for k in ("build_time", "solve_time")):
        return None
    return float(sum(x for k in ("build_time", "start_time", "setup_time", "solve_time") if isinstance(x := row.get(k), (int, float))))


def ratio_rows(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """chaosplan / peer for every peer row whose chaosplan case ran in this run."""
    mine = {r["case"]: r for r in rows if r["tool"] == "chaosplan"}
    out = []
    for p in rows:
        c = mine.get(p["problem"])
        if p["tool"] == "chaosplan" or c is None or p.get("status") in PEER_UNUSABLE:
            continue

        def ratio(key: str) -> float:
            a, b = c.get(key), p.get(key)
            return a / b if isinstance(a, (int, float)) and isinstance(b, (int, float)) and b else math.nan

        out.append({"problem": p["problem"], "peer": p["case"], "chaosplan_status": c.get("status"), "peer_status": p.get("status"),
                    "wall_ratio": ratio("wall"), "cpu_ratio": ratio("cpu_time"), "plan_ratio": ratio("plan_time"),
                    "solve_ratio": ratio("solve_time"),
                    "solve_ratio_1pct": (c["solve_time"] / p["solve_time_1pct"]
                                         if isinstance(c.get("solve_time"), (int, float)) and p.get("solve_time_1pct") else math.nan),
                    "objective_ratio": ratio("objective"),
                    "memory_ratio": ratio("peak_rss_gb"), "objective_name": p.get("objective_name"),
                    "chaosplan_objective": c.get("objective"), "peer_objective": p.get("objective")})
    return out


def format_ratios(ratios: list[dict[str, Any]]) -> str:
    head = (f"{'problem':22s} {'peer':39s} {'wall':>7s} {'cpu':>7s} {'plan':>7s} {'solve':>7s} {'solve1%':>7s} {'memory':>7s} {'objective':>10s}"
            "  (chaosplan / peer; objective: chaosplan vs peer)")
    lines = [head, "-" * len(head)]
    for q in ratios:
        obj = f"{_f(q['chaosplan_objective'], '.5g')} vs {_f(q['peer_objective'], '.5g')}"
        lines.append(f"{q['problem']:22s} {q['peer']:39s} {_f(q['wall_ratio'], '.3g'):>7s} {_f(q['cpu_ratio'], '.3g'):>7s} "
                     f"{_f(q['plan_ratio'], '.3g'):>7s} {_f(q['solve_ratio'], '.3g'):>7s} {_f(q['solve_ratio_1pct'], '.3g'):>7s} "
                     f"{_f(q['memory_ratio'], '.3g'):>7s} {_f(q['objective_ratio'], '.4g'):>10s}  {q['objective_name']}: {obj}"
                     + ("" if q["chaosplan_status"] not in ("timeout", "memory cap", "crashed") else f" [chaosplan {q['chaosplan_status']}]"))
    return "\n".join(lines)


def list_cases() -> str:
    lines = []
    for c in CASES.values():
        lines.append(f"{c.name:40s} {c.tool:10s} {'quick' if c.quick else '     '}  {c.description}")
    return "\n".join(lines)


# ---------------------------------------------------------------------------- main


def _probe_peer(python: str) -> dict[str, Any]:
    """Whether ``python`` imports crocoddyl, and the versions of its crocoddyl and Pinocchio (a few seconds)."""
    code = ("import json, sys; sys.path.insert(0, sys.argv[1]); import crocoddyl, benchmark_arms as b; "
            "print(json.dumps(b._peer_versions()))")
    try:
        p = subprocess.run([python, "-c", code, str(Path(__file__).resolve().parent)], capture_output=True, text=True,
                           timeout=120)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return {"importable": False, "error": f"{type(exc).__name__}: {exc}"}
    if p.returncode != 0:
        return {"importable": False, "error": (p.stderr.strip().splitlines() or ["exit status %d" % p.returncode])[-1]}
    return {"importable": True, "versions": json.loads(p.stdout.strip().splitlines()[-1])}


def _git_commit() -> str:
    try:
        return subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--case", action="append", choices=sorted(CASES), metavar="NAME",
                    help="run this case (repeatable; a chaosplan case brings its peers, unless --no-peers); --list names them")
    ap.add_argument("--list", action="store_true", help="list the cases and exit")
    ap.add_argument("--quick", action="store_true", help="the small subset (planar problems, UR5 deterministic) only")
    ap.add_argument("--no-peers", action="store_true", help="run the chaosplan cases only")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds per case before it is stopped (default 600)")
    ap.add_argument("--max-gb", type=float, default=6.0, help="resident memory [GB] at which a case is stopped (default 6)")
    ap.add_argument("--threads", type=int, default=1, help="OMP/OpenBLAS threads of the children (default 1)")
    ap.add_argument("--json", type=Path, metavar="FILE", help="write the rows (and ratios) to FILE")
    ap.add_argument("--allow-fail", action="store_true", help="exit 0 even if a chaosplan case does not solve")
    ap.add_argument("--peer-python", metavar="PATH",
                    help="the Python interpreter of the Crocoddyl peers (default: this one); chaosplan need not be "
                    "installed there, e.g. a venv with crocoddyl==3.2.1 pin==4.0.0 libpinocchio==4.0.0 scipy")
    ap.add_argument("--compile", choices=("auto", "on", "off"), default="auto",
                    help="solver.compile of the chaosplan cases (default auto: the compiled kernels the cache holds; "
                    "on: compile what the cache lacks, inside the case's time; off: CasADi's virtual machine)")
    ap.add_argument("--broad-phase", type=float, metavar="M",
                    help="constraints.collision.broad_phase of the chaosplan cases with obstacles [m] (default: off, every "
                    "pair); the pairs column then reads kept/total:solves")
    ap.add_argument("--no-progress", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--one", metavar="NAME", help=argparse.SUPPRESS)  # child: run one case, write its row to --out
    ap.add_argument("--out", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--spec", type=Path, help=argparse.SUPPRESS)  # child: a peer's problem, resolved by the parent
    args = ap.parse_args(argv)

    if args.one:
        return child_main(args.one, args.out, progress=not args.no_progress, spec_file=args.spec)
    os.environ["CHAOSPLAN_BENCH_COMPILE"] = args.compile  # the children inherit it
    if args.broad_phase is not None:
        if not (math.isfinite(args.broad_phase) and args.broad_phase > 0):
            ap.error(f"--broad-phase must be a positive distance in metres, got {args.broad_phase}")
        os.environ["CHAOSPLAN_BENCH_BROAD_PHASE"] = repr(args.broad_phase)
    if args.list:
        print(list_cases())
        return 0

    if args.case:
        names = list(dict.fromkeys(args.case))
        if not args.no_peers:
            chosen = set(names)
            names = [n for n, c in CASES.items() if n in chosen or (c.tool != "chaosplan" and c.problem in chosen)]
    else:
        names = [n for n, c in CASES.items() if (c.quick or not args.quick)]
        if args.no_peers:
            names = [n for n in names if CASES[n].tool == "chaosplan"]

    peer_python = args.peer_python or sys.executable
    peer_info: dict[str, Any] = {"python": peer_python}
    if any(CASES[n].tool == "crocoddyl" for n in names):
        peer_info.update(_probe_peer(peer_python))
        if not peer_info.get("importable"):
            print(f"crocoddyl cannot be imported by {peer_python} ({peer_info.get('error')}): its peer rows are skipped; "
                  f"fix: {CROCODDYL_FIX}", flush=True)
            names = [n for n in names if CASES[n].tool != "crocoddyl"]
        else:
            print(f"Crocoddyl peers: {peer_python} ({_versions_text(peer_info['versions'])})", flush=True)

    t_start = time.time()
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="chaosplan_bench_arms_") as tmp:
        for k, name in enumerate(names, start=1):
            case = CASES[name]
            print(f"[{k:2d}/{len(names)}] {name} ({case.description}) ...", flush=True)
            row = run_in_child(case, args.timeout, args.max_gb, args.threads, not args.no_progress, Path(tmp), peer_python)
            rows.append(row)
            print(f"        {row.get('status')}, wall {row['wall']:.1f} s, peak {row.get('peak_rss_gb', math.nan):.2f} GB"
                  + (f", objective {row['objective']:.6g}" if isinstance(row.get("objective"), (int, float)) else "")
                  + (f", {row['iterations']} it" if isinstance(row.get("iterations"), int) else "")
                  + (f"  ({row['note']})" if row.get("note") else ""), flush=True)
    total = time.time() - t_start

    ratios = ratio_rows(rows)
    print()
    print(f"chaosplan {_git_commit()[:10]}, {platform.node()}, {os.cpu_count()} cores, threads per child {args.threads}, "
          f"timeout {args.timeout:g} s, memory cap {args.max_gb:g} GB; total {total:.0f} s")
    print("times [s]: wall = child process start to result (imports, build, setup, solve, replays), cpu = the child's CPU time; "
          "build = NLP, start = the formulation's start (the guess's replays, other starts), setup = CasADi derivatives, "
          "solve = IPOPT (peers: their solver), plan (ratios) = build + start + setup + solve (peers: build + solve); GB = peak resident memory; "
          "~ = read from the progress log of a case stopped early or failed (setup: up to the first iteration); "
          "worst margin = the plan's replay (peers: their nodes; negative: violated); transcr = forward plans' max |q_NLP - q_replay| [rad] "
          "(Crocoddyl: its states against its torques' replay) and ok = within transcription.tolerance; x_f err = a peer's |x(t_f) - x_f| (its terminal penalty); sphere = least distance of the NLP's motion to the _obst cases' sphere [m] "
          "(negative on an obstacle-free row: the obstacle matters); pairs = collision pairs in the NLP / all : solves (--broad-phase); "
          "load = 1-min load average when the case started")
    if any(r.get("tool") == "crocoddyl" for r in rows):
        print("ratios: solve1% = chaosplan's solve time / the time the peer took to come within 1 % of its final objective")
    print()
    print(format_table(rows))
    if ratios:
        print()
        print(format_ratios(ratios))
    if args.json:
        args.json.write_text(json.dumps({
            "commit": _git_commit(), "host": platform.node(), "cores": os.cpu_count(), "threads": args.threads,
            "timeout": args.timeout, "max_gb": args.max_gb, "crocoddyl": peer_info, "total_time": total,
            "date": time.strftime("%Y-%m-%d %H:%M:%S"), "rows": rows, "ratios": ratios,
        }, indent=2, default=_json_default) + "\n")
        print(f"\nrows written to {args.json}")
    failed = [r["case"] for r in rows if r["tool"] == "chaosplan" and not r.get("success")]
    if failed:
        print(f"\nchaosplan cases that did not solve: {', '.join(failed)}")
    return 1 if failed and not args.allow_fail else 0


if __name__ == "__main__":
    sys.exit(main())
