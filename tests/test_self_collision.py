"""Self-collision (``constraints.self_collision``): the pairs kept, their distances and gradients, a plan.

References independent of the code under test: the SRDF read with ``xml.etree`` (its
``disable_collisions`` link pairs), central finite differences, Pinocchio's own
``computeDistances`` on a geometry model whose meshes are replaced by the same convex
hulls, and a replay of the plan on a fine grid.
"""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET

import coal
import numpy as np
import pinocchio as pin
import pytest

from chaosplan.collision import SignedDistance, convex_hull, self_collision_pairs
from chaosplan.config import parse_config
from chaosplan.robot import find_srdf, load_robot
from chaosplan.scenario import build_scenario

ROBOTS = ("erd:ur5", "erd:panda")


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request):
    return load_robot(request.param)


def _link(geom_model: pin.GeometryModel, model: pin.Model, name: str) -> str:
    return model.frames[geom_model.geometryObjects[geom_model.getGeometryId(name)].parentFrame].name


def test_srdf_is_found_for_ur5_and_panda(robot) -> None:
    srdf = find_srdf(robot.urdf_path)
    assert srdf is not None and srdf.suffix == ".srdf" and srdf.parent.name == "srdf"


def test_kept_pairs_follow_the_srdf_rule(robot) -> None:
    model, gm = robot.model, robot.collision_model
    srdf = find_srdf(robot.urdf_path)
    disabled = {frozenset((e.get("link1"), e.get("link2"))) for e in ET.parse(srdf).getroot().iter("disable_collisions")}
    names = [g.name for g in gm.geometryObjects]
    expected = set()
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            ga, gb = gm.geometryObjects[gm.getGeometryId(a)], gm.geometryObjects[gm.getGeometryId(b)]
            if ga.parentJoint != gb.parentJoint and frozenset((_link(gm, model, a), _link(gm, model, b))) not in disabled:
                expected.add((a, b))
    pairs = self_collision_pairs(model, gm, srdf)
    assert pairs.rule == "srdf" and set(pairs.kept) == expected
    assert len(pairs.kept) + len(pairs.dropped_srdf) == pairs.n_candidates
    assert len(pairs.kept) == {"erd:ur5": 17, "erd:panda": 44}[robot.name]


def test_default_rule_drops_adjacent_links_and_pairs_in_contact_at_the_start(robot) -> None:
    model, gm = robot.model, robot.collision_model
    q0 = pin.neutral(model)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pairs = self_collision_pairs(model, gm, None, [q0], margin=0.0)
    joint = {g.name: g.parentJoint for g in gm.geometryObjects}
    for a, b in pairs.kept:
        ja, jb = joint[a], joint[b]
        assert ja != jb and model.parents[ja] != jb and model.parents[jb] != ja
    for a, b in pairs.dropped_adjacent:
        assert model.parents[joint[a]] == joint[b] or model.parents[joint[b]] == joint[a]
    sd = SignedDistance(model, gm, [], robot_geometries=[], self_pairs=pairs.kept)
    assert np.all(sd.distances(q0) > 0.0)
    dropped = {(a, b) for a, b, _ in pairs.dropped_in_contact}
    assert len(pairs.kept) + len(pairs.dropped_adjacent) + len(dropped) == pairs.n_candidates
    if dropped:  # the Panda's hand and link 5 hulls overlap at the neutral configuration
        assert any("self-collision: not checking" in str(w.message) for w in caught)
        d = SignedDistance(model, gm, [], robot_geometries=[], self_pairs=sorted(dropped)).distances(q0)
        assert np.all(d <= 0.0)
    report = pairs.to_dict()
    assert report["n_kept"] == len(pairs.kept) and report["rule"] == "default"


def _hull_model(gm: pin.GeometryModel) -> pin.GeometryModel:
    """A copy of the geometry model with every mesh replaced by its convex hull."""
    out = pin.GeometryModel()
    for g in gm.geometryObjects:
        geometry = convex_hull(g.geometry) if isinstance(g.geometry, coal.BVHModelBase) else g.geometry
        out.addGeometryObject(pin.GeometryObject(g.name, g.parentJoint, g.parentFrame, g.placement, geometry))
    return out


def test_distances_match_pinocchio_and_jacobian_matches_finite_differences(robot) -> None:
    model, gm = robot.model, robot.collision_model
    pairs = self_collision_pairs(model, gm, find_srdf(robot.urdf_path))
    sd = SignedDistance(model, gm, [], robot_geometries=[], self_pairs=pairs.kept)
    hull = _hull_model(gm)
    for a, b in pairs.kept:
        hull.addCollisionPair(pin.CollisionPair(hull.getGeometryId(a), hull.getGeometryId(b)))
    gdata = pin.GeometryData(hull)
    rng = np.random.default_rng(3)
    h = 1e-6
    checked = 0
    for _ in range(6):
        q = pin.randomConfiguration(model)
        pin.computeDistances(model, model.createData(), hull, gdata, q)
        reference = np.array([r.min_distance for r in gdata.distanceResults])
        d, J = sd.distances_and_jacobian(q)
        apart = reference > 1e-4  # pin.computeDistances reports separation distances (no penetration depth)
        # Both are GJK on convex hulls, run with their own tolerances (seen: 1.08e-6 apart on the Panda at 0.63 m)
        np.testing.assert_allclose(d[apart], reference[apart], atol=5e-6)
        fd = np.array([(sd.distances(q + h * e) - sd.distances(q - h * e)) / (2 * h) for e in np.eye(model.nv)]).T
        smooth = np.abs(d) > 1e-3  # away from contact, where the witness points may jump
        np.testing.assert_allclose(J[smooth], fd[smooth], atol=2e-5)
        assert np.all(np.abs(J[~sd.jacobian_sparsity]) < 1e-12)  # outside the declared sparsity: round-off only
        checked += int(smooth.sum())
        rng.random()
    assert checked > 20


def test_a_folding_ur5_plan_ends_collision_free_on_a_fine_replay() -> None:
    """The straight line from q0 to qf swings wrist 1 through the folded forearm (hull penetration 3 cm)."""
    q0, qf = [0, -1.0, 2.7, -1.5, 0, 0], [0, -1.0, 2.7, 2.0, 0, 0]
    cfg = parse_config({
        "name": "ur5_fold", "robot": {"urdf": "erd:ur5"}, "formulation": "inverse", "mode": "deterministic",
        "task": {"q0": q0, "qf": qf, "t_f": 3.0},
        "trajectory": {"degree": 5, "n_ctrl": 8, "n_nodes": 21},
        "objective": {"terms": {"jerk": 1.0}},  # effort: IPOPT chatters at the hulls' flat contact (no convergence in 500 iterations)
        "constraints": {"self_collision": {"enabled": True}, "collision": {"margin": 0.005}},
        "solver": {"max_iter": 500},
    })
    scn = build_scenario(cfg, ".")
    assert scn.self_collision is not None and scn.self_collision.rule == "srdf"
    assert scn.distance.n_pairs == len(scn.self_collision.kept) == 17
    # An independent check: Pinocchio's distances on the hulls, on a fine grid.
    model, gm = scn.robot.model, scn.robot.collision_model
    hull = _hull_model(gm)
    for a, b in scn.self_collision.kept:
        hull.addCollisionPair(pin.CollisionPair(hull.getGeometryId(a), hull.getGeometryId(b)))
    gdata, data = pin.GeometryData(hull), model.createData()

    def least(qs: np.ndarray) -> float:
        worst = np.inf
        for q in qs:
            pin.computeDistances(model, data, hull, gdata, q)
            worst = min(worst, min(r.min_distance for r in gdata.distanceResults))
        return worst

    line = np.linspace(q0, qf, 41)
    assert least(line) < -0.02  # the straight line folds the arm into itself
    from chaosplan.runner import run_scenario

    res = run_scenario(scn, n_grid=101)
    t = np.linspace(0.0, res.plan.t_f, 601)
    assert least(res.plan.evaluate(t)) > 0.0
    assert res.result["self_collision"]["n_kept"] == 17
