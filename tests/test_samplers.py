"""Generic samplers G, P, C and the push trajectory sampler: every candidate marked valid
satisfies its geometric definition; the edge environment's grasp fact; the Sampler protocol and
sample accounting; bad input.

JAX compiles are slow on this CPU, so the property tests call the pure jitted functions with
fixed shapes (B=2 states, fixed cloud and pair-table sizes, the table as the one obstacle) and
share one compile per sampler.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, note, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import envs
from envs.edge import EDGE_Y
from mjx_tamp.errors import ConfigError, ParameterError, UnknownNameError
from mjx_tamp.geometry import Pose, Shape, box, convex, prism_vertices
from mjx_tamp.robot import ik, panda
from mjx_tamp.samplers import (
    ContactSampler,
    GraspSampler,
    PlacementSampler,
    SampleCounter,
    Sampler,
    SamplerKind,
    bodies,
    checks,
    contact,
    grasp,
    placement,
    sample_push,
)
from mjx_tamp.sim import State, Table

B = 2  # states per property-test call
N = 2048  # grasp candidates per state
NP = 512  # placement / contact candidates per state
ALIGN_TOL = 1e-4  # m and unit-vector components, float32
PROPERTY = settings(max_examples=12, deadline=None, derandomize=True)


# ---------------------------------------------------------------------------------------------
# strategies and helpers

@st.composite
def shapes(draw) -> Shape:
    """Boxes and prisms from 1 mm thin plates to 8 cm blocks."""
    if draw(st.booleans()):
        half = (draw(st.floats(0.005, 0.08)), draw(st.floats(0.005, 0.08)),
                draw(st.floats(0.001, 0.04)))
        return Shape("thing", (box(half),), mass=0.1)
    verts = prism_vertices(draw(st.floats(0.01, 0.08)), draw(st.floats(0.001, 0.03)),
                           draw(st.sampled_from([6, 8, 12])))
    return Shape("thing", (convex(verts),), mass=0.1)


rotations = st.tuples(*(st.floats(-1, 1) for _ in range(4))).filter(
    lambda q: np.linalg.norm(q) > 0.2)


def resting_pose(shape: Shape, quat_wxyz, lift: float, xy=(0.5, 0.0)) -> Pose:
    """``shape`` at the given orientation with its lowest point ``lift`` above the table (B,)."""
    q = np.asarray(quat_wxyz, float) / np.linalg.norm(quat_wxyz)
    verts = Rotation.from_quat([q[1], q[2], q[3], q[0]]).apply(shape.mesh.vertices)
    pos = np.array([xy[0], xy[1], lift - verts[:, 2].min()])
    return Pose(jnp.asarray(np.tile(pos, (B, 1)), jnp.float32),
                jnp.asarray(np.tile(q, (B, 1)), jnp.float32))


def posed_block(xy, half, yaw) -> tuple[Pose, bodies.Boxes]:
    """A box resting on the table at ``xy`` turned ``yaw``: its pose (B copies) and its box."""
    centre = [xy[0], xy[1], half[2]]
    pose = Pose.from_xyz_yaw(jnp.tile(jnp.asarray(centre), (B, 1)), jnp.full((B,), yaw))
    r = Rotation.from_euler("z", yaw).as_matrix()
    return pose, bodies.Boxes(jnp.asarray([centre]), jnp.asarray(r[None], jnp.float32),
                              jnp.asarray([half], jnp.float32))


def table_obstacle(extra: bodies.Boxes | None = None) -> bodies.Boxes:
    t = Table()
    centre = [(t.x[0] + t.x[1]) / 2, (t.y[0] + t.y[1]) / 2, -t.thickness / 2]
    half = [(t.x[1] - t.x[0]) / 2, (t.y[1] - t.y[0]) / 2, t.thickness / 2]
    boxes = bodies.Boxes(jnp.asarray([centre], jnp.float32), jnp.eye(3)[None],
                         jnp.asarray([half], jnp.float32))
    if extra is not None:
        boxes = bodies.Boxes(*(jnp.concatenate([a, b]) for a, b in zip(
            (boxes.center, boxes.rot, boxes.half), (extra.center, extra.rot, extra.half),
            strict=True)))
    k = boxes.center.shape[0]
    return bodies.Boxes(jnp.broadcast_to(boxes.center, (B, k, 3)),
                        jnp.broadcast_to(boxes.rot, (B, k, 3, 3)),
                        jnp.broadcast_to(boxes.half, (B, k, 3)))


def gripper_corners(width: np.ndarray) -> np.ndarray:
    """Corners (n, 24, 3) of the hand box and the two fingers' swept boxes in the TCP frame,
    from panda's constants (independent of the sampler's own box code)."""
    fx, fy, fz = panda.FINGER_HALF
    z0, z1 = panda.FINGER_BASE - panda.TCP_OFFSET, panda.FINGER_BASE + 2 * fz - panda.TCP_OFFSET
    out = []
    for w in width:
        y_in, y_out = w / 2, panda.FINGER_TRAVEL + 2 * fy
        boxes = [((-0.03, 0.03), (-0.1, 0.1), (-panda.TCP_OFFSET, 0.058 - panda.TCP_OFFSET)),
                 ((-fx, fx), (y_in, y_out), (z0, z1)), ((-fx, fx), (-y_out, -y_in), (z0, z1))]
        out.append([[x, y, z] for bx, by, bz in boxes for x in bx for y in by for z in bz])
    return np.asarray(out)


def rows(x, mask) -> np.ndarray:
    return np.asarray(x)[np.asarray(mask)]


def np_rot(quat) -> np.ndarray:
    """(n, 4) wxyz -> (n, 3, 3), by SciPy (independent of the library's quaternion code)."""
    q = np.asarray(quat, np.float64).reshape(-1, 4)
    return Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()


def np_apply(pos, quat, pts) -> np.ndarray:
    """Poses (n,) applied to points (n, ..., 3)."""
    r = np_rot(quat)
    pts = np.asarray(pts, np.float64)
    flat = pts.reshape(len(r), -1, 3)
    out = np.einsum("nij,nkj->nki", r, flat) + np.asarray(pos, np.float64).reshape(-1, 1, 3)
    return out.reshape(pts.shape)


def np_rotate(quat, vec) -> np.ndarray:
    return np_apply(np.zeros((len(np.asarray(quat).reshape(-1, 4)), 3)), quat, vec)


def check_grasps(samples, obj_pose: Pose, self_points) -> int:
    """Asserts the grasp definition for every valid candidate (``self_points`` the object's
    check points the sampler was given); returns how many were valid."""
    config = grasp.GraspConfig()
    v = np.asarray(samples.valid)
    g = samples.params
    p1, n1, p2, n2, w = (rows(x, v) for x in (g.p1, g.n1, g.p2, g.n2, g.width))
    if not len(w):
        return 0
    assert np.all(np.sum(n1 * n2, -1) <= -np.cos(config.antipodal_tol) + 1e-5)
    d = p2 - p1
    np.testing.assert_allclose(w, -np.sum(d * n1, -1), atol=1e-6)
    lateral = np.linalg.norm(d + w[:, None] * n1, axis=-1)
    assert np.all(lateral <= config.lateral_tol + 1e-5)
    assert np.all((w >= config.min_width - 1e-6) & (w <= panda.MAX_OPENING + 1e-6))
    rot = np_rot(rows(g.tcp.quat, v))
    pos = rows(g.tcp.pos, v)
    np.testing.assert_allclose(np.abs(np.sum(rot[:, :, 1] * n1, -1)), 1.0, atol=1e-4)
    np.testing.assert_allclose(np.sum(rot[:, :, 2] * n1, -1), 0.0, atol=1e-4)
    # the TCP at the pair's midpoint, or raised from it along the approach (a raised grasp)
    back = np.sum((p1 - 0.5 * w[:, None] * n1 - pos) * rot[:, :, 2], -1)
    np.testing.assert_allclose(pos + back[:, None] * rot[:, :, 2], p1 - 0.5 * w[:, None] * n1,
                               atol=1e-5)
    assert np.all((back >= -1e-5) & (back <= config.raise_max + 1e-5))
    raised = back > 1e-5
    if raised.any():  # which hold at least MIN_GRIP_DEPTH of the object between the pads
        depth = np.asarray(checks.grip_depth(Pose(jnp.asarray(pos[raised]),
                                                  jnp.asarray(rows(g.tcp.quat, v)[raised])),
                                             jnp.asarray(w[raised]), self_points))
        assert np.all(depth >= config.min_grip_depth - 1e-5)
    # the hand and the fingers stay CLEARANCE above the table top (objects sit mid-table)
    corners = np.einsum("nij,nkj->nki", rot, gripper_corners(w)) + pos[:, None]
    bidx = np.nonzero(v)[0]
    world = np_apply(np.asarray(obj_pose.pos)[bidx], np.asarray(obj_pose.quat)[bidx], corners)
    assert world[..., 2].min() >= config.clearance - 1e-4
    return len(w)


# ---------------------------------------------------------------------------------------------
# G

@PROPERTY
@given(shape=shapes(), quat=rotations, lift=st.floats(0.0, 0.03), seed=st.integers(0, 2**16))
def test_valid_grasps_satisfy_the_definition(shape, quat, lift, seed):
    cloud = bodies.shape_cloud(shape)
    pairs = grasp.antipodal_pairs(cloud)
    pose = resting_pose(shape, quat, lift)
    self_points = bodies.cloud_subset(cloud, grasp.SELF_POINTS)
    s = grasp.sample_grasps(jax.random.PRNGKey(seed), pairs, self_points, pose, table_obstacle(),
                            N)
    assert s.valid.shape == (B, N) and s.params.tcp.pos.shape == (B, N, 3)
    n = check_grasps(s, pose, self_points)
    note(f"pairs {int(pairs.count)}, valid {n} of {B * N}")
    # the self check: no check point of the object deeper than SELF_TOL in a gripper box
    v = np.asarray(s.valid) & (np.cumsum(np.asarray(s.valid).ravel()) <= 256).reshape(B, N)
    if v.any():  # (the first 256 valid candidates, to keep the test fast)
        g = s.params
        local = bodies.gripper_boxes(np.asarray(g.width))  # (B, N, 3) TCP frame, fixed shape
        rot = np_rot(rows(g.tcp.quat, v))  # TCP in the object frame
        centre = np.einsum("nij,nkj->nki", rot, rows(local.center, v)) + rows(g.tcp.pos, v)[:, None]
        pts = np.asarray(bodies.cloud_subset(cloud, grasp.SELF_POINTS))
        rel = np.einsum("nji,nksj->nksi", rot, pts[None, None] - centre[:, :, None])
        depth = np.min(rows(local.half, v)[:, :, None] - np.abs(rel), -1)
        assert depth.max() <= grasp.SELF_TOL + 1e-5


def test_box_grasps_close_on_opposite_faces():
    """For a box every valid grasp's fingers lie outside the box (exact SAT, no tolerance)."""
    shape = Shape("block", (box((0.02, 0.03, 0.025)),), mass=0.1)
    cloud = bodies.shape_cloud(shape)
    pose = resting_pose(shape, (1, 0, 0, 0), 0.0)
    self_points = bodies.cloud_subset(cloud, grasp.SELF_POINTS)
    s = grasp.sample_grasps(jax.random.PRNGKey(1), grasp.antipodal_pairs(cloud), self_points,
                            pose, table_obstacle(), N)
    assert check_grasps(s, pose, self_points) > 100
    v = np.asarray(s.valid)
    g = s.params
    fingers = bodies.gripper_boxes(g.width).transform(
        Pose(g.tcp.pos[..., None, :], g.tcp.quat[..., None, :]))  # (B, N, 3) object frame
    obj = bodies.Boxes(jnp.zeros(3), jnp.eye(3), jnp.asarray([0.02, 0.03, 0.025]))
    sep = np.asarray(bodies.box_separation(
        bodies.Boxes(fingers.center[..., 1:, :], fingers.rot[..., 1:, :, :],
                     fingers.half[..., 1:, :]), obj))
    assert sep[v].min() >= -1e-5


def overhanging(problem, name: str, overhang: float) -> np.ndarray:
    """The problem's state with object ``name`` shifted in y to overhang the edge by
    ``overhang`` (m)."""
    qpos = np.array(problem.state.qpos)
    pos, quat = problem.scene.object_pose(qpos, name)
    w, x, y, z = quat
    verts = Rotation.from_quat([x, y, z, w]).apply(problem.scene.shape(name).mesh.vertices)
    qpos[problem.scene.object_qpos_adr[problem.scene.object_index(name)] + 1] += (
        EDGE_Y + overhang - (verts[:, 1] + pos[1]).max())
    return qpos


@pytest.mark.parametrize("variant", envs.variants("edge"))
def test_edge_objects_are_graspable_only_when_overhanging(variant):
    problem = envs.make("edge", variant, seed=0)
    flat, over = np.asarray(problem.state.qpos), overhanging(problem, variant, 0.04)
    states = State(np.stack([flat, over]), np.zeros((B, problem.scene.nv)))
    s = grasp.grasp_object(jax.random.PRNGKey(0), problem.scene, variant, states, N)
    valid = np.asarray(s.valid)
    assert valid[0].sum() == 0, f"{variant} lying flat must not be graspable"
    assert valid[1].sum() > 0, f"{variant} overhanging by 4 cm must be graspable"
    # the overhang grasps hold the part beyond the edge
    pos, quat = problem.scene.object_pose(over, variant)
    centres = np_apply(pos[None], quat[None], np.asarray(s.params.tcp.pos[1])[None])[0]
    centres = centres[valid[1]]
    assert np.all(centres[:, 1] > EDGE_Y)


# ---------------------------------------------------------------------------------------------
# P and C

def check_alignment(params, valid, other_pose: Pose) -> np.ndarray:
    """Asserts T p1 = T_o p2, T n1 = -n2w and T_o pose = T for valid candidates; returns the
    world normals n2w of the valid ones."""
    v = np.asarray(valid)
    bidx = np.nonzero(v)[0]
    opos, oquat = np.asarray(other_pose.pos)[bidx], np.asarray(other_pose.quat)[bidx]
    wpos, wquat = rows(params.world.pos, v), rows(params.world.quat, v)
    p1, n1, p2, n2 = (rows(x, v) for x in (params.p1, params.n1, params.p2, params.n2))
    np.testing.assert_allclose(np_apply(wpos, wquat, p1), np_apply(opos, oquat, p2),
                               atol=ALIGN_TOL)
    n2w = np_rotate(oquat, n2)
    np.testing.assert_allclose(np_rotate(wquat, n1), -n2w, atol=ALIGN_TOL)
    np.testing.assert_allclose(n2w, rows(params.n2_world, v), atol=ALIGN_TOL)
    composed = np_apply(opos, oquat, rows(params.pose.pos, v))
    np.testing.assert_allclose(composed, wpos, atol=ALIGN_TOL)
    return n2w


def points_below(params, valid, points: jax.Array) -> float:
    """The deepest a check point of the moved body goes below the table top (m, >= 0)."""
    v = np.asarray(valid)
    pts = np.broadcast_to(np.asarray(points), (int(v.sum()),) + np.shape(points))
    z = np_apply(rows(params.world.pos, v), rows(params.world.quat, v), pts)[..., 2]
    return float(max(0.0, -z.min())) if z.size else 0.0


@PROPERTY
@given(held=shapes(), support_half=st.tuples(st.floats(0.02, 0.2), st.floats(0.02, 0.2),
                                             st.floats(0.005, 0.05)),
       yaw=st.floats(-np.pi, np.pi), seed=st.integers(0, 2**16))
def test_valid_placements_satisfy_the_definition(held, support_half, yaw, seed):
    support = Shape("block", (box(support_half),), mass=1.0)
    s_pose, block = posed_block((0.5, 0.0), support_half, yaw)
    cloud = bodies.shape_cloud(held)
    pts = bodies.cloud_subset(cloud, placement.CHECK_POINTS)
    s = placement.sample_placements(jax.random.PRNGKey(seed), cloud, pts,
                                    bodies.shape_cloud(support), s_pose,
                                    table_obstacle(block), NP)
    v = np.asarray(s.valid)
    note(f"valid {v.sum()} of {v.size}")
    assert v.sum() > 0  # the block's top face is a quarter or more of its surface
    n2w = check_alignment(s.params, s.valid, s_pose)
    assert np.all(n2w[:, 2] > placement.PLACE_NORMAL_Z)
    assert points_below(s.params, s.valid, pts) <= placement.PENETRATION_TOL + 1e-5
    # and not inside the block either
    local = np_apply(rows(s.params.pose.pos, v), rows(s.params.pose.quat, v),
                     np.broadcast_to(np.asarray(pts), (int(v.sum()),) + pts.shape))
    depth = np.min(np.asarray(support_half) - np.abs(local), -1)
    assert depth.max() <= placement.PENETRATION_TOL + 1e-5


@PROPERTY
@given(tool=shapes(), target_half=st.tuples(st.floats(0.01, 0.06), st.floats(0.01, 0.06),
                                            st.floats(0.005, 0.04)),
       yaw=st.floats(-np.pi, np.pi), seed=st.integers(0, 2**16))
def test_valid_contacts_satisfy_the_definition(tool, target_half, yaw, seed):
    target = Shape("target", (box(target_half),), mass=0.1)
    t_pose, block = posed_block((0.5, 0.1), target_half, yaw)
    cloud = bodies.shape_cloud(tool)
    pts = bodies.cloud_subset(cloud, placement.CHECK_POINTS)
    up = jnp.tile(jnp.asarray([0.0, 0.0, 1.0]), (B, 1))
    s = contact.sample_contacts(jax.random.PRNGKey(seed), cloud, pts, bodies.shape_cloud(target),
                                t_pose, up, table_obstacle(block), NP)
    v = np.asarray(s.valid)
    note(f"valid {v.sum()} of {v.size}")
    n2w = check_alignment(s.params, s.valid, t_pose)
    assert np.all(np.abs(n2w[:, 2]) <= np.sin(contact.PERP_TOL) + 1e-6)
    assert points_below(s.params, s.valid, pts) <= placement.PENETRATION_TOL + 1e-5


def test_place_transform_solves_the_alignment():
    rng = np.random.default_rng(0)
    n1 = rng.normal(size=(16, 3))
    n2 = rng.normal(size=(16, 3))
    n1 /= np.linalg.norm(n1, axis=-1, keepdims=True)
    n2 /= np.linalg.norm(n2, axis=-1, keepdims=True)
    n1[0], n2[0] = [0, 0, 1.0], [0, 0, 1.0]  # opposite after the solve: a half turn
    n1[1], n2[1] = [0, 0, 1.0], [0, 0, -1.0]  # already opposite
    p1, p2 = rng.normal(size=(16, 3)) * 0.1, rng.normal(size=(16, 3)) * 0.1
    t = placement.place_transform(p1, n1, p2, n2, rng.uniform(0, 6, 16))
    np.testing.assert_allclose(t.apply(jnp.asarray(p1, jnp.float32)), p2, atol=ALIGN_TOL)
    np.testing.assert_allclose(t.rotate(jnp.asarray(n1, jnp.float32)), -n2, atol=ALIGN_TOL)


# ---------------------------------------------------------------------------------------------
# the Sampler protocol on real environments, accounting

@pytest.fixture(scope="module")
def hook():
    return envs.make("hook", "l_stick", seed=0)


def hook_states(problem, b: int = B) -> State:
    return State(np.repeat(problem.state.qpos[None], b, 0), np.zeros((b, problem.scene.nv)))


def test_samplers_follow_the_protocol_and_are_counted(hook):
    counter = SampleCounter()
    roles = {"object": "target", "support": "table", "tool": "l_stick", "target": "target"}
    states = hook_states(hook)
    samplers = (GraspSampler(n=64), PlacementSampler(n=64, held_role="object"),
                ContactSampler(n=64))
    for i, sampler in enumerate(samplers):
        assert isinstance(sampler, Sampler)
        s = counter.draw(sampler, jax.random.PRNGKey(i), hook.scene, roles, states)
        assert s.valid.shape == (B, 64)
        assert all(leaf.shape[:2] == (B, 64) for leaf in jax.tree_util.tree_leaves(s.params))
        assert bool(jnp.all(jnp.isfinite(s.params.p1)))
    counter.draw(samplers[0], jax.random.PRNGKey(9), hook.scene, roles, states)
    counts = counter.as_dict()
    assert counts["G"]["calls"] == 2 and counts["G"]["candidates"] == 2 * B * 64
    assert counts["P"]["calls"] == 1 and counts["C"]["candidates"] == B * 64
    assert 0 < counts["G"]["valid"] <= counts["G"]["candidates"]
    assert counter.total == 4 * B * 64
    assert {s.kind for s in samplers} == {SamplerKind.GRASP, SamplerKind.PLACEMENT,
                                          SamplerKind.CONTACT}


def test_samplers_are_deterministic_from_the_key(hook):
    states = hook_states(hook)
    a = GraspSampler(n=64)(jax.random.PRNGKey(3), hook.scene, {"object": "target"}, states)
    b = GraspSampler(n=64)(jax.random.PRNGKey(3), hook.scene, {"object": "target"}, states)
    np.testing.assert_array_equal(np.asarray(a.params.tcp.pos), np.asarray(b.params.tcp.pos))
    np.testing.assert_array_equal(np.asarray(a.valid), np.asarray(b.valid))


def test_a_mixture_appends_the_fallback_candidates_under_the_primary_name(hook):
    from mjx_tamp.samplers import Mixture

    states = hook_states(hook)
    roles = {"object": "target"}
    key = jax.random.PRNGKey(5)
    mix = Mixture(GraspSampler(n=8, name="learned:x"), GraspSampler(n=2))
    assert isinstance(mix, Sampler) and mix.name == "learned:x"
    s = mix(key, hook.scene, roles, states)
    assert s.valid.shape == (B, 10)
    assert all(leaf.shape[:2] == (B, 10) for leaf in jax.tree_util.tree_leaves(s.params))
    k1, _ = jax.random.split(key)
    alone = GraspSampler(n=8)(k1, hook.scene, roles, states)
    np.testing.assert_array_equal(np.asarray(s.params.tcp.pos)[:, :8],
                                  np.asarray(alone.params.tcp.pos))
    with pytest.raises(ConfigError, match="one kind"):
        Mixture(GraspSampler(n=2), ContactSampler(n=2))


def test_bad_input_raises(hook):
    states = hook_states(hook)
    key = jax.random.PRNGKey(0)
    with pytest.raises(UnknownNameError):
        grasp.grasp_object(key, hook.scene, "teapot", states, 8)
    with pytest.raises(UnknownNameError):
        GraspSampler(n=8)(key, hook.scene, {"object": "teapot"}, states)
    with pytest.raises(UnknownNameError):
        GraspSampler(n=8)(key, hook.scene, {"tool": "l_stick"}, states)  # role missing
    with pytest.raises(UnknownNameError):
        placement.place_object(key, hook.scene, "target", "shelf", states, 8)
    with pytest.raises(UnknownNameError):
        contact.contact_object(key, hook.scene, "gripper", "table", "table", states, 8)
    empty = State(np.zeros((0, hook.scene.nq)), np.zeros((0, hook.scene.nv)))
    with pytest.raises(ParameterError):
        grasp.grasp_object(key, hook.scene, "target", empty, 8)
    with pytest.raises(ParameterError):
        placement.place_object(key, hook.scene, "target", "table", State(
            np.zeros((2, 3)), np.zeros((2, 3))), 8)
    with pytest.raises(ConfigError):
        GraspSampler(n=0)
    with pytest.raises(ConfigError):
        grasp.GraspConfig(min_width=0.1)
    with pytest.raises(ParameterError):
        placement.place_transform(np.zeros((1, 3)), [[0, 0, 2.0]], np.zeros((1, 3)),
                                  [[0, 0, 1.0]], [0.0])
    with pytest.raises(ParameterError):
        sample_push(key, np.tile(panda.HOME, (1, 1)), Pose.identity((1,)), [[0.5, 0.0, 0.0]])
    with pytest.raises(ParameterError):
        sample_push(key, np.zeros((0, 7)), Pose.identity((0,)), np.zeros((0, 3)))


# ---------------------------------------------------------------------------------------------
# push trajectories

LINE_TOL = 2e-3  # m


def test_push_keeps_the_tcp_on_the_straight_line():
    rng = np.random.default_rng(0)
    b = 16
    pos = np.stack([rng.uniform(0.35, 0.6, b), rng.uniform(-0.2, 0.2, b),
                    rng.uniform(0.05, 0.2, b)], 1)
    down = np.stack([[-1.0, 0, 0], [0, 1.0, 0], [0, 0, -1.0]], 1)
    start = Pose.from_rotation_translation(jnp.asarray(np.tile(down, (b, 1, 1))),
                                           jnp.asarray(pos, jnp.float32))
    q0 = ik.solve_ik(jax.random.PRNGKey(0), start).q
    ang = rng.uniform(0, 2 * np.pi, b)
    direction = np.stack([np.cos(ang), np.sin(ang), np.zeros(b)], 1)
    traj, valid = sample_push(jax.random.PRNGKey(1), q0, start, direction)
    valid = np.asarray(valid)
    assert valid.mean() >= 0.5
    d = np.asarray(traj.distance)
    assert np.all((d >= 0.05) & (d <= 0.25))
    tcp = np.asarray(ik.fk(traj.q))  # (b, K, 4, 4)
    off = tcp[..., :3, 3] - pos[:, None]
    along = np.sum(off * direction[:, None], -1)
    lateral = np.linalg.norm(off - along[..., None] * direction[:, None], axis=-1)
    assert lateral[valid].max() < LINE_TOL
    # it covers the whole distance, monotonically, and keeps the orientation
    np.testing.assert_allclose(along[valid, -1], d[valid], atol=LINE_TOL)
    assert np.all(np.diff(along[valid], axis=1) > 0)
    np.testing.assert_allclose(tcp[valid][..., :3, :3], np.broadcast_to(
        down, tcp[valid][..., :3, :3].shape), atol=0.02)
    # a length chosen with the contact (a learned one) is kept, clipped to the range; NaN
    # leaves the draw to the push sampler
    chosen = np.where(np.arange(b) % 2 == 0, np.nan, np.linspace(0.0, 0.4, b))
    again, _ = sample_push(jax.random.PRNGKey(1), q0, start, direction, distance=chosen)
    d2 = np.asarray(again.distance)
    np.testing.assert_allclose(d2[1::2], np.clip(chosen[1::2], 0.05, 0.25), atol=1e-6)
    np.testing.assert_allclose(d2[::2], d[::2], atol=1e-6)
    with pytest.raises(ParameterError):
        sample_push(jax.random.PRNGKey(1), q0, start, direction, distance=chosen[:3])


def test_reachable_grasps_narrow_the_mask_to_ik_solutions(hook):
    """The hook target's grasps are all out of reach; the tool's near ones are not."""
    states = hook_states(hook)
    qpos = np.asarray(states.qpos)
    for obj, reachable in (("target", False), ("l_stick", True)):
        s = GraspSampler(n=64)(jax.random.PRNGKey(0), hook.scene, {"object": obj}, states)
        pos, quat = hook.scene.object_pose(qpos, obj)
        r, q = grasp.reachable_grasps(jax.random.PRNGKey(1), s, Pose(jnp.asarray(pos),
                                                                      jnp.asarray(quat)))
        assert q.shape == (B, 64, 7)
        assert not np.any(np.asarray(r.valid) & ~np.asarray(s.valid))
        assert bool(np.any(r.valid)) == reachable
        if reachable:
            v = np.asarray(r.valid)
            tcp = np.asarray(ik.fk(q))[v][:, :3, 3]
            world = np_apply(pos[np.nonzero(v)[0]], quat[np.nonzero(v)[0]],
                             np.asarray(s.params.tcp.pos)[v][:, None])[:, 0]
            assert np.abs(tcp - world).max() < ik.POS_TOL


def test_box_separation_agrees_with_mujoco():
    """The separating-axis bound never exceeds MuJoCo's box-box distance, and agrees on overlap."""
    import mujoco

    model = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><geom name="a" type="box" size=".1 .1 .1"/>'
        '<geom name="b" type="box" size=".1 .1 .1" pos="1 0 0"/></worldbody></mujoco>')
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    rng = np.random.default_rng(0)
    n = 200
    half = rng.uniform(0.005, 0.1, (n, 2, 3))
    centre = rng.uniform(-0.15, 0.15, (n, 2, 3))
    rot = Rotation.random(2 * n, random_state=1).as_matrix().reshape(n, 2, 3, 3)
    sep = np.asarray(bodies.box_separation(
        bodies.Boxes(jnp.asarray(centre[:, 0]), jnp.asarray(rot[:, 0]), jnp.asarray(half[:, 0])),
        bodies.Boxes(jnp.asarray(centre[:, 1]), jnp.asarray(rot[:, 1]), jnp.asarray(half[:, 1]))))
    for i in range(n):
        for g in range(2):
            model.geom_size[g] = half[i, g]
            model.geom_rbound[g] = np.linalg.norm(half[i, g])
            data.geom_xpos[g] = centre[i, g]
            data.geom_xmat[g] = rot[i, g].ravel()
        dist = mujoco.mj_geomDistance(model, data, 0, 1, 1.0, None)
        assert sep[i] <= dist + 1e-4, (i, sep[i], dist)
        if dist > 1e-4:
            assert sep[i] > 0, (i, sep[i], dist)
        if dist < -1e-4:
            assert sep[i] < 0, (i, sep[i], dist)


@pytest.mark.parametrize("variant", envs.variants("edge"))
def test_gripper_pushes_thin_edge_objects_with_its_fingertips(variant):
    """C with the gripper as the tool on the edge env's flat objects (3-16 mm thick): valid
    contacts are common (>= 1 %: p1 is drawn mostly on the fingertips, not over the hand's large
    surface), satisfy the definition, touch the object low with the fingers, and keep the hand
    above the table."""
    problem = envs.make("edge", variant, seed=0)
    states = State(np.repeat(problem.state.qpos[None], B, 0), np.zeros((B, problem.scene.nv)))
    s = contact.contact_object(jax.random.PRNGKey(0), problem.scene, "gripper", variant,
                               "table", states, NP)
    v = np.asarray(s.valid)
    assert v.mean() >= 0.01, f"{variant}: only {v.mean():.3%} valid"
    t_pose = bodies.body_poses(problem.scene, variant, np.asarray(states.qpos))
    n2w = check_alignment(s.params, s.valid, t_pose)
    assert np.all(np.abs(n2w[:, 2]) <= np.sin(contact.PERP_TOL) + 1e-6)
    # exact: every corner of the hand and the finger boxes GRIPPER_CLEARANCE above the table
    corners = np.asarray(bodies.box_corners(bodies.part_boxes(bodies.gripper_shape()))
                         ).reshape(-1, 3)
    world = np_apply(rows(s.params.world.pos, v), rows(s.params.world.quat, v),
                     np.broadcast_to(corners, (int(v.sum()),) + corners.shape))
    assert world[..., 2].min() >= contact.GRIPPER_CLEARANCE - 1e-5
    assert world[:, :8, 2].min() > 0.005  # the hand (first box) stays clear
    # the contact point is on the fingers (below the hand), within the object's thickness
    p1 = rows(s.params.p1, v)
    assert np.all(p1[:, 2] >= panda.FINGER_BASE - panda.TCP_OFFSET - 1e-6)
    contact_z = np_apply(rows(s.params.world.pos, v), rows(s.params.world.quat, v),
                         p1[:, None])[:, 0, 2]
    top = problem.scene.shape(variant).bounds[1, 2] - problem.scene.shape(variant).bounds[0, 2]
    assert contact_z.max() <= top + 1e-3


@pytest.mark.parametrize("variant", envs.variants("poke"))
def test_held_tools_poke_through_the_tunnel_mouths(variant):
    """C with a held tool on the cube inside the poke env's tunnel: drawing half of p1 on the
    tool's tips and p2 only where the tool fits beside the target makes valid contacts common
    (with p1 uniform and no free-side test they are several times rarer), and every valid one
    satisfies the definition and pushes along the tunnel, the only way in."""
    problem = envs.make("poke", variant, seed=0)
    states = State(np.repeat(problem.state.qpos[None], B, 0), np.zeros((B, problem.scene.nv)))
    s = contact.contact_object(jax.random.PRNGKey(0), problem.scene, variant, "target", "table",
                               states, NP)
    v = np.asarray(s.valid)
    assert v.mean() >= 0.04, f"{variant}: only {v.mean():.3%} valid"
    t_pose = bodies.body_poses(problem.scene, "target", np.asarray(states.qpos))
    n2w = check_alignment(s.params, s.valid, t_pose)
    assert np.all(np.abs(n2w[:, 2]) <= np.sin(contact.PERP_TOL) + 1e-6)
    assert np.mean(np.abs(n2w[:, 1]) > 0.9) >= 0.95  # the tunnel runs along y


def test_tool_proposal_weights_the_ends_of_a_stick():
    """A 30 x 2 x 2 cm stick: half of p1's mass lies on its two end faces (3 % of its surface),
    and the free-side probe is 0.9 of its 2 cm thickness."""
    stick = Shape("stick", (box((0.15, 0.01, 0.01)),), mass=0.1)
    cloud = bodies.shape_cloud(stick)
    probs, probe = contact.tip_proposal(cloud)
    ends = np.abs(np.asarray(cloud.normals)[:, 0]) > 0.99
    assert 0.0 < ends.mean() < 0.1
    assert probs[ends].sum() == pytest.approx(contact.TIP_SHARE + (1 - contact.TIP_SHARE)
                                              * ends.mean(), abs=1e-6)
    assert probe == pytest.approx(contact.PROBE_FRACTION * 0.02, abs=1e-4)


def test_first_touch_agrees_with_mujoco_rays():
    """A point set swept along a line from far behind first touches two boxes (one turned)
    where the nearest of MuJoCo's rays from its points (cast from 1 m back) says, whether it
    lies before, inside or past them; then its deepest point is on a face (hull_depth 0). A line
    past both boxes is no hit."""
    import mujoco

    from mjx_tamp.samplers import checks

    parts = (box((0.03, 0.02, 0.025)), box((0.02, 0.02, 0.02), pos=(0.0, 0.08, 0.0), yaw=0.6))
    planes = bodies.hull_planes(Shape("pair", parts, mass=0.1))
    model = mujoco.MjModel.from_xml_string(
        '<mujoco><compiler angle="radian"/><worldbody><geom type="box" size=".03 .02 .025"/>'
        '<geom type="box" size=".02 .02 .02" pos="0 .08 0" euler="0 0 .6"/></worldbody>'
        '</mujoco>')
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    rng = np.random.default_rng(0)
    n = 64
    points = jnp.asarray(rng.uniform(-0.01, 0.01, (12, 3)), jnp.float32)
    pos = rng.uniform((-0.05, -0.04, -0.03), (0.05, 0.12, 0.03), (n, 3))
    pos[: n // 2, 0] = -0.2  # half start well behind both
    quat = Rotation.random(n, random_state=2).as_quat(scalar_first=True)
    d = np.zeros((n, 3))
    d[:, 0] = 1.0
    d[n // 2:] = rng.normal(size=(n - n // 2, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    pose = Pose(jnp.asarray(pos, jnp.float32), jnp.asarray(quat, jnp.float32))
    t, hit = map(np.asarray, checks.first_touch(pose, points, jnp.asarray(d, jnp.float32),
                                                planes))
    world = np.asarray(checks.posed_points(pose, points), np.float64)
    origin = Pose(jnp.zeros(3), jnp.array([1.0, 0, 0, 0]))
    geomid = np.zeros(1, np.int32)
    for i in range(n):
        rays = [mujoco.mj_ray(model, data, p - d[i], d[i], None, 1, -1, geomid) for p in world[i]]
        rays = [r - 1.0 for r in rays if r >= 0]
        assert hit[i] == bool(rays), i
        if rays:
            assert abs(t[i] - min(rays)) < 1e-5, (i, t[i], min(rays))
            moved = Pose(pose.pos[i:i + 1] + t[i] * jnp.asarray(d[i:i + 1], jnp.float32),
                         pose.quat[i:i + 1])
            after = float(checks.hull_depth(moved, points, origin, planes)[0])
            assert abs(after) < 1e-5, (i, after)
    assert hit[: n // 2].sum() > 10 and (~hit).sum() > 3 and (t[hit] < 0).sum() > 3


def test_touch_point_is_where_the_line_enters_a_face():
    """Where a swept point set first touches a box (and a turned one): on the plane of the face
    it enters (give or take TOUCH_BAND), that face's normal against the line, at first_touch's t;
    a flat face meeting a flat side touches at the middle of the face, not at one of its
    corners."""
    from mjx_tamp.samplers import checks

    parts = (box((0.03, 0.02, 0.025)), box((0.02, 0.02, 0.02), pos=(0.0, 0.08, 0.0), yaw=0.6))
    planes = bodies.hull_planes(Shape("pair", parts, mass=0.1))
    rng = np.random.default_rng(1)
    n = 64
    points = jnp.asarray(rng.uniform(-0.01, 0.01, (12, 3)), jnp.float32)
    pos = rng.uniform((-0.3, -0.03, -0.02), (-0.2, 0.11, 0.02), (n, 3))
    quat = Rotation.random(n, random_state=3).as_quat(scalar_first=True)
    d = rng.normal(size=(n, 3)) * (0.2, 0.2, 0.1) + (1.0, 0.0, 0.0)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    pose = Pose(jnp.asarray(pos, jnp.float32), jnp.asarray(quat, jnp.float32))
    dj = jnp.asarray(d, jnp.float32)
    t, hit, at, normal = map(np.asarray, checks.touch_point(pose, points, dj, planes))
    t1, hit1 = map(np.asarray, checks.first_touch(pose, points, dj, planes))
    np.testing.assert_array_equal(hit, hit1)
    np.testing.assert_allclose(t, t1, atol=1e-7)
    eq = np.asarray(planes).reshape(-1, 4)
    assert hit.sum() > 20
    for i in np.flatnonzero(hit):
        assert normal[i] @ d[i] < 0, i
        same = np.flatnonzero(np.linalg.norm(eq[:, :3] - normal[i], axis=1) < 1e-6)
        # the mean of the points that touch within TOUCH_BAND of the first
        assert np.min(np.abs(eq[same, :3] @ at[i] + eq[same, 3])) <= checks.TOUCH_BAND, i
    # a 2 x 2 cm square face pushed flat against the box's -x side from behind
    grid = np.stack(np.meshgrid([0.0], np.linspace(-0.01, 0.01, 5), np.linspace(-0.01, 0.01, 5),
                                indexing="ij"), -1).reshape(-1, 3)
    flat = Pose(jnp.asarray([[-0.2, 0.004, -0.003]], jnp.float32),
                jnp.asarray([[1.0, 0.0, 0.0, 0.0]], jnp.float32))
    t, hit, at, normal = map(np.asarray, checks.touch_point(
        flat, jnp.asarray(grid, jnp.float32), jnp.asarray([[1.0, 0.0, 0.0]], jnp.float32),
        planes))
    assert hit[0]
    np.testing.assert_allclose(at[0], (-0.03, 0.004, -0.003), atol=1e-5)
    np.testing.assert_allclose(normal[0], (-1.0, 0.0, 0.0), atol=1e-6)
