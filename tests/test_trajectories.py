"""Tests of chaosplan.trajectories: the one definition of trajectories.npz.

The arrays come from the evaluators themselves: a solved deterministic inverse run
(about a second), and forward and hybrid evaluations of plans made here (a guess,
not a solution: the evaluators replay any plan) with states of the NLP's shape, so
that every formulation's keys are checked without solving. The ``slow`` test
converts the dicts of solved forward and hybrid runs (``chaosplan run``'s own).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import CONFIGS, config_dict, scenario_from_dict

from chaosplan.output import write_npz
from chaosplan.plan import Plan
from chaosplan.finished_run import load_finished_run
from chaosplan.run_folder import RunFolderError, load_run_folder
from chaosplan.run_writer import write_outputs
from chaosplan.runner import run_scenario
from chaosplan.trajectories import KEYS, REQUIRED_KEYS, Trajectories, TrajectoriesError

# The keys each formulation writes today (README, "trajectories.npz"), besides the required ones.
EXTRA = {
    "inverse": {"qddot"},
    "forward": {"tau", "q_points", "qdot_points", "tip_frame", "tip_nominal", "tip_mean", "tip_std", "tip_points"},
    "hybrid": {"tau", "qddot", "q_points", "qdot_points", "tip_frame", "tip_nominal", "tip_mean", "tip_std",
               "tip_points", "actuated"},
}
NLP = {"nlp_t", "nlp_q_points", "nlp_qdot_points", "nlp_q_mean", "nlp_q_std", "nlp_qdot_mean", "nlp_qdot_std"}
NLP_TAU = {"nlp_tau_points", "nlp_tau_mean", "nlp_tau_std"}


# --------------------------------------------------------------------------- #
# The evaluators' dicts, made cheaply
# --------------------------------------------------------------------------- #
@pytest.fixture(scope="module")
def inverse_arrays() -> dict[str, Any]:
    """trajectories.npz of the deterministic time-optimal inverse plan (solved, 9 collocation points to replay)."""
    res = run_scenario(scenario_from_dict(config_dict(CONFIGS / "pick_place_inverse_time_deterministic.yaml")))
    return dict(res.evaluation.arrays)


def _states(cls: type, scn: Any, t_f: float, n_cp: int, hybrid: bool = False) -> Any:
    """NLP states of the right shapes (values: a straight line from q0 to qf), as the solvers return them."""
    N = 7
    t = np.linspace(0.0, t_f, N)
    s = np.linspace(0.0, 1.0, 2 * N - 1)[None, :, None]
    q = np.broadcast_to(scn.q0 + s * (scn.qf - scn.q0), (n_cp, 2 * N - 1, scn.nv)).copy()
    v = np.broadcast_to((scn.qf - scn.q0) / t_f, q.shape).copy()
    kw = dict(t=t, t_mid=0.5 * (t[:-1] + t[1:]), thetas=np.tile(scn.inertia.nominal, (n_cp, 1)),
              q=q[:, ::2], v=v[:, ::2], q_mid=q[:, 1::2], v_mid=v[:, 1::2],
              projector=np.vstack([np.full((1, n_cp), 1.0 / n_cp), np.eye(n_cp)[:1] - 1.0 / n_cp]))
    if hybrid:
        kw["tau"] = np.zeros((n_cp, N, scn.nv))
    return cls(**kw)


def _forward_arrays(with_states: bool) -> dict[str, Any]:
    from chaosplan.evaluation import evaluate_forward
    from chaosplan.formulations.forward import ForwardStates, guess_torques

    scn = scenario_from_dict(config_dict(CONFIGS / "pick_place_forward_effort.yaml"))
    t_f = 1.5
    plan = Plan.from_scenario(scn, "forward", "tau", guess_torques(scn, t_f), t_f)
    states = _states(ForwardStates, scn, t_f, 3) if with_states else None
    return dict(evaluate_forward(scn, plan, states, n_grid=41).arrays)


def _hybrid_arrays(with_states: bool) -> dict[str, Any]:
    from chaosplan.evaluation import evaluate_hybrid
    from chaosplan.formulations.hybrid import HybridStates

    scn = scenario_from_dict(config_dict(CONFIGS / "double_pendulum_hybrid_power_deterministic.yaml"))
    assert scn.hybrid is not None
    t_f = 3.0
    act = scn.hybrid.actuated
    P = np.linspace(scn.q0[act], scn.qf[act], scn.spline.n_ctrl)  # the driven joint, q0 -> qf
    plan = Plan.from_scenario(scn, "hybrid", "q", P, t_f, driven_joints=scn.hybrid.actuated_names)
    states = _states(HybridStates, scn, t_f, 2, hybrid=True) if with_states else None
    return dict(evaluate_hybrid(scn, plan, states, n_grid=41).arrays)


@pytest.fixture(scope="module")
def forward_arrays() -> dict[str, Any]:
    return _forward_arrays(with_states=True)


@pytest.fixture(scope="module")
def hybrid_arrays() -> dict[str, Any]:
    return _hybrid_arrays(with_states=True)


def _assert_same_arrays(got: dict[str, Any], want: dict[str, Any]) -> None:
    """Same keys, dtypes, shapes and values (text compared as text, numbers exactly)."""
    assert set(got) == set(want), set(got) ^ set(want)
    for key, value in want.items():
        a, b = np.asarray(value), np.asarray(got[key])
        assert (a.dtype, a.shape) == (b.dtype, b.shape), (key, a.dtype, a.shape, b.dtype, b.shape)
        assert np.array_equal(a, b), key


# --------------------------------------------------------------------------- #
# Every formulation's arrays convert, back and forth
# --------------------------------------------------------------------------- #
@pytest.mark.parametrize("which", ["inverse", "forward", "hybrid"])
def test_the_evaluators_dicts_convert_and_round_trip(which: str, request: pytest.FixtureRequest, tmp_path: Path) -> None:
    arrays = request.getfixturevalue(f"{which}_arrays")
    assert set(arrays) == set(REQUIRED_KEYS) | EXTRA[which] | (NLP if which != "inverse" else set()) | (
        NLP_TAU if which == "hybrid" else set())
    traj = Trajectories.from_arrays(arrays)
    assert traj.formulation == which
    _assert_same_arrays(traj.arrays(), arrays)  # the dict the evaluator wrote, key for key and dtype for dtype
    path = traj.to_npz(tmp_path / "trajectories.npz")
    with np.load(path) as npz:  # the file: the same arrays as writing the evaluator's dict directly
        _assert_same_arrays({k: npz[k] for k in npz.files}, arrays)
    again = Trajectories.from_npz(path)
    _assert_same_arrays(again.arrays(), arrays)
    assert not any(p.name.startswith(".") for p in tmp_path.iterdir())  # written atomically, nothing left over

    # Typed attributes instead of asking for keys.
    assert isinstance(again.alpha, float) and isinstance(again.mode, str)
    assert again.joint_names == tuple(str(n) for n in arrays["joint_names"])
    assert (again.tip is None) == (which == "inverse") and (again.nlp is None) == (which == "inverse")
    assert (again.qddot is None) == (which == "forward") and (again.actuated is None) == (which != "hybrid")
    if again.tip is not None:
        assert again.tip.frame == str(arrays["tip_frame"])
        np.testing.assert_array_equal(again.band("tip")[1], arrays["tip_std"])
    if again.nlp is not None:
        np.testing.assert_array_equal(again.nlp.q_points, arrays["nlp_q_points"])
        assert (again.nlp.tau_points is None) == (which == "forward")
    np.testing.assert_array_equal(again.band("tau")[0], arrays["tau_mean"])


def test_forward_and_hybrid_without_the_nlps_states() -> None:
    """An evaluation without the NLP's states (a plan replayed on its own) has no nlp_* arrays: nlp is None."""
    for arrays in (_forward_arrays(with_states=False), _hybrid_arrays(with_states=False)):
        assert not any(k.startswith("nlp_") for k in arrays)
        assert Trajectories.from_arrays(arrays).nlp is None


def test_docstring_documents_every_key() -> None:
    """The record's docstrings name every key of the file (tip_* and nlp_* in their groups')."""
    from chaosplan.trajectories import NlpTrajectories, TipPath

    docs = (Trajectories.__doc__ or "") + (TipPath.__doc__ or "") + (NlpTrajectories.__doc__ or "")
    assert [k for k in KEYS if f"``{k}``" not in docs and f"{k}:" not in docs] == []


# --------------------------------------------------------------------------- #
# Refusals, each naming the file and the array
# --------------------------------------------------------------------------- #
def test_from_npz_of_a_file_missing_a_required_key_names_it(inverse_arrays: dict[str, Any], tmp_path: Path) -> None:
    for key in ("q_goal", "t", "formulation"):
        arrays = dict(inverse_arrays)
        del arrays[key]
        path = write_npz(tmp_path / f"no_{key}.npz", arrays)
        with pytest.raises(TrajectoriesError, match="^" + re.escape(f"{path}: no array '{key}'")) as info:
            Trajectories.from_npz(path)
        assert info.value.key == key and info.value.source == str(path)


def test_from_arrays_refuses_unknown_keys_by_name(inverse_arrays: dict[str, Any]) -> None:
    with pytest.raises(TrajectoriesError, match=r"unknown array 'q_sample'") as info:
        Trajectories.from_arrays({**inverse_arrays, "q_sample": inverse_arrays["q"]})
    assert info.value.key == "q_sample"
    with pytest.raises(TrajectoriesError, match=r"unknown arrays 'bar', 'foo'"):
        Trajectories.from_arrays({**inverse_arrays, "foo": 1.0, "bar": 2.0})


def test_shapes_groups_and_formulations_are_checked(forward_arrays: dict[str, Any], inverse_arrays: dict[str, Any],
                                                    tmp_path: Path) -> None:
    def refused(arrays: dict[str, Any], *words: str) -> None:
        with pytest.raises(TrajectoriesError) as info:
            Trajectories.from_arrays(arrays)
        assert all(w in str(info.value) for w in words), str(info.value)

    fwd = forward_arrays
    n_cp = len(fwd["theta_points"])
    refused({**fwd, "q_points": fwd["q_points"][:, :-1]}, "'q_points'", f"({n_cp}, 40, 2)", "expected (*, n_t=41, nq=2)")
    refused({**fwd, "tip_mean": fwd["tip_mean"][:, :2]}, "'tip_mean'", "(41, 2)")
    refused({**fwd, "tau_lower": np.zeros(3)}, "'tau_lower'", "nv=2")
    refused({**fwd, "nlp_q_mean": fwd["nlp_q_mean"][:-1]}, "'nlp_q_mean'", "N=7")
    refused({k: v for k, v in fwd.items() if k != "tip_std"}, "without 'tip_std'")
    refused({k: v for k, v in fwd.items() if k != "nlp_qdot_std"}, "without 'nlp_qdot_std'")
    refused({k: v for k, v in fwd.items() if not k.startswith("tip_")}, "no array 'tip_frame'", "'forward'")
    refused({**fwd, "qddot": fwd["q"]}, "'qddot' in a 'forward'", "hybrid and inverse")
    refused({**inverse_arrays, "actuated": np.array(["joint1"])}, "'actuated' in a 'inverse'", "hybrid formulation")
    refused({**fwd, "formulation": np.array("backward")}, "'backward'", "inverse, forward, hybrid")
    refused({**fwd, "mode": np.float64(1.0)}, "'mode'", "text")
    refused({**fwd, "alpha": np.ones(2)}, "'alpha'", "a number")
    refused({**fwd, "t": fwd["t"][:1], **{k: fwd[k][:1] for k in ("q", "qdot", "q_mean", "q_std", "qdot_mean",
             "qdot_std", "tau_nominal", "tau_mean", "tau_std", "tau", "tip_nominal", "tip_mean", "tip_std")},
             **{k: fwd[k][:, :1] for k in ("tau_points", "q_points", "qdot_points", "tip_points")}}, "at least 2")
    refused({**fwd, "theta_points": np.ones((3, 2))}, "'theta_points' has 2 columns", "1 parameters")
    # a file that is not an npz at all
    (tmp_path / "bad.npz").write_text("not a zip")
    with pytest.raises(TrajectoriesError, match="^" + re.escape(f"{tmp_path / 'bad.npz'}: cannot read")):
        Trajectories.from_npz(tmp_path / "bad.npz")


def test_a_record_built_in_code_is_checked_too(inverse_arrays: dict[str, Any]) -> None:
    traj = Trajectories.from_arrays(inverse_arrays)
    fields = {k: getattr(traj, k) for k in REQUIRED_KEYS}
    with pytest.raises(TrajectoriesError, match="'q_std' has shape"):
        Trajectories(**{**fields, "q_std": traj.q_std[:-1]}, qddot=traj.qddot)
    with pytest.raises(TrajectoriesError, match="no array 'qddot', which every 'inverse'"):
        Trajectories(**fields)


# --------------------------------------------------------------------------- #
# The run folder reads it
# --------------------------------------------------------------------------- #
def test_run_folder_reads_trajectories_npz_as_the_record(tmp_path: Path) -> None:
    """chaosplan run's folder, read back: typed trajectories, the same arrays; a broken file names the key."""
    d = config_dict(CONFIGS / "pick_place_inverse_time_deterministic.yaml")
    d["trajectory"].update(n_nodes=41, n_ctrl=10)
    d["gpc"]["n_points"] = 3
    res = run_scenario(scenario_from_dict(d))
    folder = tmp_path / "run"
    write_outputs(res, folder, plots=False, html=False)
    run = load_run_folder(folder)
    assert run.trajectories is not None and run.result is not None and run.config_path == folder / "config.yaml"
    _assert_same_arrays(run.trajectories.arrays(), dict(res.evaluation.arrays))
    assert not hasattr(run, "scenario")  # the reader builds none: chaosplan.finished_run does, when asked
    finished = load_finished_run(folder)
    assert finished.scenario is not None and finished.robot is finished.scenario.robot
    arrays = dict(res.evaluation.arrays)
    del arrays["tau_std"]
    write_npz(folder / "trajectories.npz", arrays)
    with pytest.raises(RunFolderError, match=re.escape(f"{folder / 'trajectories.npz'}: no array 'tau_std'")):
        load_run_folder(folder, finished=True)


# --------------------------------------------------------------------------- #
# Solved forward and hybrid runs
# --------------------------------------------------------------------------- #
@pytest.mark.slow
@pytest.mark.parametrize("config, edits", [
    ("pick_place_forward_effort_deterministic", {"n_nodes": 41}),
    ("double_pendulum_hybrid_power_deterministic", {"n_nodes": 61}),
])
def test_solved_forward_and_hybrid_runs_convert(config: str, edits: dict[str, Any], tmp_path: Path) -> None:
    d = config_dict(CONFIGS / f"{config}.yaml")
    d["trajectory"].update(edits)
    arrays = dict(run_scenario(scenario_from_dict(d)).evaluation.arrays)
    traj = Trajectories.from_arrays(arrays)
    assert traj.nlp is not None and traj.tip is not None
    _assert_same_arrays(Trajectories.from_npz(traj.to_npz(tmp_path / "trajectories.npz")).arrays(), arrays)
