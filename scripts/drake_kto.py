#!/usr/bin/env python
r"""Drake's peer of a chaosplan time-optimal arm plan: ``KinematicTrajectoryOptimization`` on a problem spec.

Run by ``scripts/benchmark_problems.py`` in a child process of its own (its wall time is the
peer's whole process); it needs ``pip install drake`` (a benchmark extra: chaosplan never imports
Drake) and neither chaosplan nor Pinocchio, so that its start-up is Drake's alone. Written after
the team's ``drake_kto_arm.py``, generalised from the Panda and the UR5 to any URDF and to box
obstacles. The spec (JSON, written by the benchmark from the chaosplan config it plans) holds:
``urdf`` (a file), ``package_root`` (the folder ``package://example-robot-data/`` stands for),
``locked`` (joints fixed at 0), ``payloads`` ([frame, mass]: point masses welded at the frame, as
Pinocchio's ``Inertia(m, 0, 0)``), ``q0``, ``qf``, ``t_f`` ({initial, lower, upper}), ``degree``,
``n_ctrl``, ``n_nodes``, ``obstacles`` (sphere: radius; box: size; position), ``margin`` and
``half_spaces`` ({frames, normal (an axis), offset}).

The problem, as Drake allows it: one B-spline q(s), s in [0, 1], of order degree + 1 with n_ctrl
control points, and the duration T; minimise T subject to T in [lower, upper]; q(0) = q0,
q(1) = qf, qdot(0) = qdot(1) = 0; the URDF's position and velocity limits on the control points
(the convex hull, as chaosplan holds them); the URDF's effort limits at n_nodes uniform normalised
times (Drake's inverse dynamics, which includes the URDF's joint damping: the Panda's 0.003 N m s
is < 0.01 N m here); signed distance >= margin between the robot's collision geometry and the
obstacles at the same times (``MinimumDistanceLowerBoundConstraint``: exact where d < margin +
influence); the half-spaces on the frames' origins at the same times. Torques, distances and
half-spaces hold at the nodes only. Drake takes a mesh as its convex hull for signed distance, as
chaosplan does; it reads no .stl, so collision .stl meshes are written as .obj; visuals are
dropped. Start: the straight joint-space line with a minimum-jerk time law at the Greville
abscissae, T = t_f.initial (chaosplan's start). SNOPT (in the pip wheel) or IPOPT.

Writes a JSON row (``--out``): success, status, solve_s (the solver's wall time), build_s,
t_f, evaluations (SNOPT's print file stays empty in the pip wheel: the cost evaluations are
counted by a callback), iterations (IPOPT only), num_vars, and the fine grid's t, q, v, a
(``--grid`` points over [0, T]) so that the benchmark measures both plans' margins by the same
Pinocchio and coal code.

Usage: python drake_kto.py SPEC.json --out ROW.json [--solver snopt|ipopt] [--grid N]
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import re
import struct
import sys
import tempfile
import time

import numpy as np


def stl_to_obj(src: str, dst: str) -> None:
    """A binary STL written as OBJ (Drake reads .obj, .vtk and .gltf meshes)."""
    b = open(src, "rb").read()
    n = struct.unpack("<I", b[80:84])[0]
    if len(b) != 84 + 50 * n:
        raise SystemExit(f"drake_kto: {src} is not a binary STL")
    tri = np.frombuffer(b[84:84 + 50 * n], dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]))["v"]
    tri = tri.reshape(-1, 3)
    with open(dst, "w") as fh:
        fh.write("".join(f"v {x:.7g} {y:.7g} {z:.7g}\n" for x, y, z in tri))
        fh.write("".join(f"f {3 * i + 1} {3 * i + 2} {3 * i + 3}\n" for i in range(n)))


def drake_urdf(spec: dict, tmp: str) -> tuple[str, dict[str, float]]:
    """The URDF rewritten for Drake into ``tmp``: no visuals, locked joints fixed, .stl meshes as .obj; the efforts."""
    txt = open(spec["urdf"]).read()
    efforts = {m.group(1): float(m.group(2))
               for m in re.finditer(r'<joint\s+name="([^"]+)"\s+type="(?:revolute|continuous|prismatic)">.*?effort="([^"]+)"', txt, re.S)}
    txt = re.sub(r"<visual>.*?</visual>", "", txt, flags=re.S)
    txt = re.sub(r"<(mimic|safety_controller)[^>]*/>", "", txt)
    txt = re.sub(r"<gazebo.*?</gazebo>", "", txt, flags=re.S)
    for j, value in spec["locked"].items():
        if value != 0.0:
            raise SystemExit(f"drake_kto: locked joint {j} at {value}: only 0 is modelled")
        txt = re.sub(rf'(<joint\s+name="{re.escape(j)}"\s+type=)"[a-z]+"', r'\1"fixed"', txt)
    root = spec["package_root"]

    def sub(m: re.Match) -> str:
        src = m.group(1).replace("package://example-robot-data/", root.rstrip("/") + "/")
        if not src.lower().endswith(".stl"):
            return f'filename="{src}"'
        dst = os.path.join(tmp, f"{abs(hash(src))}_{os.path.basename(src)[:-4]}.obj")
        if not os.path.exists(dst):
            stl_to_obj(src, dst)
        return f'filename="{dst}"'

    txt = re.sub(r'filename="(package://[^"]+)"', sub, txt)
    path = os.path.join(tmp, "robot.urdf")
    open(path, "w").write(txt)
    return path, efforts


def build(spec: dict):
    from pydrake.all import (AddMultibodyPlantSceneGraph, Box, CollisionFilterDeclaration, DiagramBuilder, GeometrySet, Parser,
                             ProximityProperties, RigidTransform, SpatialInertia, Sphere, UnitInertia)

    tmp = tempfile.mkdtemp(prefix="drake_kto_")
    path, efforts = drake_urdf(spec, tmp)
    builder = DiagramBuilder()
    plant, sg = AddMultibodyPlantSceneGraph(builder, 0.0)
    logging.getLogger("drake").setLevel(logging.ERROR)
    (robot,) = Parser(plant).AddModels(path)
    text = open(path).read()
    children = set(re.findall(r'<child\s+link="([^"]+)"', text))
    roots = [x for x in re.findall(r'<link\s+name="([^"]+)"', text) if x not in children]
    if roots[0] != "world":  # a URDF link named world is Drake's world body (its joint to the base is parsed)
        plant.WeldFrames(plant.world_frame(), plant.GetBodyByName(roots[0], robot).body_frame())
    for k, (frame, mass) in enumerate(spec["payloads"]):
        body = plant.AddRigidBody(f"payload{k}", robot, SpatialInertia(mass, np.zeros(3), UnitInertia(0.0, 0.0, 0.0)))
        plant.WeldFrames(plant.GetFrameByName(frame, robot), body.body_frame())
    driven = {plant.get_joint_actuator(i).joint().name() for i in plant.GetJointActuatorIndices()}  # <transmission> tags
    for j in plant.GetJointIndices(robot):
        joint = plant.get_joint(j)
        if joint.num_velocities() == 1 and joint.name() in efforts and joint.name() not in driven:
            plant.AddJointActuator(joint.name(), joint, efforts[joint.name()])
    props = ProximityProperties()
    for o in spec["obstacles"]:
        shape = Sphere(o["radius"]) if o["shape"] == "sphere" else Box(*o["size"])
        plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform(np.array(o["position"], float)), shape, o["name"], props)
    plant.Finalize()
    geoms = [g for b in plant.GetBodyIndices(robot) for g in plant.GetCollisionGeometriesForBody(plant.get_body(b))]
    sg.collision_filter_manager().Apply(CollisionFilterDeclaration().ExcludeWithin(GeometrySet(geoms)))
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    return plant, plant.GetMyMutableContextFromRoot(ctx)


def problem(spec: dict, plant, pctx, influence: float):
    from pydrake.all import (BsplineBasis, BsplineTrajectory, KinematicTrajectoryOptimization, KnotVectorType,
                             MinimumDistanceLowerBoundConstraint, PositionConstraint)

    q0, qf, tf = np.array(spec["q0"]), np.array(spec["qf"]), spec["t_f"]
    nq = plant.num_positions()
    s_nodes = np.linspace(0.0, 1.0, spec["n_nodes"])
    kto = KinematicTrajectoryOptimization(nq, spec["n_ctrl"], spec["degree"] + 1, tf["initial"])
    kto.AddDurationCost(1.0)
    kto.AddDurationConstraint(tf["lower"], tf["upper"])
    kto.AddPositionBounds(plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits())
    kto.AddVelocityBounds(plant.GetVelocityLowerLimits(), plant.GetVelocityUpperLimits())
    kto.AddPathPositionConstraint(q0, q0, 0.0)
    kto.AddPathPositionConstraint(qf, qf, 1.0)
    z = np.zeros(nq)
    kto.AddPathVelocityConstraint(z, z, 0.0)
    kto.AddPathVelocityConstraint(z, z, 1.0)
    kto.AddEffortBoundsAtNormalizedTimes(plant, s_nodes, plant.GetEffortLowerLimits(), plant.GetEffortUpperLimits(), pctx)
    if spec["obstacles"]:
        dist = MinimumDistanceLowerBoundConstraint(plant, spec["margin"], pctx, None, influence)
        for s in s_nodes:
            kto.AddPathPositionConstraint(dist, s)
    for h in spec["half_spaces"]:
        n = np.array(h["normal"], float)
        if np.count_nonzero(n) != 1:
            raise SystemExit("drake_kto: axis-aligned half-space normals only")
        ax = int(np.argmax(np.abs(n)))
        lo, hi = np.full(3, -np.inf), np.full(3, np.inf)
        if n[ax] > 0:
            lo[ax] = h["offset"] / n[ax]
        else:
            hi[ax] = h["offset"] / n[ax]
        for frame in h["frames"]:
            pc = PositionConstraint(plant, plant.world_frame(), lo, hi, plant.GetFrameByName(frame), np.zeros(3), pctx)
            for s in s_nodes:
                kto.AddPathPositionConstraint(pc, s)
    basis = kto.basis()
    k, n_b = basis.order(), basis.num_basis_functions()
    knots = np.array(basis.knots())
    g = np.array([knots[i + 1:i + k].mean() for i in range(n_b)])
    law = 10 * g**3 - 15 * g**4 + 6 * g**5
    kto.SetInitialGuess(BsplineTrajectory(BsplineBasis(k, n_b, KnotVectorType.kClampedUniform, 0.0, tf["initial"]),
                                          [(q0 + si * (qf - q0)).reshape(-1, 1) for si in law]))
    return kto


def solve(kto, solver_name: str, tol: float):
    from pydrake.all import IpoptSolver, SnoptSolver, SolverOptions

    opts = SolverOptions()
    if solver_name == "snopt":
        solver = SnoptSolver()
        for key, value in (("Major optimality tolerance", tol), ("Major feasibility tolerance", tol),
                           ("Major iterations limit", 3000), ("Iterations limit", 1000000)):
            opts.SetOption(solver.id(), key, value)
        log = None
    else:
        solver = IpoptSolver()
        log = tempfile.mktemp(suffix=".ipopt")
        for key, value in (("tol", tol), ("print_level", 0), ("file_print_level", 5), ("output_file", log)):
            opts.SetOption(solver.id(), key, value)
    evals = [0]
    kto.get_mutable_prog().AddVisualizationCallback(lambda x: evals.__setitem__(0, evals[0] + 1), kto.prog().decision_variables())
    t0 = time.perf_counter()
    res = solver.Solve(kto.prog(), None, opts)
    solve_s = time.perf_counter() - t0
    iterations = None
    if log and os.path.exists(log):
        m = re.search(r"Number of Iterations\.+:\s*(\d+)", open(log).read())
        iterations = int(m.group(1)) if m else None
        os.remove(log)
    d = res.get_solver_details()
    return res, solve_s, iterations, int(d.info if solver_name == "snopt" else d.status), evals[0]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("spec")
    ap.add_argument("--out", required=True)
    ap.add_argument("--solver", choices=["snopt", "ipopt"], default="snopt")
    ap.add_argument("--tol", type=float, default=None, help="SNOPT major tolerances (default 1e-5) or IPOPT tol (1e-8)")
    ap.add_argument("--influence", type=float, default=0.05, help="MinimumDistanceLowerBoundConstraint's influence offset [m]")
    ap.add_argument("--grid", type=int, default=1001)
    a = ap.parse_args(argv)
    tol = a.tol if a.tol is not None else (1e-5 if a.solver == "snopt" else 1e-8)
    spec = json.load(open(a.spec))
    tb = time.perf_counter()
    plant, pctx = build(spec)
    kto = problem(spec, plant, pctx, a.influence)
    build_s = time.perf_counter() - tb
    res, solve_s, iterations, status, evals = solve(kto, a.solver, tol)
    traj = kto.ReconstructTrajectory(res)
    from pydrake.all import JointIndex

    names = [""] * plant.num_positions()  # the order of q: the benchmark maps it onto Pinocchio's by name
    for i in range(plant.num_joints()):
        joint = plant.get_joint(JointIndex(i))
        if joint.num_positions() == 1:
            names[joint.position_start()] = joint.name()
    T = float(traj.end_time())
    t = np.linspace(0.0, T, a.grid)
    vd, ad = traj.MakeDerivative(1), traj.MakeDerivative(2)
    import importlib.metadata

    row = dict(tool=f"drake_{a.solver}", drake_version=importlib.metadata.version("drake"), success=bool(res.is_success()),
               status=status, solve_s=solve_s, build_s=build_s, t_f=T, iterations=iterations, evaluations=evals,
               num_vars=kto.prog().num_vars(), joint_names=names, t=t.tolist(), q=[traj.value(x).ravel().tolist() for x in t],
               v=[vd.value(x).ravel().tolist() for x in t], a=[ad.value(x).ravel().tolist() for x in t])
    with open(a.out, "w") as fh:
        json.dump(row, fh)
    return 0


if __name__ == "__main__":
    sys.exit(main())
