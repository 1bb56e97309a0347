"""Every object model in the library is physically sane and MJX-collidable."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial import ConvexHull

from envs.objects import LIBRARY, PROCEDURAL, make_object
from mjx_tamp.errors import ConfigError, UnknownNameError
from mjx_tamp.geometry.shapes import MAX_HULL_VERTICES, GeomKind

NAMES = sorted(LIBRARY)
DRAWN = [f"{name}@{seed}" for name in sorted(PROCEDURAL) for seed in range(100, 106)]


@pytest.fixture(scope="module", params=NAMES + DRAWN)
def shape(request):
    name, _, seed = request.param.partition("@")
    return make_object(name, int(seed) if seed else None)


def test_inertia_positive_definite(shape):
    mass, com, inertia = shape.mass_properties
    assert np.allclose(inertia, inertia.T)
    evals = np.linalg.eigvalsh(inertia)
    assert evals.min() > 0, f"{shape.name}: inertia eigenvalues {evals}"
    # The triangle inequality of principal moments holds for every real rigid body.
    a, b, c = evals
    assert a + b >= c * (1 - 1e-9), f"{shape.name}: {evals}"
    # The centre of mass lies within the object's bounds.
    lo, hi = shape.bounds
    assert np.all(com >= lo - 1e-9) and np.all(com <= hi + 1e-9)


def test_mass_is_realistic(shape):
    assert 0.001 <= shape.mass <= 2.0, f"{shape.name}: {shape.mass} kg"
    # density between that of balsa-like light boards and steel (kg/m^3)
    volume = sum(m.volume for m in shape.meshes)
    density = shape.mass / volume
    assert 50 <= density <= 8000, f"{shape.name}: density {density:.0f} kg/m^3"


def test_pieces_are_small_convex_hulls(shape):
    for part in shape.parts:
        if part.kind is GeomKind.MESH:
            assert len(part.vertices) <= MAX_HULL_VERTICES
            assert len(ConvexHull(part.vertices).vertices) == len(part.vertices)
        assert part.mesh().is_watertight


def test_pieces_are_connected(shape):
    """The convex pieces of one object overlap (no floating or merely touching pieces), so the
    union has no internal faces."""
    meshes = shape.meshes
    n = len(meshes)
    adjacent = np.eye(n, dtype=bool)
    for i in range(n):
        for j in range(i + 1, n):
            # a vertex of one piece strictly inside the other, or vice versa, or edge overlap:
            # sample points of each and test containment with a small margin
            pi = trimesh.sample.sample_surface(meshes[i], 400, seed=0)[0]
            pj = trimesh.sample.sample_surface(meshes[j], 400, seed=0)[0]
            eq_i = ConvexHull(meshes[i].vertices).equations
            eq_j = ConvexHull(meshes[j].vertices).equations
            inside_j = ((pi @ eq_j[:, :3].T + eq_j[:, 3]).max(1) < -5e-4).any()
            inside_i = ((pj @ eq_i[:, :3].T + eq_i[:, 3]).max(1) < -5e-4).any()
            adjacent[i, j] = adjacent[j, i] = inside_i or inside_j
    reach = adjacent.copy()
    for _ in range(n):
        reach = reach | (reach.astype(int) @ reach.astype(int) > 0)
    assert reach.all(), f"{shape.name}: pieces do not overlap:\n{adjacent}"


def test_surface_cloud_normals_unit_and_outward(shape):
    cloud = shape.surface_cloud(n=1024)
    pts = np.asarray(cloud.points, dtype=np.float64)
    nrm = np.asarray(cloud.normals, dtype=np.float64)
    assert pts.shape == nrm.shape and pts.shape[0] >= 256
    np.testing.assert_allclose(np.linalg.norm(nrm, axis=1), 1.0, atol=1e-5)
    eqs = [ConvexHull(m.vertices).equations for m in shape.meshes]
    # signed distance-like value of every point to every piece (< 0 inside, 0 on its surface)
    depth = np.stack([(pts @ e[:, :3].T + e[:, 3]).max(1) for e in eqs], 1)

    def inside_union(x, margin):
        return np.any([(x @ e[:, :3].T + e[:, 3]).max(1) < -margin for e in eqs], axis=0)

    # every point lies on the union's surface: on some piece, strictly inside none
    assert (np.abs(depth).min(1) < 1e-6).all()
    assert not (depth < -1e-4).any(axis=1).any()
    # one step along the normal leaves the object; the only exceptions are a few points on the
    # seams where two pieces meet (on the boundary of both, within the sampler's margin)
    seam = (np.abs(depth) < 2e-4).sum(1) >= 2
    out = inside_union(pts + 1e-3 * nrm, 1e-6)
    assert not (out & ~seam).any(), f"{shape.name}: inward normals at {pts[out & ~seam][:5]}"
    assert out.mean() <= 0.005, f"{shape.name}: {out.mean():.1%} normals point into the object"
    # ... and one small step against it enters it (except within a hair of an acute edge)
    into = inside_union(pts - 2e-4 * nrm, -1e-7)
    assert into.mean() >= 0.995, f"{shape.name}: {1 - into.mean():.1%} normals off the surface"


def test_unknown_model_names_the_allowed_ones():
    with pytest.raises(UnknownNameError) as exc:
        make_object("teapot")
    assert "teapot" in str(exc.value)
    for name in NAMES:
        assert name in str(exc.value)


def test_a_procedural_model_is_drawn_from_its_seed():
    """The same seed gives the same shape (a dataset's instance can be rebuilt), others differ,
    and every drawn flat object stays in its documented ranges."""
    with pytest.raises(ConfigError, match="needs a seed"):
        make_object("random_flat")
    a, b = make_object("random_flat", 7), make_object("random_flat", 7)
    np.testing.assert_array_equal(a.mesh.vertices, b.mesh.vertices)
    assert a.mass == b.mass
    drawn = [make_object("random_flat", s) for s in range(40)]
    assert len({round(float(d.mesh.extents[0]), 6) for d in drawn}) == 40
    kinds = {d.parts[0].kind for d in drawn}
    assert kinds == {GeomKind.BOX, GeomKind.MESH}
    for d in drawn:
        x, y, z = d.mesh.extents
        assert 0.08 - 1e-9 <= max(x, y) <= 0.3 + 1e-9 and 0.006 - 1e-9 <= z <= 0.016 + 1e-9
        assert 0.08 <= d.mass <= 0.4
