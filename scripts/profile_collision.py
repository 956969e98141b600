"""CPU of the signed-distance callbacks in a real solve, and a replay of their inputs.

Two modes:

``run CONFIG --out DIR [--record FILE]``
    ``chaosplan run CONFIG --out DIR --no-plots --no-html --quiet`` with the three
    callbacks of :class:`chaosplan.collision.SignedDistance` (distances, their
    Jacobian, the multiplier-weighted curvature) timed by ``time.process_time``: the
    calls, CPU per call and in all, beside the run's CPU, IPOPT's iterations and t_f.
    ``--record`` keeps every callback input (npz) for ``replay``.

``replay FILE CONFIG [--reference MODULE_FILE] [--repeat R]``
    Evaluates the recorded inputs again with the evaluator the config builds (the code
    on ``sys.path``) and prints the CPU per call; with ``--reference`` (a copy of an
    older ``collision.py``) it evaluates them with that one too and prints the largest
    differences (distances absolute, gradients and curvature relative to the largest
    entry of each output).

The load of the machine (``os.getloadavg``) is printed with every figure. Run with the ``chaosplan`` to measure
on the path: ``PYTHONPATH=src python scripts/profile_collision.py run CONFIG --out DIR``.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import sys
import time
from pathlib import Path

import numpy as np


def _load() -> str:
    return "load %.2f %.2f %.2f" % os.getloadavg()


def _instrument(record: list | None) -> dict:
    """Wrap the callbacks' evaluation (``eval`` or, where they use it, ``eval_buffer``) with a CPU timer (and a
    recorder of their inputs)."""
    import casadi as ca

    from chaosplan import collision

    stats: dict[str, list[float]] = {"d": [], "jac": [], "hess": []}
    for cls, key in ((collision._DistanceCallback, "d"), (collision._DistanceJacobianCallback, "jac"),
                     (collision._DistanceHessianCallback, "hess")):
        buffered = getattr(cls, "has_eval_buffer", ca.Callback.has_eval_buffer) is not ca.Callback.has_eval_buffer
        name = "eval_buffer" if buffered else "eval"
        original = getattr(cls, name)

        def timed(self, *args, _original=original, _key=key, _buffered=buffered):
            if record is not None:
                inputs = [self.sparsity_in(i) for i in range(self.n_in())]
                arrays = ([np.frombuffer(a, dtype=np.float64).reshape(sp.size2(), sp.size1()).T.copy() for a, sp in zip(args[0], inputs)]
                          if _buffered else [np.asarray(a.full()) for a in args[0]])
                record.append((_key, arrays))
            t0 = time.process_time()
            out = _original(self, *args)
            stats[_key].append(time.process_time() - t0)
            return out

        setattr(cls, name, timed)
    return stats


def run(args: argparse.Namespace) -> None:
    from chaosplan import cli

    record: list | None = [] if args.record else None
    stats = _instrument(record)
    t0, w0 = time.process_time(), time.perf_counter()
    status = cli.main(["run", args.config, "--out", args.out, "--no-plots", "--no-html", "--quiet"])
    cpu, wall = time.process_time() - t0, time.perf_counter() - w0
    result = json.loads((Path(args.out) / "result.json").read_text()) if status == 0 else {}
    print(f"{args.config}: status {status}, iterations {result.get('iterations')}, t_f {result.get('t_f')!r}")
    print(f"  run CPU {cpu:.2f} s, wall {wall:.2f} s, solve_time {result.get('solve_time', float('nan')):.2f} s ({_load()})")
    total = 0.0
    for key, times in stats.items():
        if times:
            total += sum(times)
            print(f"  {key:5s}: {len(times):4d} calls, {1e3 * np.mean(times):7.2f} ms CPU a call, {sum(times):6.2f} s in all")
    print(f"  callbacks: {total:.2f} s CPU = {100 * total / cpu:.1f} % of the run")
    if record is not None:
        flat = {f"{i}_{key}_{j}": a for i, (key, call) in enumerate(record) for j, a in enumerate(call)}
        np.savez_compressed(args.record, **flat)


def _evaluator(config: str, collision_module):
    """The SignedDistance the config's collision constraint uses, rebuilt with ``collision_module``'s class."""
    from chaosplan.api import load_scenario

    sd = load_scenario(config).distance
    if collision_module is None:
        return sd
    obstacles = [collision_module.Obstacle(**vars(ob)) for ob in sd.obstacles]
    return collision_module.SignedDistance(sd._model, sd._geom_model, obstacles, sd.robot_geometries,
                                           self_pairs=sd.self_pairs)


def _replay_calls(sd, calls: list, repeat: int) -> tuple[list, dict]:
    """Outputs of every recorded call, evaluated by ``sd`` in the recorded order (its cache as in the solve), and the
    CPU per call of each kind (the least of ``repeat`` passes)."""
    import casadi as ca

    cpu: dict[str, float] = {}
    for _ in range(repeat):
        sd = sd.subset(range(sd.n_pairs))  # fresh coal solvers (they warm-start from their last query), caches, callbacks
        results, spent = [], {}
        for key, arg in calls:
            n_nodes = arg[0].shape[1]
            if key == "hess":
                fn = sd.lagrangian_hessian_function(n_nodes)
            else:
                fn = sd.casadi_function(n_nodes)
                fn = fn if key == "d" else sd._callbacks[n_nodes][1]
            t0 = time.process_time()
            out = fn(*arg)
            spent.setdefault(key, []).append(time.process_time() - t0)
            results.append(ca.DM(out).full())
        for key, times in spent.items():
            cpu[key] = min(cpu.get(key, np.inf), float(np.mean(times)))
    return results, cpu


def replay(args: argparse.Namespace) -> None:
    data = np.load(args.file)
    parts = sorted((tuple(name.split("_")) for name in data.files), key=lambda p: (int(p[0]), int(p[2])))
    calls: list = []
    for i, key, j in parts:
        if int(i) == len(calls):
            calls.append((key, []))
        calls[int(i)][1].append(data[f"{i}_{key}_{j}"])
    counts = {key: sum(1 for k, _ in calls if k == key) for key in ("d", "jac", "hess")}
    sd = _evaluator(args.config, None)
    outs, cpu = _replay_calls(sd, calls, args.repeat)
    print(f"{args.config}: {sd.n_pairs} pairs ({_load()})")
    for key in cpu:
        print(f"  {key:5s}: {counts[key]:4d} calls, {1e3 * cpu[key]:7.3f} ms CPU a call (current), "
              f"{counts[key] * cpu[key]:.3f} s in all")
    if args.reference:
        spec = importlib.util.spec_from_file_location("collision_reference", args.reference)
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module  # dataclasses look their module up
        spec.loader.exec_module(module)
        ref_outs, ref_cpu = _replay_calls(_evaluator(args.config, module), calls, args.repeat)
        for key in cpu:
            pairs = [(a, b) for (k, _), a, b in zip(calls, outs, ref_outs) if k == key]
            diff = max(np.max(np.abs(a - b)) / (1.0 if key == "d" else max(np.max(np.abs(b)), 1e-300)) for a, b in pairs)
            kind = "absolute" if key == "d" else "relative"
            print(f"  {key:5s}: reference {1e3 * ref_cpu[key]:7.3f} ms CPU a call, {counts[key] * ref_cpu[key]:.3f} s in all; "
                  f"largest {kind} difference {diff:.3g}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="mode", required=True)
    p = sub.add_parser("run")
    p.add_argument("config")
    p.add_argument("--out", required=True)
    p.add_argument("--record")
    p = sub.add_parser("replay")
    p.add_argument("file")
    p.add_argument("config")
    p.add_argument("--reference")
    p.add_argument("--repeat", type=int, default=1)
    args = parser.parse_args(argv)
    (run if args.mode == "run" else replay)(args)


if __name__ == "__main__":
    main()
