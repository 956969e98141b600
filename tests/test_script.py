"""The ``chaosplan`` script as a process (:func:`chaosplan.cli.entry`): main's status, every line it printed,
the atexit handlers run, and no interpreter teardown after them unless another thread is alive."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from chaosplan import cli

# A child that registers an exit handler and keeps an object whose finaliser prints only at the interpreter's
# teardown (a module global), then runs the script's entry point with the given arguments.
_CHILD = r"""
import atexit, os, sys, threading, time
from chaosplan import cli

class Teardown:
    def __del__(self):
        os.write(1, b"teardown ran\n")  # sys.stdout may be gone by then

KEEP = Teardown()
atexit.register(lambda: print("exit handler ran"))
if sys.argv[1] == "thread":  # a non-daemon thread still running when main returns: Python's exit waits for it
    main = cli.main

    def main_leaving_a_thread(argv=None):
        status = main(argv)
        threading.Thread(target=lambda: (time.sleep(0.3), print("thread finished"))).start()
        return status

    cli.main = main_leaving_a_thread
sys.argv = ["chaosplan", *sys.argv[2:]]
cli.entry()
"""


def _script(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", _CHILD, *args], capture_output=True, text=True, timeout=300)


def test_the_script_ends_after_its_exit_handlers_without_the_teardown() -> None:
    proc = _script("alone", "robots")
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert "erd:panda" in proc.stdout and lines[-1] == "exit handler ran"  # the listing whole, then the handler
    assert "teardown ran" not in proc.stdout  # os._exit: no teardown


def test_the_script_keeps_mains_status_on_an_error(tmp_path: Path) -> None:
    proc = _script("alone", "check", str(tmp_path / "missing.yaml"))
    assert proc.returncode == cli.EXIT_ERROR
    assert proc.stderr.startswith("chaosplan: error:") and "missing.yaml" in proc.stderr
    assert proc.stdout.splitlines()[-1:] == ["exit handler ran"]


def test_the_script_exits_the_normal_way_while_another_thread_runs() -> None:
    proc = _script("thread", "robots")
    assert proc.returncode == 0, proc.stderr
    # Python's own exit: the thread is waited for, then the handler, then the teardown
    assert proc.stdout.splitlines()[-3:] == ["thread finished", "exit handler ran", "teardown ran"]
