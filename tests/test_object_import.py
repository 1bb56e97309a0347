"""Objects from files: mesh import, description files, the decomposition cache, and a user's
object in the environments and the CLI (docs/objects.md)."""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh
from PIL import Image
from scipy.spatial import ConvexHull

import envs
from envs.base import _quat, _rest_z, _rotation, settle
from envs.lever import FLAT_WEIGHTS, LeverEnv, is_flat
from envs.objects import make_object, resolve_object
from mjx_tamp.cli import main
from mjx_tamp.errors import ObjectError, UnknownNameError
from mjx_tamp.geometry import (
    DEFAULT_DENSITY,
    LIMITS,
    MAX_HULLS,
    Shape,
    load_mesh,
    load_object,
    simplify_hull,
)
from mjx_tamp.geometry.mesh_import import CACHE_ENV, MAX_HULL_VERTICES, mesh_hulls
from mjx_tamp.geometry.shapes import GeomKind
from mjx_tamp.sim import Placed, SceneSpec, build_scene

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples" / "objects"
MESHES = ("mug.obj", "t_hook.stl", "rod.obj")


@pytest.fixture(scope="module", autouse=True)
def cache(tmp_path_factory):
    """A decomposition cache of this module's own: the first load of each mesh decomposes it
    (the mug takes CoACD 10-30 s), every later one reads the cache."""
    path = tmp_path_factory.mktemp("object_cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(CACHE_ENV, str(path))
        yield path


@pytest.fixture(scope="module")
def examples(cache) -> dict[str, Shape]:
    return {name: load_object(EXAMPLES / name) for name in (*MESHES, "hook_tool.toml")}


def _mesh_extents(shape: Shape) -> np.ndarray:
    lo, hi = shape.bounds
    return hi - lo


def _assert_mjx_limits(shape: Shape) -> None:
    assert 1 <= len(shape.parts) <= MAX_HULLS
    for part in shape.parts:
        if part.kind is GeomKind.MESH:
            assert len(part.vertices) <= MAX_HULL_VERTICES
            assert len(ConvexHull(part.vertices).vertices) == len(part.vertices)


@pytest.mark.parametrize("name", [*MESHES, "hook_tool.toml"])
def test_every_example_loads_within_mjx_limits(examples, name):
    shape = examples[name]
    _assert_mjx_limits(shape)
    mass, com, inertia = shape.mass_properties
    assert 0 < mass <= LIMITS.max_mass
    assert np.linalg.eigvalsh(inertia).min() > 0
    lo, hi = shape.bounds
    assert np.all(com > lo) and np.all(com < hi)
    assert LIMITS.min_extent <= (hi - lo).max() <= LIMITS.max_extent
    assert (EXAMPLES / name).stat().st_size < 100_000


def test_the_examples_have_their_sizes_and_upright_frames(examples):
    """Each mesh rests in its most stable pose with z up, its footprint's long axis along x,
    centred on its bounding box: the T-hook, modelled standing on its handle, lies flat with
    its crossbar at +x; the rod, modelled standing, lies along x; the mug stands on its base,
    its handle at +x."""
    for name, size in (("t_hook.stl", (0.30, 0.14, 0.024)), ("rod.obj", (0.30, 0.024, 0.024)),
                       ("mug.obj", (0.1115, 0.08, 0.095))):
        shape = examples[name]
        np.testing.assert_allclose(_mesh_extents(shape), size, atol=1e-3, err_msg=name)
        lo, hi = shape.bounds
        np.testing.assert_allclose((lo + hi) / 2, 0.0, atol=1e-9, err_msg=name)
    assert examples["t_hook.stl"].mass_properties[1][0] > 0.03  # the crossbar's side
    assert examples["mug.obj"].mass_properties[1][0] > 0.005  # the handle's side
    assert examples["mug.obj"].mass_properties[1][2] < -0.005  # the base is the heavier end


def test_a_mesh_gets_the_default_density_and_its_own_mass_properties(examples):
    """Mass = the default density x the mesh's volume; the centre of mass and inertia are the
    mesh's own (trimesh's), not the pieces' (the mug's pieces fill some of its inside)."""
    for name in MESHES:
        mesh = trimesh.load(EXAMPLES / name, force="mesh")
        shape = examples[name]
        assert shape.mass == pytest.approx(DEFAULT_DENSITY * mesh.volume, rel=1e-9)
        assert shape.friction == 0.6
        mass, com, inertia = shape.mass_properties
        expected = mesh.moment_inertia * mass / mesh.volume  # trimesh's is at density 1
        np.testing.assert_allclose(np.linalg.eigvalsh(inertia), np.linalg.eigvalsh(expected),
                                   rtol=1e-6)  # the same body, turned
        if name != "mug.obj":  # (the mug's file frame costs a second decomposition)
            kept = load_mesh(EXAMPLES / name, upright=False)
            np.testing.assert_allclose(kept.mass_properties[1], mesh.center_mass, atol=1e-9)
            np.testing.assert_allclose(kept.mass_properties[2], expected, rtol=1e-9,
                                       atol=1e-12)
    # the mug stands as modelled (base at z = 0): its centre of mass as high above its base
    mug, raw = examples["mug.obj"], trimesh.load(EXAMPLES / "mug.obj", force="mesh")
    com = mug.mass_properties[1]
    assert com[2] - mug.bounds[0, 2] == pytest.approx(raw.center_mass[2], abs=1e-6)
    assert load_mesh(EXAMPLES / "rod.obj", mass=0.2).mass == 0.2
    assert load_mesh(EXAMPLES / "rod.obj", density=800.0).mass == pytest.approx(
        800.0 * trimesh.load(EXAMPLES / "rod.obj", force="mesh").volume)


def test_the_48_sided_rod_is_simplified_to_32_vertices_keeping_its_extents():
    """A convex input skips CoACD; its one 96-vertex hull is cut to 32, the extents kept and
    little volume lost."""
    hulls, facts = mesh_hulls(EXAMPLES / "rod.obj", upright=False)
    rod = trimesh.load(EXAMPLES / "rod.obj", force="mesh")
    assert len(rod.convex_hull.vertices) == 96
    assert len(hulls) == 1 and len(hulls[0]) <= MAX_HULL_VERTICES
    np.testing.assert_allclose(hulls[0].max(0) - hulls[0].min(0), rod.extents, atol=1e-9)
    assert 0 < facts["volume_loss"] < 0.05
    assert ConvexHull(hulls[0]).volume > 0.95 * rod.volume


def test_simplify_hull_keeps_a_subset_and_the_extremes():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(400, 3)) * [0.1, 0.05, 0.02]
    out = simplify_hull(pts)
    assert len(out) <= MAX_HULL_VERTICES
    assert all((np.abs(pts - v).sum(1) < 1e-15).any() for v in out)  # input points only
    np.testing.assert_allclose(out.min(0), pts.min(0))
    np.testing.assert_allclose(out.max(0), pts.max(0))
    assert ConvexHull(out).volume > 0.75 * ConvexHull(pts).volume


def test_a_box_lying_on_its_long_side_is_turned_thinnest_extent_up(tmp_path):
    """A 30 x 10 x 5 cm box modelled standing on its small end and turned about two axes
    loads lying on its largest face: extents (0.3, 0.1, 0.05) along x, y, z, a box primitive
    at the origin; ``upright=False`` keeps the file's frame."""
    box = trimesh.creation.box((0.05, 0.1, 0.3))
    box.apply_transform(trimesh.transformations.euler_matrix(0.3, 0.0, 0.7))
    box.apply_translation([0.2, -0.1, 0.05])
    box.export(tmp_path / "box.stl")
    shape = load_mesh(tmp_path / "box.stl")
    np.testing.assert_allclose(_mesh_extents(shape), (0.3, 0.1, 0.05), atol=1e-6)
    assert [p.kind for p in shape.parts] == [GeomKind.BOX]
    np.testing.assert_allclose(shape.bounds.mean(0), 0.0, atol=1e-9)
    kept = load_mesh(tmp_path / "box.stl", upright=False)
    np.testing.assert_allclose(kept.bounds, box.bounds, atol=1e-6)


def test_a_scene_of_touching_bodies_and_a_ball(tmp_path):
    """A GLB scene's nodes are concatenated (cleaned one by one, so bodies that touch stay
    closed); a ball becomes a sphere primitive, which 32 vertices could not approximate."""
    handle = trimesh.creation.box((0.2, 0.03, 0.03))
    head = trimesh.creation.box((0.03, 0.1, 0.03))
    head.apply_translation([0.085, 0.065, 0.0])
    scene = trimesh.Scene()
    scene.add_geometry(handle, node_name="handle")
    scene.add_geometry(head, node_name="head")
    scene.export(tmp_path / "tool.glb")
    tool = load_mesh(tmp_path / "tool.glb")
    _assert_mjx_limits(tool)
    np.testing.assert_allclose(_mesh_extents(tool), (0.2, 0.13, 0.03), atol=1e-6)
    assert tool.mass == pytest.approx(DEFAULT_DENSITY * (handle.volume + head.volume))
    trimesh.creation.icosphere(subdivisions=3, radius=0.035).export(tmp_path / "ball.ply")
    ball = load_mesh(tmp_path / "ball.ply", mass=0.06)
    assert [p.kind for p in ball.parts] == [GeomKind.SPHERE]
    assert ball.parts[0].size[0] == pytest.approx(0.035, rel=1e-3)


def test_a_description_combines_primitives_and_a_mesh(tmp_path, examples):
    """hook_tool.toml: three primitives in its author's frame, mass = density x volume; a JSON
    description joins a mesh (relative to it) and a sphere, stood upright as one object."""
    hook = examples["hook_tool.toml"]
    assert hook.name == "grip_hook"
    assert [p.kind for p in hook.parts] == [GeomKind.BOX, GeomKind.BOX, GeomKind.CAPSULE]
    assert hook.mass == pytest.approx(650.0 * sum(m.volume for m in hook.meshes))
    assert hook.bounds[0, 2] == pytest.approx(-0.011)  # the author's frame: bottoms flush
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "rod.obj").write_bytes((EXAMPLES / "rod.obj").read_bytes())
    (tmp_path / "knob.json").write_text(json.dumps({
        "name": "knob stick", "mesh": "meshes/rod.obj", "mass": 0.1, "friction": 0.8,
        "parts": [{"type": "sphere", "radius": 0.02, "pos": [0.0, 0.0, 0.15]}]}))
    knob = load_object(tmp_path / "knob.json")
    assert knob.name == "knob stick" and knob.mass == 0.1 and knob.friction == 0.8
    assert sorted(p.kind.value for p in knob.parts) == ["mesh", "sphere"]
    ext = _mesh_extents(knob)  # lying along x (on the knob and the rod's far end)
    assert ext[0] == pytest.approx(0.32, abs=3e-3) and max(ext[1:]) < 0.05


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _export(mesh: trimesh.Trimesh, path: Path) -> Path:
    mesh.export(path)
    return path


def _open_tube() -> trimesh.Trimesh:
    """A 32-sided tube without its end caps: 64 open edges that no hole filling closes."""
    m = trimesh.creation.cylinder(radius=0.03, height=0.1, sections=32)
    return trimesh.Trimesh(m.vertices, m.faces[np.abs(m.face_normals[:, 2]) < 0.5])


BOX = "[[parts]]\ntype = 'box'\nhalf = [0.1, 0.02, 0.02]\n"


@pytest.mark.parametrize("make, message", [
    (lambda d: d / "missing.obj", "does not exist"),
    (lambda d: _write(d / "notes.obj", "this is not a mesh\n"), "holds no triangles"),
    (lambda d: _write(d / "empty.stl", ""), "holds no triangles"),
    (lambda d: d / "README", "not an object file; allowed suffixes: .toml, .json, .obj"),
    (lambda d: _export(trimesh.Trimesh([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.1, 0.1, 0]],
                                       [[0, 1, 2], [1, 3, 2]]), d / "sheet.obj"), "is flat"),
    (lambda d: _export(_open_tube(), d / "tube.obj"),
     "not closed (64 open edges after merging duplicate vertices, fixing the winding and "
     "filling holes), so it has no volume to give its mass"),
    (lambda d: _export(trimesh.creation.box((0.9, 0.1, 0.1)), d / "beam.stl"),
     "larger than the workspace allows (largest extent at most 0.6 m)"),
    (lambda d: _export(trimesh.creation.box((60.0, 20.0, 10.0)), d / "mm.stl"),
     "if the file is in millimetres, scale it by 0.001"),
    (lambda d: _export(trimesh.creation.box((0.008, 0.005, 0.005)), d / "bead.stl"),
     "too small to grasp (its largest extent must be at least 1 cm)"),
    (lambda d: _write(d / "heavy.toml", f"mass = 4.0\n{BOX}"), "outside (0, 3] (the Panda"),
    (lambda d: _write(d / "dense.toml", f"density = 30000\n{BOX}"),
     "density 30000 kg/m^3 is outside [10, 20000]"),
    (lambda d: _write(d / "grams.toml", f"mass = 150\n{BOX}"), "outside (0, 3]"),
    (lambda d: _write(d / "units.toml", f"mass = 2.0\n{BOX.replace('0.02', '0.005')}"),
     "is a density of"),
    (lambda d: _write(d / "slick.toml", f"friction = 2.5\n{BOX}"), "friction 2.5 is outside"),
    (lambda d: _write(d / "both.toml", f"mass = 0.1\ndensity = 500\n{BOX}"),
     "give mass or density, not both"),
    (lambda d: _write(d / "typo.toml", f"colour = [1, 0, 0, 1]\n{BOX}"),
     "unknown key 'colour'; allowed: name, mesh, scale, upright"),
    (lambda d: _write(d / "part.toml", BOX + "yaw = 0.3\n"),
     "unknown key 'yaw'; allowed: type, half, pos, euler"),
    (lambda d: _write(d / "kind.toml", "[[parts]]\ntype = 'cone'\n"),
     "type must be one of box, sphere, capsule, convex"),
    (lambda d: _write(d / "plane.json", json.dumps({"parts": [{"type": "convex", "vertices": [
        [0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.1, 0.1, 0]]}]})), "span no volume"),
    (lambda d: _write(d / "nomesh.toml", "mesh = 'gone.obj'\n"), "is not a file"),
    (lambda d: _write(d / "broken.toml", "mass = = 1\n"), "not valid TOML"),
    (lambda d: _write(d / "nothing.toml", "name = 'x'\n"), "needs parts, a mesh, or both"),
])
def test_bad_objects_are_one_clear_error(tmp_path, make, message):
    path = make(tmp_path)
    with pytest.raises(ObjectError) as exc:
        load_object(path)
    text = str(exc.value)
    assert message in text
    assert "\n" not in text and "Traceback" not in text


def test_mesh_options_are_checked():
    rod = EXAMPLES / "rod.obj"
    for kwargs, message in (({"mass": 3.5}, "outside (0, 3]"), ({"density": 5.0}, "[10, 20000]"),
                            ({"friction": 0.0}, "friction 0.0"), ({"scale": -1}, "scale must"),
                            ({"max_hulls": 40}, "max_hulls must be an integer in [1, 16]"),
                            ({"rgba": (1, 0, 0)}, "rgba must be four numbers")):
        with pytest.raises(ObjectError) as exc:
            load_mesh(rod, **kwargs)
        assert message in str(exc.value)


def test_the_cache_is_read_back_and_a_corrupted_entry_rebuilt(cache, examples):
    """The mug's decomposition (tens of seconds of CoACD) is read back in a fraction of a
    second and is the same; a corrupted entry is rebuilt, atomically (no temporary files)."""
    t0 = time.perf_counter()
    hulls, facts = mesh_hulls(EXAMPLES / "mug.obj")
    assert facts["cached"] and time.perf_counter() - t0 < 2.0
    again = load_object(EXAMPLES / "mug.obj")
    for a, b in zip(again.parts, examples["mug.obj"].parts, strict=True):
        np.testing.assert_array_equal(a.vertices, b.vertices)
    assert len(list(cache.glob("*.npz"))) >= len(MESHES) and not list(cache.glob(".*"))
    # other settings, another entry: the T-hook's with at most 8 pieces, then corrupted
    before = set(cache.glob("*.npz"))
    first, facts = mesh_hulls(EXAMPLES / "t_hook.stl", max_hulls=8)
    assert not facts["cached"]
    (entry,) = set(cache.glob("*.npz")) - before
    entry.write_bytes(entry.read_bytes()[:50])
    rebuilt, facts = mesh_hulls(EXAMPLES / "t_hook.stl", max_hulls=8)
    assert not facts["cached"]
    fresh, facts = mesh_hulls(EXAMPLES / "t_hook.stl", max_hulls=8)
    assert facts["cached"]
    for a, b, c in zip(first, rebuilt, fresh, strict=True):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(b, c)
    assert not list(cache.glob(".*"))


def test_a_mesh_tool_in_the_hook_settles_on_the_table(examples, monkeypatch):
    """envs.make("hook", obj=<a mesh path>): the T-hook takes the tool's slot under its
    name, lies flat at its half height on the table, and nothing else moved."""
    monkeypatch.chdir(ROOT)
    problem = envs.make("hook", obj="examples/objects/t_hook.stl", seed=2)
    assert problem.variant == "t_hook" and problem.roles["tool"] == "t_hook"
    assert problem.scene.object_names == ("t_hook", "target")
    for name in problem.scene.object_names:  # nothing flew away
        pos, _ = problem.scene.object_pose(problem.state.qpos, name)
        assert np.linalg.norm(pos - problem.nominal[name][0]) < 0.005, name
    pos, quat = problem.scene.object_pose(problem.state.qpos, "t_hook")
    assert pos[2] == pytest.approx(0.012, abs=0.002)  # its half height
    assert _rotation(quat).apply([0.0, 0.0, 1.0])[2] > np.cos(np.deg2rad(2.0))  # flat
    # and it stays at rest: another half second moves it less than a millimetre
    after = settle(problem.scene, problem.state.qpos, 0.5)
    assert np.linalg.norm(problem.scene.object_pose(after.qpos, "t_hook")[0] - pos) < 1e-3


def test_a_shape_takes_the_variant_slot_under_a_free_name():
    """A Shape in the varying role behaves exactly as the same model named (only its body
    name differs); a name the scene, the robot or the library already has gets a suffix."""
    named = envs.make("poke", "spatula", seed=4)
    mine = dataclasses.replace(make_object("spatula"), name="My Spatula!")
    custom = envs.make("poke", mine, seed=4)
    assert custom.variant == "my_spatula" and custom.roles["tool"] == "my_spatula"
    np.testing.assert_array_equal(custom.state.qpos, named.state.qpos)
    for taken, expected in (("tunnel", "tunnel_2"), ("target", "target_2"), ("cube", "cube_2"),
                            ("hand", "hand_2"), ("spatula", "spatula_2"), ("3d", "obj_3d")):
        shape = dataclasses.replace(mine, name=taken)
        assert envs.make("poke", shape, seed=0, config=_no_settle()).variant == expected
    assert resolve_object("spatula") == ("spatula", None)
    with pytest.raises(UnknownNameError, match="spatula, spoon, wooden_stick"):
        envs.make("poke", "teapot")


def _no_settle():
    return dataclasses.replace(envs.get("poke").default_config(), settle_s=0.0)


def _reference_make(name: str, variant: str, seed: int):
    """The instance as ``MechanismEnv.make`` built it before it took user objects: the
    library's model in every slot, poses drawn in slot order."""
    env = envs.get(name)
    config = env.default_config()
    lay = env.layout(variant, config)
    rng = np.random.default_rng(seed)
    placed = []
    for s in lay.slots:
        shape = make_object(s.model, seed)
        jx, jy = s.jitter_xy if s.jitter_xy is not None else (config.jitter_xy,) * 2
        jyaw = s.jitter_yaw if s.jitter_yaw is not None else config.jitter_yaw
        dx, dy = rng.uniform(-jx, jx), rng.uniform(-jy, jy)
        quat = _quat(s.tilt[0], s.tilt[1], s.yaw + rng.uniform(-jyaw, jyaw))
        z = s.z if s.z is not None else _rest_z(shape, quat, s.support_z, s.clearance)
        pos = np.array([s.xy[0] + dx, s.xy[1] + dy, z])
        if getattr(s, "com_at_xy", False):
            pos[:2] -= _rotation(quat).apply(shape.mass_properties[1])[:2]
        if s.edge_inset is not None:
            com = _rotation(quat).apply(shape.mass_properties[1])
            pos[1] = config.table.y[1] - rng.uniform(*s.edge_inset) - com[1]
        placed.append(Placed(s.name, shape, tuple(pos), tuple(quat)))
    scene = build_scene(SceneSpec(objects=tuple(placed), fixtures=lay.fixtures,
                                  table=config.table, options=config.options))
    return scene, settle(scene, scene.initial_qpos(), config.settle_s)


@pytest.mark.parametrize("name, variant, seed", [
    ("hook", "l_stick", 0), ("lever", "caliper", 3), ("lever", "dipper", 1),
    ("edge", "plate", 2), ("lever", "lever_weight", 5), ("center_of_mass", "document", 1)])
def test_named_variants_are_unchanged_bit_for_bit(name, variant, seed):
    scene, state = _reference_make(name, variant, seed)
    problem = envs.make(name, variant, seed)
    assert problem.variant == variant
    assert problem.scene.xml == scene.xml
    np.testing.assert_array_equal(problem.state.qpos, state.qpos)


def test_the_lever_decides_flat_weights_by_geometry(tmp_path):
    """The named flat weights (and only they) are flat; every drawn lever weight is not; a
    user's 1 cm thin board starts at the table's edge, a 5 cm block on the table."""
    for name in LeverEnv.variants:
        assert is_flat(make_object(name)) == (name in FLAT_WEIGHTS), name
    assert not any(is_flat(make_object("lever_weight", s)) for s in range(20))
    thin = _write(tmp_path / "tile.toml", "density = 2000\n[[parts]]\ntype = 'box'\n"
                                          "half = [0.08, 0.06, 0.005]\n")
    block = _write(tmp_path / "block.toml", "density = 700\n[[parts]]\ntype = 'box'\n"
                                            "half = [0.03, 0.03, 0.025]\n")
    config = dataclasses.replace(LeverEnv.default_config(), settle_s=0.0)
    y_edge = config.table.y[1]
    tile = envs.make("lever", thin, seed=0, config=config)
    assert y_edge - tile.nominal["tile"][0][1] < 0.03
    lump = envs.make("lever", block, seed=0, config=config)
    assert lump.nominal["block"][0][1] < 0.0


def test_render_takes_a_mesh_path(tmp_path, examples, capsys, monkeypatch):
    monkeypatch.chdir(ROOT)
    out = tmp_path / "mug.png"
    assert main(["render", "hook", "--obj", "examples/objects/mug.obj", "--out", str(out),
                 "--width", "320", "--height", "240"]) == 0
    img = np.asarray(Image.open(out))
    assert img.shape == (240, 320, 3) and img.std() > 10
    assert main(["render", "hook", "--obj", "examples/objects/teapot.obj"]) == 2
    err = capsys.readouterr().err
    assert "does not exist" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
