"""Record (or check) the plan of every bundled config: objective, t_f and IPOPT status.

The structural refactor of issue 9 must leave every plan as it was. This script
solves each config in ``configs/`` and writes ``tests/data/reference_plans.json``
(``--write``), or compares against it (default) and exits non-zero where a plan
moved by more than 1e-6 relative in objective or t_f (the refined plan's and the first
solve's, before the dense grid's back-offs), or changed status.

    python scripts/record_reference.py [--write] [CONFIG ...]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "tests" / "data" / "reference_plans.json"
RTOL = 1e-6


def solve(path: Path) -> dict:
    from chaosplan.config import load_config
    from chaosplan.runner import run_scenario
    from chaosplan.scenario import build_scenario

    cfg, base = load_config(path)
    t0 = time.perf_counter()
    res = run_scenario(build_scenario(cfg, base), n_grid=51)
    r = res.result
    first = r["refinement"]["history"][0]  # the first solve, before the dense grid's back-offs
    return {"objective": r["objective"]["value"], "t_f": r["t_f"], "status": r["status"],
            "iterations": r["iterations"], "wall_time": time.perf_counter() - t0,
            "first_objective": first["objective"], "first_t_f": first["t_f"],
            "refinement_rounds": r["refinement"]["rounds"], "node_doublings": r["refinement"]["node_doublings"]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("configs", nargs="*", type=Path)
    ap.add_argument("--write", action="store_true", help="record instead of comparing")
    args = ap.parse_args(argv)
    paths = args.configs or sorted((ROOT / "configs").glob("*.yaml"))
    ref = json.loads(REFERENCE.read_text()) if REFERENCE.exists() else {}
    bad = 0
    for path in paths:
        got = solve(path)
        name = path.stem
        print(f"{name}: {got['status']} objective {got['objective']:.10g} t_f {got['t_f']:.10g} "
              f"({got['iterations']} it, {got['wall_time']:.1f} s; first solve objective {got['first_objective']:.10g} "
              f"t_f {got['first_t_f']:.10g}, {got['refinement_rounds']} refinement rounds)", flush=True)
        want = ref.get(name)
        if want is None:
            print("  not in the reference" + (": recorded" if args.write else ""))
            bad += 0 if args.write else 1
        else:
            # A reference recorded before the dense-grid refinement holds the first solve's plan as objective and t_f
            pairs = [(k, k) for k in ("objective", "t_f", "first_objective", "first_t_f") if k in want]
            if "first_t_f" not in want:
                pairs = [("first_objective", "objective"), ("first_t_f", "t_f")]
            for key, ref_key in pairs:
                if abs(got[key] - want[ref_key]) > RTOL * max(1.0, abs(want[ref_key])):
                    print(f"  {key} moved: {want[ref_key]:.10g} -> {got[key]:.10g}")
                    bad += 0 if args.write else 1
            if got["status"] != want["status"]:
                print(f"  status changed: {want['status']} -> {got['status']}")
                bad += 0 if args.write else 1
        if args.write:
            ref[name] = got
            REFERENCE.write_text(json.dumps(ref, indent=1, sort_keys=True) + "\n")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
