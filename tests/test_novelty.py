"""A learned sampler judges an object by its geometry, not its name (learn.novelty)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import envs
from envs.families import FAMILIES
from envs.objects import make_object
from learn import checkpoint
from learn.features import SHAPE_DIM, shape_features
from learn.novelty import FAMILIAR, novelty
from learn.train import default_checkpoint, load_mechanism, trained_shapes
from mjx_tamp.geometry import Shape, box
from mjx_tamp.symbolic import SlotKind


def test_novelty_is_zero_inside_the_range_and_grows_outside():
    stick, hammer = (shape_features(make_object(n)) for n in ("l_stick", "hammer"))
    seen = np.stack([stick, hammer])
    assert novelty(stick, seen) == 0.0
    assert novelty((stick + hammer) / 2, seen) == 0.0  # between two seen objects
    longer = [novelty(stick * np.r_[[1 + d, 1, 1], np.ones(SHAPE_DIM - 3)], stick[None])
              for d in (0.1, 0.3, 0.6)]
    assert longer[0] <= FAMILIAR < longer[1] < longer[2]


def test_a_family_covers_named_objects_of_its_role():
    """Drawn on 24 seeds, the poke tools span the named ones: what self-play on the family
    sees covers a user's object of the same kind."""
    seen = np.stack([shape_features(FAMILIES["poke_tool"](np.random.default_rng([s, 0x5A9E])))
                     for s in range(24)])
    for name in ("wooden_stick", "spatula", "spoon"):
        assert novelty(shape_features(make_object(name)), seen) <= FAMILIAR, name


@pytest.fixture(scope="module")
def hook_pull():
    _, samplers = load_mechanism(default_checkpoint("hook"), "hook")
    return samplers["learned:hook/1"][SlotKind.CONTACT]


def test_the_shipped_hook_knows_its_stick_by_shape(hook_pull):
    # the L-stick and the hammer, and one shape per seed of the hook_tool family
    meta = checkpoint.read_meta(default_checkpoint("hook"))
    n = 2 + len(meta["selfplay"]["procedural_seeds"])
    assert hook_pull.trained_shapes[0].shape == (n, SHAPE_DIM)
    stick = envs.make("hook", "l_stick", 0).scene
    assert not hook_pull.unfamiliar(stick, ("l_stick", "target", "table"))
    ladle = envs.make("hook", "ladle", 0).scene
    assert hook_pull.unfamiliar(ladle, ("ladle", "target", "table"))
    # without a scene, names decide
    assert hook_pull.unfamiliar(None, ("ladle", "target", "table"))
    assert not hook_pull.unfamiliar(None, ("l_stick", "target", "table"))


def test_the_name_does_not_matter(hook_pull):
    """A copy of the L-stick under another name is familiar; a support it never acted on
    (no shape known) is judged by name."""
    stick = make_object("l_stick")
    twin = Shape("twin", stick.parts, stick.mass, stick.friction, stick.rgba)
    assert np.allclose(shape_features(twin), shape_features(stick))
    sampler = dataclasses.replace(hook_pull, trained_on=(frozenset({"l_stick"}), None,
                                                         frozenset({"table"})))
    scene = envs.make("hook", "l_stick", 0).scene
    assert sampler.unfamiliar(scene, ("l_stick", "target", "slope"))


def test_shapes_recorded_in_a_checkpoint_win_over_its_names():
    meta = {"mechanism": "hook", "demo_roles": {"tool": "l_stick"},
            "selfplay": {"objects": ["l_stick"], "seeds": [100]},
            "trained_shapes": {"?l_stick": [list(range(SHAPE_DIM))]}}
    assert trained_shapes(meta)["?l_stick"].tolist() == [list(map(float, range(SHAPE_DIM)))]
    del meta["trained_shapes"]
    assert np.allclose(trained_shapes(meta)["?l_stick"], shape_features(make_object("l_stick")))


def test_a_thin_box_far_from_training_is_unfamiliar(hook_pull):
    plate = shape_features(Shape("tray", (box((0.2, 0.15, 0.004)),), mass=0.5))
    assert novelty(plate, hook_pull.trained_shapes[0]) > FAMILIAR


def test_a_checkpoint_trained_on_an_object_file_knows_its_shape():
    """Self-play on a user's mesh: its instance files go by the mesh's stem, and the shapes a
    checkpoint records are the mesh's."""
    from envs.objects import resolve_object
    from learn.selfplay import instance_label

    path = "examples/objects/t_hook.stl"
    assert instance_label(path) == "t_hook" and instance_label("l_stick") == "l_stick"
    meta = {"mechanism": "hook", "demo_roles": {"tool": "l_stick"},
            "selfplay": {"objects": ["l_stick", path], "seeds": [100]}}
    rows = trained_shapes(meta)["?l_stick"]
    mesh = shape_features(resolve_object(path)[1])
    assert any(np.allclose(r, mesh) for r in rows) and len(rows) == 2
