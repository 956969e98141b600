#!/usr/bin/env python
r"""Many-problem benchmark: chaosplan beside Drake's KinematicTrajectoryOptimization on seeded arm problems.

In the manner of the motion-planning benchmarks (MotionBenchMaker, OMPL's planner arena): for
each arm (``--arms``, default the Panda, the UR5 and the xArm7, which no bundled config uses),
``--problems`` seeded problems (30; ``--quick``: 5), each a time-optimal move planned

* ``uncertain``: the payload at the hand of uniform mass (``chaosplan init``'s sizing), gPC order 2
  on 3 points; success = ``chaosplan run`` exits 0 and ``chaosplan validate --samples 300`` exits 0;
* ``deterministic``: the same move for the payload's mean mass, known; success = ``chaosplan run``
  exits 0 (its own checks, between the nodes too: there is no distribution to validate over);
* by Drake (``scripts/drake_kto.py``, SNOPT; ``--drake-solver``) on the deterministic twin, when
  ``pydrake`` imports (``pip install drake``: a benchmark extra, never a chaosplan dependency);
  success = SNOPT's success.

A problem (``make_problem``): ``chaosplan init``'s seeded start and goal (inside the joint limits
less 10 %, clear of self-collision, above the floor, at most half an effort limit against gravity),
its sphere on the hand's straight path (the joint-space line passes through it, the ends clear of
it) and 0 to 2 more obstacles (spheres or boxes) on the same path at a quarter and three quarters
of the way, each kept only where both ends stay 2 cm clear of it; the floor half-space on the hand
and the wrist. Gripper fingers locked at 0 (Drake's URDF has them fixed there).

Both deterministic plans (chaosplan's and Drake's) are measured by the same code on one fine grid
(``--grid`` points over each plan's [0, t_f]): the torques by Pinocchio's RNEA on chaosplan's model
(payload included), the distances by coal (chaosplan's ``SignedDistance``, meshes as convex hulls,
as both planners take them) and the half-spaces; ``torque_margin`` [N m] is the least
``limit - |tau|``, ``distance_margin`` [m] the least distance less the collision margin,
``half_space_margin`` [m]: negative numbers are broken constraints between (or at) the nodes.

Every run is a child process (its wall time is ``process_s``: imports, build, solve, checks and
writing; its peak resident memory by ``wait4``); ``solve_s`` is the solver's time as the tool
reports it (chaosplan's ``result.json`` ``solve_time``: IPOPT with its evaluations). ``--cache
empty`` (the default) gives each chaosplan run an empty kernel cache (``CHAOSPLAN_CACHE``), as a
new user has; ``--cache warm`` one shared folder filled by a ``solver.compile: on`` run of each
robot first (its build time is not counted).

``--json FILE`` writes a JSON list (rewritten after each problem), one row per problem and tool:
``tool`` (chaosplan, drake_snopt), ``arm``, ``mode``, ``problem``, ``seed``, ``success``, ``exit`` (chaosplan run's exit status; Drake's solver
status), ``validate_exit``, ``solve_s``, ``process_s``, ``validate_s``, ``iterations`` (IPOPT's; SNOPT's
are not reported by the pip wheel: ``evaluations`` of the cost instead), ``t_f``, ``peak_mb``,
``n_obstacles``, ``torque_margin``, ``torque_ratio`` (max |tau| / limit), ``distance_margin``,
``half_space_margin`` (deterministic plans) and ``error`` (the last line a failed run printed).

Usage: python scripts/benchmark_problems.py [--quick] [--arms panda,ur5,xarm7] [--problems N]
       [--json FILE] [--out DIR] [--cache empty|warm] [--no-drake] [--timeout S]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[1]
DRAKE = REPO / "scripts" / "drake_kto.py"

#: The arms: robot name and the joints locked at 0 (the Panda's fingers).
ARMS: dict[str, tuple[str, dict[str, float]]] = {
    "panda": ("erd:panda", {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}),
    "ur5": ("erd:ur5", {}),
    "xarm7": ("erd:xarm7", {}),
}
EXTRA_FRACTIONS = (0.25, 0.75)  # where on the hand's straight path the further obstacles stand
END_CLEARANCE = 0.02  # [m] beyond the collision margin: both ends this clear of every obstacle
SEED_STRIDE = 1000  # problem k of an arm draws with seed k, then k + 1000, ... until init finds a sphere in the way


@dataclass
class Problem:
    arm: str
    index: int
    seed: int
    uncertain: dict[str, Any]
    deterministic: dict[str, Any]

    @property
    def name(self) -> str:
        return f"{self.arm}-{self.index:02d}"


def _extra_obstacles(cfg: dict[str, Any], rng: np.random.Generator) -> list[dict[str, Any]]:
    """0 to 2 spheres or boxes on the hand's straight path, both ends clear of each (see the module's docstring)."""
    import pinocchio as pin

    from chaosplan.api import load_scenario
    from chaosplan.collision import SignedDistance, obstacles_from_config

    scn = load_scenario(cfg)
    model, data = scn.robot.model, scn.robot.model.createData()
    frame = model.getFrameId(cfg["uncertainty"]["parameters"][0]["frame"])
    r0 = float(cfg["constraints"]["obstacles"][0]["radius"])
    floor = float(cfg["constraints"]["half_spaces"][0]["offset"])
    margin = float(cfg["constraints"]["collision"]["margin"])
    q0, qf = np.array(cfg["task"]["q0"]), np.array(cfg["task"]["qf"])
    out: list[dict[str, Any]] = []
    for k, frac in enumerate(EXTRA_FRACTIONS[: int(rng.integers(0, 3))]):
        pin.framesForwardKinematics(model, data, q0 + frac * (qf - q0))
        c = np.round(data.oMf[frame].translation, 3).tolist()
        box = bool(rng.random() < 0.5)
        for r in (r0, 0.75 * r0, 0.5 * r0):
            r = float(f"{r:.2g}")
            o = ({"name": f"box{k}", "shape": "box", "size": [2 * r] * 3, "position": c} if box
                 else {"name": f"sphere{k}", "shape": "sphere", "radius": r, "position": c})
            if c[2] - r < floor + END_CLEARANCE:
                continue
            sd = SignedDistance(model, scn.robot.collision_model, obstacles_from_config([o]))
            if min(float(np.min(sd.distances(q))) for q in (q0, qf)) >= margin + END_CLEARANCE:
                out.append(o)
                break
    return out


def deterministic_twin(cfg: dict[str, Any]) -> dict[str, Any]:
    """The same move for the payload's mean mass, known: no distribution, no gPC."""
    det = json.loads(json.dumps(cfg))
    p = det.pop("uncertainty")["parameters"][0]
    det.pop("gpc", None)
    det["mode"] = "deterministic"
    det["name"] = cfg["name"] + "_deterministic"
    det["robot"]["payloads"] = [{"frame": p["frame"], "mass": p["distribution"]["mean"]}]
    return det


def make_problem(arm: str, index: int) -> Problem:
    """Problem ``index`` of ``arm``: init's seeded start, goal, payload, floor and sphere in the way, and 0-2 obstacles more."""
    from chaosplan.errors import RobotError
    from chaosplan.starter import make_starter

    robot, locked = ARMS[arm]
    for attempt in range(20):
        seed = index + SEED_STRIDE * attempt
        try:
            s = make_starter(robot, "uncertain", locked_joints=locked or None, seed=seed, obstacle="in-the-way")
        except RobotError:
            continue
        if s.sphere is None:
            continue
        cfg = yaml.safe_load(s.text)
        cfg["name"] = f"{arm}_{index:02d}"
        if not locked:
            cfg["robot"].pop("locked_joints", None)
        cfg["constraints"]["obstacles"] += _extra_obstacles(cfg, np.random.default_rng(seed))
        return Problem(arm, index, seed, cfg, deterministic_twin(cfg))
    raise SystemExit(f"benchmark: no problem {index} for {arm} in 20 seeds")


# ---------------------------------------------------------------------------- child processes


def _hwm_mb(pid: int) -> float:
    """The process's resident high-water mark [MB] (``VmHWM``: its own, from its exec; 0 once it is gone)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return 0.0


def run_child(cmd: list[str], env: dict[str, str], timeout: float, log: Path) -> tuple[int, float, float]:
    """Run ``cmd`` with its output in ``log``: (exit status, or -9 when stopped at ``timeout``; wall s; peak MB).

    The peak is read from ``/proc`` while the child runs: ``wait4``'s ``ru_maxrss`` counts the parent's memory
    the child had before its exec."""
    t0 = time.perf_counter()
    peak = 0.0
    with open(log, "w") as fh:
        p = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, env=env)
        while p.poll() is None:
            peak = max(peak, _hwm_mb(p.pid))
            if time.perf_counter() - t0 > timeout:
                p.kill()
                p.wait()
                return -9, time.perf_counter() - t0, peak
            time.sleep(0.02)
    return p.returncode, time.perf_counter() - t0, peak


def _last_line(log: Path) -> str:
    lines = [x for x in log.read_text(errors="replace").splitlines() if x.strip() and not x.lstrip().startswith("iter ")]
    return lines[-1].strip()[:300] if lines else ""


def _env(cache: Path) -> dict[str, str]:
    env = dict(os.environ, OMP_NUM_THREADS="1", CHAOSPLAN_CACHE=str(cache), MPLBACKEND="Agg")
    env.pop("DISPLAY", None)
    return env


def run_chaosplan(pb: Problem, mode: str, work: Path, cache: str, timeout: float) -> tuple[dict[str, Any], Path]:
    cfg = pb.uncertain if mode == "uncertain" else pb.deterministic
    folder = work / pb.arm / f"{pb.index:02d}_{mode}"
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    (folder / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    cache_dir = work / "cache_warm" if cache == "warm" else Path(tempfile.mkdtemp(prefix="kernels_", dir=work))
    run = folder / "run"
    rc, wall, peak = run_child([sys.executable, "-m", "chaosplan", "run", str(folder / "config.yaml"), "--out", str(run)],
                               _env(cache_dir), timeout, folder / "run.log")
    row: dict[str, Any] = dict(tool="chaosplan", arm=pb.arm, mode=mode, problem=pb.name, seed=pb.seed, exit=rc, process_s=wall,
                               peak_mb=peak, n_obstacles=len(cfg["constraints"]["obstacles"]), cache=cache)
    res = run / "result.json"
    if res.is_file():
        r = json.loads(res.read_text())
        row.update(solve_s=r.get("solve_time"), iterations=r.get("iterations"), t_f=r.get("t_f"), status=r.get("status"))
    if rc != 0:
        row["error"] = _last_line(folder / "run.log")
    row["validate_exit"] = None
    if mode == "uncertain" and rc == 0:
        vrc, vwall, _ = run_child([sys.executable, "-m", "chaosplan", "validate", str(run), "--samples", "300"],
                                  _env(cache_dir), timeout, folder / "validate.log")
        row.update(validate_exit=vrc, validate_s=vwall)
        if vrc != 0:
            row["error"] = _last_line(folder / "validate.log")
    row["success"] = rc == 0 and (mode == "deterministic" or row["validate_exit"] == 0)
    if cache == "empty":
        shutil.rmtree(cache_dir, ignore_errors=True)
    return row, run


def drake_spec(cfg: dict[str, Any]) -> dict[str, Any]:
    from chaosplan.robot import erd_share_dir, resolve_robot

    urdf, _ = resolve_robot(cfg["robot"]["urdf"])
    c, tr, tf = cfg["constraints"], cfg["trajectory"], cfg["task"]["t_f"]
    return dict(urdf=str(urdf), package_root=str(Path(erd_share_dir()) / "example-robot-data"),
                locked=cfg["robot"].get("locked_joints", {}), payloads=[[p["frame"], p["mass"]] for p in cfg["robot"]["payloads"]],
                q0=cfg["task"]["q0"], qf=cfg["task"]["qf"], t_f=dict(initial=tf["initial"], lower=tf["lower"], upper=tf["upper"]),
                degree=tr["degree"], n_ctrl=tr["n_ctrl"], n_nodes=tr["n_nodes"], obstacles=c["obstacles"],
                margin=c["collision"]["margin"], half_spaces=c["half_spaces"])


def run_drake(pb: Problem, work: Path, solver: str, timeout: float, grid: int) -> tuple[dict[str, Any], dict[str, Any] | None]:
    folder = work / pb.arm / f"{pb.index:02d}_drake"
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "spec.json").write_text(json.dumps(drake_spec(pb.deterministic)))
    out = folder / "row.json"
    out.unlink(missing_ok=True)
    rc, wall, peak = run_child([sys.executable, str(DRAKE), str(folder / "spec.json"), "--out", str(out), "--solver", solver,
                                "--grid", str(grid)], dict(os.environ, OMP_NUM_THREADS="1"), timeout, folder / "drake.log")
    row: dict[str, Any] = dict(tool=f"drake_{solver}", arm=pb.arm, mode="deterministic", problem=pb.name, seed=pb.seed,
                               process_s=wall, peak_mb=peak, n_obstacles=len(pb.deterministic["constraints"]["obstacles"]),
                               validate_exit=None)
    if rc != 0 or not out.is_file():
        row.update(success=False, exit=rc, error=_last_line(folder / "drake.log"))
        return row, None
    r = json.loads(out.read_text())
    row.update({k: r[k] for k in ("success", "solve_s", "t_f", "iterations", "evaluations", "num_vars")}, exit=r["status"])
    return row, r


# ---------------------------------------------------------------------------- one fine grid for both plans


def fine_margins(scn: Any, t: np.ndarray, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> dict[str, float]:
    """Torque, distance and half-space margins of a plan on a grid, by Pinocchio and coal (see the docstring)."""
    import pinocchio as pin

    from chaosplan.dynamics.casadi_model import model_with_parameters

    model = model_with_parameters(scn.robot.model, scn.pi_nominal)  # the payload is in the parameters, not the URDF's model
    data = model.createData()
    tau = np.array([pin.rnea(model, data, qi, vi, ai) for qi, vi, ai in zip(q, v, a)])
    over = np.minimum(scn.tau_upper - tau, tau - scn.tau_lower)
    out = dict(torque_margin=float(over.min()), torque_ratio=float(np.max(np.abs(tau) / np.maximum(np.abs(scn.tau_upper), 1e-12))))
    margin = float(scn.config.constraints.collision.margin)
    out["distance_margin"] = (float(min(np.min(scn.distance.distances(qi)) for qi in q)) - margin
                              if scn.distance is not None else math.inf)
    hmin = math.inf
    for h in scn.config.constraints.half_spaces:
        n = np.asarray(h.normal, float) / np.linalg.norm(h.normal)
        ids = [model.getFrameId(f) for f in h.frames]
        for qi in q:
            pin.framesForwardKinematics(model, data, qi)
            hmin = min(hmin, min(float(n @ data.oMf[i].translation - h.offset) for i in ids))
    out["half_space_margin"] = hmin
    return out


def chaosplan_grid(run: Path, n: int) -> tuple[np.ndarray, ...]:
    from chaosplan.plan import Plan

    plan = Plan.load(run / "plan.json")
    t = np.linspace(0.0, plan.t_f, n)
    return t, plan.evaluate(t, 0), plan.evaluate(t, 1), plan.evaluate(t, 2)


def drake_grid(r: dict[str, Any], joint_names: list[str]) -> tuple[np.ndarray, ...]:
    """Drake's grid in Pinocchio's joint order (by name)."""
    idx = [r["joint_names"].index(j) for j in joint_names]
    return (np.array(r["t"]),) + tuple(np.array(r[k])[:, idx] for k in ("q", "v", "a"))


# ---------------------------------------------------------------------------- summary


def _pct(xs: list[float], p: float) -> float | None:
    xs = [x for x in xs if x is not None]
    return float(np.percentile(xs, p)) if xs else None


def _f(x: Any, fmt: str = ".2f") -> str:
    return "-" if x is None else format(x, fmt)


def summary(rows: list[dict[str, Any]]) -> str:
    """Per arm, mode and tool: success rate, median / p90 of solve and process time, iterations, peak memory;
    then chaosplan's medians over Drake's on the problems both solved."""
    L = [f"{'arm':7} {'mode':13} {'tool':12} {'success':>9} {'solve med':>9} {'p90':>7} {'process med':>11} {'p90':>7}"
         f" {'iter med':>8} {'peak MB':>8} {'t_f med':>8} {'tau margin min':>14} {'dist margin min':>15}"]
    keys = sorted({(r["arm"], r["mode"], r["tool"]) for r in rows}, key=lambda k: (k[0], k[1] != "uncertain", k[2]))
    for arm, mode, tool in keys:
        g = [r for r in rows if (r["arm"], r["mode"], r["tool"]) == (arm, mode, tool)]
        ok = [r for r in g if r["success"]]
        tm = [r.get("torque_margin") for r in g if r.get("torque_margin") is not None]
        dm = [r.get("distance_margin") for r in g if r.get("distance_margin") is not None]
        L.append(f"{arm:7} {mode:13} {tool:12} {len(ok):>3}/{len(g):<3}{100 * len(ok) / len(g):>3.0f}%"
                 f" {_f(_pct([r.get('solve_s') for r in ok], 50)):>9} {_f(_pct([r.get('solve_s') for r in ok], 90)):>7}"
                 f" {_f(_pct([r['process_s'] for r in ok], 50)):>11} {_f(_pct([r['process_s'] for r in ok], 90)):>7}"
                 f" {_f(_pct([r.get('iterations') for r in ok], 50), '.0f'):>8} {_f(_pct([r['peak_mb'] for r in g], 50), '.0f'):>8}"
                 f" {_f(_pct([r.get('t_f') for r in ok], 50), '.3f'):>8} {_f(min(tm) if tm else None, '.3f'):>14}"
                 f" {_f(min(dm) if dm else None, '.4f'):>15}")
    L.append("")
    L.append("ratios (chaosplan / drake, medians over the problems both solved):")
    drake = {(r["arm"], r["problem"]): r for r in rows if r["tool"].startswith("drake") and r["success"]}
    for arm, mode, tool in keys:
        if tool != "chaosplan":
            continue
        pairs = [(r, drake[(arm, r["problem"])]) for r in rows
                 if (r["arm"], r["mode"], r["tool"]) == (arm, mode, tool) and r["success"] and (arm, r["problem"]) in drake]
        if not pairs:
            continue
        ratio = {k: float(np.median([c[k] / d[k] for c, d in pairs])) for k in ("solve_s", "process_s", "t_f")}
        L.append(f"  {arm:7} {mode:13} on {len(pairs):2} problems: solve x{ratio['solve_s']:.2f}, process x{ratio['process_s']:.2f},"
                 f" t_f x{ratio['t_f']:.4f}")
    return "\n".join(L)


def machine() -> str:
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return f"{platform.machine()}, {os.cpu_count()} cores, load {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}, Python {platform.python_version()}"


def _has_drake() -> bool:
    return subprocess.run([sys.executable, "-c", "import pydrake"], capture_output=True).returncode == 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="5 problems an arm")
    ap.add_argument("--problems", type=int, default=30)
    ap.add_argument("--arms", default=",".join(ARMS))
    ap.add_argument("--json", default=None, help="write one row per problem and tool to this file")
    ap.add_argument("--out", default=None, help="keep the run folders here (default: a temporary folder, removed)")
    ap.add_argument("--cache", choices=["empty", "warm"], default="empty")
    ap.add_argument("--no-drake", action="store_true")
    ap.add_argument("--drake-solver", choices=["snopt", "ipopt"], default="snopt")
    ap.add_argument("--modes", default="uncertain,deterministic")
    ap.add_argument("--timeout", type=float, default=600.0, help="per run [s]")
    ap.add_argument("--grid", type=int, default=1001, help="fine-grid points of the margin check")
    a = ap.parse_args(argv)
    arms = [x for x in a.arms.split(",") if x]
    for x in arms:
        if x not in ARMS:
            ap.error(f"--arms: {x!r} is not one of {', '.join(ARMS)}")
    modes = [m for m in a.modes.split(",") if m]
    n = 5 if a.quick else a.problems
    drake = not a.no_drake and _has_drake()
    if not a.no_drake and not drake:
        print("benchmark: pydrake does not import (pip install drake): Drake's rows are left out", file=sys.stderr)
    work = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="chaosplan_problems_"))
    work.mkdir(parents=True, exist_ok=True)
    print(f"benchmark_problems: {', '.join(arms)}, {n} problems each, modes {', '.join(modes)}, cache {a.cache},"
          f" peer {'drake ' + a.drake_solver if drake else 'none'}; {machine()}", flush=True)
    from chaosplan.api import load_scenario

    rows: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    for arm in arms:
        if a.cache == "warm":
            warm_cache(make_problem(arm, 0), work, a.timeout)
        for k in range(n):
            pb = make_problem(arm, k)
            scn = load_scenario(pb.deterministic)
            for mode in modes:
                row, run = run_chaosplan(pb, mode, work, a.cache, a.timeout)
                if mode == "deterministic" and row["exit"] in (0, 7) and (run / "plan.json").is_file():
                    row.update(fine_margins(scn, *chaosplan_grid(run, a.grid)))
                rows.append(row)
                print(_line(row), flush=True)
            if drake:
                row, r = run_drake(pb, work, a.drake_solver, a.timeout, a.grid)
                if r is not None:
                    row.update(fine_margins(scn, *drake_grid(r, scn.robot.joint_names)))
                rows.append(row)
                print(_line(row), flush=True)
            if a.json:
                Path(a.json).write_text(json.dumps(rows, indent=1, default=float))
    print(f"\n{summary(rows)}\n\n{len(rows)} runs in {time.perf_counter() - t0:.0f} s; {machine()}")
    if not a.out:
        shutil.rmtree(work, ignore_errors=True)
    return 0


def warm_cache(pb: Problem, work: Path, timeout: float) -> None:
    """Fill the shared kernel cache: each mode of the robot's first problem planned once with ``solver.compile: on``."""
    for cfg in (pb.uncertain, pb.deterministic):
        c = json.loads(json.dumps(cfg))
        c.setdefault("solver", {})["compile"] = "on"
        c["solver"]["max_iter"] = 1
        folder = work / "warm" / pb.arm / c["name"]
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "config.yaml").write_text(yaml.safe_dump(c, sort_keys=False))
        run_child([sys.executable, "-m", "chaosplan", "run", str(folder / "config.yaml"), "--out", str(folder / "run")],
                  _env(work / "cache_warm"), timeout, folder / "run.log")


def _line(r: dict[str, Any]) -> str:
    extra = "".join(f" {k}={_f(r.get(k), '.4f')}" for k in ("torque_margin", "distance_margin") if k in r)
    return (f"  {r['problem']:9} {r['mode']:13} {r['tool']:12} {'ok  ' if r['success'] else 'FAIL'} exit={r.get('exit')}"
            f" solve={_f(r.get('solve_s'))} s process={_f(r['process_s'])} s it={r.get('iterations')} t_f={_f(r.get('t_f'), '.4f')}"
            f" peak={r['peak_mb']:.0f} MB{extra}" + (f"  [{r['error']}]" if r.get("error") and not r["success"] else ""))


if __name__ == "__main__":
    sys.exit(main())
