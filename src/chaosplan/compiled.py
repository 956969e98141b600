"""Compiled kernels: a per-node CasADi Function as C, built by the system's C compiler, cached on disk.

CasADi's SX virtual machine runs a kernel's straight-line code one instruction at a
time. The same code compiled is 3-9 times faster (the Panda's ABA Hessian over 121
nodes: 43 ms in the virtual machine, 13 ms at ``-O0``, 4.8 ms at ``-O1``; the Weighted
Hessian of an uncertain Panda's torques over 61 nodes: 16 ms, 4.0 ms, 1.7 ms).
Compiling it takes seconds at ``-O0`` and tens of seconds at ``-O1`` (1.6 s and 21 s
for that Hessian), so a library is built once and kept.

``solver.compile: on`` builds the ``-O1`` libraries the cache lacks before the solve.
``auto`` uses what the cache holds and, for what it lacks, starts a
:class:`SwitchingKernel`: the solve begins in the virtual machine while the
libraries are built on another core (``-O0`` first, then, once the solve has gone on for
:data:`O1_DELAY` seconds, ``-O1``), and every evaluation after one is written runs it.
The switch changes no number: the C code performs the virtual machine's operations in
its order, and ``-ffp-contract=off`` keeps the compiler from fusing multiplies and adds,
so the compiled kernel's results equal the virtual machine's bit for bit
(``tests/test_kernels.py``), and a plan does not depend on when a build finished.

The cache key is a digest of the generated C source, the compiler and its flags. The
source holds every number of the model (the kernels take the inertial parameters as an
input, but the kinematics are constants), so a changed URDF is a new key and never a
stale library. ``CHAOSPLAN_CACHE`` names the folder (default
``$XDG_CACHE_HOME/chaosplan/kernels``, or ``~/.cache/chaosplan/kernels``). A library is
written under a temporary name and renamed when complete, so a concurrent or interrupted
build never leaves half a file.

Why our own: CasADi's ``jit`` option compiles into a temporary folder on every run (no
cache, and before the solve), and ``casadi.Importer`` needs a compiler plugin that the
PyPI wheel does not ship for every platform. The system compiler plus
``casadi.external`` is what both do underneath.
"""

from __future__ import annotations

import atexit
import hashlib
import heapq
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from chaosplan.errors import ChaosplanError

__all__ = ["SwitchingKernel", "cache_dir", "cancel_builds", "compiled", "compiler", "stop_builds", "wait_for_builds"]

#: The optimisation levels, best first: -O1 is 9x the virtual machine on the arm kernels (-O2 and -Os
#: compile longer for no more); -O0 about 3-4x, in a tenth of -O1's compile time.
LEVELS = ("-O1", "-O0")
#: The other flags: a shared library, and no fused multiply-add (the results stay the virtual machine's).
COMMON_FLAGS = ("-shared", "-fPIC", "-ffp-contract=off")
#: ``solver.compile: on`` and the libraries ``auto`` looks up first.
FLAGS = (LEVELS[0], *COMMON_FLAGS)
#: Seconds from the moment ``auto`` asks for a kernel's ``-O1`` build to the moment it may start. Beside the solve, the
#: ``-O1`` builds of a 7-DOF arm's kernels take 10-40 s of gcc (the uncertain Panda's Hessian: 39 s and 0.9 GB) and
#: slow the solve while they run, on its own core (the uncertain Panda problem 0 of ``scripts/benchmark_problems.py``
#: with its ``-O0`` kernels cached: 8.45 s median with the build beside it, 6.96 s with it delayed; docs/design.md);
#: a run that ended first killed them unused, so that a robot planned again and again in short runs was slowed every
#: time and its cache never held ``-O1``. Delayed, a run shorter than the delay pays nothing for them, and a longer one
#: (the closed loops, hard problems) still gets ``-O1`` for its remainder and for the runs after it.
O1_DELAY = 20.0


def cache_dir() -> Path:
    """Where compiled kernels are kept (``CHAOSPLAN_CACHE``, else the user's cache folder)."""
    env = os.environ.get("CHAOSPLAN_CACHE")
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "chaosplan" / "kernels"


def compiler() -> str | None:
    """The C compiler: ``CC``, else ``cc`` or ``gcc`` on the path; None when there is none."""
    cc = os.environ.get("CC")
    if cc:
        return shutil.which(cc)
    return shutil.which("cc") or shutil.which("gcc")


def _source(fn: ca.Function) -> str:
    cg = ca.CodeGenerator(f"{fn.name()}.c", {"with_header": False})
    cg.add(fn)
    return cg.dump()


def _library(source: str, name: str, cc: str, level: str) -> Path:
    key = hashlib.sha256("\0".join([source, cc, level, *COMMON_FLAGS, ca.__version__]).encode()).hexdigest()[:20]
    return cache_dir() / f"{name}_{key}.so"


def _build(source: str, name: str, lib: Path, cc: str, level: str, started: Any = None) -> None:
    """Compile ``source`` into ``lib`` (whole, or not at all); ``started(proc)`` is told the compiler's process.

    Raises :class:`ChaosplanError` with the compiler's message when it fails.
    """
    lib.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="chaosplan-cc-") as tmp:
        c_file = Path(tmp) / f"{name}.c"
        c_file.write_text(source)
        out = lib.parent / f".{lib.name}.{os.getpid()}.{threading.get_ident()}.tmp"
        try:
            proc = subprocess.Popen([cc, level, *COMMON_FLAGS, str(c_file), "-o", str(out), "-lm"], stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True, start_new_session=True)
            if started is not None:
                started(proc)
            _, err = proc.communicate()
            if proc.returncode != 0:
                raise ChaosplanError(f"compiling kernel {name!r} with {cc} failed: {err.strip()[-500:]}")
            os.replace(out, lib)  # complete, or not there at all
        finally:
            out.unlink(missing_ok=True)


def compiled(fn: ca.Function, build: bool) -> ca.Function | None:
    """The compiled twin of ``fn`` (same inputs, outputs and sparsity), or None.

    Args:
        fn: An SX Function whose name is a C identifier.
        build: Compile it (``-O1``) when the cache does not hold it; else the cache's best
            library (``-O1``, else ``-O0``) or None.

    Returns None when there is no C compiler. Raises :class:`ChaosplanError` when the
    compiler fails (its message), so that ``solver.compile: on`` never silently runs slow.
    """
    cc = compiler()
    if cc is None:
        return None
    source = _source(fn)
    for level in LEVELS[:1] if build else LEVELS:  # building: nothing less than -O1 will do
        lib = _library(source, fn.name(), cc, level)
        if lib.exists():
            return ca.external(fn.name(), str(lib))
    if not build:
        return None
    lib = _library(source, fn.name(), cc, LEVELS[0])
    _build(source, fn.name(), lib, cc, LEVELS[0])
    print(f"chaosplan: compiled kernel {fn.name()} ({len(source) // 1000} kB of C) into {lib}", file=sys.stderr)
    return ca.external(fn.name(), str(lib))


class _Builder:
    """The process's background builds: one compiler at a time on a daemon thread, every ``-O0`` before any
    ``-O1`` (the quick win first) and, within a level, the newest first (the problem being solved, not one
    built before it), an ``-O1`` build not before :data:`O1_DELAY` seconds after it was asked for, stopped at
    exit (the compiler killed, its temporary file removed).

    One thread and one compiler: with the solve on one core, the compiler takes the other; two would share it.
    """

    def __init__(self) -> None:
        self._lock = threading.Condition()
        self._queue: list[tuple[int, int, float, str, str, Path, str, str]] = []
        self._seen: set[Path] = set()
        self._pending: set[Path] = set()
        self._running: subprocess.Popen | None = None
        self._thread: threading.Thread | None = None
        self._working = False  # set and cleared under the lock: a job queued while it is True will be taken
        self._stopped = False
        self._seq = 0
        atexit.register(self.stop)

    def submit(self, source: str, name: str, lib: Path, cc: str, level: str) -> None:
        with self._lock:
            if self._stopped or lib in self._seen or lib.exists():
                return
            self._seen.add(lib)
            self._pending.add(lib)
            self._seq += 1
            not_before = time.monotonic() + (O1_DELAY if level == LEVELS[0] else 0.0)
            heapq.heappush(self._queue, (len(LEVELS) - 1 - LEVELS.index(level), -self._seq, not_before, source, name, lib, cc, level))
            self._lock.notify_all()  # a worker waiting for a delayed build takes this one if it comes first
            if not self._working:
                self._working = True
                self._thread = threading.Thread(target=self._work, name="chaosplan-compile", daemon=True)
                self._thread.start()

    def _work(self) -> None:
        while True:
            with self._lock:
                while self._queue and not self._stopped and self._queue[0][2] > time.monotonic():
                    self._lock.wait(max(self._queue[0][2] - time.monotonic(), 0.0))  # woken by a new job or stop()
                if not self._queue or self._stopped:
                    self._working = False
                    self._pending.clear()
                    self._lock.notify_all()
                    return
                *_, source, name, lib, cc, level = heapq.heappop(self._queue)
            try:
                _build(source, name, lib, cc, level, started=self._started)
            except (ChaosplanError, OSError) as exc:
                if not self._stopped:
                    print(f"chaosplan: background compile of kernel {name!r} ({level}) failed, it keeps running in "
                          f"CasADi's virtual machine: {exc}", file=sys.stderr)
            finally:
                with self._lock:
                    self._running = None
                    self._pending.discard(lib)
                    self._lock.notify_all()

    def _started(self, proc: subprocess.Popen) -> None:
        with self._lock:
            self._running = proc
            if self._stopped:
                _kill(proc)

    def wait(self, libs: Any = None, timeout: float | None = None) -> bool:
        """Block until the builds of ``libs`` (default: all) are done (True) or ``timeout`` seconds have passed."""
        with self._lock:
            return self._lock.wait_for(lambda: not (self._pending if libs is None else self._pending.intersection(libs)), timeout)

    def stop(self, timeout: float = 0.0) -> None:
        """The queue dropped, a running compiler killed, and up to ``timeout`` seconds for the thread to end (at
        exit: none)."""
        with self._lock:
            self._stopped = True
            self._queue.clear()
            self._lock.notify_all()  # a worker waiting for a delayed build ends
            if self._running is not None:
                _kill(self._running)
        thread = self._thread
        if timeout > 0 and thread is not None and thread is not threading.current_thread():
            thread.join(timeout)

    def cancel(self, timeout: float) -> bool:
        """:meth:`stop`, and new builds taken again; False (and stopped for good) when the thread did not end
        within ``timeout`` seconds."""
        self.stop(timeout)
        with self._lock:
            if self._working:
                return False
            self._stopped = False
            self._seen = {lib for lib in self._seen if lib.exists()}  # the ones not built may be asked for again
            return True


def _kill(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)  # the driver and its cc1 (a session of their own)
    except (ProcessLookupError, PermissionError):
        pass


_BUILDER = _Builder()


def stop_builds(timeout: float = 2.0) -> None:
    """Stop this process's background builds: the queue dropped, a running compiler killed (as at exit), and up to
    ``timeout`` seconds for its thread to remove the compiler's temporary files."""
    _BUILDER.stop(timeout)


def cancel_builds(timeout: float = 2.0) -> bool:
    """Stop the background builds under way and queued, as :func:`stop_builds` does, but take new ones later
    (``chaosplan run`` once its solves are done: the spare core then draws the plots). True when the builder's
    thread has ended within ``timeout`` seconds (else the builds stay stopped for good)."""
    return _BUILDER.cancel(timeout)


def wait_for_builds(timeout: float | None = None) -> bool:
    """Wait for this process's background builds; True when none is left."""
    return _BUILDER.wait(None, timeout)


def background_builds_possible() -> bool:
    """A compiler and a core to spare (on one core the compiler would slow the solve it is meant to speed up)."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)  # macOS: no affinity
    return compiler() is not None and cores >= 2


class SwitchingKernel(ca.Callback):
    """``fn.map(n)`` that switches to its compiled library as soon as one is in the cache.

    Built for ``solver.compile: auto`` when the cache lacks a kernel: the missing levels are
    queued on the process's background builder, and each evaluation first looks whether a
    better library than the current one has been written since (a file check). The result
    is the same whichever runs (module docstring); only the time changes.

    It keeps its last arguments and outputs, and gives those outputs again for the same arguments: IPOPT asks for
    the constraint Jacobian and the Hessian of the Lagrangian at the same iterate, and both hold a kernel's
    Jacobian (the Hessian through :math:`J^T L_{FF} J`), which was evaluated twice at every iteration (in the
    virtual machine, an uncertain Panda's: 9 ms a call).

    CasADi does not own a callback: keep this object alive while a Function that calls it is.
    """

    def __init__(self, fn: ca.Function, n: int) -> None:
        ca.Callback.__init__(self)
        self._name, self._n = fn.name(), n
        self._last: tuple[list[np.ndarray], list[Any]] | None = None
        self._current = fn.map(n)
        self.level: str | None = None  # the optimisation level running, None: the virtual machine
        cc = compiler()
        source = _source(fn)
        self._libs = [(level, _library(source, fn.name(), cc, level)) for level in LEVELS] if cc else []
        self._switch()
        if self.level != LEVELS[0] and cc is not None and background_builds_possible():
            for level, lib in reversed(self._libs):  # -O0 first: the builder starts on the first job it is given
                if self.level is None or LEVELS.index(level) < LEVELS.index(self.level):
                    _BUILDER.submit(source, fn.name(), lib, cc, level)
        self.construct(f"{fn.name()}_switching", {})

    def wait(self, timeout: float | None = None) -> bool:
        """Wait for this kernel's background builds; True when none is left (then the next evaluation runs the best)."""
        return _BUILDER.wait([lib for _, lib in self._libs], timeout)

    @property
    def best(self) -> bool:
        """Whether it runs the best level already (then nothing is built, and the callback is not needed)."""
        return self.level == LEVELS[0]

    @property
    def current(self) -> ca.Function:
        """The mapped Function it runs now."""
        return self._current

    def _switch(self) -> None:
        for level, lib in self._libs:
            if self.level is not None and LEVELS.index(level) >= LEVELS.index(self.level):
                return
            if lib.exists():
                self._current = ca.external(self._name, str(lib)).map(self._n)
                self.level = level
                return

    def get_n_in(self) -> int:
        return self._current.n_in()

    def get_n_out(self) -> int:
        return self._current.n_out()

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return self._current.sparsity_in(i)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return self._current.sparsity_out(i)

    def eval(self, arg: list) -> list:
        if self.level != LEVELS[0]:
            self._switch()
        values = [np.asarray(a) for a in arg]
        last = self._last
        if last is not None and all(np.array_equal(v, w) for v, w in zip(values, last[0])):
            return last[1]  # the same arguments as the call before: its outputs (NaN never equals, so never reused)
        out = self._current.call(arg)
        self._last = (values, out)
        return out
