"""Learned samplers: parameter encodings round-trip, features are deterministic and sized by the
spec, and an MDN fitted on grasps of the L-stick near the free end of its handle samples valid
grasps there, through the Sampler protocol and the planner's Proposer."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import envs
from envs.center_of_mass import BLOCK_HALF
from learn import features, mdn, training
from learn.features import FeatureSpec
from learn.sampler import (
    LearnedSampler,
    decode_contacts,
    decode_grasps,
    decode_placements,
    training_pairs,
)
from mjx_tamp.errors import CheckpointError, ConfigError, ParameterError, UnknownNameError
from mjx_tamp.samplers import (
    ContactSampler,
    GraspSampler,
    PlacementSampler,
    SampleCounter,
    Sampler,
    SamplerKind,
    bodies,
)
from mjx_tamp.sim import State
from mjx_tamp.symbolic import SlotKind

END_X = -0.08  # synthetic successes: the TCP at the handle's free end, x < END_X (object frame)


def random_poses(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q = Rotation.random(n, random_state=seed).as_quat()[:, [3, 0, 1, 2]]
    return rng.normal(size=(n, 3)) * 0.2, q


def same_rotation(qa, qb) -> np.ndarray:
    return np.abs(np.sum(np.asarray(qa) * np.asarray(qb), -1))


def test_pose_vectors_round_trip():
    pos, quat = random_poses(200)
    v = features.pose_to_vector(pos, quat)
    assert v.shape == (200, 9)
    p2, q2 = features.vector_to_pose(v)
    np.testing.assert_allclose(p2, pos, atol=1e-6)
    np.testing.assert_allclose(same_rotation(q2, quat), 1.0, atol=1e-6)
    # Gram-Schmidt makes any 6 numbers a rotation, and keeps the first column's direction
    noisy = v.astype(np.float64) + np.random.default_rng(1).normal(size=v.shape) * 0.1
    r = features.rot_from_6d(noisy[:, 3:])
    np.testing.assert_allclose(np.einsum("nji,njk->nik", r, r), np.broadcast_to(
        np.eye(3), r.shape), atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-9)
    a = noisy[:, 3:6] / np.linalg.norm(noisy[:, 3:6], axis=-1, keepdims=True)
    np.testing.assert_allclose(r[:, :, 0], a, atol=1e-9)


def test_slot_values_round_trip():
    pos, quat = random_poses(50, seed=2)
    values = np.concatenate([pos, quat], -1)
    for kind in ("grasp", "placement"):
        v = features.encode_values(kind, values)
        p2, q2 = features.vector_to_pose(v)
        np.testing.assert_allclose(p2, pos, atol=1e-6)
        np.testing.assert_allclose(same_rotation(q2, quat), 1.0, atol=1e-6)
    # contact: the push direction goes into the target frame and back
    _, target_q = random_poses(50, seed=3)
    push = np.random.default_rng(4).normal(size=(50, 3))
    push /= np.linalg.norm(push, axis=-1, keepdims=True)
    length = np.random.default_rng(5).uniform(0.05, 0.25, (50, 1))
    rec = np.concatenate([values, push, length], -1)
    v = features.encode_values(SlotKind.CONTACT, rec, target_q)
    assert v.shape == (50, 13)
    p2, q2, d, dist = features.decode_contact(v)
    np.testing.assert_allclose(p2, pos, atol=1e-6)
    np.testing.assert_allclose(same_rotation(q2, quat), 1.0, atol=1e-6)
    world = np.einsum("nij,nj->ni", features.quat_to_matrix(target_q), d)
    np.testing.assert_allclose(world, push, atol=1e-6)
    np.testing.assert_allclose(dist, length[:, 0], atol=1e-6)
    # version 1 had no push length: 12 numbers, the length left to the push sampler (NaN)
    v1 = features.encode_values(SlotKind.CONTACT, rec, target_q, version=1)
    np.testing.assert_array_equal(v1, v[:, :12])
    assert np.all(np.isnan(features.decode_contact(v1)[3]))
    with pytest.raises(ParameterError):
        features.decode_contact(v[:, :11])


def test_feature_spec_is_versioned():
    spec = FeatureSpec()
    d = spec.to_dict()
    assert FeatureSpec.from_dict(d) == spec
    assert d["context_dim"] == {"grasp": 24, "placement": 59, "contact": 82}
    assert d["param_dim"]["contact"] == 13
    v3 = FeatureSpec(version=3).to_dict()  # a placement did not see what rests on the support
    assert v3["context_dim"]["placement"] == 49 and FeatureSpec.from_dict(v3).version == 3
    v2 = FeatureSpec(version=2).to_dict()  # a placement also saw the held object's pose
    assert v2["context_dim"]["placement"] == 58 and FeatureSpec.from_dict(v2).version == 2
    with pytest.raises(CheckpointError):
        FeatureSpec.from_dict({**v2, "context_dim": d["context_dim"]})
    old = FeatureSpec(version=1).to_dict()  # the first version, still read: no push length
    assert old["param_dim"]["contact"] == 12 and FeatureSpec.from_dict(old).version == 1
    with pytest.raises(CheckpointError):
        FeatureSpec.from_dict({**old, "param_dim": d["param_dim"]})
    with pytest.raises(CheckpointError):
        FeatureSpec.from_dict({**d, "version": 99})
    with pytest.raises(CheckpointError):
        FeatureSpec.from_dict({**d, "context_dim": {"grasp": 1}})
    with pytest.raises(CheckpointError):
        FeatureSpec.from_dict({"name": "other"})


def test_a_placement_sees_the_body_resting_on_its_support_and_not_one_beside_it():
    p = envs.make("slope_blocker", "wooden_stick", seed=0)
    scene, qpos = p.scene, np.asarray(p.state.qpos)[None]
    # at the start nothing rests on the slope: the stick and the cube lie on the table beside it
    assert np.all(features.resting_on(scene, "slope", "cube", qpos) == 0)
    on = qpos.copy()  # the stick put on the slope, 3 cm along it from its centre
    adr = scene.object_qpos_adr[scene.object_index("wooden_stick")]
    slope = next(f for f in scene.spec.fixtures if f.name == "slope")
    on[0, adr:adr + 3] = np.asarray(slope.pos) + (0.03, 0.0, 0.05)
    rest = features.resting_on(scene, "slope", "cube", on)
    assert rest[0, -1] == 1.0
    rel, _ = features.relative(np.asarray(slope.pos)[None], np.asarray(slope.quat)[None],
                               on[:, adr:adr + 3], on[:, adr + 3:adr + 7])
    np.testing.assert_allclose(rest[0, :3], rel[0], atol=1e-6)
    # the held object itself is not what rests there
    assert np.all(features.resting_on(scene, "slope", "wooden_stick", on) == 0)


@pytest.fixture(scope="module")
def hook():
    return envs.make("hook", "l_stick", seed=0)


def stick_states(problem, b: int, seed: int) -> State:
    """``b`` states with the L-stick moved by up to +-4 cm and turned by up to +-15 deg."""
    scene = problem.scene
    rng = np.random.default_rng(seed)
    qpos = np.repeat(np.asarray(problem.state.qpos)[None], b, 0)
    adr = scene.object_qpos_adr[scene.object_index("l_stick")]
    qpos[:, adr:adr + 2] += rng.uniform(-0.04, 0.04, (b, 2))
    yaw = Rotation.from_euler("z", rng.uniform(-0.26, 0.26, (b, 1)))
    q0 = qpos[0, adr + 3:adr + 7]
    q = (yaw * Rotation.from_quat([q0[1], q0[2], q0[3], q0[0]])).as_quat()
    qpos[:, adr + 3:adr + 7] = q[:, [3, 0, 1, 2]]
    return State(qpos, np.zeros((b, scene.nv)))


def test_features_are_deterministic_and_sized(hook):
    scene = hook.scene
    states = stick_states(hook, 3, seed=0)
    roles = {"object": "l_stick", "support": "table", "tool": "l_stick", "target": "target"}
    for kind in ("grasp", "placement", "contact"):
        a = features.context(kind, scene, roles, states.qpos)
        b = features.context(kind, scene, roles, states.qpos)
        assert a.shape == (3, features.context_dim(kind)) and a.dtype == np.float32
        np.testing.assert_array_equal(a, b)
        assert np.all(np.isfinite(a))
    # version 3's placement is version 2's without the held object's pose in the support
    v2 = features.context("placement", scene, roles, states.qpos, FeatureSpec(version=2))
    v3 = features.context("placement", scene, roles, states.qpos, FeatureSpec(version=3))
    assert v2.shape == (3, 58)
    np.testing.assert_array_equal(v3, np.concatenate([v2[:, :40], v2[:, 49:]], -1))
    # version 4's is version 3's and what rests on the support: the target, on the table
    v4 = features.context("placement", scene, roles, states.qpos)
    np.testing.assert_array_equal(v4[:, :49], v3)
    assert np.all(v4[:, -1] == 1.0)
    # the gripper as the tool has its own shape row
    g = features.context("contact", scene, {**roles, "tool": "gripper"}, states.qpos)
    assert not np.allclose(g[:, :features.SHAPE_DIM], a[:, :features.SHAPE_DIM])
    with pytest.raises(UnknownNameError):
        features.context("grasp", scene, {"tool": "l_stick"}, states.qpos)


@pytest.fixture(scope="module")
def fitted(hook):
    """An MDN fitted on the generic sampler's valid L-stick grasps at the handle's free end."""
    scene = hook.scene
    states = stick_states(hook, 32, seed=1)
    s = GraspSampler(n=512)(jax.random.PRNGKey(0), scene, {"object": "l_stick"}, states)
    valid = np.asarray(s.valid)
    pos = np.asarray(s.params.tcp.pos)
    keep = valid & (pos[..., 0] < END_X)
    b, i = np.nonzero(keep)
    values = np.concatenate([pos[b, i], np.asarray(s.params.tcp.quat)[b, i]], -1)
    ctx, vec = training_pairs(SamplerKind.GRASP, scene, {"object": "l_stick"},
                              states.qpos[b], values)
    assert len(vec) >= 100, f"only {len(vec)} synthetic successes"
    generic_share = float(keep.sum() / valid.sum())
    cfg = mdn.MDNConfig(ctx.shape[1], vec.shape[1], components=4, hidden=(32, 32))
    model = training.fit(ctx, vec, cfg, training.TrainConfig(epochs=30, batch_size=32,
                                                             patience=30))
    return model, generic_share


def test_learned_grasps_concentrate_where_the_successes_were(hook, fitted):
    model, generic_share = fitted
    sampler = LearnedSampler(SlotKind.GRASP, model, name="G-learned", n=64)
    assert isinstance(sampler, Sampler) and sampler.kind is SamplerKind.GRASP
    assert sampler.roles == ("object",)
    states = stick_states(hook, 4, seed=7)  # unseen stick poses
    counter = SampleCounter()
    s = counter.draw(sampler, jax.random.PRNGKey(3), hook.scene, {"object": "l_stick"}, states)
    assert s.valid.shape == (4, 64)
    assert all(leaf.shape[:2] == (4, 64) for leaf in jax.tree_util.tree_leaves(s.params))
    assert s.params.tcp.quat.shape == (4, 64, 4) and s.params.width.shape == (4, 64)
    valid = np.asarray(s.valid)
    assert valid.mean() >= 0.5, f"only {valid.mean():.0%} of the learned grasps are valid"
    x = np.asarray(s.params.tcp.pos)[..., 0][valid]
    share = float(np.mean(x < END_X + 0.02))
    assert share >= 0.9 and share > generic_share + 0.4, (share, generic_share)
    assert counter.as_dict()["G-learned"]["candidates"] == 4 * 64
    # the widths are the handle's (24 mm) where the fingers close on it
    w = np.asarray(s.params.width)[valid]
    assert np.median(np.abs(w - 0.024)) < 0.004


def test_the_planner_accepts_a_learned_sampler(hook, fitted):
    from mjx_tamp.actions import Proposer
    from mjx_tamp.sim.collision import collision_scene
    from mjx_tamp.symbolic import basis_schemas, ground_op

    model, _ = fitted
    sampler = LearnedSampler(SamplerKind.GRASP, model, n=8)
    scene = hook.scene
    op = ground_op(basis_schemas()["grasp"], ("l_stick",))
    states = stick_states(hook, 4, seed=9)
    prop = Proposer(scene, collision_scene(scene)).propose(
        jax.random.PRNGKey(0), op, states, {SlotKind.GRASP: sampler}, SampleCounter(), 8)
    assert prop.call is not None and prop.call.batch >= 1, prop.stats
    assert prop.values["grasp"].shape[1] == 7
    assert np.all(prop.values["grasp"][:, 0] < END_X + 0.03)


def test_decoders_accept_what_the_generic_samplers_find(hook):
    """Generic candidates, encoded as parameter vectors and decoded by the learned path, are
    still valid (the learned checks are the generic ones) and keep their poses."""
    scene = hook.scene
    states = stick_states(hook, 2, seed=3)
    qpos = np.asarray(states.qpos)
    key = jax.random.PRNGKey(5)
    g = GraspSampler(n=128)(key, scene, {"object": "l_stick"}, states)
    v = np.asarray(g.valid)
    vec = features.pose_to_vector(np.asarray(g.params.tcp.pos).reshape(-1, 3),
                                  np.asarray(g.params.tcp.quat).reshape(-1, 4)).reshape(2, 128, 9)
    d = decode_grasps(scene, "l_stick", qpos, vec)
    agree = np.asarray(d.valid)[v]
    assert v.sum() > 10 and agree.mean() >= 0.9, agree.mean()
    np.testing.assert_allclose(np.asarray(d.params.width)[v][agree],
                               np.asarray(g.params.width)[v][agree], atol=3e-3)

    p = PlacementSampler(n=128)(key, scene, {"object": "target", "support": "table"}, states)
    v = np.asarray(p.valid)
    vec = features.pose_to_vector(np.asarray(p.params.pose.pos).reshape(-1, 3),
                                  np.asarray(p.params.pose.quat).reshape(-1, 4)).reshape(2, 128, 9)
    d = decode_placements(scene, "target", "table", qpos, vec)
    assert v.sum() > 10 and np.asarray(d.valid)[v].mean() >= 0.9
    np.testing.assert_allclose(np.asarray(d.params.world.pos)[v], np.asarray(p.params.world.pos)[v],
                               atol=2e-3)

    edge = envs.make("edge", "document", seed=0)
    es = State(np.repeat(np.asarray(edge.state.qpos)[None], 2, 0), np.zeros((2, edge.scene.nv)))
    c = ContactSampler(n=256)(key, edge.scene, {"target": "document", "support": "table"}, es)
    v = np.asarray(c.valid)
    vec = features.encode_contact(np.asarray(c.params.pose.pos).reshape(-1, 3),
                                  np.asarray(c.params.pose.quat).reshape(-1, 4),
                                  -np.asarray(c.params.n2).reshape(-1, 3),
                                  np.full(512, 0.1)).reshape(2, 256, 13)
    d = decode_contacts(edge.scene, "gripper", "document", "table", np.asarray(es.qpos), vec)
    assert v.sum() > 10 and np.asarray(d.valid)[v].mean() >= 0.9
    # C leaves the push length to the push sampler; a decoded contact carries its own
    assert np.all(np.isnan(np.asarray(c.params.distance)))
    np.testing.assert_allclose(np.asarray(d.params.distance), 0.1, atol=1e-6)
    np.testing.assert_allclose(np.asarray(d.params.n2_world)[v], np.asarray(c.params.n2_world)[v],
                               atol=1e-4)
    # along the push line the decoder puts the tool where it touches: a few millimetres from
    # where C put it (C's touching point need not be one of the check points), and, where the
    # line meets the target, the same wherever on the line it was drawn
    near = np.linalg.norm(np.asarray(d.params.world.pos) - np.asarray(c.params.world.pos), axis=-1)
    assert np.all(near[v] < 0.01), near[v].max()
    shifted = vec.copy()
    shifted[..., :3] += np.random.default_rng(0).uniform(-0.05, 0.05, (2, 256, 1)) * vec[..., 9:12]
    s = decode_contacts(edge.scene, "gripper", "document", "table", np.asarray(es.qpos), shifted)
    np.testing.assert_array_equal(np.asarray(s.valid), np.asarray(d.valid))
    ok = np.asarray(d.valid)
    np.testing.assert_allclose(np.asarray(s.params.world.pos)[ok],
                               np.asarray(d.params.world.pos)[ok], atol=2e-4)


def test_a_learned_push_runs_along_the_side_it_touches():
    """Generic contacts on the edge's 16-sided plate, their pushes turned 20-40 degrees about
    the vertical as a learned draw can be: decoded, each push runs along the inward normal of
    the side nearest its direction (at most half a side's 22.5 degrees off it), and the tool
    touches where that line passes the plate's middle within a side's width. As drawn, the
    lines pass it centimetres off, and such pushes slide along the rim."""
    from mjx_tamp.geometry import Pose
    from mjx_tamp.samplers import checks, contact

    edge = envs.make("edge", "plate", seed=0)
    scene = edge.scene
    qpos = np.repeat(np.asarray(edge.state.qpos)[None], 2, 0)
    c = ContactSampler(n=256)(jax.random.PRNGKey(3), scene,
                              {"target": "plate", "support": "table"},
                              State(qpos, np.zeros((2, scene.nv))))
    v = np.asarray(c.valid).reshape(-1)
    pos = np.asarray(c.params.pose.pos).reshape(-1, 3)[v]
    quat = np.asarray(c.params.pose.quat).reshape(-1, 4)[v]
    push = -np.asarray(c.params.n2).reshape(-1, 3)[v]
    m = len(pos)
    rng = np.random.default_rng(0)
    angle = rng.choice([-1, 1], m) * rng.uniform(np.deg2rad(20), np.deg2rad(40), m)
    drawn = Rotation.from_euler("z", angle[:, None]).apply(push)
    vec = features.encode_contact(pos, quat, drawn, np.full(m, 0.2))[None]
    d = decode_contacts(scene, "gripper", "plate", "table", qpos[:1], vec)
    ok = np.asarray(d.valid)[0]
    assert m > 100 and ok.mean() > 0.5, (m, ok.mean())
    n2 = np.asarray(d.params.n2)[0]
    sides = np.asarray(bodies.body_cloud(scene, "plate").normals)
    sides = np.unique(sides[np.abs(sides[:, 2]) < 1e-3].round(4), axis=0)
    assert len(sides) == 16
    assert np.all(np.min(np.linalg.norm(n2[ok, None] - sides[None], axis=-1), -1) < 1e-3)
    turned = np.degrees(np.arccos(np.clip(np.sum(drawn * -n2, -1), -1, 1)))
    assert np.all(turned[ok] <= 22.5 / 2 + 0.1), turned[ok].max()
    ns = jnp.asarray(contact.support_normals(scene, "plate", "table", qpos[:1]), jnp.float32)
    _, points, _ = contact.tool_geometry(scene, "gripper", ns)
    planes = bodies.hull_planes(scene.shape("plate"))

    def offset(pose_pos, pose_quat, direction):
        pose = Pose(jnp.asarray(pose_pos, jnp.float32), jnp.asarray(pose_quat, jnp.float32))
        _, hit, at, _ = map(np.asarray, checks.touch_point(
            pose, points, jnp.asarray(direction, jnp.float32), planes))
        xy, dxy = at[:, :2], direction[:, :2] / np.linalg.norm(direction[:, :2], axis=-1,
                                                                keepdims=True)
        return hit, np.linalg.norm(xy - np.sum(xy * dxy, -1, keepdims=True) * dxy, axis=-1)

    hit, before = offset(pos, quat, drawn)
    assert hit.all() and np.median(before) > 0.04
    _, after = offset(np.asarray(d.params.pose.pos)[0], np.asarray(d.params.pose.quat)[0], -n2)
    side = 2 * 0.1 * np.sin(np.pi / 16)  # 3.9 cm
    assert np.all(after[ok] < side), after[ok].max()


def test_a_placement_centred_on_a_small_support_rests_on_it():
    """Drawn flat over center_of_mass's 4 cm block, each object is lowered onto the block's
    top. Lowered by the held object's lowest point overall instead (a corner of the sheet or a
    point of the plate's rim beside the block), most draws there would be refused, the centred
    ones among them."""
    rng = np.random.default_rng(0)
    n = 64
    for obj in ("document", "plate", "calculator"):
        problem = envs.make("center_of_mass", obj, seed=0)
        scene, qpos = problem.scene, np.asarray(problem.state.qpos)[None]
        yaw = rng.uniform(-np.pi, np.pi, n)
        quat = Rotation.from_euler("z", yaw[:, None]).as_quat()[:, [3, 0, 1, 2]]
        inside = 0.75 * BLOCK_HALF[0]
        pos = np.concatenate([rng.uniform(-inside, inside, (n, 2)),
                              rng.uniform(0.08, 0.12, (n, 1))], -1)  # block frame, above it
        far = pos + [0.5, 0.0, 0.0]  # beside the block: nothing beneath to rest on
        vec = features.pose_to_vector(np.concatenate([pos, far]), np.concatenate([quat, quat]))
        d = decode_placements(scene, obj, "block", qpos, vec[None])
        valid = np.asarray(d.valid)[0]
        assert valid[:n].all() and not valid[n:].any(), (obj, valid[:n].mean(), valid[n:].mean())
        # its lowest surface point on the block's top
        bottom = np.asarray(bodies.body_cloud(scene, obj).points)[:, 2].min()
        np.testing.assert_allclose(np.asarray(d.params.pose.pos)[0, :n, 2],
                                   BLOCK_HALF[2] - bottom, atol=1e-3)


def test_trimming_the_padded_face_planes_changes_no_placement():
    """The slope's three pieces have different face counts, padded to 32 by repeating planes;
    cut to the most any piece has, the decoder must rest every tilted draw at the same height
    and keep the same ones. Cutting one face too many would lower draws through a piece."""
    problem = envs.make("slope_blocker", "wooden_stick", seed=0)
    planes = bodies.hull_planes(bodies.body_shape(problem.scene, "slope"))
    counts = [len(np.unique(np.asarray(p), axis=0)) for p in planes]
    assert len(set(counts)) > 1 or max(counts) < planes.shape[1], counts
    assert bodies.distinct_faces(planes).shape[1] == max(counts)
    rng = np.random.default_rng(1)
    n = 128
    pos = rng.normal([0.0, 0.0, 0.05], [0.08, 0.08, 0.02], (n, 3))
    quat = Rotation.from_euler("xyz", rng.normal(0, 0.4, (n, 3))).as_quat()[:, [3, 0, 1, 2]]
    vec = features.pose_to_vector(pos, quat)[None]
    qpos = np.asarray(problem.state.qpos)[None]
    cut = decode_placements(problem.scene, "cube", "slope", qpos, vec)
    full = decode_placements(problem.scene, "cube", "slope", qpos, vec, trim_faces=False)
    assert 0.2 < np.asarray(cut.valid).mean() <= 1.0
    np.testing.assert_array_equal(np.asarray(cut.valid), np.asarray(full.valid))
    np.testing.assert_allclose(np.asarray(cut.params.world.pos), np.asarray(full.params.world.pos),
                               atol=1e-6)


@pytest.mark.parametrize("kind", [SlotKind.PLACEMENT, SlotKind.CONTACT])
def test_learned_placements_and_pushes_follow_the_protocol(kind):
    """Models fitted (briefly) on recorded generic values of P (the document onto the table)
    and C (the gripper pushing the document) sample SurfaceParams with the planner's fields."""
    edge = envs.make("edge", "document", seed=0)
    scene = edge.scene
    qpos = np.repeat(np.asarray(edge.state.qpos)[None], 4, 0)
    states = State(qpos, np.zeros((4, scene.nv)))
    key = jax.random.PRNGKey(2)
    if kind is SlotKind.PLACEMENT:
        roles = {"object": "document", "support": "table"}
        s = PlacementSampler(n=128)(key, scene, roles, states)
        rec = np.concatenate([np.asarray(s.params.pose.pos), np.asarray(s.params.pose.quat)], -1)
    else:
        roles = {"tool": "gripper", "target": "document", "support": "table"}
        s = ContactSampler(n=128)(key, scene, roles, states)
        rec = np.concatenate([np.asarray(s.params.pose.pos), np.asarray(s.params.pose.quat),
                              -np.asarray(s.params.n2_world), np.full((4, 128, 1), 0.1)], -1)
    b, i = np.nonzero(np.asarray(s.valid))
    ctx, vec = training_pairs(kind, scene, roles, qpos[b], rec[b, i])
    assert ctx.shape == (len(b), features.context_dim(kind))
    assert vec.shape == (len(b), features.param_dim(kind))
    cfg = mdn.MDNConfig(ctx.shape[1], vec.shape[1], components=2, hidden=(16,))
    model = training.fit(ctx, vec, cfg, training.TrainConfig(epochs=5, batch_size=32))
    sampler = LearnedSampler(kind, model, n=16, roles=tuple(features.ROLES[kind.value]))
    out = sampler(jax.random.PRNGKey(4), scene, roles, states)
    assert out.valid.shape == (4, 16) and out.params.world.pos.shape == (4, 16, 3)
    assert out.params.n2_world.shape == (4, 16, 3) and out.params.pose.quat.shape == (4, 16, 4)
    assert np.asarray(out.valid).any()
    v = np.asarray(out.valid)
    n2w = np.asarray(out.params.n2_world)[v]
    if kind is SlotKind.PLACEMENT:
        assert np.all(n2w[:, 2] > 0.9)
    else:
        assert np.all(np.abs(n2w[:, 2]) <= np.sin(np.deg2rad(10.0)) + 1e-6)
        # no tool bound: the gripper pushes
        alone = sampler(jax.random.PRNGKey(4), scene, {"target": "document", "support": "table"},
                        states)
        np.testing.assert_array_equal(np.asarray(alone.valid), v)


def test_mismatched_models_are_refused(fitted):
    model, _ = fitted
    with pytest.raises(ConfigError):
        LearnedSampler(SamplerKind.PLACEMENT, model)
    with pytest.raises(ConfigError):
        LearnedSampler(SamplerKind.GRASP, model, roles=("a", "b"))
    with pytest.raises(UnknownNameError):
        LearnedSampler(SamplerKind.PUSH, model)


def test_a_push_is_checked_for_a_grasp_by_the_next_steps_own_sampler():
    """The planner keeps a push's end state only if the object it must leave graspable has a
    grasp passing the cheap checks. When the next step grasps it with a learned sampler, that
    sampler's draws count too: 16 plates overhanging the edge by 4 cm then pass 15 or more,
    more than with the generic draws alone, which are valid only a few times in a hundred
    there."""
    from envs.edge import EDGE_Y
    from learn.library import mechanism_macros
    from mjx_tamp.planner import Planner, PlannerConfig
    from mjx_tamp.probe import parse_skeleton

    problem = envs.make("edge", "plate", 0)
    scene = problem.scene
    macros, samplers = mechanism_macros("edge", True)
    planner = Planner(scene, PlannerConfig(particles=8), samplers)
    (push, _), nxt = parse_skeleton("edge(plate, table)", scene, macros)
    assert nxt[1][SlotKind.GRASP].startswith("learned")
    init = State(np.asarray(problem.state.qpos), np.asarray(problem.state.qvel))
    adr = scene.object_qpos_adr[scene.object_index("plate")]
    qpos = np.repeat(init.qpos[None], 16, 0)
    qpos[:, adr] += np.linspace(-0.05, 0.05, 16)
    qpos[:, adr + 1] = EDGE_Y - 0.1 + 0.04  # the plate's radius is 10 cm
    qvel = np.zeros((16, scene.nv))
    key = jax.random.PRNGKey(0)
    generic = planner._left_graspable(key, ("plate",), push, init, qpos, qvel)
    own = planner._left_graspable(key, ("plate",), push, init, qpos, qvel, nxt)
    assert own.sum() >= 15 and own.sum() > generic.sum(), (own.sum(), generic.sum())


def test_an_object_rests_only_on_its_stable_faces():
    """trimesh's stable poses of the hull about the centre of mass: a plate rests on its two
    flat faces (its 16 rim facets are below REST_MIN_PROBABILITY), a cube on all six."""
    plate = envs.make("center_of_mass", "plate", seed=0).scene.shape("plate")
    downs = np.unique(np.round(bodies.rest_downs(plate), 3), axis=0)
    np.testing.assert_allclose(np.abs(downs), [[0, 0, 1], [0, 0, 1]], atol=1e-3)
    cube = envs.make("slope_blocker", "wooden_stick", seed=0).scene.shape("cube")
    downs = np.unique(np.round(bodies.rest_downs(cube), 3), axis=0)
    np.testing.assert_allclose(np.sort(np.abs(downs).sum(1)), np.ones(6), atol=1e-3)
    assert bodies.rest_downs(plate).shape == (bodies.REST_FACES, 3)


def test_a_placement_drawn_between_resting_faces_is_turned_onto_the_nearest():
    """A plate drawn tilted over center_of_mass's block (a mixture fitted on its two flat
    faces at every yaw puts mass between them) is turned about its centre of mass onto the
    face nearest below, keeping its yaw and where its centre is over the block; left tilted,
    its rim lands on the block's edge and it falls off."""
    rng = np.random.default_rng(3)
    n = 64
    problem = envs.make("center_of_mass", "plate", seed=0)
    scene, qpos = problem.scene, np.asarray(problem.state.qpos)[None]
    yaw = rng.uniform(-np.pi, np.pi, n)
    tilt = rng.uniform(0.2, 0.6, n) * rng.choice([-1, 1], n)  # 11-34 degrees either way
    flip = rng.random(n) < 0.5
    rot = (Rotation.from_euler("z", yaw[:, None])
           * Rotation.from_euler("x", (tilt + np.pi * flip)[:, None]))
    pos = np.concatenate([rng.uniform(-0.01, 0.01, (n, 2)), np.full((n, 1), 0.1)], -1)
    vec = features.pose_to_vector(pos, rot.as_quat()[:, [3, 0, 1, 2]])[None]
    snapped = decode_placements(scene, "plate", "block", qpos, vec)
    assert np.asarray(snapped.valid).all()
    quat = np.asarray(snapped.params.pose.quat)[0]
    up = Rotation.from_quat(quat[:, [1, 2, 3, 0]]).apply([0.0, 0.0, 1.0])
    np.testing.assert_allclose(up[:, 2], np.where(flip, -1.0, 1.0), atol=1e-4)
    # the least rotation: the plate's x axis, the tilt's axis, keeps its heading
    x_after = Rotation.from_quat(quat[:, [1, 2, 3, 0]]).apply([1.0, 0.0, 0.0])
    np.testing.assert_allclose(x_after, rot.apply([1.0, 0.0, 0.0]), atol=1e-4)
    com = scene.shape("plate").mass_properties[1]
    centre = np.asarray(snapped.params.pose.pos)[0] + Rotation.from_quat(
        quat[:, [1, 2, 3, 0]]).apply(com)
    np.testing.assert_allclose(centre[:, :2], pos[:, :2] + rot.apply(com)[:, :2], atol=1e-4)
    raw = decode_placements(scene, "plate", "block", qpos, vec, snap=False)
    raw_quat = np.asarray(raw.params.pose.quat)[0]
    np.testing.assert_allclose(same_rotation(raw_quat, rot.as_quat()[:, [3, 0, 1, 2]]), 1.0,
                               atol=1e-4)
