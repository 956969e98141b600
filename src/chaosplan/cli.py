"""The ``chaosplan`` command: ``run``, ``check``, ``robots``, ``view``.

Every subcommand returns an exit status; errors of chaosplan's own (bad config,
unknown robot, solver failure) are printed as one clear line on stderr and give a
non-zero status, never a traceback.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

from chaosplan.errors import ChaosplanError, PlanningError

EXIT_ERROR = 2  # bad input
EXIT_SOLVER = 3  # the solver failed


def _run(args: argparse.Namespace) -> int:
    from chaosplan.config import load_config
    from chaosplan.runner import run_scenario, write_outputs
    from chaosplan.scenario import build_scenario

    cfg, base = load_config(args.config)
    scn = build_scenario(cfg, base)
    progress = None if args.quiet else sys.stderr
    print(f"chaosplan: {cfg.name}: {cfg.formulation} dynamics, {cfg.mode}, robot {cfg.robot.urdf}", file=sys.stderr)
    res = run_scenario(scn, progress=progress)
    written = write_outputs(res, args.out, plots=not args.no_plots, html=not args.no_html)
    r = res.result
    print(f"chaosplan: {r['status']}: {r['objective']['name']} = {r['objective']['value']:.6g}, t_f = {r['t_f']:.4f} s, "
          f"{r['iterations']} iterations, {r['solve_time']:.2f} s", file=sys.stderr)
    for name, value in r["margins"].items():
        flag = "" if value >= -1e-6 else "   <-- violated"
        print(f"  margin {name:28s} {value: .4g}{flag}", file=sys.stderr)
    if r["margins_family"] is not None and cfg.mode == "deterministic":
        print("  over the declared distribution (mu +/- alpha sigma):", file=sys.stderr)
        for name in ("torque_upper", "torque_lower"):
            value = r["margins_family"][name]
            flag = "" if value >= -1e-6 else "   <-- violated"
            print(f"  margin {name:28s} {value: .4g}{flag}", file=sys.stderr)
    print(f"chaosplan: wrote {', '.join(p.name for p in written)} to {args.out}", file=sys.stderr)
    return 0


def _check(args: argparse.Namespace) -> int:
    from chaosplan.config import load_config
    from chaosplan.formulations import build_forward, build_inverse
    from chaosplan.scenario import build_scenario

    for path in args.configs:
        cfg, base = load_config(path)
        scn = build_scenario(cfg, base)
        problem = (build_forward if cfg.formulation == "forward" else build_inverse)(scn).problem
        gpc = f", gPC n_b={scn.gpc.n_b} n_cp={scn.gpc.n_cp}" if scn.gpc is not None else ""
        print(f"{path}: ok ({cfg.formulation}, {cfg.mode}, robot {cfg.robot.urdf} with {scn.nv} joints{gpc}; "
              f"NLP {problem.n_x} variables, {problem.n_g} constraints)")
    return 0


def _robots(args: argparse.Namespace) -> int:
    from chaosplan.robot import available_robots

    print("\n".join(available_robots()))
    return 0


def _view(args: argparse.Namespace) -> int:
    from chaosplan.viewer import load_run_folder, serve, write_html

    run = load_run_folder(args.dir)
    for note in run.notes:
        print(f"chaosplan: note: {note}", file=sys.stderr)
    options = {"collision": args.collision, "n_ghosts": args.ghosts}
    if args.html is not None:
        path = write_html(run, args.html, **options)
        print(f"chaosplan: wrote {path} ({path.stat().st_size / 1e6:.1f} MB)", file=sys.stderr)
        return 0
    serve(run, zmq_url=args.zmq_url, **options)
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="chaosplan", description="Optimal motion planning of robots with uncertain dynamics.")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="solve a YAML config and write the plan, results and plots")
    r.add_argument("config", type=Path)
    r.add_argument("--out", type=Path, required=True, help="output folder (created)")
    r.add_argument("--quiet", action="store_true", help="no per-iteration progress")
    r.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    r.add_argument("--no-html", action="store_true", help="skip plan.html (the meshcat viewer)")
    r.set_defaults(func=_run)
    c = sub.add_parser("check", help="validate configs (robot, uncertainty, NLP build) without solving")
    c.add_argument("configs", type=Path, nargs="+")
    c.set_defaults(func=_check)
    rb = sub.add_parser("robots", help="list the robot names 'robot.urdf' accepts")
    rb.set_defaults(func=_robots)
    v = sub.add_parser("view", help="show a run's plan in meshcat: a live viewer on loopback, or --html FILE")
    v.add_argument("dir", type=Path, help="a folder written by 'chaosplan run'")
    v.add_argument("--html", type=Path, metavar="FILE", help="write one self-contained HTML file instead of serving")
    v.add_argument("--zmq-url", metavar="URL",
                   help="send the scene to a running meshcat-server (tcp://127.0.0.1:6000) instead of starting one")
    v.add_argument("--collision", action="store_true", help="show the collision shapes instead of the visual meshes")
    v.add_argument("--ghosts", type=int, default=5, metavar="N",
                   help="translucent robots at N collocation points when the configuration is uncertain (default 5; 0: none)")
    v.set_defaults(func=_view)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``chaosplan`` command; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except PlanningError as exc:
        print(f"chaosplan: error: {exc}", file=sys.stderr)
        return EXIT_SOLVER
    except ChaosplanError as exc:
        print(f"chaosplan: error: {exc}", file=sys.stderr)
        return EXIT_ERROR


if __name__ == "__main__":
    sys.exit(main())
