"""Monte Carlo validation: the cost of a draw, where it goes, the batched integrator, and the speed-up on Dask workers.

    python scripts/benchmark_validation.py [--workers 1,2,4] [--speedup-plans forward,hybrid] [--quick]
                                           [--closed-loop] [--closed-loop-draws 1000]

1. Solves three bundled plans into a temporary folder (or ``--runs DIR``, kept):
   inverse (``pick_place_inverse_time``: ``pin.rnea`` along the one q(t)), forward
   (``pick_place_forward_effort``: DOP853 of ``pin.aba``) and hybrid
   (``double_pendulum_hybrid_power_deterministic``: DOP853 of the unactuated joint's
   equation from ``pin.crba`` and ``pin.nonLinearEffects``).
2. The cost of a draw of each, serially: replay and geometry (frame positions, coal
   distances), right-hand-side evaluations per draw and microseconds per evaluation.
3. Where a draw's time goes (cProfile of the replays of a few draws): the share of the
   Python right-hand side and, inside it, of Pinocchio, scipy's BSpline, numpy and the
   Python code itself.
4. The speed-up of ``validate_run`` on a LocalCluster of 1, 2 and 4 workers against the
   serial run (the wall time of the draws, and of the whole call with the cluster's
   start), each checked to give the serial statistics bit for bit. On a machine with
   fewer cores than workers the extra workers only share the cores: the script says so.
5. The batched integrator (``--integrator batch``, :mod:`chaosplan.integrate_batch`) against
   the adaptive one, serially, for the forward plan and, with ``--closed-loop``, the UR5 closed
   loop (``configs/ur5_closed_loop.yaml``, planned first: about 30 s): ms per draw,
   right-hand sides per draw and microseconds per right-hand side of each, the largest
   difference of the batched states from the adaptive ones on the checked draws, and whether
   every verdict is the same; then the whole validation of ``--closed-loop-draws`` draws with
   ``--jobs auto`` beside the run's planning time.
"""

from __future__ import annotations

import argparse
import cProfile
import dataclasses
import os
import pstats
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
PLANS = {
    "inverse": "pick_place_inverse_time",
    "forward": "pick_place_forward_effort",
    "hybrid": "double_pendulum_hybrid_power_deterministic",
}
DRAWS = {"inverse": 400, "forward": 100, "hybrid": 40}


def solve(runs: Path) -> dict[str, Path]:
    from chaosplan.run_writer import run_config

    out = {}
    for kind, name in PLANS.items():
        folder = runs / name
        if not (folder / "result.json").is_file():
            t0 = time.perf_counter()
            run_config(REPO / "configs" / f"{name}.yaml", folder, plots=False, html=False)
            print(f"  solved {name} in {time.perf_counter() - t0:.1f} s", flush=True)
        out[kind] = folder
    return out


def cost(folders: dict[str, Path], scale: float) -> dict[str, dict[str, float]]:
    from chaosplan.validation import validate_run

    print("\nCost of a draw (serial, this process, the adaptive integrator; the run's 401-point grid)")
    print(f"  {'plan':8s} {'draws':>6s} {'ms/draw':>8s} {'replay':>8s} {'geometry':>9s} {'rhs/draw':>9s} {'us/rhs':>7s}")
    out = {}
    for kind, folder in folders.items():
        n = max(10, int(DRAWS[kind] * scale))
        d = validate_run(folder, n, seed=0, integrator="adaptive").data
        rhs = d["replay"]["mean_rhs_evaluations"]
        per = {"ms": 1e3 * d["seconds_per_sample"], "replay": 1e3 * d["seconds_per_sample_replay"],
               "geometry": 1e3 * d["seconds_per_sample_geometry"], "rhs": rhs}
        us = 1e6 * d["seconds_per_sample_replay"] / rhs if rhs else float("nan")
        print(f"  {kind:8s} {n:6d} {per['ms']:8.2f} {per['replay']:8.2f} {per['geometry']:9.2f} {rhs:9.0f} {us:7.1f}")
        out[kind] = per
    return out


def _group(path: str, name: str) -> str:
    if "pinocchio" in name or "pinocchio" in path:
        return "Pinocchio (C++)"
    if "coal" in name or "coal" in path:
        return "coal (C++)"
    if "scipy/interpolate" in path or "_bspl" in name:
        return "scipy BSpline"
    if "scipy/integrate" in path:
        return "scipy DOP853 stepping (Python)"
    if "numpy" in path or "numpy" in name or name.startswith("<built-in method numpy") or "linalg" in path:
        return "numpy"
    if path.endswith(os.path.join("chaosplan", "integrate.py")) or path.endswith(os.path.join("chaosplan", "integrate_batch.py")):
        return "chaosplan RHS (Python + Pinocchio)"
    if "chaosplan" in path:
        return "chaosplan other (Python)"
    return "other (Python, builtins)"


def rhs_calls(st: pstats.Stats) -> int:
    return max((v[1] for (path, _, name), v in st.stats.items()
                if path.endswith(os.path.join("chaosplan", "integrate.py")) and name == "rhs"), default=0)


def _pinocchio_us(spec, kind: str) -> float:  # type: ignore[no-untyped-def]
    """Microseconds of the Pinocchio calls of one right-hand side: aba (forward), crba + nonLinearEffects (hybrid)."""
    import timeit

    import pinocchio as pin

    from chaosplan.validation import _setup

    scn, _ = _setup(spec)
    model = scn.inertia.model_at(np.array([d.mean for d in scn.inertia.distributions]))
    data = model.createData()
    q, v, tau = np.full(model.nq, 0.3), np.full(model.nv, 0.2), np.full(model.nv, 0.1)
    if kind == "forward":
        call = lambda: pin.aba(model, data, q, v, tau)  # noqa: E731
    else:
        call = lambda: (pin.crba(model, data, q), pin.nonLinearEffects(model, data, q, v))  # noqa: E731
    n = 20000
    return 1e6 * min(timeit.repeat(call, number=n, repeat=3)) / n


def profile(folders: dict[str, Path], kinds: list[str], n: int) -> None:
    from chaosplan.validation import load_run, replay_chunk, draw_chunks, _replay_spec, _report_frame, _setup

    for kind in kinds:
        run = load_run(folders[kind])
        # the adaptive replay, a draw at a time (what the profile's groups and rhs counts describe)
        spec = dataclasses.replace(_replay_spec(run, run.trajectories.t, _report_frame(run), 1e-10, 1e-10), integrator="adaptive")
        _setup(spec)  # the scenario is rebuilt once per process: not part of a draw's cost
        chunk = draw_chunks(n, 0, n)[0]
        prof = cProfile.Profile()
        t0 = time.perf_counter()
        prof.enable()
        replay_chunk(spec, chunk)
        prof.disable()
        wall = time.perf_counter() - t0
        st = pstats.Stats(prof)
        total = sum(v[2] for v in st.stats.values())
        groups: dict[str, float] = {}
        rhs_cum = 0.0
        for (path, _, name), (_, _, tt, ct, _) in st.stats.items():
            groups[_group(path, name)] = groups.get(_group(path, name), 0.0) + tt
            if path.endswith(os.path.join("chaosplan", "integrate.py")) and name == "rhs":
                rhs_cum = max(rhs_cum, ct)
        print(f"\nWhere a {kind} draw's time goes (cProfile of {n} draws, {1e3 * wall / n:.1f} ms per draw under the profiler)")
        print(f"  the right-hand side, with what it calls: {100 * rhs_cum / total:5.1f} % of the time")
        for g, tt in sorted(groups.items(), key=lambda kv: -kv[1]):
            print(f"  {g:38s} {100 * tt / total:5.1f} %")
        print(f"  (cProfile does not see Pinocchio's Boost.Python calls apart: their time is the caller's own; "
              f"timed alone: {_pinocchio_us(spec, kind):.1f} us per right-hand side of the {rhs_calls(st)} calls)")
        print("  the functions of most own time:")
        top = sorted(st.stats.items(), key=lambda kv: -kv[1][2])[:10]
        for (path, line, name), (_, nc, tt, _, _) in top:
            where = f"{Path(path).name}:{line}" if path != "~" else "builtin"
            print(f"    {100 * tt / total:5.1f} %  {nc:8d} calls  {name[:60]}  ({where})")


def speedup(folders: dict[str, Path], kinds: list[str], workers: list[int], scale: float) -> None:
    from chaosplan.distributed import open_engine
    from chaosplan.validation import validate_run

    cores = os.cpu_count() or 1
    print(f"\nSpeed-up on a LocalCluster (this machine: {cores} cores; "
          + ("workers beyond the cores share them" if max(workers) > cores else "one core per worker") + ")")
    print(f"  {'plan':8s} {'workers':>8s} {'draws s':>8s} {'speed-up':>9s} {'with start s':>13s} {'ms/draw':>8s}  identical")
    for kind in kinds:
        n = max(16, int(4 * DRAWS[kind] * scale))
        t0 = time.perf_counter()
        ref = validate_run(folders[kind], n, seed=1)
        total = time.perf_counter() - t0
        base = ref.data["seconds_draws"]
        print(f"  {kind:8s} {'serial':>8s} {base:8.2f} {1.0:9.2f} {total:13.2f} {1e3 * ref.data['seconds_per_sample']:8.2f}  -"
              f"   (load average {os.getloadavg()[0]:.2f})")
        for k in workers:
            t0 = time.perf_counter()
            with open_engine(workers=k) as engine:
                rep = validate_run(folders[kind], n, seed=1, engine=engine)
            total = time.perf_counter() - t0
            same = all(np.array_equal(ref.arrays[a], rep.arrays[a]) for a in ref.arrays)
            d = rep.data
            print(f"  {kind:8s} {k:8d} {d['seconds_draws']:8.2f} {base / d['seconds_draws']:9.2f} {total:13.2f} "
                  f"{1e3 * d['seconds_per_sample']:8.2f}  {'yes' if same else 'NO'}   (load average {os.getloadavg()[0]:.2f})",
                  flush=True)


def integrators(folders: dict[str, Path], n_by_kind: dict[str, int]) -> None:
    """The batched integrator against the adaptive one: the same draws, serially."""
    from chaosplan.validation import validate_run

    print("\nBatched against adaptive integration (serial, the same draws; load average "
          f"{os.getloadavg()[0]:.2f})")
    print(f"  {'plan':12s} {'draws':>6s} {'integrator':>10s} {'ms/draw':>8s} {'rhs/draw':>9s} {'us/rhs':>7s}  "
          "max |dq|, |dqdot| (checked draws)  verdicts")
    for kind, n in n_by_kind.items():
        if kind not in folders:
            continue
        reps = {}
        for integ in ("adaptive", "batch"):
            reps[integ] = rep = validate_run(folders[kind], n, seed=0, integrator=integ, jobs=1)
            d = rep.data
            rhs = d["replay"]["mean_rhs_evaluations"]
            b = d["replay"].get("batch") or {}
            diff = (f"{b['max_abs_diff']['q']:.1e}, {b['max_abs_diff']['qdot']:.1e}" if b.get("checks") else "-")
            print(f"  {kind:12s} {n:6d} {d['replay']['integrator']:>10s} {1e3 * d['seconds_per_sample']:8.2f} {rhs:9.0f} "
                  f"{1e6 * d['seconds_per_sample_replay'] / rhs:7.2f}  {diff:33s}", flush=True)

        def verdicts(r):  # type: ignore[no-untyped-def]
            c = r.data["constraints"]
            return {k: e["verdict"] for k, e in {**c["per_draw"], **c["statistical"]}.items()}

        same = verdicts(reps["batch"]) == verdicts(reps["adaptive"])
        print(f"  {kind:12s} every verdict the same: {'yes' if same else 'NO'} {verdicts(reps['batch'])}")


def closed_loop_pace(folder: Path, n: int, planning: float | None) -> None:
    """``chaosplan validate DIR --samples n`` as a process (jobs auto), beside the planning's process time."""
    import shutil
    import subprocess

    with tempfile.TemporaryDirectory(prefix="chaosplan-cl-") as tmp:
        copy = Path(tmp) / "cl"
        shutil.copytree(folder, copy)
        load = os.getloadavg()[0]
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "chaosplan", "validate", str(copy), "--samples", str(n), "--quiet"],
                              capture_output=True, text=True, check=False)
        wall = time.perf_counter() - t0
    plan_txt = f"; planning it took {planning:.1f} s (process)" if planning is not None else ""
    print(f"\nchaosplan validate --samples {n} of the UR5 closed loop: {wall:.1f} s (process, exit {proc.returncode}, "
          f"load average {load:.2f} before it){plan_txt}")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", type=Path, help="folder for the solved run folders (kept; reused when there)")
    p.add_argument("--workers", default="1,2,4", help="worker counts of the speed-up (default 1,2,4)")
    p.add_argument("--speedup-plans", default="forward,hybrid", help="plans timed on the workers (default forward,hybrid)")
    p.add_argument("--profile-draws", type=int, default=8, help="draws profiled per plan (default 8)")
    p.add_argument("--quick", action="store_true", help="a quarter of the draws (a smoke test of the script)")
    p.add_argument("--closed-loop", action="store_true",
                   help="also plan configs/ur5_closed_loop.yaml and compare the integrators on it (about 30 s more)")
    p.add_argument("--closed-loop-draws", type=int, default=1000, help="draws of the closed loop's whole validation (default 1000)")
    args = p.parse_args()
    scale = 0.25 if args.quick else 1.0
    workers = [int(w) for w in args.workers.split(",") if w.strip()]
    kinds = [k.strip() for k in args.speedup_plans.split(",") if k.strip()]
    unknown = [k for k in kinds if k not in PLANS]
    if unknown:
        p.error(f"--speedup-plans: unknown plan(s) {unknown}; choose from {', '.join(PLANS)}")
    from chaosplan.distributed import dask_available

    print(f"chaosplan validation benchmark: {os.cpu_count()} cores, Python {sys.version.split()[0]}; "
          f"load average before it {os.getloadavg()[0]:.2f} (another process on the cores makes every time here larger)")
    with tempfile.TemporaryDirectory(prefix="chaosplan-bench-") as tmp:
        runs = args.runs or Path(tmp)
        folders = solve(runs)
        planning = None
        if args.closed_loop:
            import subprocess

            cl = runs / "ur5_closed_loop"
            if not (cl / "result.json").is_file():
                t0 = time.perf_counter()
                subprocess.run([sys.executable, "-m", "chaosplan", "run", str(REPO / "configs" / "ur5_closed_loop.yaml"),
                                "--out", str(cl), "--no-html"], check=True, capture_output=True)
                planning = time.perf_counter() - t0
                print(f"  planned ur5_closed_loop in {planning:.1f} s (process)", flush=True)
            folders["closed_loop"] = cl
        cost({k: v for k, v in folders.items() if k in PLANS}, scale)
        profile(folders, ["forward", "hybrid"], args.profile_draws)
        integrators(folders, {"forward": max(16, int(DRAWS["forward"] * scale)),
                              "closed_loop": max(16, int(64 * scale))})
        if args.closed_loop:
            closed_loop_pace(folders["closed_loop"], args.closed_loop_draws, planning)
        if not dask_available():
            print('\nNo speed-up measured: dask.distributed is not installed (pip install "chaosplan[distributed]")')
            return 0
        speedup(folders, kinds, workers, scale)
    return 0


if __name__ == "__main__":
    sys.exit(main())
