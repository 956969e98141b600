"""Where independent tasks run: in this process, or on a Dask cluster (``--workers K`` / ``--scheduler ADDRESS``).

Monte Carlo validation (its chunks of draws), the Pareto sweep (its weights) and
``chaosplan batch`` (its cases) are lists of independent tasks. They are handed to
an *engine*, which runs ``fn(shared, item)`` for every item and yields
``(index, result)`` as each finishes:

* :class:`SerialEngine` (the default, and the only one without Dask): one task after
  another, in order, in this process.
* :class:`DaskEngine`: ``dask.distributed`` futures (``Client.submit`` with
  ``retries``, ``as_completed``) on a :class:`~distributed.LocalCluster` of ``K``
  worker processes with one thread each (``--workers K``), or on a cluster the user
  started (``--scheduler ADDRESS``: ``dask scheduler`` / ``dask worker``, or
  dask-jobqueue). A worker that dies takes no result with it: the scheduler runs its
  tasks again on another worker (Dask's own rescheduling; ``retries`` covers a task
  that raised), and :meth:`DaskEngine.rescheduled` reads from the scheduler's
  transition log (``Client.story``) which tasks were run again and why, for the reports.

The ``shared`` argument goes with every task. It is small (a config, a plan: about
6 kB pickled), and a future of its own that every task depended on made the
scheduler place every task on the worker holding it (measured: 2 workers no faster
than 1); scattered data would also be lost with its worker. Chaosplan's own errors
raised by a task are returned as values and raised again here with their type (they
are not retried: a bad config stays bad).

Dask is the optional extra ``distributed`` (``pip install "chaosplan[distributed]"``);
only this module imports it, and only when a Dask engine is opened.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from chaosplan.errors import ChaosplanError
from chaosplan.output import atomic_write

__all__ = [
    "DASK_HINT",
    "RETRIES",
    "DaskEngine",
    "DistributedError",
    "Engine",
    "Rescheduled",
    "SerialEngine",
    "TaskFailed",
    "dask_available",
    "open_engine",
    "read_folder_files",
    "write_folder_files",
]

#: How to install what ``--workers`` and ``--scheduler`` need.
DASK_HINT = 'pip install "chaosplan[distributed]"'
#: Times a task that raised (not one of chaosplan's errors) is run again (``Client.submit(retries=...)``).
#: A task on a worker that dies is rescheduled by the scheduler itself, up to its
#: ``distributed.scheduler.allowed-failures`` (3 by default), then fails with ``KilledWorker``.
RETRIES = 3
#: Seconds to wait for a user's scheduler to answer, and for its first worker (workers started by a
#: batch system may take a while).
CONNECT_TIMEOUT = 10.0
WORKER_TIMEOUT = 60.0


class DistributedError(ChaosplanError):
    """Dask is missing, the scheduler cannot be reached, its workers cannot run chaosplan, or a task kept killing its workers."""


def dask_available() -> bool:
    """Whether ``dask.distributed`` can be imported (the ``distributed`` extra is installed)."""
    return importlib.util.find_spec("distributed") is not None


@dataclass
class Rescheduled:
    """A task the scheduler ran more than once.

    Attributes:
        index: The item's index in :meth:`Engine.map`.
        attempts: Times the scheduler gave the task to a worker (to run, or queued there).
        reason: ``worker lost`` (its worker died or left while it was assigned there) or
            ``raised`` (it raised and was retried), from the scheduler's transition log.
    """

    index: int
    attempts: int
    reason: str


@dataclass
class TaskFailed:
    """What :meth:`Engine.map` yields for a task that failed, with ``raise_errors=False``."""

    message: str
    killed_worker: bool = False


@dataclass
class _Raised:
    """A chaosplan error raised by a task, carried back as a value.

    chaosplan's exceptions take their own constructor arguments (``ConfigError(path,
    message)``), which ``pickle`` cannot replay; this carries the class, the message
    and the attributes, and :meth:`rebuild` makes the same exception again.
    """

    module: str
    name: str
    args: tuple[Any, ...]
    state: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def of(cls, exc: ChaosplanError) -> _Raised:
        return cls(type(exc).__module__, type(exc).__qualname__, tuple(exc.args), dict(vars(exc)))

    def rebuild(self) -> ChaosplanError:
        try:
            kind = getattr(importlib.import_module(self.module), self.name)
        except (ImportError, AttributeError):
            kind = ChaosplanError
        exc = kind.__new__(kind)
        Exception.__init__(exc, *self.args)
        exc.__dict__.update(self.state)
        return exc


def _call(fn: Callable[[Any, Any], Any], shared: Any, item: Any) -> Any:
    """Run one task on a worker; chaosplan's own errors come back as values (not retried)."""
    try:
        return fn(shared, item)
    except ChaosplanError as exc:
        return _Raised.of(exc)


#: What every worker imports when the engine opens (Pinocchio, CasADi, coal: about a
#: second), all workers at once, so that the first tasks do not each pay for it.
WARM_MODULES = ("chaosplan.validation", "chaosplan.runner")


def _import(*modules: str) -> None:
    for name in modules:
        importlib.import_module(name)


class Engine:
    """Runs ``fn(shared, item)`` for every item; see :class:`SerialEngine` and :class:`DaskEngine`.

    Attributes:
        kind: ``serial`` or ``dask``.
        description: One line for the reports (``serial (this process)``, ``Dask LocalCluster, 2 workers``...).
        n_workers: Workers (1 for the serial engine).
        local: Whether the tasks run in this process (then ``fn`` need not be picklable).
    """

    kind = "serial"
    description = "serial (this process)"
    n_workers = 1
    local = True

    def map(
        self, fn: Callable[[Any, Any], Any], items: Sequence[Any], shared: Any = None, name: str = "chaosplan",
        raise_errors: bool = True,
    ) -> Iterator[tuple[int, Any]]:
        """Yield ``(index, fn(shared, items[index]))`` for every item, as each finishes.

        Args:
            fn: A module-level function (it is pickled by reference for the workers).
            items: One per task.
            shared: Passed to every call (sent with every task: keep it small).
            name: Prefix of the tasks' keys (seen on the Dask dashboard).
            raise_errors: Raise a task's error here (the remaining tasks are cancelled);
                False: yield a :class:`TaskFailed` in its place and go on.
        """
        raise NotImplementedError

    def rescheduled(self) -> list[Rescheduled]:
        """The tasks of the last :meth:`map` that were run more than once (none for the serial engine)."""
        return []

    def to_dict(self) -> dict[str, Any]:
        """The engine for the reports: ``kind``, ``description``, ``n_workers``."""
        return {"kind": self.kind, "description": self.description, "n_workers": self.n_workers}


class SerialEngine(Engine):
    """Every task in this process, one after another, in order."""

    def map(
        self, fn: Callable[[Any, Any], Any], items: Sequence[Any], shared: Any = None, name: str = "chaosplan",
        raise_errors: bool = True,
    ) -> Iterator[tuple[int, Any]]:
        for i, item in enumerate(items):
            if raise_errors:
                yield i, fn(shared, item)
                continue
            try:
                value = fn(shared, item)
            except ChaosplanError as exc:
                value = TaskFailed(str(exc))
            yield i, value


class DaskEngine(Engine):
    """Tasks as ``dask.distributed`` futures on a client's cluster.

    Args:
        client: A connected ``distributed.Client``.
        description: For the reports.
        retries: ``Client.submit(retries=...)`` of every task.
    """

    kind = "dask"
    local = False

    def __init__(self, client: Any, description: str = "Dask", retries: int = RETRIES) -> None:
        self.client = client
        self.description = description
        self.retries = retries
        self._keys: list[str] = []
        self._rescheduled: list[Rescheduled] | None = None

    @property
    def n_workers(self) -> int:  # type: ignore[override]
        return len(self.client.scheduler_info().get("workers", {}))

    def map(
        self, fn: Callable[[Any, Any], Any], items: Sequence[Any], shared: Any = None, name: str = "chaosplan",
        raise_errors: bool = True,
    ) -> Iterator[tuple[int, Any]]:
        from distributed import as_completed

        token = uuid.uuid4().hex[:10]
        self._keys = [f"{name}-{token}-{i}" for i in range(len(items))]
        self._rescheduled = None
        futures = [self.client.submit(_call, fn, shared, item, key=key, pure=False, retries=self.retries)
                   for key, item in zip(self._keys, items)]
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            for fut in as_completed(futures):
                i = index[fut.key]
                try:
                    value = fut.result()
                except Exception as exc:  # noqa: BLE001 - the task's own error, or KilledWorker
                    failure = _failure(exc, i)
                    if raise_errors:
                        if failure.killed_worker:
                            raise DistributedError(failure.message) from None
                        raise
                    value = failure
                finally:
                    fut.release()
                if isinstance(value, _Raised):
                    exc = value.rebuild()
                    if raise_errors:
                        raise exc
                    value = TaskFailed(str(exc))
                yield i, value
        finally:
            self.client.cancel([f for f in futures if not f.done()])

    def rescheduled(self) -> list[Rescheduled]:
        if self._rescheduled is None:
            self._rescheduled = _rescheduled_from_story(self.client, self._keys)
        return self._rescheduled

    def to_dict(self) -> dict[str, Any]:
        return {**super().to_dict(), "scheduler": self.client.scheduler.address}


def _failure(exc: BaseException, index: int) -> TaskFailed:
    from distributed import KilledWorker

    if isinstance(exc, KilledWorker):
        return TaskFailed(f"task {index} was running on every worker that died ({exc}); it is not retried again "
                          "(the task may be what kills them: memory, a crash in a compiled library)", killed_worker=True)
    return TaskFailed(f"task {index} failed: {type(exc).__name__}: {exc}")


def _rescheduled_from_story(client: Any, keys: Sequence[str]) -> list[Rescheduled]:
    """Tasks that the scheduler started more than once, read from its transition log (``Client.story``).

    Dask reschedules the tasks of a lost worker without telling the client; the
    scheduler's log of every task's transitions is the one record of it. A transition
    tuple is ``(source, key, start, finish, recommendations, stimulus_id, timestamp)``;
    a task that leaves ``processing`` other than for ``memory`` was taken from its
    worker (stimulus ``handle-worker-cleanup``/``remove-worker``) or raised (``erred``).
    """
    if not keys:
        return []
    try:
        story = client.story(*keys, on_error="ignore")
    except Exception:  # noqa: BLE001 - an older scheduler without the story: the results are still complete
        return []
    position = {k: i for i, k in enumerate(keys)}
    started: dict[str, int] = {}
    reasons: dict[str, set[str]] = {}
    for entry in story:
        if len(entry) < 6 or entry[0] != "scheduler" or entry[1] not in position:
            continue
        key, start, finish = entry[1], entry[2], entry[3]
        if finish == "processing":
            started[key] = started.get(key, 0) + 1
        elif start == "processing" and finish != "memory":
            reasons.setdefault(key, set()).add("raised" if finish == "erred" else "worker lost")
    return [Rescheduled(position[k], started.get(k, 0), ", ".join(sorted(reasons[k])))
            for k in sorted(reasons, key=position.__getitem__)]


def _require_dask(flag: str) -> None:
    if not dask_available():
        raise DistributedError(f"{flag} runs on Dask, which is not installed (dask.distributed): {DASK_HINT}")


def _check_workers(client: Any, where: str) -> None:
    """Every worker imports the same chaosplan as this process (else its tasks would fail one by one)."""
    try:
        client.wait_for_workers(1, timeout=WORKER_TIMEOUT)
    except Exception as exc:  # noqa: BLE001 - TimeoutError, OSError
        raise DistributedError(f"{where} has no worker after {WORKER_TIMEOUT:g} s ({exc}); start one with "
                               "'dask worker ADDRESS'") from None
    ours = importlib.metadata.version("chaosplan")
    versions = client.run(importlib.metadata.version, "chaosplan", on_error="return")
    bad = {w: v for w, v in versions.items() if v != ours}
    if bad:
        shown = "; ".join(f"{w}: {v if isinstance(v, str) else type(v).__name__ + ': ' + str(v)}" for w, v in sorted(bad.items()))
        raise DistributedError(f"the workers of {where} must have chaosplan {ours} installed, as this process has: {shown}")
    client.run(_import, *WARM_MODULES)


@contextmanager
def open_engine(workers: int | None = None, scheduler: str | None = None) -> Iterator[Engine]:
    """The engine of ``--workers K`` / ``--scheduler ADDRESS``; serial without either.

    ``workers``: a :class:`~distributed.LocalCluster` of ``K`` worker processes with one
    thread each (a replay or an IPOPT solve holds the GIL, so threads would not run
    them in parallel), closed on exit. ``scheduler``: a client of the user's cluster
    (closed on exit; the cluster keeps running).

    Raises:
        DistributedError: Both asked for, ``K`` < 1, Dask not installed, the scheduler
            not reachable or without workers, workers without chaosplan.
    """
    if workers is None and scheduler is None:
        yield SerialEngine()
        return
    if workers is not None and scheduler is not None:
        raise DistributedError("--workers and --scheduler exclude each other: --workers K starts a cluster on this "
                               "machine, --scheduler ADDRESS uses one that runs already")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise DistributedError(f"--workers must be an integer >= 1, got {workers!r}")
    _require_dask("--workers" if workers is not None else "--scheduler")
    import logging

    from distributed import Client, LocalCluster

    cluster = None
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT)
        except (OSError, TimeoutError, ValueError) as exc:
            raise DistributedError(f"--scheduler {scheduler}: cannot connect to a Dask scheduler there ({exc})") from None
        where = f"the Dask scheduler at {scheduler}"
    else:
        assert workers is not None
        import dask

        # Dask's statistical profiler samples every worker's stack every 10 ms; on a replay
        # (scipy's DOP853 calling a Python right-hand side, deep stacks) that doubled the
        # cost of a draw (measured: 0.19 s against 0.08 s per chunk of 4 forward draws).
        # The event loop's 20 ms tick and 0.5 s system monitor take the GIL from the task
        # too: at 1 s and 5 s a chunk of 8 hybrid draws took 0.96 s instead of 1.07 s.
        quiet = {"distributed.worker.profile.enabled": False, "distributed.admin.tick.interval": "1s",
                 "distributed.admin.system-monitor.interval": "5s"}
        with dask.config.set(quiet):
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                                   silence_logs=logging.ERROR)
        client = Client(cluster)
        where = "the LocalCluster"
    try:
        _check_workers(client, where)
        n = len(client.scheduler_info().get("workers", {}))
        text = (f"Dask LocalCluster, {n} worker process{'es' if n != 1 else ''} of one thread" if cluster is not None
                else f"Dask scheduler {scheduler}, {n} worker{'s' if n != 1 else ''}")
        yield DaskEngine(client, text)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


# --------------------------------------------------------------------------- #
# Run folders made on a worker, written by the client
# --------------------------------------------------------------------------- #
def read_folder_files(folder: str | Path) -> dict[str, bytes]:
    """Every file of a folder (not its subfolders) by name: what a worker sends back of a run folder it wrote.

    A worker writes a run folder into a temporary folder of its own and returns its
    files, so the output folder needs to be seen by the client only (no file system
    shared with the workers).
    """
    return {p.name: p.read_bytes() for p in sorted(Path(folder).iterdir()) if p.is_file()}


def write_folder_files(folder: str | Path, files: Mapping[str, bytes], last: str = "result.json") -> list[Path]:
    """Write ``files`` into ``folder`` (created), each atomically, ``last`` after every other one.

    ``result.json`` last, as ``chaosplan run`` writes it: its presence says the folder is complete.
    """
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name in sorted(files, key=lambda n: (n == last, n)):
        if Path(name).name != name:
            raise ValueError(f"not a file name: {name!r}")
        data = files[name]
        atomic_write(out / name, lambda fh, data=data: fh.write(data), binary=True)
        written.append(out / name)
    return written
