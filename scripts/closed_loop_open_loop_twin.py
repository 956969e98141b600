"""What a closed-loop plan's feedback buys: its family against the same motion played open loop.

For a closed-loop run folder (``chaosplan run`` of a ``formulation: closed_loop`` config),
every drawn robot is replayed (DOP853, :func:`chaosplan.integrate.replay_closed_loop`) twice:

* **closed loop**: under the plan's controller, as ``chaosplan validate`` does;
* **open loop**: under the torque the nominal robot needs along the reference, without
  feedback (the ``pd`` law with zero gains and the nominal feed-forward, i.e.
  tau(t) = pin.rnea(nominal, q_ref, qdot_ref, qddot_ref): the forward plan a planner for the
  nominal robot would send).

It prints, for both, the Monte Carlo mean distance of the tool from its goal at t_f and
the terminal sum of variances of its position (the plan's ``terminal.variance_max``
quantity), with their 95 % intervals.

    python scripts/closed_loop_open_loop_twin.py out/ur5_closed_loop --samples 300
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace

import numpy as np
import pinocchio as pin

from chaosplan.controller import Controller
from chaosplan.dynamics.numeric import frame_path
from chaosplan.integrate import replay_closed_loop
from chaosplan.finished_run import plan_scenario
from chaosplan.run_folder import load_run_folder
from chaosplan.validation import mean_interval, sum_variance_interval


def open_loop(ctrl: Controller) -> Controller:
    """The same reference played open loop: the nominal robot's inverse dynamics along it, no feedback."""
    return Controller("pd", ctrl.joint_names, ctrl.actuated, np.zeros_like(ctrl.kp[:1]), np.zeros_like(ctrl.kd[:1]),
                      None, ctrl.degree, nominal_feedforward=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folder")
    ap.add_argument("--samples", type=int, default=300)
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args(argv)
    run = load_run_folder(args.folder)
    plan = run.plan
    if plan.controller is None:
        print(f"{args.folder}: not a closed-loop plan", file=sys.stderr)
        return 2
    scn = plan_scenario(run.path, run.config_path, plan)
    frame = scn.config.terminal.frame or scn.robot.model.frames[-1].name
    fid = scn.robot.frame_id(frame)
    goal = frame_path(scn.robot.model, fid, scn.qf[None])[0]
    nominal = scn.inertia.model_at(scn.inertia.nominal)
    rng = np.random.default_rng(args.seed)
    thetas = np.stack([d.sample(args.samples, rng) for d in scn.inertia.distributions], axis=1)
    t = np.array([0.0, plan.t_f])
    rows = []
    for label, ctrl in (("closed loop (the plan)", plan.controller), ("open loop (nominal torques)", open_loop(plan.controller))):
        p = replace(plan, controller=ctrl)
        tips, failed = [], 0
        for th in thetas:
            model = scn.inertia.model_at(th)
            try:
                r = replay_closed_loop(model, p, scn.q0, scn.v0, t, nominal, plan.passive_torques(scn), rtol=1e-9, atol=1e-9)
            except Exception:  # an open-loop replay may blow up; counted, not hidden
                failed += 1
                continue
            data = model.createData()
            pin.framesForwardKinematics(model, data, r.q[-1])
            tips.append(np.array(data.oMf[fid].translation))
        tips = np.array(tips)
        dist = np.linalg.norm(tips - goal, axis=1)
        m, lo, hi = mean_interval(dist)
        v, vlo, vhi = sum_variance_interval(tips - goal)
        rows.append((label, float(m), float(lo), float(hi), v, vlo, vhi, failed))
    print(f"{run.path.name}: {args.samples} draws of {', '.join(p.name for p in scn.inertia.parameters)}, tool frame {frame}, "
          f"variance_max {scn.config.terminal.variance_max}")
    print(f"{'replay':32s} {'E|p - p_goal| [m] (95 %)':34s} {'Sum Var p(t_f) [m^2] (95 %)':38s} failed")
    for label, m, lo, hi, v, vlo, vhi, failed in rows:
        print(f"{label:32s} {m:9.4g} [{lo:.4g}, {hi:.4g}]{'':6s} {v:10.4g} [{vlo:.4g}, {vhi:.4g}]{'':6s} {failed}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
