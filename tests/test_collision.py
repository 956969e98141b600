"""Tests of chaosplan.collision: signed distances, their Jacobians, the CasADi bridge.

References are independent of the code under test: closed-form sphere-to-cylinder
distances, central finite differences, a direct coal query on Pinocchio's
geometry placements.
"""

from __future__ import annotations

import gc
import importlib.metadata
from pathlib import Path

import casadi as ca
import coal
import numpy as np
import pinocchio as pin
import pytest

from chaosplan.collision import Obstacle, SignedDistance, _cross, obstacles_from_config
from chaosplan.errors import ConfigError, RobotError

ROBOTS = Path(__file__).resolve().parents[1] / "robots"
LINK_RADIUS = 0.05  # planar_2link collision cylinders [m]


# --------------------------------------------------------------------------- #
# Fixtures and helpers
# --------------------------------------------------------------------------- #
def _load(path: str, package_dirs: list[str] | None = None) -> tuple[pin.Model, pin.GeometryModel]:
    model = pin.buildModelFromUrdf(path)
    if package_dirs is None:
        geom = pin.buildGeomFromUrdf(model, path, pin.COLLISION)
    else:
        geom = pin.buildGeomFromUrdf(model, path, pin.COLLISION, package_dirs=package_dirs)
    return model, geom


@pytest.fixture(scope="module")
def arm() -> tuple[pin.Model, pin.GeometryModel]:
    return _load(str(ROBOTS / "planar_2link.urdf"))


@pytest.fixture(scope="module")
def ur5() -> tuple[pin.Model, pin.GeometryModel]:
    dist = importlib.metadata.distribution("example-robot-data")
    urdf = dist.locate_file(
        "cmeel.prefix/share/example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"
    )
    share = dist.locate_file("cmeel.prefix/share")
    return _load(str(urdf), [str(share)])


def _fd_jacobian(sd: SignedDistance, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central finite differences of distances(q), shape (n_pairs, nq)."""
    cols = []
    for e in np.eye(len(q)):
        cols.append((sd.distances(q + h * e) - sd.distances(q - h * e)) / (2 * h))
    return np.array(cols).T


def _joint_frames(model: pin.Model, q: np.ndarray) -> list[pin.SE3]:
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    return [data.oMi[j].copy() for j in range(model.njoints)]


def _point_segment_distance(c: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    t = np.clip(np.dot(c - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
    return float(np.linalg.norm(c - (a + t * (b - a))))


def _direct_coal_distance(model, geom, q, geom_name: str, obstacle: Obstacle) -> float:
    """Signed distance by a direct coal query (independent of SignedDistance's plumbing)."""
    data, gdata = model.createData(), pin.GeometryData(geom)
    pin.updateGeometryPlacements(model, data, geom, gdata, q)
    gid = geom.getGeometryId(geom_name)
    req = coal.DistanceRequest()
    req.enable_signed_distance = True
    res = coal.DistanceResult()
    return coal.distance(
        geom.geometryObjects[gid].geometry,
        coal.Transform3s(gdata.oMg[gid]),
        obstacle.geometry(),
        coal.Transform3s(obstacle.placement),
        req,
        res,
    )


@pytest.mark.parametrize("shapes, axis", [(((6, 3), (6, 3)), 1), (((4, 3, 1), (4, 3, 7)), 1), (((5, 9, 3), (5, 9, 3)), 2)])
def test_cross_by_components_is_numpys_cross_bit_for_bit(shapes, axis) -> None:
    rng = np.random.default_rng(3)
    a, b = (rng.normal(size=s) for s in shapes)
    assert np.array_equal(_cross(a, b, axis), np.cross(a, b, axis=axis))


# --------------------------------------------------------------------------- #
# coal conventions this module relies on
# --------------------------------------------------------------------------- #
def test_coal_signed_distance_and_normal_convention() -> None:
    req = coal.DistanceRequest()
    req.enable_signed_distance = True
    a, b = coal.Sphere(0.5), coal.Sphere(0.5)
    for x, expected in [(2.0, 1.0), (0.8, -0.2)]:
        res = coal.DistanceResult()
        d = coal.distance(a, coal.Transform3s(), b, coal.Transform3s(np.eye(3), np.array([x, 0, 0])), req, res)
        assert d == pytest.approx(expected, abs=1e-12)
        # Normal from object 1 to object 2 in both cases, p2 - p1 = d n.
        np.testing.assert_allclose(res.normal, [1.0, 0.0, 0.0], atol=1e-12)
        np.testing.assert_allclose(res.getNearestPoint2() - res.getNearestPoint1(), d * res.normal, atol=1e-12)


# --------------------------------------------------------------------------- #
# Closed-form distances
# --------------------------------------------------------------------------- #
@pytest.mark.parametrize(
    "link, offset, radius",
    [
        ("link1_0", (0.4, 0.30, 0.0), 0.10),  # separated, in the plane
        ("link1_0", (0.6, 0.20, 0.15), 0.08),  # separated, out of the plane
        ("link1_0", (0.5, 0.10, 0.0), 0.10),  # penetrating by 0.05 m
        ("link2_0", (0.5, -0.25, 0.0), 0.10),  # separated
        ("link2_0", (0.45, -0.06, 0.04), 0.12),  # penetrating
    ],
)
def test_sphere_distance_matches_closed_form(arm, link, offset, radius) -> None:
    model, geom = arm
    q = np.array([0.4, 1.3])
    frames = _joint_frames(model, q)
    joint = 1 if link == "link1_0" else 2
    o, R = frames[joint].translation, frames[joint].rotation
    centre = o + R @ np.array(offset)  # the offset is in the link's frame
    sd = SignedDistance(model, geom, [Obstacle("ball", "sphere", tuple(centre), radius=radius)])
    expected = _point_segment_distance(centre, o, o + R @ np.array([1.0, 0, 0])) - LINK_RADIUS - radius
    k = sd.pair_names.index(f"{link}~ball")
    d = sd.distances(q)
    assert d[k] == pytest.approx(expected, abs=1e-7)
    assert (d[k] < 0) == (expected < 0)

    # Normal convention: from the robot shape to the obstacle, p_obstacle - p_robot = d n.
    p1, p2, n = sd.closest_points(q)
    np.testing.assert_allclose(np.linalg.norm(n[k]), 1.0, atol=1e-9)
    np.testing.assert_allclose(p2[k] - p1[k], d[k] * n[k], atol=1e-7)
    foot = o + R @ np.array([offset[0], 0.0, 0.0])
    np.testing.assert_allclose(n[k], (centre - foot) / np.linalg.norm(centre - foot), atol=1e-6)

    # The gradient is the closed form's: -n . (velocity of the robot's witness point).
    _, J = sd.distances_and_jacobian(q)
    np.testing.assert_allclose(J, _fd_jacobian(sd, q), atol=1e-6)


# --------------------------------------------------------------------------- #
# Jacobians against finite differences
# --------------------------------------------------------------------------- #
@pytest.mark.parametrize("penetrating", [False, True])
def test_arm_box_jacobian_matches_finite_differences(arm, penetrating) -> None:
    model, geom = arm
    rng = np.random.default_rng(7 + penetrating)
    for _ in range(5):
        q = rng.uniform(-2.0, 2.0, 2)
        frames = _joint_frames(model, q)
        o, R = frames[2].translation, frames[2].rotation
        s = rng.uniform(0.3, 0.7)
        side = rng.choice([-1.0, 1.0])
        offset = side * (rng.uniform(0.0, 0.1) if penetrating else rng.uniform(0.2, 0.4))
        centre = o + R @ np.array([s, offset, 0.0])
        # Real depth in every direction (0.4 m along z): EPA keeps an in-plane normal.
        box = Obstacle("box", "box", tuple(centre), rpy=(0.0, 0.0, rng.uniform(-3, 3)), size=(0.2, 0.2, 0.4))
        sd = SignedDistance(model, geom, [box])
        d, J = sd.distances_and_jacobian(q)
        k = sd.pair_names.index("link2_0~box")
        assert (d[k] < 0) == penetrating
        assert d[k] == pytest.approx(_direct_coal_distance(model, geom, q, "link2_0", box), abs=1e-6)
        np.testing.assert_allclose(J, _fd_jacobian(sd, q), atol=1e-6)
        # In-plane normal, so the gradient does not vanish (the flat-box pitfall).
        _, _, n = sd.closest_points(q)
        assert abs(n[k, 2]) < 1e-6
        assert np.linalg.norm(J[k]) > 1e-2


@pytest.mark.parametrize("penetrating", [False, True])
def test_ur5_sphere_jacobian_matches_finite_differences(ur5, penetrating) -> None:
    model, geom = ur5
    rng = np.random.default_rng(11 + penetrating)
    gdata = pin.GeometryData(geom)
    data = model.createData()
    gid = geom.getGeometryId("forearm_link_0")
    for _ in range(4):
        q = rng.uniform(-np.pi, np.pi, model.nq)
        pin.updateGeometryPlacements(model, data, geom, gdata, q)
        shift = np.array([0.0, 0.1, 0.05]) if penetrating else np.array([0.0, 0.3, 0.1])
        centre = gdata.oMg[gid].act(np.array([0.0, 0.0, 0.2])) + shift
        sd = SignedDistance(model, geom, [Obstacle("ball", "sphere", tuple(centre), radius=0.1)])
        d, J = sd.distances_and_jacobian(q)
        assert (d[sd.pair_names.index("forearm_link_0~ball")] < 0) == penetrating
        np.testing.assert_allclose(J, _fd_jacobian(sd, q), atol=1e-6)
        # Structural zeros: a shape does not move with the joints after its parent.
        assert np.all(J[~sd.jacobian_sparsity] == 0.0)


def test_mesh_convex_hull_gives_penetration_depth(ur5) -> None:
    model, geom = ur5
    q = np.zeros(model.nq)
    data, gdata = model.createData(), pin.GeometryData(geom)
    pin.updateGeometryPlacements(model, data, geom, gdata, q)
    gid = geom.getGeometryId("upper_arm_link_0")
    mesh = geom.geometryObjects[gid].geometry
    mesh.computeLocalAABB()
    centre = gdata.oMg[gid].act(np.asarray(mesh.aabb_center))
    ball = Obstacle("ball", "sphere", tuple(centre), radius=0.05)
    sd = SignedDistance(model, geom, [ball], robot_geometries=["upper_arm_link_0"])
    # The ball sits inside the link (about 6 cm from the hull's sides): deep penetration.
    assert sd.distances(q)[0] < -0.05
    assert geom.geometryObjects[gid].geometry.convex is None  # no hull built on the given model


# --------------------------------------------------------------------------- #
# CasADi bridge
# --------------------------------------------------------------------------- #
@pytest.fixture()
def arm_sd(arm) -> SignedDistance:
    model, geom = arm
    obstacles = [
        Obstacle("box", "box", (1.6, 0.3, 0.0), rpy=(0.0, 0.0, 0.3), size=(0.2, 0.2, 0.4)),
        Obstacle("ball", "sphere", (0.5, 0.55, 0.0), radius=0.2),
    ]
    return SignedDistance(model, geom, obstacles)


def test_casadi_function_values_and_names(arm_sd) -> None:
    rng = np.random.default_rng(3)
    n_nodes = 4
    f = arm_sd.casadi_function(n_nodes)
    assert f.name() == "signed_distance"
    assert f.name_in() == ["q"] and f.name_out() == ["d"]
    assert f.size_in(0) == (2, n_nodes) and f.size_out(0) == (arm_sd.n_pairs, n_nodes)
    Q1, Q2 = rng.uniform(-2, 2, (2, n_nodes)), rng.uniform(-2, 2, (2, n_nodes))
    # Repeated evaluations at changing points (as in IPOPT): no stale cache.
    for Q in (Q1, Q2, Q1, Q2):
        D = f(Q).full()
        expected = np.column_stack([arm_sd.distances(Q[:, i]) for i in range(n_nodes)])
        np.testing.assert_allclose(D, expected, atol=1e-12)
    assert arm_sd.casadi_function(n_nodes) is f


def test_casadi_jacobian_block_diagonal_and_zero_curvature(arm_sd) -> None:
    rng = np.random.default_rng(5)
    n_nodes, nq, n_pairs = 3, 2, arm_sd.n_pairs
    f = arm_sd.casadi_function(n_nodes)
    del f
    gc.collect()  # the callbacks must survive: the SignedDistance keeps them
    f = arm_sd.casadi_function(n_nodes)
    x = ca.MX.sym("x", nq, n_nodes)
    lam = ca.MX.sym("lam", n_pairs, n_nodes)
    jac = ca.jacobian(f(x), x)
    hess = ca.hessian(ca.dot(lam, f(x)), ca.vec(x))[0]
    F = ca.Function("F", [x, lam], [jac, hess])
    Q = rng.uniform(-2, 2, (nq, n_nodes))
    J, H = F(Q, np.ones((n_pairs, n_nodes)))

    # Central differences of vec(d) w.r.t. vec(q) (CasADi vectorises column-major).
    h = 1e-6
    J_fd = np.zeros((n_pairs * n_nodes, nq * n_nodes))
    for c in range(nq * n_nodes):
        E = np.zeros(nq * n_nodes)
        E[c] = h
        Ep = E.reshape((nq, n_nodes), order="F")
        dp = f(Q + Ep).full().ravel(order="F")
        dm = f(Q - Ep).full().ravel(order="F")
        J_fd[:, c] = (dp - dm) / (2 * h)
    np.testing.assert_allclose(J.full(), J_fd, atol=1e-6)

    # Declared sparsity: block-diagonal (node i's distances depend on node i's q only),
    # and within a block link1's pairs do not depend on joint 2.
    rows, cols = J.sparsity().get_triplet()
    assert all(r // n_pairs == c // nq for r, c in zip(rows, cols))
    expected = np.kron(np.eye(n_nodes, dtype=bool), arm_sd.jacobian_sparsity)
    np.testing.assert_array_equal(np.array(J.sparsity()), expected)
    np.testing.assert_array_equal(np.array(f.jac_sparsity(0, 0)), expected)
    assert not arm_sd.jacobian_sparsity[arm_sd.pair_names.index("link1_0~box"), 1]
    # Zero declared curvature: the Hessian of lam . d(q) is structurally empty.
    assert H.nnz() == 0


def _second_differences(fun, x: np.ndarray, h: float = 1e-4) -> np.ndarray:
    """Hessian of a scalar function by second differences of its values (no gradient used)."""
    n = x.size
    H = np.zeros((n, n))
    E = np.eye(n) * h
    for i in range(n):
        for j in range(n):
            H[i, j] = (fun(x + E[i] + E[j]) - fun(x + E[i] - E[j]) - fun(x - E[i] + E[j]) + fun(x - E[i] - E[j])) / (4 * h * h)
    return H


@pytest.mark.parametrize("shape", ["sphere", "capsule"])
def test_lagrangian_hessian_matches_second_differences_of_distances(arm, shape) -> None:
    """The curvature given to IPOPT for strictly convex obstacles is that of the distances coal computes."""
    model, geom = arm
    extra = {"radius": 0.1} if shape == "sphere" else {"radius": 0.1, "length": 0.4}
    sd = SignedDistance(model, geom, [Obstacle("post", shape, (0.8, 0.6, 0.0), **extra)])
    rng = np.random.default_rng(7)
    n_nodes = 3
    Q = np.array([[0.4], [0.3]]) + rng.normal(0.0, 0.3, (2, n_nodes))
    lam = rng.uniform(0.2, 1.0, (sd.n_pairs, n_nodes))
    H = sd.lagrangian_hessian_function(n_nodes)(Q, lam)
    assert sd.lagrangian_hessian_function(n_nodes).name() == "signed_distance_hess"

    def lagrangian(x: np.ndarray) -> float:
        Qx = x.reshape((2, n_nodes), order="F")
        return float(sum(lam[:, i] @ sd.distances(Qx[:, i]) for i in range(n_nodes)))

    H_fd = _second_differences(lagrangian, Q.ravel(order="F"))
    np.testing.assert_allclose(H.full(), H_fd, atol=1e-5)
    assert np.abs(H_fd).max() > 0.1  # the distances do bend
    rows, cols = H.sparsity().get_triplet()
    assert all(r // 2 == c // 2 for r, c in zip(rows, cols))  # block-diagonal over the nodes


def _feature(sd: SignedDistance, q: np.ndarray, k: int) -> int:
    """How many distinct face planes of robot pair k's hull hold its witness point at q (1 face, 2 edge, 3 vertex)."""
    from chaosplan.collision import FEATURE_TOLERANCE, _distinct_directions

    r = sd._pair_robot[k]
    N, offsets = sd._hull_planes[r]
    p1, _, _ = sd.closest_points(q)
    M = sd._pair_data.oMg[r]  # the robot slot's placement at q
    x = M.rotation.T @ (p1[k] - M.translation)
    return len(_distinct_directions(N[np.abs(N @ x + offsets) < FEATURE_TOLERANCE]))


@pytest.mark.parametrize("robot", ["ur5", "panda"])
def test_closed_form_curvature_is_the_differenced_one_on_mesh_hulls_and_boxes(robot: str) -> None:
    """The curvature IPOPT gets for a robot's mesh hulls and boxes against a sphere (closed form at the witness
    feature: vertex, edge or face) is the second derivative coal's distances have, as differenced from their gradient.

    Where the witness point is within the difference step of another feature the two differ (the curvature jumps
    there): at most a few pairs in a hundred; each feature is met and matched."""
    from chaosplan.robot import load_robot

    rob = load_robot(f"erd:{robot}", locked_joints={"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0} if robot == "panda" else None)
    sd = SignedDistance(rob.model, rob.collision_model, [Obstacle("ball", "sphere", (0.35, 0.2, 0.45), radius=0.1)])
    assert sd._closed_form_pairs.all()  # hulls of meshes (and the Panda's finger boxes) against a sphere
    rng = np.random.default_rng(3)
    agree, total, matched = 0, 0, set()
    lo, hi = rob.model.lowerPositionLimit, rob.model.upperPositionLimit
    for _ in range(40):
        q = rng.uniform(np.maximum(lo, -3.0), np.minimum(hi, 3.0))
        H_diff = sd.hessians(q)
        for k in range(sd.n_pairs):
            w = np.zeros(sd.n_pairs)
            w[k] = 1.0
            H = sd.curvature(q, w)
            total += 1
            if np.abs(H - H_diff[k]).max() <= 1e-6 * max(1.0, np.abs(H_diff[k]).max()):
                agree += 1
                if sd._hull_planes[sd._pair_robot[k]] is not None:
                    matched.add(min(_feature(sd, q, k), 3))
    assert agree >= 0.95 * total, (agree, total)
    assert {1, 2, 3} <= matched, matched


def test_closed_form_curvature_of_a_robot_sphere_is_the_distances_second_derivative(arm) -> None:
    """A sphere on the link against a sphere obstacle: d = |c_link - c| - r - R, twice differentiable."""
    model, geom = arm
    geom = geom.copy()
    joint = model.getJointId("joint2") if model.existJointName("joint2") else model.njoints - 1
    geom.addGeometryObject(pin.GeometryObject("bead", joint, pin.SE3(np.eye(3), np.array([0.6, 0.05, 0.0])), coal.Sphere(0.07)))
    sd = SignedDistance(model, geom, [Obstacle("ball", "sphere", (0.9, 0.9, 0.1), radius=0.15)], robot_geometries=["bead"])
    assert sd._closed_form_pairs.all()
    for q in (np.array([0.4, 0.3]), np.array([-0.2, 1.1])):
        H = sd.curvature(q, np.ones(1))
        np.testing.assert_allclose(H, _second_differences(lambda x: float(sd.distances(x)[0]), q), atol=1e-5)
        assert np.abs(H).max() > 0.05


def test_small_multipliers_give_no_curvature(ur5) -> None:
    """The Lagrangian's distance curvature keeps the pairs whose multiplier is at least CURVATURE_CUTOFF of the largest."""
    from chaosplan.collision import CURVATURE_CUTOFF

    model, geom = ur5
    sd = SignedDistance(model, geom, [Obstacle("ball", "sphere", (0.35, 0.2, 0.45), radius=0.1)])
    q = np.array([0.3, -1.2, 1.1, -0.5, 0.4, 0.2])
    lam = np.full((sd.n_pairs, 1), 0.5 * CURVATURE_CUTOFF)
    lam[2, 0] = 1.0
    H = sd.lagrangian_hessian_function(1)(q, lam).full()
    w = np.zeros(sd.n_pairs)
    w[2] = 1.0
    np.testing.assert_allclose(H, sd.curvature(q, w), atol=1e-12)
    lam[:, 0] = 1.0
    np.testing.assert_allclose(sd.lagrangian_hessian_function(1)(q, lam).full(), sd.curvature(q, np.ones(sd.n_pairs)), atol=1e-12)


def test_lagrangian_hessian_is_zero_for_flat_faced_obstacles(arm_sd) -> None:
    """Box pairs get no curvature (their distance is not twice differentiable); sphere pairs do."""
    q = np.array([0.7, 0.4])
    H = arm_sd.hessians(q)
    names = arm_sd.pair_names
    for k, name in enumerate(names):
        if name.endswith("~box"):
            assert np.all(H[k] == 0.0)
    assert np.abs(H[names.index("link2_0~ball")]).max() > 0.0
    np.testing.assert_allclose(H, np.transpose(H, (0, 2, 1)))


def test_ipopt_exact_hessian_respects_margin(arm) -> None:
    model, geom = arm
    q_target = np.array([0.4, 0.6])
    data = model.createData()
    pin.framesForwardKinematics(model, data, q_target)
    tip = data.oMf[model.getFrameId("tip")].translation
    ball = Obstacle("ball", "sphere", tuple(tip), radius=0.15)
    sd = SignedDistance(model, geom, [ball])
    f = sd.casadi_function(1)
    margin = 0.05
    x = ca.MX.sym("q", 2)
    solver = ca.nlpsol(
        "solver",
        "ipopt",
        {"x": x, "f": ca.sumsqr(x - q_target), "g": f(x)},
        {
            "ipopt.hessian_approximation": "exact",
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "print_time": False,
        },
    )
    sol = solver(x0=q_target + np.array([0.3, 0.5]), lbg=margin, ubg=np.inf)
    stats = solver.stats()
    assert stats["success"], stats["return_status"]
    assert stats["iter_count"] < 50
    q = sol["x"].full().ravel()
    # Checked independently by direct coal queries: margin respected and active.
    d = [_direct_coal_distance(model, geom, q, name, ball) for name in ("link1_0", "link2_0")]
    assert min(d) >= margin - 1e-6
    assert min(d) == pytest.approx(margin, abs=1e-5)


# --------------------------------------------------------------------------- #
# Obstacle specs and names
# --------------------------------------------------------------------------- #
def test_obstacle_round_trip_geometry_and_placement() -> None:
    specs = [
        {"name": "b", "shape": "box", "size": [0.2, 0.3, 0.4], "position": [1, 2, 3], "rpy": [0.1, 0.2, 0.3]},
        {"name": "s", "shape": "sphere", "radius": 0.1, "position": [0, 0, 0]},
        {"name": "c", "shape": "cylinder", "radius": 0.1, "length": 0.5, "position": [0, 0, 1]},
        {"name": "k", "shape": "capsule", "radius": 0.1, "length": 0.5, "position": [0, 1, 0]},
    ]
    obstacles = obstacles_from_config(specs, "task.obstacles")
    for spec, ob in zip(specs, obstacles):
        assert Obstacle.from_dict(ob.to_dict()) == ob
        assert ob.to_dict()["rpy"] == spec.get("rpy", [0.0, 0.0, 0.0])
    box, sphere, cyl, cap = (ob.geometry() for ob in obstacles)
    np.testing.assert_allclose(box.halfSide, [0.1, 0.15, 0.2])
    assert sphere.radius == 0.1
    assert (cyl.radius, cyl.halfLength) == (0.1, 0.25)
    assert (cap.radius, cap.halfLength) == (0.1, 0.25)
    M = obstacles[0].placement
    np.testing.assert_allclose(M.translation, [1, 2, 3])
    np.testing.assert_allclose(pin.rpy.matrixToRpy(M.rotation), [0.1, 0.2, 0.3], atol=1e-12)


@pytest.mark.parametrize(
    "spec, path",
    [
        ({"name": "b", "shape": "box", "size": [0.2, 0.0, 0.4], "position": [0, 0, 0]}, "task.obstacles[0].size"),
        ({"name": "b", "shape": "box", "size": [0.2, 0.4], "position": [0, 0, 0]}, "task.obstacles[0].size"),
        ({"name": "b", "shape": "box", "position": [0, 0, 0]}, "task.obstacles[0].size"),
        ({"name": "b", "shape": "box", "size": [1, 1, 1], "radius": 1, "position": [0, 0, 0]}, "task.obstacles[0].radius"),
        ({"name": "s", "shape": "sphere", "radius": -0.1, "position": [0, 0, 0]}, "task.obstacles[0].radius"),
        ({"name": "s", "shape": "sphere", "radius": True, "position": [0, 0, 0]}, "task.obstacles[0].radius"),
        ({"name": "c", "shape": "cylinder", "radius": 0.1, "length": 0, "position": [0, 0, 0]}, "task.obstacles[0].length"),
        ({"name": "s", "shape": "sphere", "radius": 0.1, "position": [0, 0, 0], "colour": "red"}, "task.obstacles[0].colour"),
        ({"name": "s", "shape": "cone", "radius": 0.1, "position": [0, 0, 0]}, "task.obstacles[0].shape"),
        ({"name": "s", "shape": "sphere", "radius": 0.1}, "task.obstacles[0].position"),
        ({"name": "s", "shape": "sphere", "radius": 0.1, "position": [0, 0, float("nan")]}, "task.obstacles[0].position"),
        ({"name": "s", "shape": "sphere", "radius": 0.1, "position": [0, 0, 0], "rpy": [0, 0]}, "task.obstacles[0].rpy"),
        ({"name": "", "shape": "sphere", "radius": 0.1, "position": [0, 0, 0]}, "task.obstacles[0].name"),
        (["not", "a", "mapping"], "task.obstacles[0]"),
    ],
)
def test_bad_obstacle_spec_raises_config_error_with_path(spec, path) -> None:
    with pytest.raises(ConfigError) as info:
        Obstacle.from_dict(spec, "task.obstacles[0]")
    assert info.value.path == path
    assert path in str(info.value)


def test_bad_obstacle_construction_and_duplicates() -> None:
    with pytest.raises(ConfigError):
        Obstacle("b", "box", (0, 0, 0), size=(0.1, -0.1, 0.1))
    with pytest.raises(ConfigError):
        Obstacle("s", "sphere", (0, 0, 0))  # no radius
    ball = {"name": "x", "shape": "sphere", "radius": 0.1, "position": [0, 0, 0]}
    with pytest.raises(ConfigError) as info:
        obstacles_from_config([ball, dict(ball)], "task.obstacles")
    assert info.value.path == "task.obstacles[1].name"


def test_unknown_robot_geometry_raises_robot_error_listing_names(arm) -> None:
    model, geom = arm
    ball = Obstacle("ball", "sphere", (1.0, 1.0, 0.0), radius=0.1)
    with pytest.raises(RobotError) as info:
        SignedDistance(model, geom, [ball], robot_geometries=["link1_0", "gripper_0"])
    message = str(info.value)
    assert "gripper_0" in message and "link1_0" in message and "link2_0" in message
    sd = SignedDistance(model, geom, [ball], robot_geometries=["link2_0"])
    assert sd.pair_names == ["link2_0~ball"]
    with pytest.raises(ConfigError):
        SignedDistance(model, geom, [ball, ball])


def test_double_pendulum_loads_and_pairs(arm) -> None:
    model, geom = _load(str(ROBOTS / "double_pendulum.urdf"))
    wall = Obstacle("wall", "box", (0.8, 0.0, 0.0), size=(0.2, 0.5, 2.0))
    sd = SignedDistance(model, geom, [wall])
    assert sd.pair_names == ["link1_0~wall", "link2_0~wall"]
    q = np.array([0.7, -0.4])
    _, J = sd.distances_and_jacobian(q)
    np.testing.assert_allclose(J, _fd_jacobian(sd, q), atol=1e-6)


# --------------------------------------------------------------------------- #
# The queries in C++ and the gradients and curvature of all nodes at once
# --------------------------------------------------------------------------- #
def _ur5_with_self_pairs(ur5) -> SignedDistance:
    from chaosplan.collision import self_collision_pairs

    model, geom = ur5
    obstacles = [Obstacle("ball", "sphere", (0.35, 0.2, 0.45), radius=0.1),
                 Obstacle("post", "box", (0.3, -0.3, 0.3), rpy=(0.1, 0.2, 0.3), size=(0.1, 0.2, 0.3)),
                 Obstacle("pill", "capsule", (-0.3, 0.3, 0.4), radius=0.05, length=0.2)]
    return SignedDistance(model, geom, obstacles, self_pairs=self_collision_pairs(model, geom).kept)


def test_pinocchio_queries_are_coal_queries_bit_for_bit(ur5) -> None:
    """pin.computeDistances on the evaluator's own geometry model gives what one coal solver per pair gives, queried
    from Python in the same order (coal warm-starts each solver from its last query: fresh solvers on both sides)."""
    from chaosplan.collision import _distance_request

    sd = _ur5_with_self_pairs(ur5)
    model = sd._model
    solvers = [coal.ComputeDistance(sd._robot_shapes[r], sd._obstacle_shapes[o] if o >= 0 else sd._robot_shapes[b])
               for r, o, b in zip(sd._pair_robot, sd._pair_obstacle, sd._pair_other)]
    data, gdata, request = model.createData(), pin.GeometryData(sd._geom_model), _distance_request()
    rng = np.random.default_rng(5)
    for _ in range(20):
        q = rng.uniform(-3.0, 3.0, model.nq)
        p1, p2, n = sd.closest_points(q)
        pin.updateGeometryPlacements(model, data, sd._geom_model, gdata, q)
        for k, (r, o, b) in enumerate(zip(sd._pair_robot, sd._pair_obstacle, sd._pair_other)):
            res = coal.DistanceResult()
            other = coal.Transform3s(sd.obstacles[o].placement) if o >= 0 else gdata.oMg[sd._geom_ids[b]]
            solvers[k](gdata.oMg[sd._geom_ids[r]], other, request, res)
            assert (p1[k] == res.getNearestPoint1()).all() and (p2[k] == res.getNearestPoint2()).all()
            assert (n[k] == res.normal).all()


def test_callbacks_over_nodes_are_the_single_node_results(ur5) -> None:
    """The callbacks' distances, Jacobian (from the value call's witnesses) and curvature, made for every node at once,
    are the per-node distances_and_jacobian and curvature (same arithmetic up to rounding)."""
    sd = _ur5_with_self_pairs(ur5)
    n_nodes, nq = 5, sd._model.nq
    rng = np.random.default_rng(6)
    Q = rng.uniform(-3.0, 3.0, (nq, n_nodes))
    lam = rng.uniform(0.0, 1.0, (sd.n_pairs, n_nodes)) * (rng.uniform(size=(sd.n_pairs, n_nodes)) < 0.5)
    D = sd.casadi_function(n_nodes)(Q).full()
    J = ca.DM(sd._callbacks[n_nodes][1](Q, D)).full()
    H = ca.DM(sd.lagrangian_hessian_function(n_nodes)(Q, lam)).full()
    cut = np.where(np.abs(lam) >= 1e-3 * np.abs(lam).max(), lam, 0.0)  # CURVATURE_CUTOFF
    for i in range(n_nodes):
        d, Ji = sd.distances_and_jacobian(Q[:, i])
        np.testing.assert_allclose(D[:, i], d, rtol=0, atol=1e-12)  # another query sequence: within GJK's tolerance
        block = J[i * sd.n_pairs:(i + 1) * sd.n_pairs, i * nq:(i + 1) * nq]
        np.testing.assert_allclose(block[sd.jacobian_sparsity], Ji[sd.jacobian_sparsity], atol=1e-9)
        Hi = H[i * nq:(i + 1) * nq, i * nq:(i + 1) * nq]
        np.testing.assert_allclose(Hi, sd.curvature(Q[:, i], cut[:, i]), atol=1e-6 * max(1.0, np.abs(Hi).max()))
    assert np.abs(H).max() > 0.0
