"""The ``chaosplan`` command: ``run``, ``check``, ``robots``, ``inspect``, ``view``, ``sweep``, ``validate``, ``batch``, ``certify``.

Every subcommand returns an exit status (README, "Exit status"; ``validate`` gives 7 when a claim fails); errors of chaosplan's own (bad config,
unknown robot, solver failure) are printed as one clear line on stderr and give a
non-zero status, never a traceback. ``validate``, ``sweep`` and ``batch`` take
``--workers K`` (a Dask LocalCluster on this machine) or ``--scheduler ADDRESS`` (a
Dask cluster that runs already); their input is checked before a cluster is started.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import warnings
from pathlib import Path
from typing import Any, Sequence

from chaosplan.errors import ChaosplanError, CheckFailedError, PlanningError

EXIT_ERROR = 2  # bad input
EXIT_SOLVER = 3  # the solver failed
EXIT_CHECK = 4  # the solver found a plan that fails the run's own checks (e.g. its replay)
EXIT_BATCH = 5  # some cases of a batch failed (batch.csv says which and why); the others ran
EXIT_UNCERTIFIED = 6  # certify: a claim cannot be certified (certificate.json and the message name it)
EXIT_CLAIM_FAILED = 7  # validate: a validated claim failed over the draws (with --strict: or is inconclusive)


def _run(args: argparse.Namespace) -> int:
    from chaosplan.compiled import cancel_builds
    from chaosplan.config import load_config
    from chaosplan.run_writer import prepared_plots, write_outputs
    from chaosplan.runner import failed_checks, run_scenario
    from chaosplan.scenario import build_scenario

    cfg, base = load_config(args.config)
    scn = build_scenario(cfg, base)
    _print_robot_warnings(scn)
    progress = None if args.quiet else sys.stderr
    print(f"chaosplan: {cfg.name}: {cfg.formulation} dynamics, {cfg.mode}, robot {cfg.robot.urdf}", file=sys.stderr)
    with prepared_plots(scn, not args.no_plots) as plots_child:  # forked now, with no other thread: it imports while we solve
        res = run_scenario(scn, progress=progress)
        # The kernels' background builds served the solves, which are done (at exit they would be killed): the
        # spare core writes the outputs instead.
        cancel_builds()
        written = write_outputs(res, args.out, plots=not args.no_plots, html=not args.no_html, plots_child=plots_child)
    r = res.result
    print(f"chaosplan: {r['status']}: {r['objective']['name']} = {r['objective']['value']:.6g}, t_f = {r['t_f']:.4f} s, "
          f"{r['iterations']} iterations, {r['solve_time']:.2f} s", file=sys.stderr)
    _print_margins(r, cfg)
    if cfg.formulation == "hybrid":
        _print_hybrid(r, cfg.mode)
    elif r.get("starts"):
        _print_starts(r)
    tr = r.get("transcription")
    if tr is not None:
        print(f"  transcription: max |q_NLP - q_adaptive| = {tr['max_abs_q_error']:.3g} rad (tolerance {tr['tolerance']:g}); "
              f"over one interval {tr['max_abs_q_step_error']:.3g} rad; {'closed' if cfg.formulation == 'closed_loop' else 'open'}-loop gain "
              f"{tr['open_loop_gain']:.3g}", file=sys.stderr)
    print(f"chaosplan: wrote {', '.join(p.name for p in written)} to {args.out}", file=sys.stderr)
    failed = failed_checks(r)
    if failed:  # the files are written (result.json says success: false) so the plan can be inspected
        raise CheckFailedError(failed)
    return 0


def _margin_flag(name: str, value: float, r: dict) -> str:
    """What a margin means, beside its line: on its bound, inside the safety margin, a physical limit broken.

    The hard constraints' notes come from ``result.json``'s ``margin_notes``; the other margins (the collision
    form not configured, the least distances) are information, and a negative one says so.
    """
    from chaosplan.refine import describe_break

    note = r.get("margin_notes", {}).get(name)
    if note is None:
        return "" if value >= -1e-6 else "   (information, not a claim of the plan)"
    if note == "holds":
        return ""
    if note.startswith("on its bound"):
        return f"   ({note})"
    worst = [describe_break(b) for b in r.get("refinement", {}).get("broken", []) if b["constraint"] == name]
    return f"   <-- {note}" + (f": {worst[0]}" if worst else "")


def _print_margins(r: dict, cfg: object) -> None:
    """Every claimed margin on the dense grid, what it means, the refinement and what sets the optimum, on stderr."""
    ref = r.get("refinement")
    if ref is not None and ref["rounds"]:
        for h in ref["history"][1:]:
            bo = ", ".join(f"{b['constraint']} {b['name']} {b['amount']:.3g}" for b in h["backoffs"])
            print(f"  refinement round {h['round']}: backed off {bo}; {h['iterations']} iterations, t_f = {h['t_f']:.6g} s, "
                  f"{len(h['broken'])} broken on the {ref['n_grid']}-point grid", file=sys.stderr)
    margins = r.get("margins_dense") or r["margins"]
    for name, value in margins.items():
        print(f"  margin {name:28s} {value: .4g}{_margin_flag(name, value, r)}", file=sys.stderr)
    if r["margins_family"] is not None and cfg.mode == "deterministic":
        print("  over the declared distribution (mu +/- alpha sigma): a deterministic plan is planned for its nominal robot; "
              "'chaosplan validate' checks these over the family, and exits 7 where they break:", file=sys.stderr)
        for name in r["margins_family"]:  # every claim validate checks over the family, not only the torques
            value = r["margins_family"][name]
            flag = "" if value >= -1e-6 else f"   (the family leaves the bound by {-value:.4g})"
            print(f"  family {name:28s} {value: .4g}{flag}", file=sys.stderr)
    if r.get("t_f_set_by"):
        print(f"  {r['t_f_set_by']}", file=sys.stderr)
    on_bound = [n for n, note in r.get("margin_notes", {}).items() if "certify" in note]
    if on_bound:
        one = len(on_bound) == 1
        print(f"  {', '.join(on_bound)} {'sits on its bound' if one else 'sit on their bounds'} (margin ~ 0): "
              f"{'this claim is a statistic' if one else 'these claims are statistics'} of the family (mu +/- alpha sigma), "
              "so the robots in its tail go past the bound ('chaosplan validate' measures the share: its per-draw rate; "
              "constraints.chance bounds the share instead); Monte Carlo noise cannot decide a claim on its bound: "
              "'chaosplan certify' plans it with a margin a validation can confirm", file=sys.stderr)


def _print_starts(r: dict) -> None:
    """Every start the solve tried and how it ended (the kept one marked), on stderr."""
    for s in r.get("starts", []):
        obj = "" if s["objective"] is None else f", objective {s['objective']:.6g}"
        effort = (f"; from the effort-optimal plan: {s['effort_status']} after {s['effort_iterations']} iterations"
                  if "effort_status" in s else "")
        print(f"  start {s['label']}: {s['status']} ({s['iterations']} iterations, {s['solve_time']:.1f} s{obj}{effort})"
              + ("   <-- kept" if s.get("kept") else ""), file=sys.stderr)


def _print_hybrid(r: dict, mode: str) -> None:
    """The hybrid run's starts and terminal statistics (replayed), on stderr."""
    _print_starts(r)
    term = r["terminal"]
    for who in ("nominal", "family"):
        if term.get(who) is not None:
            print(f"  terminal ({who}, replayed): |E e| = {term[who]['error_mean_norm']:.3g}, sum Var e = {term[who]['error_variance']:.3g}"
                  + (f" (bound {term['variance_max']:g})" if term.get("variance_max") is not None else ""), file=sys.stderr)
    if mode == "deterministic" and r["margins_family"] is not None and "terminal_variance" in r["margins_family"]:
        value = r["margins_family"]["terminal_variance"]
        print(f"  family {'terminal_variance':28s} {value: .4g}{'' if value >= -1e-6 else '   (information: the family exceeds the bound)'}",
              file=sys.stderr)


def _check(args: argparse.Namespace) -> int:
    """Validate every config and build its NLP; nothing is solved, integrated or started."""
    from chaosplan.broad_phase import BroadPhase
    from chaosplan.config import load_config
    from chaosplan.formulations import get_formulation
    from chaosplan.preflight import line_clearance
    from chaosplan.scenario import build_scenario

    for path in args.configs:
        cfg, base = load_config(path)
        scn = build_scenario(cfg, base)
        _print_robot_warnings(scn)
        if scn.gpc is not None:  # before the build: what the NLP will be the size of (a tensor rule grows as (p + 1)^n_p)
            g = cfg.gpc
            print(f"  gPC: {scn.inertia.n_params} random dimension{'s' if scn.inertia.n_params != 1 else ''}, order {g.order}"
                  f"{f', q_norm {g.q_norm:g}' if g.q_norm < 1 else ''}: n_b = {scn.gpc.n_b} basis terms, n_cp = {scn.gpc.n_cp} "
                  f"collocation points ({g.rule}){'; the NLP is made for them' if cfg.mode == 'uncertain' else '; the plan is for the nominal robot'}",
                  file=sys.stderr, flush=True)
        problem = get_formulation(cfg.formulation).build(scn).problem
        gpc = f", gPC n_b={scn.gpc.n_b} n_cp={scn.gpc.n_cp}" if scn.gpc is not None else ""
        cont = scn.robot.continuous_joints
        cont = f" ({', '.join(cont)} continuous: unbounded angles)" if cont else ""
        pairs = ""
        if scn.distance is not None:
            broad = BroadPhase.of(scn)
            pairs = f", {scn.distance.n_pairs} collision pairs" + (
                f" ({int(broad.kept.sum())} within {broad.threshold:g} m of the start enter the first solve: broad phase)"
                if broad is not None else "")
        print(f"{path}: ok ({cfg.formulation}, {cfg.mode}, robot {cfg.robot.urdf} with {scn.nv} joints{cont}{gpc}; "
              f"NLP {problem.n_x} variables, {problem.n_g} constraints{pairs})")
        margin = float(cfg.constraints.collision.margin)
        for c in line_clearance(scn):
            d, where = c["distance"], f"link {c['link']} at s = {c['s']:.2f} of the line"
            how = (f"passes {1e3 * -d:.1f} mm inside it ({where}): the plan must go around it" if d < 0 else
                   f"comes within {1e3 * d:.1f} mm of it ({where}): inside the {1e3 * margin:g} mm collision margin, the plan "
                   "must keep away from it" if d < margin else
                   f"clears it by {1e3 * d:.1f} mm ({where}): it does not stand in the way of the straight move")
            print(f"  obstacle {c['obstacle']}: the joint-space line from task.q0 to task.qf {how}")
    return 0


def _robots(args: argparse.Namespace) -> int:
    """Every robot name (arms marked with their DOF and end effector), or with ``--arms`` only the fixed-base arms."""
    from chaosplan.inspection import list_robots

    print("\n".join(list_robots(arms_only=args.arms)))
    return 0


def _init(args: argparse.Namespace) -> int:
    """Write a starter config for a fixed-base arm that runs and validates as written, and say what comes next."""
    from chaosplan.inspection import parse_locked_joints
    from chaosplan.starter import write_starter

    locked = parse_locked_joints(args.locked_joints) if args.locked_joints is not None else None
    s = write_starter(args.robot, args.out, mode=args.mode, force=args.force, locked_joints=locked, seed=args.seed,
                      obstacle=args.obstacle)
    lock = f", {', '.join(s.locked)} locked" if s.locked else ""
    where = "on the hand's straight path" if s.sphere_in_the_way else "beside the hand's straight path"
    sphere = (f", one sphere {where}" if s.sphere is not None else
              f", no sphere (none fits {where} with the ends clear of it: another --seed draws other ends)")
    print(f"chaosplan: wrote {args.out}: {s.robot} ({len(s.q0)} joints{lock}), {args.mode} time-optimal inverse plan, "
          f"start {s.source[0]} and goal {s.source[1]}, payload U(mean {s.payload_mean:g}, std {s.payload_std:g}) kg "
          f"at {s.end_effector}, floor at z >= {s.floor:g} m{sphere}", file=sys.stderr)
    out = args.out.with_suffix("")
    print(f"next: chaosplan check {args.out}\n      chaosplan run {args.out} --out {out}\n"
          f"      chaosplan validate {out} --samples 500", file=sys.stderr)
    return 0


def _inspect(args: argparse.Namespace) -> int:
    """A robot's joints, frames, collision links, mass, self-collision pairs, end effector and warnings."""
    import json

    from chaosplan.inspection import format_report, inspect_robot, parse_locked_joints

    rep = inspect_robot(args.robot, parse_locked_joints(args.locked_joints))
    for w in rep["warnings"]:
        print(f"chaosplan: warning: {w}", file=sys.stderr)
    print(json.dumps(rep, indent=1) if args.json else format_report(rep))
    return 0


def _print_robot_warnings(scn: object) -> None:
    """The robot-data warnings of a scenario, and where an omitted payload frame went (stderr; never a failure)."""
    from chaosplan.inspection import scenario_notes

    for line in scenario_notes(scn):
        print(f"chaosplan: {line}", file=sys.stderr)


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


def _sweep(args: argparse.Namespace) -> int:
    from chaosplan.config import load_config
    from chaosplan.distributed import open_engine
    from chaosplan.scenario import build_scenario
    from chaosplan.sweep import pareto_scenario, parse_weights, run_sweep

    weights = parse_weights(args.weights)  # bad weights fail before the config is loaded
    cfg, base = load_config(args.config)
    scn = build_scenario(cfg, base)
    pareto_scenario(scn, weights[0])  # a config without a terminal variance fails before a cluster starts
    print(f"chaosplan: {cfg.name}: Pareto sweep of effort + w * terminal_variance over w = "
          f"{', '.join(f'{w:g}' for w in weights)}", file=sys.stderr)
    with open_engine(args.workers, args.scheduler) as engine:
        res = run_sweep(scn, weights, args.out, runs=not args.no_runs, run_plots=args.run_plots,
                        progress=None if args.quiet else sys.stderr, engine=engine)
    front = [f"{p.weight:g}" for p in res.points if p.non_dominated]
    print(f"chaosplan: wrote pareto.csv, pareto.json, pareto.png to {args.out}; non-dominated: w = {', '.join(front) or '(none)'}",
          file=sys.stderr)
    if res.failed:
        print(f"chaosplan: error: {len(res.failed)} of {len(res.points)} weights failed: "
              + "; ".join(f"w = {p.weight:g}: {p.status}" for p in res.failed), file=sys.stderr)
        return EXIT_SOLVER
    return 0


def _validate(args: argparse.Namespace) -> int:
    from chaosplan.distributed import open_engine
    from chaosplan.validation import (
        check_arguments,
        failed_claims,
        gate_summary,
        inconclusive_claims,
        load_run,
        print_summary,
        validate_run,
        write_validation,
    )

    check_arguments(args.samples, args.confidence, 1)  # bad input fails before a cluster starts
    load_run(args.dir)
    with open_engine(args.workers, args.scheduler) as engine:
        local = args.workers is None and args.scheduler is None
        report = validate_run(args.dir, args.samples, seed=args.seed, confidence=args.confidence,
                              progress=None if args.quiet else sys.stderr, engine=engine if not local else None,
                              integrator=args.integrator, jobs=args.jobs if local else 1)
    written = write_validation(report, plots=not args.no_plots)
    if not args.quiet:
        print_summary(report, sys.stderr)
    print(f"chaosplan: wrote {', '.join(p.name for p in written)} to {args.dir}", file=sys.stderr)
    failed = failed_claims(report, strict=args.strict)
    if not args.strict:
        for line in inconclusive_claims(report):
            print(f"chaosplan: note: inconclusive (passes; --strict fails it, chaosplan certify decides it): {line}", file=sys.stderr)
    for line in failed:
        print(f"chaosplan: error: claim {'not passed' if args.strict else 'failed'}: {line}", file=sys.stderr)
    if failed:
        print(f"chaosplan: error: {gate_summary(report, strict=args.strict)}", file=sys.stderr)
        return EXIT_CLAIM_FAILED
    return 0


def _certify(args: argparse.Namespace) -> int:
    from chaosplan.certify import certify, print_certificate
    from chaosplan.config import load_config
    from chaosplan.distributed import open_engine
    from chaosplan.validation import check_arguments

    check_arguments(args.samples, args.confidence, 1)  # bad input fails before a cluster starts
    if args.max_rounds < 1:
        raise ChaosplanError(f"--max-rounds must be an integer >= 1, got {args.max_rounds}")
    cfg, _ = load_config(args.config)
    print(f"chaosplan: certify {cfg.name}: {cfg.formulation} dynamics, {cfg.mode}; {args.samples} draws per round at "
          f"{100 * args.confidence:g} %, at most {args.max_rounds} rounds", file=sys.stderr)
    with open_engine(args.workers, args.scheduler) as engine:
        cert = certify(args.config, args.out, args.samples, confidence=args.confidence, max_rounds=args.max_rounds,
                       seed=args.seed, engine=engine, progress=None if args.quiet else sys.stderr,
                       plots=not args.no_plots, html=not args.no_html)
    print_certificate(cert, sys.stderr)
    print(f"chaosplan: wrote certificate.json, the plan and round_*/ to {args.out}", file=sys.stderr)
    if not cert.certified:
        print(f"chaosplan: error: not certified: {cert.reason}", file=sys.stderr)
        return EXIT_UNCERTIFIED
    return 0


def _batch(args: argparse.Namespace) -> int:
    from chaosplan.batch import plan_cases, run_batch, summary
    from chaosplan.distributed import open_engine

    cases = plan_cases(args.configs, args.sets)  # bad --set input fails here, before any case runs
    print(f"chaosplan: batch of {len(cases)} case{'s' if len(cases) != 1 else ''} "
          f"({len(args.configs)} config{'s' if len(args.configs) != 1 else ''}"
          + "".join(f" x {s.split('=', 1)[0]}" for s in args.sets) + f") into {args.out}", file=sys.stderr)
    with open_engine(args.workers, args.scheduler) as engine:
        batch = run_batch(args.configs, args.out, args.sets, engine=engine, plots=not args.no_plots,
                          html=not args.no_html, progress=None if args.quiet else sys.stderr, cases=cases)
    print(f"chaosplan: wrote batch.csv, batch.json and the case folders to {args.out}: {summary(batch)}", file=sys.stderr)
    if batch.failed:
        print(f"chaosplan: error: {len(batch.failed)} of {len(batch.records)} cases failed (batch.csv: status, message)",
              file=sys.stderr)
        return EXIT_BATCH
    return 0


def _engine_arguments(parser: argparse.ArgumentParser) -> None:
    """``--workers K`` | ``--scheduler ADDRESS`` (Dask; without either: serially, in this process)."""
    g = parser.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, metavar="K",
                   help="run on a Dask LocalCluster of K worker processes on this machine (needs chaosplan[distributed])")
    g.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on the Dask cluster of the scheduler at ADDRESS, e.g. tcp://HOST:8786 (needs chaosplan[distributed])")


def _export(args: argparse.Namespace) -> int:
    from chaosplan.export import export_run

    path = export_run(args.dir, args.rate, args.format, args.out)
    print(f"chaosplan: wrote {path} ({args.format}, {args.rate:g} Hz)", file=sys.stderr)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The ``chaosplan`` command line.

    One helper per subcommand (``_add_run``...), so that each command's options read
    together; they are added in the order ``chaosplan --help`` lists them.
    """
    p = argparse.ArgumentParser(prog="chaosplan", description="Optimal motion planning of robots with uncertain dynamics.")
    sub = p.add_subparsers(dest="command", required=True)
    _add_run(sub)
    _add_check(sub)
    _add_robots(sub)
    _add_inspect(sub)
    _add_init(sub)
    _add_view(sub)
    _add_validate(sub)
    _add_sweep(sub)
    _add_batch(sub)
    _add_certify(sub)
    _add_export(sub)
    return p


def _add_run(sub: "argparse._SubParsersAction[argparse.ArgumentParser]") -> None:
    """``chaosplan run``: solve a config and write its run folder."""
    r = sub.add_parser("run", help="solve a YAML config and write the plan, results and plots")
    r.add_argument("config", type=Path)
    r.add_argument("--out", type=Path, required=True, help="output folder (created)")
    r.add_argument("--quiet", action="store_true", help="no per-iteration progress")
    r.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    r.add_argument("--no-html", action="store_true", help="skip plan.html (the meshcat viewer)")
    r.set_defaults(func=_run)


def _add_check(sub: "argparse._SubParsersAction[argparse.ArgumentParser]") -> None:
    """``chaosplan check``: validate configs without solving."""
    c = sub.add_parser("check", help="validate configs (robot, uncertainty, NLP build) without solving")
    c.add_argument("configs", type=Path, nargs="+")
    c.set_defaults(func=_check)


def _add_robots(sub: "argparse._SubParsersAction[argparse.ArgumentParser]") -> None:
    """``chaosplan robots``: the robot names ``robot.urdf`` accepts."""
    rb = sub.add_parser("robots", help="list the robot names 'robot.urdf' accepts (fixed-base arms marked)")
    rb.add_argument("--arms", action="store_true", help="only the fixed-base arms, with their DOF and suggested end-effector frame")
    rb.set_defaults(func=_robots)


def _add_inspect(sub: "argparse._SubParsersAction[argparse.ArgumentParser]") -> None:
    """``chaosplan inspect``: a robot's joints, frames, limits and what its data lacks."""
    ins = sub.add_parser("inspect", help="a robot's joints, frames, limits, collision links, mass, self-collision pairs, "
                                         "suggested end-effector frame and data warnings")
    ins.add_argument("robot", help="as robot.urdf takes it: erd:NAME, a project robot name or a URDF path")
    ins.add_argument("--json", action="store_true", help="the same report as one JSON object on stdout")
    ins.add_argument("--locked-joints", metavar="J=V,...", help="joints to lock at a position (rad or m), as robot.locked_joints")
    ins.set_defaults(func=_inspect)


def _add_init(sub: "argparse._SubParsersAction[argparse.ArgumentParser]") -> None:
    """``chaosplan init``: a starter config for a fixed-base arm."""
    it = sub.add_parser("init", help="write a starter config for a fixed-base arm that runs and validates as written")
    it.add_argument("robot", help="as robot.urdf takes it: erd:NAME (chaosplan robots --arms) or a URDF path")
    it.add_argument("--out", type=Path, required=True, metavar="FILE", help="the YAML file to write")
    it.add_argument("--mode", choices=("uncertain", "deterministic"), default="uncertain", help="mode of the plan (default uncertain)")
    it.add_argument("--force", action="store_true", help="overwrite FILE if it exists")
    it.add_argument("--locked-joints", metavar="J=V,...",
                    help="joints to lock at a position (rad or m) instead of the gripper joints init finds")
    it.add_argument("--seed", type=int, default=0, help="seed of the drawn start and goal (default 0)")
    it.add_argument("--obstacle", choices=("beside", "in-the-way"), default="beside",
                    help="the sphere beside the hand's straight path (default), or on it, so that the plan must go around it")
    it.set_defaults(func=_init)


def _add_view(sub: "argparse._SubParsersAction[argparse.ArgumentParser]") -> None:
    """``chaosplan view``: a run's plan in meshcat (live or one HTML file)."""
    v = sub.add_parser("view", help="show a run's plan in meshcat: a live viewer on loopback, or --html FILE")
    v.add_argument("dir", type=Path, help="a folder written by 'chaosplan run'")
    v.add_argument("--html", type=Path, metavar="FILE", help="write one self-contained HTML file instead of serving")
    v.add_argument("--zmq-url", metavar="URL",
                   help="send the scene to a running meshcat-server (tcp://127.0.0.1:6000) instead of starting one")
    v.add_argument("--collision", action="store_true", help="show the collision shapes instead of the visual meshes")
    v.add_argument("--ghosts", type=int, default=5, metavar="N",
                   help="translucent robots at N collocation points when the configuration is uncertain (default 5; 0: none)")
    v.set_defaults(func=_view)


def _jobs(text: str) -> int | None:
    """``--jobs``: ``auto`` (None) or an integer >= 1."""
    if text == "auto":
        return None
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be 'auto' or an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be 'auto' or an integer >= 1, got {text!r}")
    return value


def _add_validate(sub: "argparse._SubParsersAction[argparse.ArgumentParser]") -> None:
    """``chaosplan validate``: Monte Carlo validation of a run folder."""
    va = sub.add_parser("validate", help="Monte Carlo validation of a run folder over its declared distribution")
    va.add_argument("dir", type=Path, help="a folder written by 'chaosplan run' (with config.yaml)")
    va.add_argument("--samples", type=int, required=True, metavar="N", help="number of Monte Carlo draws (>= 10)")
    va.add_argument("--seed", type=int, default=0, help="seed of the draws (default 0)")
    va.add_argument("--confidence", type=float, default=0.95, help="coverage of every interval (default 0.95)")
    va.add_argument("--no-plots", action="store_true", help="skip the validation_*.png figures")
    va.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    va.add_argument("--strict", action="store_true",
                    help="an inconclusive claim (Monte Carlo cannot decide it: it sits on its bound) fails too (exit 7)")
    va.add_argument("--integrator", choices=("batch", "adaptive"), default="batch",
                    help="batch (default): each chunk's draws of a forward, hybrid or closed-loop plan integrated together with "
                         "DOP853's steps on the grid, every step checked by DOP853's acceptance test, some draws checked "
                         "against the adaptive replay; adaptive: every draw alone with scipy's DOP853")
    va.add_argument("--jobs", type=_jobs, default=None, metavar="N",
                    help="processes of this machine for the draws without --workers/--scheduler (default auto: the idle "
                         "cores when the plan's replays integrate, else 1)")
    _engine_arguments(va)
    va.set_defaults(func=_validate)


def _add_sweep(sub: "argparse._SubParsersAction[argparse.ArgumentParser]") -> None:
    """``chaosplan sweep``: the Pareto sweep of a forward config."""
    sw = sub.add_parser("sweep", help="Pareto sweep of a forward config: effort + w * terminal variance over a list of weights")
    sw.add_argument("config", type=Path, help="a forward, uncertain config (its objective is replaced)")
    sw.add_argument("--weights", required=True, metavar="W1,W2,...", help="weights w >= 0 of the terminal variance, e.g. 0,10,100,1000")
    sw.add_argument("--out", type=Path, required=True, help="output folder (created): pareto.csv, pareto.json, pareto.png, w_<w>/")
    sw.add_argument("--no-runs", action="store_true", help="skip the per-weight run folders w_<w>/")
    sw.add_argument("--run-plots", action="store_true", help="also write each run folder's PNG plots")
    sw.add_argument("--quiet", action="store_true", help="no per-weight progress lines")
    _engine_arguments(sw)
    sw.set_defaults(func=_sweep)


def _add_batch(sub: "argparse._SubParsersAction[argparse.ArgumentParser]") -> None:
    """``chaosplan batch``: many configs, or configs over grids of overrides."""
    ba = sub.add_parser("batch", help="run many configs, or configs over grids of --set overrides: one run folder per case, "
                                      "batch.csv and batch.json; resumable")
    ba.add_argument("configs", type=Path, nargs="+", metavar="CONFIG")
    ba.add_argument("--out", type=Path, required=True, help="output folder (created): <case>/, batch.csv, batch.json")
    ba.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY.PATH=V1,V2,...",
                    help="run every config with KEY.PATH set to each value, e.g. "
                         "uncertainty.parameters[0].distribution.std=0.1,0.2,0.5 (repeat: every combination)")
    ba.add_argument("--no-plots", action="store_true", help="skip each run's PNG plots")
    ba.add_argument("--no-html", action="store_true", help="skip each run's plan.html")
    ba.add_argument("--quiet", action="store_true", help="no per-case lines")
    _engine_arguments(ba)
    ba.set_defaults(func=_batch)


def _add_certify(sub: "argparse._SubParsersAction[argparse.ArgumentParser]") -> None:
    """``chaosplan certify``: plan, validate, repair until every claim holds."""
    ce = sub.add_parser("certify", help="plan, validate by Monte Carlo, tighten what fails and re-plan until every claim holds "
                                         "at the confidence: certificate.json")
    ce.add_argument("config", type=Path)
    ce.add_argument("--out", type=Path, required=True, help="output folder (created): the plan, certificate.json, round_<k>/")
    ce.add_argument("--samples", type=int, required=True, metavar="N", help="Monte Carlo draws per round (>= 10)")
    ce.add_argument("--confidence", type=float, default=0.95, help="coverage of every interval (default 0.95)")
    ce.add_argument("--max-rounds", type=int, default=4, metavar="R", help="rounds (solve + validation) at most (default 4)")
    ce.add_argument("--seed", type=int, default=0, help="round k draws with seed S + k (default 0)")
    ce.add_argument("--no-plots", action="store_true", help="skip the final plan's PNG plots")
    ce.add_argument("--no-html", action="store_true", help="skip the final plan's plan.html")
    ce.add_argument("--quiet", action="store_true", help="no per-round lines")
    _engine_arguments(ce)
    ce.set_defaults(func=_certify)


def _add_export(sub: "argparse._SubParsersAction[argparse.ArgumentParser]") -> None:
    """``chaosplan export``: a run's plan sampled at a fixed rate."""
    ex = sub.add_parser("export", help="write a run's plan sampled at a fixed rate (q, qdot, qddot, torque mean/std) as CSV or "
                                       "ROS JointTrajectory-shaped JSON")
    ex.add_argument("dir", type=Path, help="a folder written by 'chaosplan run'")
    ex.add_argument("--rate", type=float, required=True, metavar="HZ", help="samples per second, e.g. 125 (UR) or 1000 (Panda)")
    ex.add_argument("--format", choices=("csv", "json"), default="json", help="csv or json (default json)")
    ex.add_argument("--out", type=Path, metavar="FILE", help="output file (default DIR/trajectory_<HZ>hz.<format>)")
    ex.set_defaults(func=_export)

EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE, as a shell reports a tool its reader closed (`chaosplan robots | head`)


def _broken_pipe() -> int:
    """The reader of stdout went away: stop quietly, as Unix tools do (no traceback, no 'Exception ignored' at exit)."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # Python's final flush of stdout then goes nowhere
    except (OSError, ValueError, AttributeError):
        pass
    return EXIT_BROKEN_PIPE


def _terminated(signum: int, frame: object) -> None:
    """SIGTERM or SIGHUP: stop the background kernel builds (a compiler in a session of its own would outlive the
    command otherwise; atexit does not run on a signal), then end as the signal's default action would."""
    import os
    import signal

    from chaosplan.compiled import stop_builds

    stop_builds()
    signal.signal(signum, signal.SIG_DFL)
    os.kill(os.getpid(), signum)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``chaosplan`` command; returns the exit status."""
    import signal
    import threading

    args = build_parser().parse_args(argv)
    handled: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():  # signal handlers belong to the main thread
        for sig in (signal.SIGTERM, signal.SIGHUP):
            if signal.getsignal(sig) == signal.SIG_DFL:
                handled[sig] = signal.signal(sig, _terminated)

    def show(message: Warning | str, category: type[Warning], *_: object, **__: object) -> None:
        print(f"chaosplan: warning: {message}", file=sys.stderr)  # one line, as the robot-data warnings

    previous, warnings.showwarning = warnings.showwarning, show
    try:
        status = int(args.func(args))
        sys.stdout.flush()  # a closed pipe shows here, inside the handler, not at interpreter exit
        return status
    except BrokenPipeError:
        return _broken_pipe()
    except PlanningError as exc:
        print(f"chaosplan: error: {exc}", file=sys.stderr)
        return EXIT_SOLVER
    except CheckFailedError as exc:
        print(f"chaosplan: error: {exc}", file=sys.stderr)
        return EXIT_CHECK
    except ChaosplanError as exc:
        print(f"chaosplan: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    finally:
        warnings.showwarning = previous
        for sig, before in handled.items():
            signal.signal(sig, before)


def entry() -> None:
    """The ``chaosplan`` script (and ``python -m chaosplan``): :func:`main`, then the process ends at once.

    Python's own exit frees every object before the process ends (the interpreter's teardown): 0.4-0.5 s after
    a plan of an arm (its NLP's CasADi graphs, Pinocchio's models), for memory the system takes back anyway. So,
    once :func:`main` has returned, stdio is flushed, the atexit handlers run (the kernel builder's stop, logging's
    flush, meshcat's ZeroMQ context) and the process ends by ``os._exit``. It takes that way only with no other
    thread alive (Python's exit would wait for a non-daemon one) and where CPython's ``atexit._run_exitfuncs``
    is there to run the handlers; otherwise, and on an uncaught exception, it exits the normal way.
    """
    import atexit
    import os
    import threading

    status = main()
    run_exitfuncs = getattr(atexit, "_run_exitfuncs", None)
    if run_exitfuncs is None or threading.active_count() > 1:
        sys.exit(status)
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except (OSError, ValueError):  # a reader gone or a stream closed: the normal exit reports it as it would
        sys.exit(status)
    run_exitfuncs()
    with contextlib.suppress(OSError, ValueError):
        sys.stdout.flush()  # what a handler printed
        sys.stderr.flush()
    os._exit(status)


if __name__ == "__main__":
    entry()
