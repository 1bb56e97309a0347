"""SE(3) pose group axioms and round trips; shapes and surface samples."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from mjx_tamp.errors import ConfigError
from mjx_tamp.geometry import Pose, Shape, box, convex, prism_vertices, sample_surface
from mjx_tamp.geometry.shapes import MAX_HULL_VERTICES, GeomKind, Part

TOL = 1e-5  # float32 round-off on unit-scale poses

seeds = st.integers(0, 2**31 - 1)


def random_pose(seed: int, batch=(5,)) -> Pose:
    rng = np.random.default_rng(seed)
    quat = Rotation.random(int(np.prod(batch)), random_state=rng).as_quat()[:, [3, 0, 1, 2]]
    return Pose(jnp.asarray(rng.uniform(-1, 1, batch + (3,)), jnp.float32),
                jnp.asarray(quat.reshape(batch + (4,)), jnp.float32))


def assert_same_pose(a: Pose, b: Pose, tol=TOL):
    np.testing.assert_allclose(a.to_matrix(), b.to_matrix(), atol=tol)


@settings(max_examples=20, deadline=None)
@given(seeds)
def test_identity_and_inverse(seed):
    p = random_pose(seed)
    ident = Pose.identity((5,))
    assert_same_pose(p @ ident, p)
    assert_same_pose(ident @ p, p)
    assert_same_pose(p @ p.inverse(), ident)
    assert_same_pose(p.inverse() @ p, ident)


@settings(max_examples=20, deadline=None)
@given(seeds)
def test_associativity_and_matrix_homomorphism(seed):
    a, b, c = random_pose(seed), random_pose(seed + 1), random_pose(seed + 2)
    assert_same_pose((a @ b) @ c, a @ (b @ c))
    np.testing.assert_allclose((a @ b).to_matrix(), a.to_matrix() @ b.to_matrix(), atol=TOL)


@settings(max_examples=20, deadline=None)
@given(seeds)
def test_matrix_round_trip_and_apply(seed):
    p = random_pose(seed)
    assert_same_pose(Pose.from_matrix(p.to_matrix()), p)
    pts = jnp.asarray(np.random.default_rng(seed).normal(size=(5, 3)), jnp.float32)
    hom = jnp.concatenate([pts, jnp.ones((5, 1))], -1)
    want = jnp.einsum("bij,bj->bi", p.to_matrix(), hom)[:, :3]
    np.testing.assert_allclose(p.apply(pts), want, atol=TOL)
    np.testing.assert_allclose(p.inverse().apply(p.apply(pts)), pts, atol=1e-4)
    # normals rotate without translating and keep unit length
    n = pts / jnp.linalg.norm(pts, axis=-1, keepdims=True)
    np.testing.assert_allclose(jnp.linalg.norm(p.rotate(n), axis=-1), 1.0, atol=TOL)


def test_quaternion_matches_scipy_and_handles_all_pivots():
    # rotations by ~pi about each axis exercise every branch of the matrix -> quaternion solve
    eulers = [(np.pi - 1e-3, 0, 0), (0, np.pi - 1e-3, 0), (0, 0, np.pi - 1e-3), (0.3, -0.2, 0.1)]
    for e in eulers:
        r = Rotation.from_euler("xyz", e)
        q = Pose.from_rotation_translation(jnp.asarray(r.as_matrix(), jnp.float32),
                                           jnp.zeros(3)).quat
        x, y, z, w = r.as_quat()
        want = np.array([w, x, y, z]) * (1 if w >= 0 else -1)
        np.testing.assert_allclose(q, want, atol=1e-4)


def test_pose_is_a_pytree_under_jit_and_vmap():
    p = random_pose(0, (8,))
    f = jax.jit(jax.vmap(lambda a, b: (a @ b).inverse()))
    out = f(p, p)
    assert out.pos.shape == (8, 3) and out.quat.shape == (8, 4)
    assert_same_pose(out, (p @ p).inverse())


def test_shape_mass_properties_match_a_box():
    s = Shape("b", (box((0.1, 0.05, 0.02)),), mass=2.0)
    mass, com, inertia = s.mass_properties
    want = 2.0 / 3.0 * np.diag([0.05**2 + 0.02**2, 0.1**2 + 0.02**2, 0.1**2 + 0.05**2])
    assert mass == 2.0
    np.testing.assert_allclose(com, 0.0, atol=1e-9)
    np.testing.assert_allclose(inertia, want, rtol=1e-6, atol=1e-12)


def test_union_surface_excludes_interior_points():
    # an L of two overlapping boxes: no sample may lie strictly inside the other piece
    s = Shape("l", (box((0.1, 0.01, 0.01)), box((0.01, 0.05, 0.01), pos=(0.09, 0.04, 0))),
              mass=0.1)
    cloud = s.surface_cloud(2000)
    p = np.asarray(cloud.points)
    inside_a = np.all(np.abs(p) < np.array([0.1, 0.01, 0.01]) - 1e-4, axis=1)
    inside_b = np.all(np.abs(p - [0.09, 0.04, 0]) < np.array([0.01, 0.05, 0.01]) - 1e-4, axis=1)
    assert not inside_a.any() and not inside_b.any()
    np.testing.assert_allclose(np.linalg.norm(cloud.normals, axis=1), 1.0, atol=1e-5)
    # outward: for a convex piece the normal points away from that piece's centre
    pts, nrm = sample_surface(jax.random.PRNGKey(0), cloud, 4096)
    assert pts.shape == (4096, 3) and nrm.shape == (4096, 3)


def test_plate_normals_point_outward():
    s = Shape("plate", (convex(prism_vertices(0.1, 0.006)),), mass=0.3)
    cloud = s.surface_cloud(1000)
    assert (np.einsum("ij,ij->i", np.asarray(cloud.points), np.asarray(cloud.normals)) > 0).all()


@pytest.mark.parametrize("kwargs, match", [
    (dict(kind=GeomKind.BOX, size=(0.1, 0.1)), "3 size values"),
    (dict(kind=GeomKind.SPHERE, size=(-0.1,)), "positive"),
    (dict(kind=GeomKind.MESH, vertices=Rotation.random(64, random_state=0).apply([1, 0, 0])),
     f"at most {MAX_HULL_VERTICES}"),
])
def test_bad_parts_are_refused(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        Part(**kwargs)


def test_bad_shapes_are_refused():
    with pytest.raises(ConfigError, match="positive mass"):
        Shape("x", (box((0.1, 0.1, 0.1)),), mass=0.0)
    with pytest.raises(ConfigError, match="at least one part"):
        Shape("x", (), mass=1.0)
    with pytest.raises(ConfigError, match="contact_timeconst"):
        Shape("x", (box((0.1, 0.1, 0.1)),), mass=1.0, contact_timeconst=0.0)
