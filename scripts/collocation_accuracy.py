"""How accurate the LSCM's statistics are as the number of random dimensions grows, by collocation rule.

The quantity is nonlinear in every parameter: where the UR5's tool ends after 0.5 s of a fixed torque plan
(gravity at the start plus a smooth excursion), replayed by chaosplan.integrate.replay_forward, with up to 13
uncertain parameters (the payload's mass and grasp offset, link scales, viscous friction and armature). For
d = 1, 2, 4, 7, 10, 13 and each rule (roots where its (p+1)^d points stay few, then hammersley, halton, sobol,
random) the order-2 gPC (q_norm 1 and 0.5) on 3 n_b points predicts the mean and std of the tool's x; a Monte
Carlo of --samples draws is the reference. Printed: n_b, n_cp, the errors of mean and std relative to the MC
std (the MC's own standard error of the mean is 1/sqrt(samples) of it), and the wall time of the replays.

    python scripts/collocation_accuracy.py [--samples 2000] [--dims 1 2 4 7 10 13] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import pinocchio as pin

from chaosplan.errors import PolynomialChaosError
from chaosplan.integrate import replay_forward
from chaosplan.pce import Collocation, PolynomialChaosBasis
from chaosplan.plan import Plan
from chaosplan.robot import load_robot
from chaosplan.uncertainty import UncertainInertia, parameter_from_dict

T_F = 0.5
Q0 = np.array([0.0, -1.2, 1.0, -1.0, 0.3, 0.0])


def _declarations() -> list[dict]:
    """13 parameters, in the order the dimensions are added."""
    def U(mean: float, std: float) -> dict:
        return {"type": "uniform", "mean": mean, "std": std}
    out = [{"name": "payload", "kind": "payload", "frame": "tool0", "distribution": U(2.0, 0.5)},
           {"name": "grasp", "kind": "payload_com", "frame": "tool0", "axis": "z", "distribution": U(0.05, 0.02)}]
    links = ["upper_arm_link", "forearm_link", "wrist_1_link"]
    joints = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint"]
    out += [{"name": f"scale_{l}", "kind": "link_scale", "link": l, "distribution": U(1.0, 0.05)} for l in links]
    out += [{"name": f"viscous_{j}", "kind": "joint_friction", "joint": j, "component": "viscous", "distribution": U(2.0, 0.6)} for j in joints]
    out += [{"name": f"armature_{j}", "kind": "armature", "joint": j, "distribution": U(0.1, 0.03)} for j in joints]
    return out


def _plan(model: pin.Model) -> Plan:
    rng = np.random.default_rng(0)
    P = rng.uniform(-8, 8, (6, model.nv)) + pin.computeGeneralizedGravity(model, model.createData(), Q0)
    return Plan("forward", "deterministic", "tau", [str(n) for n in list(model.names)[1:]], 3, P, T_F, "erd:ur5")


def _quantity(ui: UncertainInertia, plan: Plan, fid: int, thetas: np.ndarray) -> np.ndarray:
    """The tool's x [m] at t_f for every row of ``thetas``."""
    out = []
    for th in thetas:
        model, eff = ui.robot_at(th)
        r = replay_forward(model, plan, Q0, np.zeros(6), np.array([T_F]), rtol=1e-9, atol=1e-9, effects=eff)
        data = model.createData()
        pin.framesForwardKinematics(model, data, r.q[-1])
        out.append(data.oMf[fid].translation[0])
    return np.array(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=2000)
    ap.add_argument("--dims", type=int, nargs="+", default=[1, 2, 4, 7, 10, 13])
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    model = load_robot("erd:ur5").model
    fid = model.getFrameId("tool0")
    plan = _plan(model)
    rows = []
    print(f"{'d':>3} {'q':>4} {'rule':>10} {'n_b':>5} {'n_cp':>5} {'mean err/σ_MC':>14} {'std err/σ_MC':>13} {'replays s':>10}")
    for d in args.dims:
        params = [parameter_from_dict(p, f"p[{i}]") for i, p in enumerate(_declarations()[:d])]
        ui = UncertainInertia(model, params)
        rng = np.random.default_rng(1)
        draws = np.column_stack([p.distribution.sample(args.samples, rng) for p in params])
        t0 = time.perf_counter()
        mc = _quantity(ui, plan, fid, draws)
        t_mc = time.perf_counter() - t0
        mu_mc, sd_mc = float(mc.mean()), float(mc.std(ddof=1))
        print(f"{d:>3} {'':>4} {'monte carlo':>10} {'':>5} {args.samples:>5} {'(ref)':>14} {'(ref)':>13} {t_mc:>10.1f}   mean {mu_mc:.5f} m, std {sd_mc * 1e3:.3f} mm")
        for q_norm in (1.0, 0.5):
            basis = PolynomialChaosBasis([p.distribution for p in params], 2, q_norm)
            if q_norm < 1 and d == 1:
                continue
            rules = (["roots"] if 3**d <= 3 * basis.n_b * 4 else []) + ["hammersley", "halton", "sobol", "random"]
            for rule in rules:
                n_cp = 3**d if rule == "roots" else 3 * basis.n_b
                try:
                    coll = Collocation.from_rule(basis, rule, n_cp, 0)
                except PolynomialChaosError as exc:  # a rule whose points do not determine the expansion: say so, go on
                    rows.append({"d": d, "q_norm": q_norm, "rule": rule, "n_b": basis.n_b, "n_cp": n_cp, "error": str(exc)})
                    print(f"{d:>3} {q_norm:>4.1f} {rule:>10} {basis.n_b:>5} {n_cp:>5}   refused: {str(exc)[:90]}")
                    continue
                t0 = time.perf_counter()
                values = _quantity(ui, plan, fid, np.asarray(coll.physical_points))
                dt = time.perf_counter() - t0
                c = np.asarray(coll.coefficients(values))
                mu, sd = float(c[0]), float(np.sqrt(np.sum(c[1:] ** 2)))
                row = {"d": d, "q_norm": q_norm, "rule": rule, "n_b": basis.n_b, "n_cp": n_cp, "mean": mu, "std": sd,
                       "mc_mean": mu_mc, "mc_std": sd_mc, "mc_samples": args.samples,
                       "mean_error_over_mc_std": (mu - mu_mc) / sd_mc, "std_error_over_mc_std": (sd - sd_mc) / sd_mc, "replay_s": dt}
                rows.append(row)
                print(f"{d:>3} {q_norm:>4.1f} {rule:>10} {basis.n_b:>5} {n_cp:>5} {row['mean_error_over_mc_std']:>+14.4f} "
                      f"{row['std_error_over_mc_std']:>+13.4f} {dt:>10.1f}")
    print(f"Monte Carlo's own standard error of the mean: {1 / np.sqrt(args.samples):.4f} sigma; of the std: about {1 / np.sqrt(2 * (args.samples - 1)):.4f} sigma")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
