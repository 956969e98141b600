"""Closed-loop arm plans: build, setup and solve time, iterations and peak memory, on this machine.

Runs ``configs/ur5_closed_loop.yaml`` (and, with ``--panda``, the same problem on the Panda:
computed torque, gains optimised, payload U(2, 0.8) kg at the hand, hand-position variance
bounded) end to end in a fresh process each, and prints one row per case. The issue's
target for closed-loop arm plans is the forward formulation's: under 2 minutes and 4 GB.

    python scripts/benchmark_closed_loop.py [--panda]
"""

from __future__ import annotations

import argparse
import copy
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
UR5 = ROOT / "configs" / "ur5_closed_loop.yaml"

#: The Panda twin of the UR5 case: the shelf case's start and goal, a 2 s move, the hand's variance bounded.
PANDA = {
    "name": "panda_closed_loop",
    "robot": {"urdf": "erd:panda", "locked_joints": {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}},
    "task": {"q0": [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785], "qf": [-0.0157, 0.0118, 0.0157, -1.9912, 0.0011, 3.5736, 0.785], "t_f": 2.0},
    "terminal": {"hard_mean": False, "error": "frame", "frame": "panda_hand_tcp", "variance_max": 4.0e-4},
}

_CHILD = """
import json, sys, time
from chaosplan.config import load_config
from chaosplan.runner import run_scenario, peak_memory_mb
from chaosplan.scenario import build_scenario
cfg, base = load_config(sys.argv[1])
t0 = time.perf_counter()
res = run_scenario(build_scenario(cfg, base))
r = res.result
print(json.dumps({"status": r["status"], "success": r["success"], "build": r["build_time"], "setup": r["setup_time"],
                  "solve": r["solve_time"], "iterations": r["iterations"], "total": time.perf_counter() - t0,
                  "memory_mb": peak_memory_mb(), "objective": r["objective"]["value"],
                  "variance": r["terminal"]["family"]["error_variance"], "bound": r["terminal"]["variance_max"],
                  "transcription": r["transcription"]["max_abs_q_error"], "gain": r["transcription"]["open_loop_gain"]}))
"""


def panda_config(folder: Path) -> Path:
    d = yaml.safe_load(UR5.read_text())
    d = copy.deepcopy(d)
    d.update(name=PANDA["name"], robot=PANDA["robot"], task=PANDA["task"], terminal=PANDA["terminal"])
    d["uncertainty"]["parameters"][0]["frame"] = "panda_hand_tcp"
    d["description"] = "Panda twin of ur5_closed_loop (scripts/benchmark_closed_loop.py)"
    for key in ("kp", "kd"):
        d["controller"][key] = [d["controller"][key][0]] * 7
    path = folder / "panda_closed_loop.yaml"
    path.write_text(yaml.safe_dump(d))
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--panda", action="store_true", help="also the Panda twin")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        cases = [("UR5", UR5)] + ([("Panda", panda_config(Path(tmp)))] if args.panda else [])
        print(f"{'case':6s} {'status':16s} {'build s':>8s} {'setup s':>8s} {'solve s':>8s} {'iter':>5s} {'total s':>8s} {'peak MB':>8s} "
              f"{'objective':>10s} {'Sum Var / bound':>20s} {'replay err':>10s} {'loop gain':>9s}")
        failed = 0
        for label, path in cases:
            out = subprocess.run([sys.executable, "-c", _CHILD, str(path)], capture_output=True, text=True)
            if out.returncode != 0:
                print(f"{label:6s} failed: {out.stderr.strip().splitlines()[-1] if out.stderr.strip() else out.returncode}")
                failed += 1
                continue
            r = json.loads(out.stdout.strip().splitlines()[-1])
            failed += not r["success"]
            print(f"{label:6s} {r['status']:16s} {r['build']:8.2f} {r['setup']:8.2f} {r['solve']:8.1f} {r['iterations']:5d} {r['total']:8.1f} "
                  f"{r['memory_mb']:8.0f} {r['objective']:10.2f} {r['variance']:9.3g} / {r['bound']:8.3g} {r['transcription']:10.2g} {r['gain']:9.3g}")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
