"""Run the pipeline on real arms (UR5, Panda from example-robot-data) and check each plan independently.

Every case goes through the same pipeline as the bundled configs (``chaosplan.solve``)
and is checked by the plan's own replay, not by the NLP: the worst margin of every
constraint on the 401-point evaluation grid (``pin.rnea`` or adaptive replays), and
for forward plans the transcription error against DOP853. The script prints one
line per case and exits non-zero if a solve fails or a check does not hold.

    python scripts/real_arms.py [--case NAME ...]

Peak memory is the process's: run one case per process to read it per case.
"""

from __future__ import annotations

import argparse
import copy
import sys
import time
from typing import Any

import chaosplan

PAYLOAD = {"name": "payload_mass", "kind": "payload", "distribution": {"type": "uniform", "mean": 2.0, "std": 0.5}}

UR5_Q0, UR5_QF = [0.0, "-pi/2", 0.0, "-pi/2", 0.0, 0.0], ["pi/2", "-pi/3", "-pi/6", "-pi/2", "pi/4", "pi/4"]
PANDA_LOCK = {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}
PANDA_Q0 = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
PANDA_QF = [0.8, -0.4, 0.3, -1.9, 0.2, 1.9, 1.2]


def _case(name: str, urdf: str, frame: str, q0: list, qf: list, formulation: str, mode: str, **extra: Any) -> dict[str, Any]:
    d: dict[str, Any] = {
        "name": name,
        "robot": {"urdf": urdf},
        "formulation": formulation,
        "mode": mode,
        "uncertainty": {"parameters": [{**copy.deepcopy(PAYLOAD), "frame": frame}]},
        "gpc": {"order": 1, "n_points": 4, "rule": "roots"},
        "task": {"q0": q0, "qf": qf, "t_f": 2.0},
        "trajectory": {"degree": 5, "n_ctrl": 10, "n_nodes": 21},
        "objective": {"terms": {"effort": 1.0}},
        "constraints": {"alpha": 1.0},
    }
    for key, value in extra.items():
        d[key] = {**d.get(key, {}), **value} if isinstance(value, dict) else value
    return d


CASES: dict[str, dict[str, Any]] = {
    "ur5_inverse_uncertain": _case("ur5_inverse_uncertain", "erd:ur5", "tool0", UR5_Q0, UR5_QF, "inverse", "uncertain"),
    "ur5_inverse_time_box": _case(
        "ur5_inverse_time_box", "erd:ur5", "tool0", UR5_Q0, UR5_QF, "inverse", "deterministic",
        task={"t_f": {"free": True, "initial": 2.0, "lower": 0.3, "upper": 5.0}}, objective={"terms": {"time": 1.0}},
        constraints={"half_spaces": [{"normal": [0, 0, 1], "offset": 0.05, "frames": ["tool0"]}],
                     "obstacles": [{"name": "box", "shape": "box", "size": [0.2, 0.2, 0.2], "position": [0.5, 0.5, 0.2]}]},
    ),
    "panda_inverse_uncertain": _case(
        "panda_inverse_uncertain", "erd:panda", "panda_hand_tcp", PANDA_Q0, PANDA_QF, "inverse", "uncertain",
        robot={"locked_joints": PANDA_LOCK},
    ),
    "panda_time_sphere": _case(
        "panda_time_sphere", "erd:panda", "panda_hand_tcp", PANDA_Q0, PANDA_QF, "inverse", "deterministic",
        robot={"locked_joints": PANDA_LOCK}, trajectory={"n_ctrl": 14, "n_nodes": 61},
        task={"t_f": {"free": True, "initial": 2.0, "lower": 0.3, "upper": 5.0}}, objective={"terms": {"time": 1.0}},
        constraints={"half_spaces": [{"normal": [0, 0, 1], "offset": 0.1, "frames": ["panda_hand_tcp"]}],
                     "obstacles": [{"name": "ball", "shape": "sphere", "radius": 0.12, "position": [0.45, 0.3, 0.45]}]},
    ),
    "ur5_forward_deterministic": _case(
        "ur5_forward_deterministic", "erd:ur5", "tool0", UR5_Q0, UR5_QF, "forward", "deterministic",
        trajectory={"n_ctrl": 12, "n_nodes": 41}, terminal={"hard_mean": True, "error": "q"},
    ),
}


def run(name: str) -> bool:
    d = copy.deepcopy(CASES[name])
    t0 = time.perf_counter()
    try:
        res = chaosplan.solve(d)
    except chaosplan.ChaosplanError as exc:
        print(f"{name}: FAILED: {exc}")
        return False
    r = res.result
    worst = min(r["margins"].items(), key=lambda kv: kv[1])
    ok = worst[1] >= -1e-3
    line = (f"{name}: {r['status']}, {r['objective']['name']} = {r['objective']['value']:.5g}, t_f = {r['t_f']:.4f} s, "
            f"{r['iterations']} it, build {r['build_time']:.1f} s + setup {r['setup_time']:.1f} s + solve {r['solve_time']:.1f} s "
            f"(wall {time.perf_counter() - t0:.1f} s, peak {r['peak_memory_mb']:.0f} MB); worst replayed margin {worst[0]} = {worst[1]:.3g}")
    tr = r.get("transcription")
    if tr is not None:
        ok = ok and bool(tr["within_tolerance"])
        line += f"; replay vs NLP {tr['max_abs_q_error']:.2g} rad (tolerance {tr['tolerance']:g})"
    print(line + ("" if ok else "   <-- check failed"), flush=True)
    return ok


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", action="append", choices=sorted(CASES), help="run only these cases")
    args = ap.parse_args(argv)
    results = [run(name) for name in (args.case or list(CASES))]
    return 0 if all(results) else 1


if __name__ == "__main__":
    sys.exit(main())
