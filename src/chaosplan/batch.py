r"""Batches of runs (``chaosplan batch``): many configs, or configs over a grid of overrides.

Every config given, crossed with every value of every ``--set KEY.PATH=V1,V2,...``
(the cartesian product of the grids), is one *case*: the config with those keys
set, validated and resolved (:func:`chaosplan.runner.run_folder_config`), solved as
``chaosplan run`` solves it, and written to its own run folder ``OUT/<case>/``. The
cases run on an engine (:mod:`chaosplan.distributed`: here one after another, or on
Dask workers), and ``OUT/batch.csv`` / ``OUT/batch.json`` list every case's status,
objective, t_f, iterations and times, rewritten (atomically) after every case, so an
interrupted batch keeps what it finished.

* **Bad input first.** Every ``--set`` is checked before any case runs: its syntax,
  its key path against every config (an index beyond a list, a key below a number)
  and the schema (an unknown key), its values (a non-finite number), and every
  config it makes (validated and resolved as a case would be). Each error names the
  key. A config file that does not load or validate on its own is not bad ``--set``
  input: its cases are recorded as ``invalid`` and the others run.
* **A failed case does not stop the others.** IPOPT failing (``solver_failed``), a
  plan failing its own checks (``check_failed``, written with ``success: false`` as
  ``chaosplan run`` writes it), an error of the case (``error``), a worker lost more
  often than the scheduler retries: each is recorded with its message.
* **Resumable.** A case is *done* when its folder holds a finished ``result.json``
  (``chaosplan run`` writes it last) beside a ``config.yaml`` of the same resolved
  config; running the same batch again skips it (``skipped`` in the table) and runs
  only the rest. A case whose folder holds a finished run of another config is run
  again, its old ``result.json`` removed first.
"""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import math
import copy
import re
import tempfile
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence, TextIO

import yaml

from chaosplan.config import eval_number, key_path, load_config, parse_config
from chaosplan.distributed import Engine, SerialEngine, TaskFailed, read_folder_files, write_folder_files
from chaosplan.errors import ChaosplanError, ConfigError, PlanningError
from chaosplan.output import RESULT_FORMAT, atomic_write, write_json

__all__ = [
    "BATCH_FORMAT",
    "STATUS_EXIT",
    "BatchResult",
    "Case",
    "CaseRecord",
    "Override",
    "parse_set",
    "plan_cases",
    "run_batch",
    "summary",
    "write_tables",
]

#: Format tag of ``batch.json``.
BATCH_FORMAT = "chaosplan.batch/1"
#: A case's status, and the exit status ``chaosplan run`` would have given it.
STATUS_EXIT = {"ok": 0, "check_failed": 4, "solver_failed": 3, "invalid": 2, "error": 1, "pending": None}
_SEGMENT = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)\Z")
_NON_FINITE = re.compile(r"[+-]?(\.?nan|\.?inf|infinity)\Z", re.I)


# --------------------------------------------------------------------------- #
# --set KEY.PATH=V1,V2,...
# --------------------------------------------------------------------------- #
@dataclass(frozen=True)
class Override:
    """One ``--set``: a key path and the values of its grid.

    Attributes:
        key: The key path as written (``uncertainty.parameters[0].distribution.std``).
        path: Its parts: names and list indices (``["uncertainty", "parameters", 0, ...]``).
        values: The values, parsed (numbers as numbers, YAML otherwise).
        texts: The values as written (they name the case folders).
    """

    key: str
    path: tuple[str | int, ...]
    values: tuple[Any, ...]
    texts: tuple[str, ...]


def _key_parts(key: str) -> tuple[str | int, ...]:
    """``a.b[0].c`` -> ``("a", "b", 0, "c")``; a malformed path is a ConfigError naming it."""
    parts: list[str | int] = []
    for seg in key.split("."):
        m = _SEGMENT.match(seg)
        if m is None:
            raise ConfigError(f"--set {key}", "a key path is names joined by '.', each with optional list indices "
                                              "[i], e.g. uncertainty.parameters[0].distribution.std")
        parts.append(m.group(1))
        parts += [int(i) for i in re.findall(r"\[(\d+)\]", m.group(2))]
    return tuple(parts)


def _split_values(text: str) -> list[str]:
    """Split ``v1,v2,...`` at the commas outside brackets and braces (``[0, 1],[1, 0]`` is two values)."""
    out, depth, cur = [], 0, ""
    for ch in text:
        if ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        if ch == "," and depth == 0:
            out.append(cur)
            cur = ""
        else:
            cur += ch
    out.append(cur)
    return [v.strip() for v in out]


def _finite(value: Any, where: str, text: str) -> None:
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(where, f"{text!r} is not a finite number")
    if isinstance(value, dict):
        for v in value.values():
            _finite(v, where, text)
    elif isinstance(value, list):
        for v in value:
            _finite(v, where, text)


def _parse_value(text: str, where: str) -> Any:
    """A number (``0.1``, ``1e-3``, ``pi/6``, ``3``), else the YAML value (``true``, ``[0, 1]``, ``uniform``)."""
    if text == "":
        raise ConfigError(where, "an empty value (write the values as V1,V2,...)")
    if _NON_FINITE.match(text):
        raise ConfigError(where, f"{text!r} is not a finite number")
    if re.fullmatch(r"[+-]?\d+", text):
        return int(text)
    try:
        return eval_number(text)
    except ArithmeticError:  # 1e400, 1/0
        raise ConfigError(where, f"{text!r} is not a finite number") from None
    except (SyntaxError, ValueError):
        pass
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        problem = getattr(exc, "problem", None) or " ".join(str(exc).split())
        raise ConfigError(where, f"{text!r} is not a value (YAML: {problem})") from None
    _finite(value, where, text)
    return value


def parse_set(text: str) -> Override:
    """One ``--set KEY.PATH=V1,V2,...``.

    Raises:
        ConfigError: No ``=``, a malformed key path, an empty or non-finite value; the path is ``--set KEY``.
    """
    key, eq, values = text.partition("=")
    key = key.strip()
    if not eq or not key:
        raise ConfigError("--set", f"expected KEY.PATH=V1,V2,... (e.g. uncertainty.parameters[0].distribution.std=0.1,0.2), got {text!r}")
    where = f"--set {key}"
    path = _key_parts(key)
    texts = _split_values(values)
    parsed = [_parse_value(v, where) for v in texts]
    unique: dict[str, Any] = {}
    for t, v in zip(texts, parsed):
        unique.setdefault(t, v)
    return Override(key, path, tuple(unique.values()), tuple(unique))


def _apply(data: dict[str, Any], ov: Override, value: Any, source: str) -> None:
    """Set ``ov.path`` in a config mapping to ``value`` (missing sections are created, list entries must exist)."""
    node: Any = data
    where = f"--set {ov.key}"
    for i, part in enumerate(ov.path):
        last = i == len(ov.path) - 1
        here = key_path(ov.path[:i]) or "the top level"
        if isinstance(part, int):
            if not isinstance(node, list):
                raise ConfigError(where, f"{source}: {here} is not a list, it has no [{part}]")
            if part >= len(node):
                raise ConfigError(where, f"{source}: {here} has {len(node)} entr{'y' if len(node) == 1 else 'ies'}, no [{part}]")
        elif not isinstance(node, dict):
            raise ConfigError(where, f"{source}: {here} is a value, not a section with a key {part!r}")
        if last:
            node[part] = value
        elif isinstance(part, str) and part not in node:
            if isinstance(ov.path[i + 1], int):
                raise ConfigError(where, f"{source}: {key_path(ov.path[: i + 1])} is not set, it has no [{ov.path[i + 1]}]")
            node[part] = {}
            node = node[part]
        else:
            node = node[part]


# --------------------------------------------------------------------------- #
# Cases
# --------------------------------------------------------------------------- #
@dataclass
class Case:
    """One config with one value of every ``--set``.

    Attributes:
        name: Its folder's name in the output folder.
        config: The config file as given.
        overrides: ``{key: value}`` of the ``--set`` values of this case.
        texts: The values as written.
        resolved: The validated, self-contained config (what ``config.yaml`` holds), or None when invalid.
        base_dir: The folder relative paths of the config are taken from.
        error: Why the config file does not load or validate on its own (the case is ``invalid``).
    """

    name: str
    config: Path
    overrides: dict[str, Any]
    texts: dict[str, str]
    resolved: dict[str, Any] | None
    base_dir: str
    error: str | None = None


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._=+-]+", "_", text).strip("_") or "_"


def _label(ov: Override) -> str:
    """The last name of a key path with its indices: ``std``, ``qf.1``."""
    i = max(j for j, p in enumerate(ov.path) if isinstance(p, str))
    return ".".join(str(p) for p in ov.path[i:])


def _resolve(data: dict[str, Any], path: Path) -> dict[str, Any]:
    """Validate a config mapping and build its scenario: the mapping ``config.yaml`` would hold."""
    from chaosplan.runner import run_folder_config
    from chaosplan.scenario import build_scenario

    cfg = parse_config(data, str(path))
    return run_folder_config(build_scenario(cfg, path.resolve().parent))


def plan_cases(configs: Sequence[str | Path], sets: Sequence[str | Override] = ()) -> list[Case]:
    """Every case of a batch, each validated and resolved; nothing is solved.

    Raises:
        ConfigError: Bad ``--set`` input (syntax, a key path that does not fit a config, a
            non-finite number, a config it makes that does not validate): the path names the
            ``--set`` key, the message the config.
    """
    overrides = [s if isinstance(s, Override) else parse_set(s) for s in sets]
    keys = [o.key for o in overrides]
    if len(set(keys)) != len(keys):
        dup = next(k for k in keys if keys.count(k) > 1)
        raise ConfigError(f"--set {dup}", "given twice (write its values as one list: KEY=V1,V2,...)")
    if not configs:
        raise ConfigError("", "chaosplan batch needs at least one config")
    cases: list[Case] = []
    seen: set[tuple[str, tuple[str, ...]]] = set()
    for given in configs:
        path = Path(given)
        base = str(path.resolve().parent)
        try:
            if not path.is_file():
                raise ConfigError("", f"config file {str(path)!r} not found")
            data = yaml.safe_load(path.read_text())
            _resolve(data, path)  # the config on its own
        except (ChaosplanError, yaml.YAMLError) as exc:
            data, error = None, f"{path}: {' '.join(str(exc).split())}"
        else:
            error = None
        for combo in itertools.product(*[list(zip(o.texts, o.values)) for o in overrides]):
            texts = {o.key: t for o, (t, _) in zip(overrides, combo)}
            ident = (str(path.resolve()), tuple(texts.values()))
            if ident in seen:
                continue
            seen.add(ident)
            resolved = None
            if data is not None:
                case_data = copy.deepcopy(data)
                for o, (t, v) in zip(overrides, combo):
                    _apply(case_data, o, v, str(path))
                try:
                    resolved = _resolve(case_data, path)
                except ChaosplanError as exc:
                    what = ", ".join(f"{k}={t}" for k, t in texts.items())
                    key = _blame(exc, overrides)
                    raise ConfigError(f"--set {key}", f"{path} with {what}: {exc}") from None
            name = _slug(path.stem) + "".join(f"__{_slug(_label(o))}={_slug(t)}" for o, (t, _) in zip(overrides, combo))
            cases.append(Case(name, path, {o.key: v for o, (_, v) in zip(overrides, combo)}, texts, resolved, base, error))
    _unique_names(cases)
    return cases


def _blame(exc: ChaosplanError, overrides: list[Override]) -> str:
    """The ``--set`` key an error of an overridden config is about (its key path starts with it), else all of them."""
    path = getattr(exc, "path", "") or ""
    for o in overrides:
        if path == o.key or path.startswith((o.key + ".", o.key + "[")) or o.key.startswith((path + ".", path + "[")):
            return o.key
    return ", ".join(o.key for o in overrides)


def _unique_names(cases: list[Case]) -> None:
    """Cases whose folder names collide (two configs of one name, keys of one last name) get a digest of what they are."""
    counts: dict[str, int] = {}
    for c in cases:
        counts[c.name] = counts.get(c.name, 0) + 1
    for c in cases:
        if counts[c.name] > 1:
            ident = json.dumps([str(c.config.resolve()), sorted(c.texts.items())])
            c.name += "-" + hashlib.sha256(ident.encode()).hexdigest()[:8]


# --------------------------------------------------------------------------- #
# Running a case (on a worker or here)
# --------------------------------------------------------------------------- #
@dataclass
class CaseRecord:
    """One row of ``batch.csv`` / ``batch.json`` (docs/outputs.md).

    Attributes:
        case, config, folder: The case's name, its config file, its folder (relative to the output folder).
        overrides: ``{key: value}`` of its ``--set`` values.
        status: ``ok``, ``check_failed``, ``solver_failed``, ``invalid``, ``error`` or ``pending``.
        exit: The exit status ``chaosplan run`` would have given it (None while pending).
        skipped: Done by an earlier run of the batch (its folder was kept, nothing was solved).
    """

    case: str
    config: str
    folder: str
    overrides: dict[str, Any]
    status: str = "pending"
    exit: int | None = None
    skipped: bool = False
    solver_status: str | None = None
    objective_name: str | None = None
    objective: float | None = None
    t_f: float | None = None
    iterations: int | None = None
    build_time: float | None = None
    start_time: float | None = None
    setup_time: float | None = None
    solve_time: float | None = None
    wall_time: float | None = None
    checks_failed: list[str] = field(default_factory=list)
    message: str = ""

    @property
    def failed(self) -> bool:
        return self.status not in ("ok", "pending")

    def from_result(self, result: dict[str, Any]) -> CaseRecord:
        """Fill the solver's fields from a ``result.json`` mapping."""
        from chaosplan.runner import failed_checks

        checks = result.get("checks") or {}
        self.checks_failed = [k for k, c in checks.items() if not c.get("passed", True)]
        self.status = "ok" if result.get("success", False) else "check_failed"
        self.exit = STATUS_EXIT[self.status]
        self.solver_status = result.get("status")
        obj = result.get("objective") or {}
        self.objective_name, self.objective = obj.get("name"), obj.get("value")
        self.t_f, self.iterations = result.get("t_f"), result.get("iterations")
        self.build_time, self.start_time, self.setup_time, self.solve_time = (
            result.get(k) for k in ("build_time", "start_time", "setup_time", "solve_time"))
        self.message = "; ".join(failed_checks(result))
        return self

    def row(self) -> dict[str, Any]:
        """The record as one flat table row (``batch.csv``)."""
        d = self.to_dict()
        d["overrides"] = "; ".join(f"{k}={json.dumps(v)}" for k, v in self.overrides.items())
        d["checks_failed"] = ";".join(self.checks_failed)
        return d

    def to_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass(frozen=True)
class _CaseSpec:
    """The options of every case of a batch (sent to each worker once)."""

    plots: bool
    html: bool
    n_grid: int


@dataclass
class _CaseOutcome:
    """A case run on a worker: its record's fields and its run folder's files (none when it failed to solve)."""

    status: str
    result: dict[str, Any] | None
    files: dict[str, bytes]
    wall_time: float
    message: str = ""
    solver_status: str | None = None
    iterations: int | None = None


def _run_case(spec: _CaseSpec, item: tuple[dict[str, Any], str]) -> _CaseOutcome:
    """Solve one case and write its run folder into a temporary folder; an engine task.

    Every error is caught and returned (a case's failure is recorded, not retried):
    only a worker that dies makes the scheduler run the case again.
    """
    from chaosplan.run_writer import write_outputs
    from chaosplan.runner import run_scenario
    from chaosplan.scenario import build_scenario

    config, base_dir = item
    t0 = time.perf_counter()
    try:
        cfg, base = load_config(config, base_dir=base_dir)
        res = run_scenario(build_scenario(cfg, base))
        with tempfile.TemporaryDirectory(prefix="chaosplan-batch-") as tmp:
            write_outputs(res, tmp, plots=spec.plots, html=spec.html)
            files = read_folder_files(tmp)
    except PlanningError as exc:
        return _CaseOutcome("solver_failed", None, {}, time.perf_counter() - t0, str(exc), exc.status, exc.iterations)
    except ChaosplanError as exc:
        return _CaseOutcome("invalid", None, {}, time.perf_counter() - t0, str(exc))
    except Exception as exc:  # noqa: BLE001 - recorded with the case; the batch goes on
        where = traceback.extract_tb(exc.__traceback__)[-1]
        return _CaseOutcome("error", None, {}, time.perf_counter() - t0,
                            f"{type(exc).__name__}: {exc} ({Path(where.filename).name}:{where.lineno})")
    return _CaseOutcome("ran", res.result, files, time.perf_counter() - t0)


# --------------------------------------------------------------------------- #
# The batch
# --------------------------------------------------------------------------- #
@dataclass
class BatchResult:
    """Every case of a batch, in the order they were planned."""

    out: Path
    configs: list[str]
    sets: dict[str, list[Any]]
    engine: dict[str, Any]
    records: list[CaseRecord]
    seconds_total: float = 0.0

    @property
    def failed(self) -> list[CaseRecord]:
        return [r for r in self.records if r.failed]

    def to_dict(self) -> dict[str, Any]:
        """``batch.json``'s content."""
        return {
            "format": BATCH_FORMAT,
            "configs": self.configs,
            "sets": self.sets,
            "engine": self.engine,
            "n_cases": len(self.records),
            "n_ok": sum(r.status == "ok" for r in self.records),
            "n_failed": len(self.failed),
            "n_skipped": sum(r.skipped for r in self.records),
            "n_pending": sum(r.status == "pending" for r in self.records),
            "seconds_total": self.seconds_total,
            "cases": [r.to_dict() for r in self.records],
        }


def _done(folder: Path, resolved: dict[str, Any]) -> dict[str, Any] | None:
    """The folder's ``result.json`` when it is a finished run of this resolved config, else None."""
    result_path, config_path = folder / "result.json", folder / "config.yaml"
    if not (result_path.is_file() and config_path.is_file()):
        return None
    try:
        result = json.loads(result_path.read_text())
        kept = yaml.safe_load(config_path.read_text())
    except (OSError, ValueError, yaml.YAMLError):
        return None
    if not isinstance(result, dict) or result.get("format") != RESULT_FORMAT:
        return None
    # config.yaml is written by yaml.safe_dump of the resolved config: compare through the same round trip.
    same = yaml.safe_load(yaml.safe_dump(resolved, sort_keys=False, default_flow_style=None))
    return result if kept == same else None


def write_tables(batch: BatchResult) -> list[Path]:
    """Write ``batch.csv`` and ``batch.json`` into the output folder, both atomically."""
    batch.out.mkdir(parents=True, exist_ok=True)
    rows = [r.row() for r in batch.records]
    fields = list(CaseRecord.__dataclass_fields__)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: ("" if v is None else (f"{v:.10g}" if isinstance(v, float) else v)) for k, v in r.items()})
    text = buf.getvalue()
    path = batch.out / "batch.csv"
    atomic_write(path, lambda fh: fh.write(text))
    return [path, write_json(batch.out / "batch.json", batch.to_dict())]


def _line(k: int, n: int, r: CaseRecord) -> str:
    head = f"  [{k}/{n}] {r.case}: {r.status}"
    if r.skipped:
        head += " (done before: skipped)"
    if r.objective is not None:
        head += f", {r.objective_name} = {r.objective:.6g}, t_f = {r.t_f:.4f} s, {r.iterations} iterations"
    if r.wall_time is not None and not r.skipped:
        head += f", {r.wall_time:.1f} s"
    if r.message:
        head += f": {r.message}"
    return head


def run_batch(
    configs: Sequence[str | Path],
    out_dir: str | Path,
    sets: Sequence[str | Override] = (),
    engine: Engine | None = None,
    plots: bool = True,
    html: bool = True,
    progress: TextIO | None = None,
    n_grid: int = 401,
    cases: list[Case] | None = None,
) -> BatchResult:
    """Run every case of a batch (module docstring) and write its folders and tables.

    Args:
        configs: Config files.
        out_dir: The output folder (created): ``<case>/``, ``batch.csv``, ``batch.json``.
        sets: ``--set`` overrides (``"KEY.PATH=V1,V2"`` or :class:`Override`).
        engine: Where the cases run (:func:`chaosplan.distributed.open_engine`); default here.
        plots, html: Write each run folder's plots and ``plan.html``.
        progress: Stream for one line per case (None: quiet).
        n_grid: Times of each run's evaluation grid.
        cases: The cases, when :func:`plan_cases` made them already (``chaosplan batch`` checks
            its input before it starts a cluster).

    Returns:
        The records, in the order of the cases.

    Raises:
        ConfigError: Bad ``--set`` input, before any case runs (nothing is written then).
    """
    t_start = time.perf_counter()
    cases = cases if cases is not None else plan_cases(configs, sets)
    engine = engine if engine is not None else SerialEngine()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    overrides = [s if isinstance(s, Override) else parse_set(s) for s in sets]
    records = [CaseRecord(c.name, str(c.config), c.name, c.overrides) for c in cases]
    batch = BatchResult(out, [str(c) for c in configs], {o.key: list(o.values) for o in overrides}, engine.to_dict(), records)
    todo: list[int] = []
    shown = 0
    for i, (case, rec) in enumerate(zip(cases, records)):
        if case.resolved is None:
            rec.status, rec.exit, rec.message = "invalid", STATUS_EXIT["invalid"], case.error or ""
        elif (result := _done(out / case.name, case.resolved)) is not None:
            rec.from_result(result).skipped = True
        else:
            (out / case.name / "result.json").unlink(missing_ok=True)  # a finished run of another config: stale
            todo.append(i)
            continue
        shown += 1
        if progress is not None:
            progress.write(_line(shown, len(cases), rec) + "\n")
    write_tables(batch)
    if progress is not None and todo:
        progress.write(f"chaosplan: batch: {len(todo)} of {len(cases)} cases to run on {engine.description}\n")
    items = [(cases[i].resolved, cases[i].base_dir) for i in todo]
    for j, outcome in engine.map(_run_case, items, shared=_CaseSpec(plots, html, n_grid), name="chaosplan-batch",
                                 raise_errors=False):
        case, rec = cases[todo[j]], records[todo[j]]
        _record(rec, outcome, out / case.name)
        batch.seconds_total = time.perf_counter() - t_start
        write_tables(batch)
        shown += 1
        if progress is not None:
            progress.write(_line(shown, len(cases), rec) + "\n")
    batch.seconds_total = time.perf_counter() - t_start
    for r in engine.rescheduled():
        rec = records[todo[r.index]]
        rec.message = (rec.message + "; " if rec.message else "") + f"run {r.attempts} times ({r.reason})"
    write_tables(batch)
    return batch


def _record(rec: CaseRecord, outcome: _CaseOutcome | TaskFailed, folder: Path) -> None:
    """Fill a record from what its task returned, writing the run folder when it solved."""
    if isinstance(outcome, TaskFailed):
        rec.status, rec.exit, rec.message = "error", STATUS_EXIT["error"], outcome.message
        return
    rec.wall_time = outcome.wall_time
    if outcome.status == "ran":
        assert outcome.result is not None
        write_folder_files(folder, outcome.files)  # result.json last
        rec.from_result(outcome.result)
        return
    rec.status, rec.exit, rec.message = outcome.status, STATUS_EXIT[outcome.status], outcome.message
    rec.solver_status, rec.iterations = outcome.solver_status, outcome.iterations


def summary(batch: BatchResult) -> str:
    """One line: how many cases ran, were skipped, failed, and the failed ones with why."""
    n = len(batch.records)
    ok = sum(r.status == "ok" for r in batch.records)
    skipped = sum(r.skipped for r in batch.records)
    text = f"{ok} of {n} cases ok ({skipped} done before, skipped)"
    if batch.failed:
        text += f"; {len(batch.failed)} failed: " + "; ".join(
            f"{r.case}: {r.status}" + (f" ({r.solver_status})" if r.status == "solver_failed" and r.solver_status else "")
            for r in batch.failed)
    return text

