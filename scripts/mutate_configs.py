#!/usr/bin/env python
r"""Mutation campaign on the bundled configs: does every bad value stop where the scenario is resolved?

Every bundled config (``configs/*.yaml``) is mutated one value at a time, and each
mutant is validated the way ``chaosplan check`` starts: :func:`~chaosplan.config.parse_config`
and :func:`~chaosplan.scenario.build_scenario` (robot, uncertainty, gPC collocation,
spline, constraint data), *not* the NLP. The mutations of a numeric leaf (an int, a
float, or an angle expression such as ``pi/6``):

``nan``, ``inf``, ``-inf``
    non-finite: must be refused (a ChaosplanError), except an infinity where the
    config documents one (:data:`chaosplan.config.INFINITY_ALLOWED`: a torque bound on
    its own side, no bound);
``negative``, ``zero``, ``huge``
    ``-|v|`` (``-1`` for 0), ``0``, ``1e300`` (a float) or ``10**9`` (an int): may be
    accepted or refused, must not crash;
``wrong type``
    the string ``"not-a-number"``: must be refused.

Every other scalar leaf (a string or a bool) gets ``wrong type`` (a number for a
string, a string for a bool). Each case runs in a forked child with a time limit
(``--timeout``) and an address-space limit (``--memory``), so that a hang or a huge
allocation is a finding, not a stuck or swapping machine.

The findings, printed as tables:

* cases *accepted with a non-finite value*,
* cases ending in an exception that is not a :class:`~chaosplan.errors.ChaosplanError`
  (a traceback for the user; also a killed or timed-out child),
* *slow* cases (validation longer than ``--slow`` seconds).

The default is a check: the exit status is 1 if any case is accepted with a
non-finite value or crashes (``--check`` says the same explicitly), 0 otherwise.
Slow cases are reported, not failed on.

Usage::

    python scripts/mutate_configs.py                      # every config, every leaf; about a minute
    python scripts/mutate_configs.py --check              # the same (the default is a check)
    python scripts/mutate_configs.py --config 'pick_place_inverse*' --verbose
    python scripts/mutate_configs.py --json cases.json    # also write every case
"""

from __future__ import annotations

import argparse
import copy
import fnmatch
import json
import math
import multiprocessing as mp
import os
import resource
import sys
import time
import traceback
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Iterator

import yaml

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"

NON_FINITE = ("nan", "inf", "-inf")
#: Where the configs document an infinity (a torque bound of ``.inf``: none); chaosplan.config.INFINITY_ALLOWED.
_TORQUE_INFINITIES = {("constraints", "torque", "upper"): math.inf, ("constraints", "torque", "lower"): -math.inf}


@dataclass
class Case:
    """One mutant: which config, which leaf, which mutation, and what validation did."""

    config: str
    key: str
    mutation: str
    value: str
    outcome: str = ""  # accepted | refused | crash | timeout
    error: str = ""  # the exception's type and message (first line)
    seconds: float = 0.0
    finding: str = ""  # non-finite accepted | crash | ""






def leaves(data: Any, loc: tuple[Any, ...] = ()) -> Iterator[tuple[tuple[Any, ...], Any]]:
    """Every scalar leaf of a config mapping with its location."""
    if isinstance(data, dict):
        for key, value in data.items():
            yield from leaves(value, (*loc, key))
    elif isinstance(data, list):
        for i, value in enumerate(data):
            yield from leaves(value, (*loc, i))
    else:
        yield loc, data


def mutations(value: Any) -> list[tuple[str, Any]]:
    """The mutations of one leaf: ``(name, new value)``."""
    from chaosplan.config import eval_number, is_number

    if is_number(value):
        v = eval_number(value) if isinstance(value, str) else value
        huge: Any = 10**9 if isinstance(value, int) else 1e300
        negative: Any = -abs(v) if v != 0 else (-1 if isinstance(value, int) else -1.0)
        return [("nan", math.nan), ("inf", math.inf), ("-inf", -math.inf), ("negative", negative),
                ("zero", 0 if isinstance(value, int) else 0.0), ("wrong type", "not-a-number"), ("huge", huge)]
    if isinstance(value, bool):
        return [("wrong type", "maybe")]
    if isinstance(value, str):
        return [("wrong type", 12345)]
    return []


def with_value(d: dict[str, Any], loc: tuple[Any, ...], value: Any) -> dict[str, Any]:
    d = copy.deepcopy(d)
    node: Any = d
    for part in loc[:-1]:
        node = node[part]
    node[loc[-1]] = value
    return d


def _meaningful_infinity(loc: tuple[Any, ...], mutation: str) -> bool:
    import chaosplan.config

    table = getattr(chaosplan.config, "INFINITY_ALLOWED", _TORQUE_INFINITIES)  # older checkouts: the documented use
    allowed = table.get(tuple(str(p) for p in loc if not isinstance(p, int)))
    return allowed is not None and mutation in ("inf", "-inf") and float(mutation) == allowed


# ---------------------------------------------------------------------------- one case, in a child
def _limit_memory(megabytes: int) -> None:
    """Cap the child's address space at its current size plus ``megabytes``."""
    try:
        with open("/proc/self/statm") as fh:
            pages = int(fh.read().split()[0])
        current = pages * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError):
        current = 0
    limit = current + megabytes * 2**20
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))


def _validate(data: dict[str, Any], memory_mb: int, conn: Any) -> None:
    from chaosplan.config import parse_config
    from chaosplan.errors import ChaosplanError
    from chaosplan.scenario import build_scenario

    _limit_memory(memory_mb)
    t0 = time.perf_counter()
    try:
        build_scenario(parse_config(data), CONFIGS)
        result = ("accepted", "")
    except ChaosplanError as exc:
        result = ("refused", f"{type(exc).__name__}: {exc}".splitlines()[0])
    except BaseException as exc:  # noqa: BLE001 - the point is to find these
        frame = traceback.extract_tb(exc.__traceback__)[-1] if exc.__traceback__ else None
        where = f" [{Path(frame.filename).name}:{frame.lineno}]" if frame else ""
        result = ("crash", f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}{where}")
    conn.send((*result, time.perf_counter() - t0))
    conn.close()


def run_case(ctx: Any, data: dict[str, Any], timeout: float, memory_mb: int) -> tuple[str, str, float]:
    """Validate one mutant in a forked child: ``(outcome, error, seconds)``."""
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_validate, args=(data, memory_mb, child))
    t0 = time.perf_counter()
    proc.start()
    child.close()
    try:
        if parent.poll(timeout):
            outcome, error, seconds = parent.recv()
        else:
            outcome, error, seconds = "timeout", f"no result after {timeout:g} s", time.perf_counter() - t0
    except EOFError:  # the child died without a word (killed: memory, a signal)
        outcome, error, seconds = "crash", "", time.perf_counter() - t0
    finally:
        if proc.is_alive():
            proc.kill()
        proc.join()
        parent.close()
    if outcome == "crash" and not error:
        error = f"the child died (exit code {proc.exitcode})"
    return outcome, error, seconds


# ---------------------------------------------------------------------------- the campaign
def campaign(paths: list[Path], timeout: float, memory_mb: int, verbose: bool) -> list[Case]:
    ctx = mp.get_context("fork")  # the children inherit the imported chaosplan, Pinocchio, CasADi
    import chaosplan.scenario  # noqa: F401 - import once, before forking
    from chaosplan.config import key_path as config_key_path

    cases: list[Case] = []
    for path in paths:
        base = yaml.safe_load(path.read_text())
        outcome, error, _ = run_case(ctx, base, timeout, memory_mb)
        if outcome != "accepted":
            raise SystemExit(f"{path.name} itself does not validate: {outcome} {error}")
        for loc, value in leaves(base):
            for name, new in mutations(value):
                case = Case(path.name, config_key_path(loc), name, repr(new))
                case.outcome, case.error, case.seconds = run_case(ctx, with_value(base, loc, new), timeout, memory_mb)
                if case.outcome == "accepted" and name in NON_FINITE and not _meaningful_infinity(loc, name):
                    case.finding = "non-finite accepted"
                elif case.outcome in ("crash", "timeout"):
                    case.finding = "crash"
                cases.append(case)
                if verbose:
                    print(f"{case.config:50s} {case.key:45s} {name:10s} {case.outcome:8s} {case.seconds:6.3f} s  {case.error[:100]}",
                          flush=True)
    return cases


def _table(rows: list[list[str]], header: list[str]) -> str:
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
    line = lambda r: "  ".join(str(c).ljust(w) for c, w in zip(r, widths)).rstrip()  # noqa: E731
    return "\n".join([line(header), line(["-" * w for w in widths]), *(line(r) for r in rows)])


def report(cases: list[Case], slow: float) -> str:
    out = []
    by_config: dict[str, list[Case]] = {}
    for c in cases:
        by_config.setdefault(c.config, []).append(c)
    rows = []
    for name, cs in by_config.items():
        nf = [c for c in cs if c.mutation in NON_FINITE]
        rows.append([name, len(cs), sum(c.outcome == "refused" for c in cs), sum(c.outcome == "accepted" for c in cs),
                     f"{sum(c.outcome == 'refused' for c in nf)}/{len(nf)}",
                     sum(c.finding == "non-finite accepted" for c in cs), sum(c.finding == "crash" for c in cs),
                     sum(c.seconds > slow for c in cs), f"{max(c.seconds for c in cs):.3f}"])
    total = ["total", len(cases), sum(c.outcome == "refused" for c in cases), sum(c.outcome == "accepted" for c in cases),
             f"{sum(c.outcome == 'refused' for c in cases if c.mutation in NON_FINITE)}/{sum(c.mutation in NON_FINITE for c in cases)}",
             sum(c.finding == "non-finite accepted" for c in cases), sum(c.finding == "crash" for c in cases),
             sum(c.seconds > slow for c in cases), f"{max((c.seconds for c in cases), default=0):.3f}"]
    out.append(_table([*rows, total], ["config", "cases", "refused", "accepted", "non-finite refused", "non-finite accepted",
                                       "crashes", f"slow (> {slow:g} s)", "max s"]))
    for title, pick in (("accepted with a non-finite value", lambda c: c.finding == "non-finite accepted"),
                        ("crashes (not a ChaosplanError)", lambda c: c.finding == "crash"),
                        (f"slow (> {slow:g} s)", lambda c: c.seconds > slow)):
        chosen = [c for c in cases if pick(c)]
        out.append(f"\n{title}: {len(chosen)}")
        if chosen:
            out.append(_table([[c.config, c.key, c.mutation, c.outcome, f"{c.seconds:.3f}", c.error[:110]] for c in chosen],
                              ["config", "key", "mutation", "outcome", "s", "error"]))
    allowed = [c for c in cases if c.outcome == "accepted" and c.mutation in ("inf", "-inf") and not c.finding]
    if allowed:
        out.append(f"\naccepted infinities where the config documents them (no torque bound): {len(allowed)}")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true", help="the default: exit 1 on a non-finite value accepted or a crash")
    parser.add_argument("--config", default="*.yaml", metavar="GLOB", help="which configs/ files (default: all)")
    parser.add_argument("--timeout", type=float, default=20.0, help="seconds per case before it counts as a crash (default 20)")
    parser.add_argument("--slow", type=float, default=1.0, help="seconds above which a case is reported slow (default 1)")
    parser.add_argument("--memory", type=int, default=2048, metavar="MB", help="address space a case may add (default 2048 MB)")
    parser.add_argument("--json", type=Path, metavar="FILE", help="also write every case as JSON")
    parser.add_argument("--verbose", action="store_true", help="print every case as it finishes")
    args = parser.parse_args(argv)

    sys.path.insert(0, str(ROOT / "src"))  # this checkout's chaosplan, also without an install
    paths = sorted(p for p in CONFIGS.glob("*.yaml") if fnmatch.fnmatch(p.name, args.config))
    if not paths:
        parser.error(f"no configs/{args.config}")
    t0 = time.perf_counter()
    cases = campaign(paths, args.timeout, args.memory, args.verbose)
    print(report(cases, args.slow))
    print(f"\n{len(cases)} cases of {len(paths)} configs in {time.perf_counter() - t0:.1f} s")
    if args.json:
        args.json.write_text(json.dumps([asdict(c) for c in cases], indent=1))
    findings = [c for c in cases if c.finding]
    if findings:
        print(f"mutation check failed: {sum(c.finding == 'non-finite accepted' for c in findings)} non-finite values accepted, "
              f"{sum(c.finding == 'crash' for c in findings)} crashes", file=sys.stderr)
        return 1
    print("mutation check passed: every non-finite value refused, no crash", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
