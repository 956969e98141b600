"""Validation, sweeps and batches on Dask (chaosplan.distributed): one LocalCluster of 2 workers for the module.

* The validation statistics of 2 workers are bit-identical to the serial run's, and
  the draws are the chunks' streams ``SeedSequence(seed).spawn`` (drawn here again).
* A worker killed in the middle of a validation loses nothing: the task of one chunk
  kills its worker process once (a marker file says it did), the scheduler runs the
  chunk again, the statistics are still the serial ones and the report names the chunk.
* A parallel sweep (the star of warm starts) and a batch with a bad config, through the
  command line with ``--scheduler`` (the module's cluster).

Skipped without ``dask.distributed``; the ``test`` extra installs it, so CI runs them.
"""

from __future__ import annotations

import csv
import json
import logging
import os
from functools import partial
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import pytest
import yaml
from conftest import CONFIGS, config_dict, scenario_from_dict

distributed = pytest.importorskip("distributed")

from chaosplan.cli import main  # noqa: E402
from chaosplan.distributed import DaskEngine  # noqa: E402
from chaosplan.run_writer import write_outputs  # noqa: E402
from chaosplan.runner import run_scenario  # noqa: E402
from chaosplan.validation import draw_chunks, validate_run  # noqa: E402


@pytest.fixture(scope="module")
def client() -> Iterator[Any]:
    import dask

    with dask.config.set({"distributed.worker.profile.enabled": False}):
        cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                           silence_logs=logging.ERROR)
    c = distributed.Client(cluster)
    try:
        yield c
    finally:
        c.close()
        cluster.close()


@pytest.fixture(scope="module")
def engine(client: Any) -> DaskEngine:
    return DaskEngine(client, "test LocalCluster")


def _variant(name: str, **sections: dict[str, Any]) -> dict[str, Any]:
    d = config_dict(CONFIGS / f"{name}.yaml")
    for section, values in sections.items():
        d[section].update(values)
    return d


@pytest.fixture(scope="module")
def run_dirs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Cheap run folders: an inverse plan (rnea replays) and a forward plan (DOP853 replays, uncertain configuration)."""
    out = {}
    for key, d in (
        ("inverse", _variant("pick_place_inverse_time_deterministic", trajectory={"n_nodes": 41, "n_ctrl": 10}, gpc={"n_points": 3})),
        ("forward", _variant("pick_place_forward_effort_deterministic", trajectory={"n_nodes": 41})),
    ):
        folder = tmp_path_factory.mktemp(key)
        write_outputs(run_scenario(scenario_from_dict(d)), folder, plots=False, html=False)
        out[key] = folder
    return out


def _same_report(a: Any, b: Any) -> None:
    assert a.arrays.keys() == b.arrays.keys()
    differ = [k for k in a.arrays if not np.array_equal(a.arrays[k], b.arrays[k])]
    assert not differ, f"arrays differ: {differ}"
    skip = ("seconds_total", "seconds_draws", "seconds_per_sample", "seconds_per_sample_replay",
            "seconds_per_sample_geometry", "engine")
    strip = lambda d: json.dumps({k: v for k, v in d.items() if k not in skip}, sort_keys=True, default=str)  # noqa: E731
    assert strip(a.data) == strip(b.data)


@pytest.mark.slow
@pytest.mark.parametrize("kind, n", [("inverse", 60), ("forward", 40)])
def test_two_workers_give_the_serial_statistics_bit_for_bit(run_dirs: dict[str, Path], engine: DaskEngine, kind: str, n: int) -> None:
    serial = validate_run(run_dirs[kind], n, seed=7)
    parallel = validate_run(run_dirs[kind], n, seed=7, engine=engine)
    _same_report(serial, parallel)
    assert serial.data["engine"]["kind"] == "serial" and parallel.data["engine"]["kind"] == "dask"
    assert parallel.data["engine"]["n_workers"] == 2 and parallel.data["engine"]["rescheduled_chunks"] == []
    # The draws are every chunk's own stream, SeedSequence(seed).spawn(n_chunks), drawn here again.
    chunks = draw_chunks(n, 7, batched=kind == "forward")  # a forward plan's draws integrate together: larger chunks
    assert parallel.data["draws"] == {"chunk_size": chunks[0].size, "n_chunks": len(chunks),
                                      "streams": f"numpy.random.SeedSequence(7).spawn({len(chunks)})"}
    children = np.random.SeedSequence(7).spawn(len(chunks))
    dist = scenario_from_dict(yaml.safe_load((run_dirs[kind] / "config.yaml").read_text())).inertia.distributions[0]
    expected = np.concatenate([dist.sample(c.size, np.random.default_rng(s)) for c, s in zip(chunks, children)])
    np.testing.assert_array_equal(parallel.arrays["thetas"][:, 0], expected)


def _kill_once(marker: str, victim: int, fn: Any, shared: Any, chunk: Any) -> Any:
    """The task of chunk ``victim`` kills its worker process the first time (pickled by value: defined in a test)."""
    if chunk.index == victim and not os.path.exists(marker):
        Path(marker).write_text(str(os.getpid()))
        os._exit(1)
    return fn(shared, chunk)


class _KillingEngine(DaskEngine):
    def __init__(self, client: Any, marker: Path, victim: int) -> None:
        super().__init__(client, "killing LocalCluster")
        self.marker, self.victim = str(marker), victim

    def map(self, fn: Any, items: Any, shared: Any = None, name: str = "chaosplan", raise_errors: bool = True) -> Iterator[Any]:
        return super().map(partial(_kill_once, self.marker, self.victim, fn), items, shared, name, raise_errors)


@pytest.mark.slow
def test_a_killed_worker_loses_no_draw(run_dirs: dict[str, Path], client: Any, tmp_path: Path) -> None:
    import cloudpickle

    import test_distributed

    cloudpickle.register_pickle_by_value(test_distributed)  # the workers cannot import the test module
    try:
        marker = tmp_path / "killed"
        # chunks of 4 draws (a forward plan's default would be 32 and 8): the killed worker has others queued
        rep = validate_run(run_dirs["forward"], 40, seed=11, chunk_size=4, engine=_KillingEngine(client, marker, victim=2))
    finally:
        cloudpickle.unregister_pickle_by_value(test_distributed)
    assert marker.is_file(), "no worker was killed"
    assert int(marker.read_text()) not in {info.get("pid") for info in client.scheduler_info()["workers"].values()}
    _same_report(validate_run(run_dirs["forward"], 40, seed=11, chunk_size=4), rep)
    # The report names the chunk (others queued on the lost worker may be named too: they were moved).
    again = {r["chunk"]: r for r in rep.data["engine"]["rescheduled_chunks"]}
    assert 2 in again, again
    assert again[2]["reason"] == "worker lost" and again[2]["attempts"] >= 2 and again[2]["draws"] == [8, 11]
    client.wait_for_workers(2, timeout=60)  # the nanny restarted it


@pytest.mark.slow
def test_sweep_and_batch_on_the_cluster_from_the_command_line(client: Any, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    address = client.scheduler.address
    d = _variant("pick_place_forward_variance", gpc={"order": 2, "n_points": 6}, trajectory={"n_nodes": 41})
    config = tmp_path / "var.yaml"
    config.write_text(yaml.safe_dump(d, sort_keys=False))
    out = tmp_path / "sweep"
    assert main(["sweep", str(config), "--weights", "0,1e4", "--out", str(out), "--scheduler", address]) == 0
    err = capsys.readouterr().err
    assert "w = 0 first, then 1 weight(s) at once" in err
    with (out / "pareto.csv").open() as fh:
        table = list(csv.DictReader(fh))
    assert [float(r["weight"]) for r in table] == [0.0, 1e4] and all(r["success"] == "True" for r in table)
    assert float(table[1]["terminal_variance"]) < float(table[0]["terminal_variance"]) and float(table[1]["effort"]) > float(table[0]["effort"])
    for w in ("0", "10000"):  # the run folders were made on the workers and written here
        result = json.loads((out / f"w_{w}" / "result.json").read_text())
        assert result["objective"]["terms"].keys() == {"effort", "terminal_variance"}

    det = _variant("pick_place_inverse_time_deterministic", trajectory={"n_nodes": 31, "n_ctrl": 10}, gpc={"n_points": 3})
    good = tmp_path / "det.yaml"
    good.write_text(yaml.safe_dump(det, sort_keys=False))
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nrobot: {urdf: no_such_robot}\n")
    out = tmp_path / "batch"
    argv = ["batch", str(good), str(bad), "--out", str(out), "--no-plots", "--no-html", "--set", "trajectory.n_nodes=31,33",
            "--scheduler", address]
    assert main(argv) == 5
    assert "2 of 4 cases ok" in capsys.readouterr().err
    with (out / "batch.csv").open() as fh:
        rows = {r["case"]: r for r in csv.DictReader(fh)}
    assert {k: r["status"] for k, r in rows.items()} == {"det__n_nodes=31": "ok", "det__n_nodes=33": "ok",
                                                          "bad__n_nodes=31": "invalid", "bad__n_nodes=33": "invalid"}
    assert json.loads((out / "batch.json").read_text())["engine"]["kind"] == "dask"
    for name in ("det__n_nodes=31", "det__n_nodes=33"):
        assert (out / name / "result.json").is_file() and (out / name / "plan.json").is_file()
    assert main(argv) == 5  # resumed: nothing left to solve
    assert json.loads((out / "batch.json").read_text())["n_skipped"] == 2
