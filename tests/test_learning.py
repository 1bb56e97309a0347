"""The learned density model learns; checkpoints round-trip exactly and refuse bad files."""

import json

import jax
import numpy as np
import pytest

from learn import checkpoint, mdn, scorer
from learn.training import TrainConfig, context_z, fit, log_likelihood, sample
from mjx_tamp.errors import CheckpointError, ConfigError
from mjx_tamp.symbolic import SlotKind

SPEC = {"name": "synthetic", "version": 1, "context": ["x"]}


def synthetic(n, seed=0):
    """Successes of a toy slot: given context c in [-1, 1], good parameters lie in two modes at
    (c, +0.5) and (c, -0.5) with 0.05 spread; everything else fails."""
    rng = np.random.default_rng(seed)
    c = rng.uniform(-1, 1, (n, 1))
    mode = rng.choice([-0.5, 0.5], n)
    p = np.stack([c[:, 0], mode], -1) + rng.normal(0, 0.05, (n, 2))
    return c.astype(np.float32), p.astype(np.float32)


def is_success(c, p):
    return (np.abs(p[:, 0] - c[:, 0]) < 0.15) & (np.abs(np.abs(p[:, 1]) - 0.5) < 0.15)


@pytest.fixture(scope="module")
def fitted():
    c, p = synthetic(2000)
    return fit(c, p, mdn.MDNConfig(1, 2, components=4, hidden=(64, 64)),
               TrainConfig(epochs=60, batch_size=256, patience=10, seed=0))


def test_learned_sampler_puts_its_mass_where_successes_are(fitted):
    c = np.random.default_rng(1).uniform(-1, 1, (2000, 1)).astype(np.float32)
    p = np.asarray(sample(fitted, jax.random.PRNGKey(0), c))
    rate = is_success(c, p).mean()
    # a uniform sampler over the box [-1, 1]^2 succeeds ~2.2% of the time
    uniform = is_success(c, np.random.default_rng(2).uniform(-1, 1, (2000, 2))).mean()
    assert rate > 0.8 and uniform < 0.05
    # and it covers both modes, not one
    good = is_success(c, p)
    assert 0.3 < (p[good, 1] > 0).mean() < 0.7


def test_a_lower_temperature_draws_nearer_the_modes_and_keeps_both(fitted):
    c = np.random.default_rng(1).uniform(-1, 1, (2000, 1)).astype(np.float32)
    key = jax.random.PRNGKey(0)
    spread = {}
    for t in (1.0, 0.5):
        p = np.asarray(sample(fitted, key, c, t))
        spread[t] = np.abs(np.abs(p[:, 1]) - 0.5).mean()
        assert 0.3 < (p[is_success(c, p), 1] > 0).mean() < 0.7
    assert spread[0.5] < 0.7 * spread[1.0], spread


def test_contexts_beyond_the_training_data_are_held_not_extrapolated():
    """A context feature constant in training (here the second) is read at its training value,
    a varying one beyond sqrt(n_train - 1) deviations (further than any training row can lie)
    at that bound, and every context within reach is the model's input unchanged."""
    c, p = synthetic(300, seed=5)
    c2 = np.concatenate([c, np.zeros_like(c)], 1)
    f = fit(c2, p, mdn.MDNConfig(2, 2, components=2, hidden=(16,)),
            TrainConfig(epochs=3, batch_size=64, patience=3, seed=0))
    norm, bound = f.context_norm, np.sqrt(f.metrics["n_train"] - 1)
    # unchanged within reach, to float32 rounding (the held path computes it in another order)
    np.testing.assert_allclose(np.asarray(context_z(f, c2)), np.asarray(norm.forward(c2)),
                               rtol=1e-6, atol=1e-6)
    key = jax.random.PRNGKey(3)

    def draw(x):
        return np.asarray(sample(f, key, np.asarray(x, np.float32)))

    np.testing.assert_array_equal(draw([[0.5, 220.0]]), draw([[0.5, 0.0]]))
    edge = norm.mean[0] + bound * norm.std[0]
    np.testing.assert_allclose(draw([[1e4, 0.0]]), draw([[edge, 0.0]]), rtol=1e-5, atol=1e-5)
    assert not np.array_equal(draw([[0.9, 0.0]]), draw([[-0.9, 0.0]]))


def uniform_rows(n, seed):
    """Contexts and parameters drawn uniformly, labelled by :func:`is_success` (~2% succeed,
    like a hard step's generic candidates)."""
    rng = np.random.default_rng(seed)
    c = rng.uniform(-1, 1, (n, 1)).astype(np.float32)
    p = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
    return c, p, is_success(c, p)


@pytest.fixture(scope="module")
def fitted_scorer():
    c, p, ok = uniform_rows(6000, 0)
    return scorer.fit_scorer(c, p, ok, scorer.ScorerConfig(1, 2),
                             TrainConfig(epochs=80, batch_size=256, patience=10, seed=0))


def test_a_scorer_ranks_fresh_candidates_by_their_success(fitted_scorer):
    c, p, ok = uniform_rows(4000, 1)
    s = scorer.score(fitted_scorer, c, p)
    assert scorer.auc(s, ok) > 0.9
    top = np.argsort(-s)[:len(s) // 20]
    assert ok[top].mean() > 8 * ok.mean(), (ok[top].mean(), ok.mean())
    with pytest.raises(ConfigError, match="at least 10 successes"):
        scorer.fit_scorer(c[:100], p[:100], ok[:100] & False, scorer.ScorerConfig(1, 2))


def instance_rows(general: bool, n_instances=12, rows=300, seed=0):
    """Self-play-like rows: each instance one context and uniform parameters. ``general``: the
    success rule of :func:`is_success`, the same for every instance; otherwise each instance
    succeeds in its own square that no context predicts (a rule only memorised rows tell)."""
    rng = np.random.default_rng(seed)
    c = np.repeat(rng.uniform(-1, 1, (n_instances, 1)), rows, 0).astype(np.float32)
    p = rng.uniform(-1, 1, (n_instances * rows, 2)).astype(np.float32)
    instance = np.repeat(np.arange(n_instances), rows)
    if general:
        return c, p, is_success(c, p), instance
    centre = rng.uniform(-0.7, 0.7, (n_instances, 2))[instance]
    return c, p, np.all(np.abs(p - centre) < 0.2, -1), instance


@pytest.mark.parametrize("general", [True, False])
def test_held_out_instances_tell_a_rule_from_memorised_rows(general):
    from learn.train import gated_scorer

    c, p, ok, instance = instance_rows(general)
    cfg = TrainConfig(epochs=80, batch_size=256, patience=10, seed=0)
    fs, why = gated_scorer({"ctx": c, "par": p, "inst": instance}, ok,
                           scorer.ScorerConfig(1, 2), cfg)
    assert why["val_auc"] > 0.85, why  # rows of the training instances rank well either way
    if general:
        assert why["instance_auc"] > 0.85 and fs is not None, why
    else:
        assert why["instance_auc"] < 0.65 and fs is None, why
        assert "held-out-instance" in why["verdict"]


def test_checkpoint_round_trip_is_exact(fitted, fitted_scorer, tmp_path):
    checkpoint.save(tmp_path / "ck", {"grasp": fitted}, "hook", SPEC,
                    scorers={"grasp": fitted_scorer})
    models, scorers, meta = checkpoint.load_with_scorers(tmp_path / "ck", "hook", SPEC)
    c, p, _ = uniform_rows(50, 2)
    np.testing.assert_array_equal(scorer.score(fitted_scorer, c, p),
                                  scorer.score(scorers["grasp"], c, p))
    with pytest.raises(CheckpointError, match="without a model"):
        checkpoint.save(tmp_path / "bad", {"grasp": fitted}, "hook", SPEC,
                        scorers={"contact": fitted_scorer})
    back = models["grasp"]
    for a, b in zip(jax.tree_util.tree_leaves(fitted.params),
                    jax.tree_util.tree_leaves(back.params), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    c, p = synthetic(50, seed=3)
    np.testing.assert_array_equal(log_likelihood(fitted, c, p), log_likelihood(back, c, p))
    assert meta["versions"]["jax"] == jax.__version__


def test_bad_checkpoints_are_refused(fitted, tmp_path):
    ck = checkpoint.save(tmp_path / "ck", {"grasp": fitted}, "hook", SPEC)
    with pytest.raises(CheckpointError, match="mechanism 'hook', not 'lever'"):
        checkpoint.load(ck, "lever")
    with pytest.raises(CheckpointError, match="feature spec"):
        checkpoint.load(ck, "hook", {**SPEC, "version": 2})
    with pytest.raises(CheckpointError, match="no checkpoint"):
        checkpoint.load(tmp_path / "missing")
    blob = bytearray((ck / "weights.msgpack").read_bytes())
    blob[len(blob) // 2] ^= 0xFF
    (ck / "weights.msgpack").write_bytes(bytes(blob))
    with pytest.raises(CheckpointError, match="corrupted"):
        checkpoint.load(ck)
    (ck / "meta.json").write_text("{not json")
    with pytest.raises(CheckpointError, match="corrupted"):
        checkpoint.load(ck)
    (ck / "meta.json").write_text(json.dumps({"format_version": 99}))
    with pytest.raises(CheckpointError, match="format version 99"):
        checkpoint.load(ck)


def test_a_shipped_checkpoint_with_a_changed_meta_is_refused(tmp_path):
    """load_mechanism checks the mechanism it was asked for, and that every model fits the
    feature spec the checkpoint records: the edge's contact model is 13 wide (spec version 2),
    so a meta claiming version 1 (12-wide contacts) must be refused, not sampled from."""
    import shutil

    from learn.train import default_checkpoint, load_mechanism

    ck = tmp_path / "edge"
    shutil.copytree(default_checkpoint("edge"), ck)
    with pytest.raises(CheckpointError, match="mechanism 'edge', not 'hook'"):
        load_mechanism(ck, "hook")
    with pytest.raises(ConfigError, match="temperature must be positive"):
        load_mechanism(ck, "edge", temperature=0.0)
    _, samplers = load_mechanism(ck, "edge", temperature=0.5)
    assert {s.temperature for table in samplers.values() for s in table.values()} == {0.5}
    meta = json.loads((ck / "meta.json").read_text())
    meta["feature_spec"] = {**meta["feature_spec"], "version": 1,
                            "param_dim": {**meta["feature_spec"]["param_dim"], "contact": 12}}
    (ck / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="does not fit the checkpoint's feature spec "
                                              "version 1"):
        load_mechanism(ck, "edge")


def test_training_refuses_bad_data():
    with pytest.raises(ConfigError, match="at least 10"):
        fit(np.zeros((3, 1)), np.zeros((3, 2)), mdn.MDNConfig(1, 2))
    with pytest.raises(ConfigError, match="expects"):
        fit(np.zeros((30, 2)), np.zeros((30, 2)), mdn.MDNConfig(1, 2))
    with pytest.raises(ConfigError, match="components"):
        mdn.MDNConfig(1, 2, components=0)


@pytest.mark.parametrize("mechanism, schemas", [
    ("hook", ["grasp", "move-with-contact", "place", "grasp"]), ("edge", ["push", "grasp"]),
    ("lever", ["grasp", "place", "grasp"]),
    ("poke", ["grasp", "move-with-contact", "place", "grasp"]),
    ("center_of_mass", ["grasp", "place"]),
    ("slope_blocker", ["grasp", "place", "grasp", "place"])])
def test_shipped_checkpoints_have_a_learned_sampler_for_every_step(mechanism, schemas):
    """Every step has a model fit on goal-reaching samples: a retrain that loses a step's
    model (self-play can keep too few successes of a hard step, such as the hook's pull or the
    edge's grasp), or fits one on step successes (where winners fall below
    learn.train.MIN_WINNERS), fails here. A step plans with its
    model unless the checkpoint's evaluation on validation seeds put it back on the generic
    sampler (learn.evaluate.select_steps), which meta.json then records."""
    from learn.train import default_checkpoint, load_mechanism

    macro, samplers = load_mechanism(default_checkpoint(mechanism), mechanism)
    assert [step.schema for step in macro.steps] == schemas
    meta = json.loads((default_checkpoint(mechanism) / "meta.json").read_text())
    fit_on = {key: m["trained_on"] for key, m in meta["metrics"].items()}
    assert len(fit_on) == len(schemas) and set(fit_on.values()) == {"winners"}, fit_on
    generic = meta.get("evaluation", {}).get("generic_steps", [])
    assert len(generic) < len(schemas)
    for k, step in enumerate(macro.steps):
        name = f"learned:{mechanism}/{k}"
        assert name in samplers
        want = [] if k in generic else [name]
        assert list(dict(step.samplers).values()) == want, (k, step.samplers)


def test_a_checkpoint_says_which_objects_its_samplers_saw():
    from learn.train import default_checkpoint, load_mechanism, trained_objects

    # the named tools and a procedural family
    meta = json.loads((default_checkpoint("hook") / "meta.json").read_text())
    assert trained_objects(meta) == {"?l_stick": {"l_stick", "hammer", "hook_tool"},
                                     "?table": {"table"}}
    # named no objects: all of the environment's; the support is the scene's own
    meta = json.loads((default_checkpoint("edge") / "meta.json").read_text())
    assert trained_objects(meta) == {"?plate": {"plate", "calculator", "caliper", "document"},
                                     "?table": {"table"}}
    # the named objects and a procedural family, one shape per seed
    meta = json.loads((default_checkpoint("center_of_mass") / "meta.json").read_text())
    assert trained_objects(meta) == {"?plate": {"plate", "calculator", "document",
                                                "flat_object"}, "?block": {"block"}}
    assert len(meta["trained_shapes"]["?plate"]) == 3 + len(meta["selfplay"]["procedural_seeds"])
    assert trained_objects({"mechanism": "hook"}) == {}  # a meta that does not say
    _, samplers = load_mechanism(default_checkpoint("hook"), "hook")
    pull = samplers["learned:hook/1"][SlotKind.CONTACT]
    # (tool, target, table)
    assert pull.trained_on == ({"l_stick", "hammer", "hook_tool"}, None, {"table"})
