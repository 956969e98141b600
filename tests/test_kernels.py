"""Per-node kernels (what each formulation's policy picks for the arms, forward and closed-loop plans; :class:`chaosplan.nlp.KernelProblem`).

The NLP's derivatives are assembled from every kernel's own Jacobian and weighted Hessian
by the chain rule. The reference is CasADi's symbolic differentiation of the same NLP
expanded into one SX graph (``build_*(..., kernels=False)``): the same variables, so the objective,
constraints, gradient, constraint Jacobian and Hessian of the Lagrangian must agree, value
and sparsity, at random points and multipliers. A finite difference of the Lagrangian's
gradient checks the Hessian a second way.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import casadi as ca
import numpy as np
import pytest
import yaml

from chaosplan.errors import ChaosplanError
from chaosplan.formulations import build_closed_loop, build_forward, build_hybrid, build_inverse, get_formulation, solve_forward
from chaosplan.nlp import AssembledProblem, KernelProblem, NLPBuilder, Problem
from chaosplan.scenario import build_scenario
from chaosplan.config import parse_config
from pathlib import Path

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def _planar(uncertain: bool, free_time: bool) -> dict[str, Any]:
    cfg: dict[str, Any] = {
        "name": "kernels_planar",
        "robot": {"urdf": "planar_2link"},
        "formulation": "forward",
        "mode": "uncertain" if uncertain else "deterministic",
        "task": {"q0": [math.pi / 6, math.pi / 6], "qf": [-math.pi / 6, -math.pi / 6], "t_f": 1.5},
        "trajectory": {"degree": 5, "n_ctrl": 8, "n_nodes": 9},
        "objective": {"terms": {"effort": 1.0}},
        "terminal": {"hard_mean": True, "error": "q"},
        "constraints": {"torque": {"lower": [-10, -10], "upper": [10, 10]}},
    }
    if uncertain:
        cfg["uncertainty"] = {"parameters": [{"name": "m", "kind": "payload", "frame": "tip", "distribution": {"type": "uniform", "mean": 1.0, "std": 0.5}}]}
        cfg["gpc"] = {"order": 2, "n_points": 4, "rule": "roots"}
        cfg["terminal"]["variance_max"] = 1.0
    else:
        cfg["robot"]["payloads"] = [{"frame": "tip", "mass": 1.0}]
    if free_time:
        cfg["task"]["t_f"] = {"free": True, "initial": 1.5, "lower": 0.5, "upper": 3.0}
        cfg["objective"]["terms"]["time"] = 10.0
    return cfg


def _ur5_sphere() -> dict[str, Any]:
    """The UR5, an uncertain payload, a sphere (coal distances: the callbacks' rows) and a half-space."""
    return {
        "name": "kernels_ur5",
        "robot": {"urdf": "erd:ur5"},
        "formulation": "forward",
        "mode": "uncertain",
        "uncertainty": {"parameters": [{"name": "m", "kind": "payload", "frame": "tool0", "distribution": {"type": "uniform", "mean": 2.0, "std": 0.8}}]},
        "gpc": {"order": 1, "n_points": 3, "rule": "roots"},
        "task": {"q0": [-0.785, -1.571, 1.571, -1.571, -1.571, 0.0], "qf": [2.356, -2.094, 2.094, -1.571, -1.571, 1.571], "t_f": 2.0},
        "trajectory": {"degree": 3, "n_ctrl": 6, "n_nodes": 5},
        "objective": {"terms": {"effort": 1.0}},
        "terminal": {"hard_mean": True, "error": "q"},
        "constraints": {
            "obstacles": [{"name": "sphere", "shape": "sphere", "radius": 0.12, "position": [0.2, 0.35, 0.42]}],
            "collision": {"margin": 0.0},
            "half_spaces": [{"frames": ["tool0"], "normal": [0, 0, 1], "offset": 0.1}],
        },
    }


def _built(cfg: dict[str, Any], symbolic: str) -> Any:
    """The NLP with per-node kernels (``symbolic`` "kernels") or expanded into one SX graph ("sx")."""
    build = {"inverse": build_inverse, "forward": build_forward, "hybrid": build_hybrid, "closed_loop": build_closed_loop}[cfg["formulation"]]
    return build(build_scenario(parse_config(copy.deepcopy(cfg)), CONFIGS), kernels=symbolic == "kernels")


def _from_config(name: str, **changes: Any) -> dict[str, Any]:
    """A bundled config, made small (``trajectory`` and ``gpc`` from ``changes``)."""
    d = yaml.safe_load((CONFIGS / name).read_text())
    for key, value in changes.items():
        d[key] = {**d.get(key, {}), **value}
    d["solver"] = {k: v for k, v in d.get("solver", {}).items() if k not in ("warm_start", "continuation", "multistart")}
    return d


def _reference(problem: Problem) -> dict[str, ca.Function]:
    """The SX NLP's derivatives: CasADi's symbolic ones, or those AssembledProblem hands to IPOPT."""
    if isinstance(problem, AssembledProblem) and problem._options:
        return problem._options
    x, f, g = problem.nlp["x"], problem.nlp["f"], problem.nlp["g"]
    lam_f, lam_g, p = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", g.numel()), ca.SX.sym("p", 0)
    hess = ca.triu(ca.hessian(lam_f * f + ca.dot(lam_g, g), x)[0])
    return {
        "grad_f": ca.Function("grad_f", [x, p], [f, ca.gradient(f, x)]),
        "jac_g": ca.Function("jac_g", [x, p], [g, ca.jacobian(g, x)]),
        "hess_lag": ca.Function("hess_lag", [x, p, lam_f, lam_g], [hess]),
    }


def _ad_reference(problem: KernelProblem) -> dict[str, ca.Function]:
    """CasADi's own derivatives of the kernel problem's MX graph (the mapped kernels called in it)."""
    x, f, g = problem.nlp["x"], problem.nlp["f"], problem.nlp["g"]
    lam_f, lam_g, p = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.numel()), ca.MX.sym("p", 0)
    return {
        "grad_f": ca.Function("grad_f", [x, p], [f, ca.gradient(f, x)]),
        "jac_g": ca.Function("jac_g", [x, p], [g, ca.jacobian(g, x)]),
        "hess_lag": ca.Function("hess_lag", [x, p, lam_f, lam_g], [ca.triu(ca.hessian(lam_f * f + ca.dot(lam_g, g), x)[0])]),
    }


def _compare(cfg: dict[str, Any], n_points: int = 3, reference: str = "sx") -> KernelProblem:
    """The kernel problem's derivatives against the SX build's (``reference`` "sx": same variables), or against
    CasADi's differentiation of its own MX graph ("ad": for a problem whose kernels lift variables of their own)."""
    ker_nlp = _built(cfg, "kernels")
    ker = ker_nlp.problem
    assert isinstance(ker, KernelProblem)
    if reference == "sx":
        ref = _built(cfg, "sx").problem
        assert not isinstance(ref, KernelProblem) and (ref.n_x, ref.n_g) == (ker.n_x, ker.n_g)
        R = _reference(ref)
    else:
        ref, R = ker, _ad_reference(ker)
    K = ker._options
    rng = np.random.default_rng(0)
    x0 = ker_nlp.start() if hasattr(ker_nlp, "start") else np.clip(ker.x0 + 0.1, ker.lbx, ker.ubx)
    for i in range(n_points):
        x = x0 + 0.05 * rng.standard_normal(ker.n_x) * (i > 0)
        lam_f, lam_g = rng.uniform(0.5, 2.0), rng.standard_normal(ker.n_g)
        for name, args in (("grad_f", [x, []]), ("jac_g", [x, []]), ("hess_lag", [x, [], lam_f, lam_g])):
            r, k = R[name](*args), K[name](*args)
            r, k = (r if isinstance(r, (list, tuple)) else [r]), (k if isinstance(k, (list, tuple)) else [k])
            for a, b in zip(r, k):
                a, b = ca.DM(a), ca.DM(b)
                scale = max(1.0, float(ca.norm_inf(a)))
                assert float(ca.norm_inf(a - b)) <= 1e-9 * scale, (name, float(ca.norm_inf(a - b)), scale)
        # The sparsity is the expanded graph's, or a little more: a kernel takes its inertial parameters as
        # an input, where the expanded graph drops the terms of a parameter that is zero at every point.
        for name, out in (("hess_lag", 0), ("jac_g", 1)):
            sk, sr = K[name].sparsity_out(out), R[name].sparsity_out(out)
            superset = sk.unite(sr).nnz() == sk.nnz()
            assert superset and sk.nnz() <= 1.01 * sr.nnz(), (name, sk.nnz(), sr.nnz())
        # f and g as IPOPT evaluates them (the MX graph of the mapped kernels).
        fg_k = ca.Function("fg", [ker.nlp["x"]], [ker.nlp["f"], ker.nlp["g"]])(x)
        fg_r = ca.Function("fg", [ref.nlp["x"]], [ref.nlp["f"], ref.nlp["g"]])(x)
        assert float(ca.norm_inf(fg_k[1] - fg_r[1])) <= 1e-10 * max(1.0, float(ca.norm_inf(fg_r[1])))
        assert abs(float(fg_k[0]) - float(fg_r[0])) <= 1e-10 * max(1.0, abs(float(fg_r[0])))
    return ker


@pytest.mark.parametrize("uncertain, free_time", [(False, False), (True, False), (True, True)])
def test_planar_derivatives_equal_the_expanded_graphs(uncertain: bool, free_time: bool) -> None:
    _compare(_planar(uncertain, free_time))


def test_arm_with_coal_distances_equals_the_expanded_graph() -> None:
    _compare(_ur5_sphere(), n_points=2)


def test_arm_inverse_plan_equals_the_ad_of_its_graph() -> None:
    """The inverse plan of an arm (the default for more than 4 joints): the kernel of one node's torque
    coefficients takes the lifted node values in normalised time and t_f (free here), around a sphere (the
    distances' curvature) with a half-space, for a payload family; the jerk term is a kernel of its own."""
    cfg = _ur5_sphere()
    # CasADi's differentiation of the graph knows no curvature of coal's distances (the callbacks declare none):
    # the reference is exact without the sphere; test_planning checks the curvature against finite differences.
    del cfg["constraints"]["obstacles"]
    cfg.update(formulation="inverse", objective={"terms": {"time": 1.0, "jerk": 1e-3}}, trajectory={"degree": 5, "n_ctrl": 8, "n_nodes": 5},
               gpc={"order": 2, "n_points": 3, "rule": "roots"})
    cfg["task"]["t_f"] = {"free": True, "initial": 2.0, "lower": 0.3, "upper": 5.0}
    del cfg["terminal"]
    ker = _compare(cfg, n_points=2, reference="ad")
    assert {v.name for v in ker.variables} >= {"q_nodes", "v_nodes", "a_nodes"}
    assert get_formulation("inverse").kernels(build_scenario(parse_config(cfg), CONFIGS))  # the default for arms


def test_hybrid_double_pendulum_equals_the_expanded_graph() -> None:
    """The hybrid kernel takes the spline's derivatives in normalised time and t_f (free here)."""
    _compare(_from_config("double_pendulum_hybrid_power_narrow.yaml", trajectory={"n_nodes": 9}, gpc={"order": 2, "n_points": 3}))


def test_closed_loop_with_free_gains_equals_the_expanded_graph() -> None:
    """Two kernels, the controller law's torques lifted into variables that ABA's kernel takes."""
    _compare(_from_config("ur5_closed_loop.yaml", trajectory={"n_nodes": 5}), n_points=2, reference="ad")


def test_hessian_against_finite_differences_of_the_gradient() -> None:
    """d/de grad L(x + e d) = H d, by central differences of the assembled gradient and Jacobian."""
    nlp = _built(_planar(True, True), "kernels")
    K = nlp.problem._options
    rng = np.random.default_rng(1)
    x = nlp.start() + 0.01 * rng.standard_normal(nlp.problem.n_x)
    lam_f, lam_g = 1.3, rng.standard_normal(nlp.problem.n_g)
    d = rng.standard_normal(nlp.problem.n_x)

    def grad_l(y: np.ndarray) -> np.ndarray:
        gf = np.asarray(K["grad_f"](y, [])[1]).reshape(-1)
        J = K["jac_g"](y, [])[1]
        return lam_f * gf + np.asarray(ca.mtimes(J.T, ca.DM(lam_g))).reshape(-1)

    eps = 1e-6
    fd = (grad_l(x + eps * d) - grad_l(x - eps * d)) / (2 * eps)
    H = K["hess_lag"](x, [], lam_f, lam_g)
    H = H + H.T - ca.diag(ca.diag(H))  # IPOPT gets the upper triangle
    Hd = np.asarray(ca.mtimes(H, ca.DM(d))).reshape(-1)
    assert np.max(np.abs(fd - Hd)) <= 1e-5 * max(1.0, np.max(np.abs(Hd)))


@pytest.mark.slow
def test_solve_reaches_the_expanded_graphs_optimum() -> None:
    """Same NLP, same IPOPT: the same iterations' optimum to round-off."""
    cfg = _planar(True, False)
    cfg["trajectory"] = {"degree": 5, "n_ctrl": 12, "n_nodes": 31}
    cfg["solver"] = {"initial_guess": {"offset": [-0.5, 1.5]}, "mu_strategy": "adaptive"}
    a, b = solve_forward(_built(cfg, "sx")), solve_forward(_built(cfg, "kernels"))
    assert a.solution.status == b.solution.status == "Solve_Succeeded"
    assert b.solution.objective == pytest.approx(a.solution.objective, rel=1e-8)
    np.testing.assert_allclose(b.plan.control_points, a.plan.control_points, atol=1e-6)


def test_kernel_arguments_must_be_affine_and_outputs_columns() -> None:
    x = ca.SX.sym("x")
    fn = ca.Function("sq", [x], [x**2])
    b = NLPBuilder(kernels=True)
    v = b.variable("v", (1, 3))
    out = b.call(fn, v**2)  # not affine in v
    b.constrain("c", out, 0.0, 1.0)
    with pytest.raises(ChaosplanError, match="affine"):
        b.build()
    b2 = NLPBuilder(kernels=True)
    w = b2.variable("w", (2, 3))
    a = ca.SX.sym("a", 2)
    row = ca.Function("row", [a], [a.T])
    with pytest.raises(ChaosplanError, match="column"):
        b2.call(row, w)
    with pytest.raises(ChaosplanError, match="argument 0"):
        b2.call(fn, w)


def test_without_kernels_a_call_is_the_mapped_function() -> None:
    x = ca.SX.sym("x", 2)
    fn = ca.Function("f", [x], [ca.vertcat(x[0] * x[1], ca.sin(x[0]))])
    b = NLPBuilder()
    v = b.variable("v", (2, 4))
    out = b.call(fn, v)
    vals = np.arange(8.0).reshape(2, 4, order="F")
    got = ca.Function("g", [v], [out])(vals)
    np.testing.assert_allclose(np.asarray(got), np.vstack([vals[0] * vals[1], np.sin(vals[0])]))
    assert not b.calls


# --------------------------------------------------------------------------- compiled kernels


needs_cc = pytest.mark.skipif(__import__("chaosplan.compiled", fromlist=["compiler"]).compiler() is None, reason="no C compiler")


def _derivatives(problem: Any, x: np.ndarray, lam: np.ndarray) -> list[np.ndarray]:
    """The NLP's constraint Jacobian and Hessian of the Lagrangian at ``(x, lam)``, as arrays."""
    return [np.asarray(problem._options["jac_g"](x, [])[1].full()), np.asarray(problem._options["hess_lag"](x, [], 1.0, lam).full())]


@needs_cc
def test_compiled_kernels_equal_the_virtual_machines_bit_for_bit(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """solver.compile: 'auto' with an empty cache starts in the virtual machine and builds -O0 and -O1 in the
    background, switching once each is written; 'on' builds the -O1 libraries (whole files only) before; 'auto' then
    uses them. Every one gives the virtual machine's derivatives bit for bit, so when a build lands changes no plan."""
    monkeypatch.setattr("chaosplan.compiled.O1_DELAY", 0.0)
    monkeypatch.setenv("CHAOSPLAN_CACHE", str(tmp_path / "auto"))
    cfg = _planar(True, True)
    cfg["solver"] = {"compile": "off"}
    vm = _built(cfg, "kernels").problem
    rng = np.random.default_rng(2)
    x, lam = rng.standard_normal(vm.n_x), rng.standard_normal(vm.n_g)
    expected = _derivatives(vm, x, lam)
    assert not vm.compiled and not (tmp_path / "auto").exists()
    cfg["solver"] = {"compile": "auto"}
    auto = _built(cfg, "kernels").problem
    assert all(np.array_equal(a, b) for a, b in zip(_derivatives(auto, x, lam), expected))  # before or after a switch
    assert auto.wait_for_compiled(120)
    libs = sorted(p.name for p in (tmp_path / "auto").iterdir())
    assert len(libs) == 4 and all(n.endswith(".so") and n.startswith("state_derivative_") for n in libs), libs  # -O0, -O1
    assert all(np.array_equal(a, b) for a, b in zip(_derivatives(auto, x, lam), expected))
    assert auto.compiled == ["state_derivative"]

    monkeypatch.setenv("CHAOSPLAN_CACHE", str(tmp_path / "on"))
    cfg["solver"] = {"compile": "on"}
    on = _built(cfg, "kernels").problem
    libs = sorted(p.name for p in (tmp_path / "on").iterdir())
    assert len(libs) == 2 and all(n.endswith(".so") and n.startswith("state_derivative_") for n in libs), libs
    assert on.compiled == ["state_derivative"]
    assert all(np.array_equal(a, b) for a, b in zip(_derivatives(on, x, lam), expected))
    cfg["solver"] = {"compile": "auto"}
    again = _built(cfg, "kernels").problem
    assert again.compiled == ["state_derivative"] and again.wait_for_compiled(0.0)  # nothing queued: the cache had -O1
    assert sorted(p.name for p in (tmp_path / "on").iterdir()) == libs


@needs_cc
def test_background_build_that_fails_or_has_no_core_keeps_the_virtual_machine(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                                               capsys: pytest.CaptureFixture[str]) -> None:
    """'auto' with an empty cache: a compiler that fails in the background is reported and the kernels keep running in the
    virtual machine (same derivatives, no error); on one core nothing is built."""
    import chaosplan.compiled as compiled_mod

    cfg = _planar(False, False)
    cfg["solver"] = {"compile": "auto"}
    monkeypatch.setenv("CHAOSPLAN_CACHE", str(tmp_path / "one_core"))
    monkeypatch.setattr(compiled_mod.os, "sched_getaffinity", lambda pid: {0})
    lone = _built(cfg, "kernels").problem
    assert lone.wait_for_compiled(0.0) and not lone.compiled and not (tmp_path / "one_core").exists()
    monkeypatch.undo()
    monkeypatch.setenv("CHAOSPLAN_CACHE", str(tmp_path / "failing"))
    monkeypatch.setattr("chaosplan.compiled.O1_DELAY", 0.0)
    monkeypatch.setenv("CC", "false")
    failing = _built(cfg, "kernels").problem
    assert failing.wait_for_compiled(600)  # behind the compiler of an earlier test's kernel, on a loaded machine
    x = np.random.default_rng(3).standard_normal(failing.n_x)
    lam = np.random.default_rng(4).standard_normal(failing.n_g)
    cfg["solver"] = {"compile": "off"}
    assert all(np.array_equal(a, b) for a, b in zip(_derivatives(failing, x, lam), _derivatives(_built(cfg, "kernels").problem, x, lam)))
    assert not failing.compiled and "background compile of kernel" in capsys.readouterr().err
    assert not [p for p in (tmp_path / "failing").iterdir() if p.suffix == ".so" or p.name.endswith(".tmp")]


@needs_cc
def test_cancelled_builds_leave_no_thread_nor_file_and_new_ones_are_taken(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """cancel_builds (``chaosplan run`` once its solves are done): the compiler killed, the builder's thread ended (so
    that the plots may be drawn in a forked child), no temporary file left; a kernel built after it is built."""
    import threading

    from chaosplan.compiled import cancel_builds

    cfg = _planar(True, True)
    cfg["solver"] = {"compile": "auto"}
    monkeypatch.setattr("chaosplan.compiled.O1_DELAY", 0.0)
    monkeypatch.setenv("CHAOSPLAN_CACHE", str(tmp_path / "cancelled"))
    _built(cfg, "kernels")
    assert cancel_builds(30)
    assert not [t for t in threading.enumerate() if t.name == "chaosplan-compile"]
    assert not [p.name for p in (tmp_path / "cancelled").glob("*") if p.name.endswith(".tmp")]
    monkeypatch.setenv("CHAOSPLAN_CACHE", str(tmp_path / "after"))
    after = _built(cfg, "kernels").problem
    assert after.wait_for_compiled(600)
    assert len([p for p in (tmp_path / "after").iterdir() if p.suffix == ".so"]) == 4  # -O0 and -O1 of both
    _derivatives(after, np.zeros(after.n_x), np.zeros(after.n_g))  # an evaluation switches to the library
    assert after.compiled == ["state_derivative"]


@needs_cc
def test_o1_builds_wait_for_their_delay_and_a_cancel_ends_the_wait(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """'auto' with an empty cache builds -O0 at once and -O1 only O1_DELAY seconds later: a run that ends before has not
    started the compiler (whose build beside a short solve slowed it, to be killed at exit); cancel_builds wakes the
    waiting builder, which ends without building."""
    import threading
    import time

    import chaosplan.compiled as compiled_mod

    monkeypatch.setattr(compiled_mod, "O1_DELAY", 3600.0)
    monkeypatch.setenv("CHAOSPLAN_CACHE", str(tmp_path / "delayed"))
    cfg = _planar(True, True)
    cfg["solver"] = {"compile": "auto"}
    problem = _built(cfg, "kernels").problem
    deadline = time.monotonic() + 600  # behind the compiler of an earlier test's kernel, on a loaded machine
    while len(list((tmp_path / "delayed").glob("*.so"))) < 2 and time.monotonic() < deadline:
        time.sleep(0.1)
    assert len(list((tmp_path / "delayed").glob("*.so"))) == 2  # the -O0 of the Jacobian and of the Hessian
    assert not problem.wait_for_compiled(0.5)  # the -O1 builds are still to come
    assert compiled_mod._BUILDER._running is None  # and no compiler runs for them
    assert compiled_mod.cancel_builds(30)
    assert not [t for t in threading.enumerate() if t.name == "chaosplan-compile"]
    assert len(list((tmp_path / "delayed").glob("*.so"))) == 2
    _derivatives(problem, np.zeros(problem.n_x), np.zeros(problem.n_g))  # an evaluation switches to the -O0 libraries
    assert problem.compiled == ["state_derivative"]


def test_switching_kernel_gives_its_last_outputs_again_for_the_same_arguments(monkeypatch: pytest.MonkeyPatch) -> None:
    """IPOPT asks for the constraint Jacobian and the Lagrangian's Hessian at the same iterate, and both hold a kernel's
    Jacobian: the second evaluation at the same arguments gives the first one's outputs without running the kernel;
    other arguments (and NaN, which equals nothing) run it again, and every output is the mapped Function's."""
    import chaosplan.compiled as compiled_mod

    monkeypatch.setattr(compiled_mod, "compiler", lambda: None)  # the virtual machine, nothing built
    x = ca.SX.sym("x", 2)
    fn = ca.Function("memo_kernel", [x], [ca.vertcat(ca.sin(x[0]) * x[1], x[0] ** 2)])
    kernel = compiled_mod.SwitchingKernel(fn, 3)
    mapped, runs = fn.map(3), []

    class Counting:
        def call(self, arg: list) -> list:
            runs.append(1)
            return mapped.call(arg)

    kernel._current = Counting()
    a, b = ca.DM(np.arange(6.0).reshape(2, 3)), ca.DM(np.arange(6.0).reshape(2, 3) + 0.5)
    for arg, expected_runs in ((a, 1), (a, 1), (b, 2), (a, 3), (ca.DM.nan(2, 3), 4), (ca.DM.nan(2, 3), 5)):
        out = np.asarray(kernel(arg))
        assert len(runs) == expected_runs
        np.testing.assert_array_equal(out, np.asarray(mapped(arg)))


def test_compile_without_a_compiler_falls_back_and_a_failing_one_is_an_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                                           capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setenv("CHAOSPLAN_CACHE", str(tmp_path))
    cfg = _planar(False, False)
    cfg["solver"] = {"compile": "on"}
    monkeypatch.setenv("CC", "no-such-compiler-here")
    assert isinstance(_built(cfg, "kernels").problem, KernelProblem)
    assert "no C compiler" in capsys.readouterr().err
    monkeypatch.setenv("CC", "false")  # a compiler that fails
    with pytest.raises(ChaosplanError, match="compiling kernel"):
        _built(cfg, "kernels")
    assert not list(tmp_path.iterdir())  # nothing half-written


@needs_cc
def test_a_terminated_run_stops_its_background_compiler(tmp_path: Path) -> None:
    """SIGTERM to ``chaosplan run`` while a kernel compiles in the background: the compiler (in a session of its own,
    which the signal does not reach) is killed too, and no half-written library is left in the cache."""
    import os
    import signal
    import subprocess
    import sys
    import time

    env = {**os.environ, "CHAOSPLAN_CACHE": str(tmp_path / "cache"), "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "chaosplan", "run", str(CONFIGS / "ur5_pick_place_deterministic.yaml"),
                             "--out", str(tmp_path / "run"), "--quiet"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)

    def children() -> list[int]:
        out = []
        for d in Path("/proc").iterdir():
            try:
                if d.name.isdigit() and f"PPid:\t{proc.pid}\n" in (d / "status").read_text():
                    out.append(int(d.name))
            except OSError:
                continue
        return out

    def compiling() -> list[int]:  # the children that run the compiler: a child caught between fork and exec has
        return [pid for pid in children() if any(a.endswith(".c") for a in _cmdline(pid))]  # Python's command line

    deadline = time.monotonic() + 120
    while not compiling() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    compilers = compiling()
    assert compilers, "no background compiler started"
    sources = {pid: _cmdline(pid) for pid in compilers}
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(30) == -signal.SIGTERM
    time.sleep(0.5)
    assert not [pid for pid in compilers if Path(f"/proc/{pid}").exists() and "Z" not in
                Path(f"/proc/{pid}/status").read_text().split("State:")[1][:4]]
    assert not [p.name for p in (tmp_path / "cache").iterdir() if p.name.endswith(".tmp")]
    source_dirs = {Path(a).parent for args in sources.values() for a in args if a.endswith(".c")}
    assert source_dirs and not [d for d in source_dirs if d.exists()]  # the sources' temporary folder removed


def _cmdline(pid: int) -> list[str]:
    try:
        return Path(f"/proc/{pid}/cmdline").read_text().split("\0")
    except OSError:
        return []
