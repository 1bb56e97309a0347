"""Self-play: instance files with each rolled-out sample's outcome, more than one solution per
instance, resumable collection, and a refinement round with the learned samplers."""

from __future__ import annotations

import dataclasses
import json

import jax
import numpy as np
import pytest

from learn import checkpoint, selfplay
from learn.induction import induce
from learn.train import (
    DEMOS,
    LearnConfig,
    add_scorers,
    default_checkpoint,
    demo_problem,
    load_mechanism,
    main,
    merge_rounds,
    train_mechanism,
)
from learn.training import TrainConfig
from mjx_tamp.errors import CheckpointError, ConfigError
from mjx_tamp.sim.recording import Recording

MECHANISM = "center_of_mass"  # two steps, solved within a few dozen samples


def test_self_play_goes_on_after_a_success_and_resumes(tmp_path):
    rec = Recording.load(DEMOS / f"{MECHANISM}.npz")
    demo = demo_problem(rec)
    macro = induce(MECHANISM, demo.scene, rec)
    base = selfplay.SelfPlayConfig()
    cfg = dataclasses.replace(base, seeds=(100,), objects=("plate",), solutions=2,
                              planner=dataclasses.replace(base.planner, particles=8,
                                                          budget=400))
    (path,) = selfplay.collect(MECHANISM, macro, demo.roles, tmp_path, cfg)
    with np.load(path) as z:
        head = json.loads(str(z["header"]))
        arrays = {k: z[k] for k in z.files if k != "header"}
    assert head["solutions"] == 2 and head["solved"], head
    for k in head["slots"]:
        ok, win = arrays[f"ok{k}"], arrays[f"win{k}"]
        assert len(ok) == len(arrays[f"ctx{k}"]) == len(arrays[f"par{k}"])
        assert not (win & ~ok).any(), "a winner whose own step failed"
        # each solution is a fresh attempt with its own samples at every step
        assert win.sum() >= 2, f"step {k}: {win.sum()} winners from two solutions"
    data = selfplay.load([path, path])
    assert set(data) == {int(k) for k in head["slots"]}
    for k, d in data.items():  # each row knows its instance file
        n = len(arrays[f"ok{k}"])
        np.testing.assert_array_equal(d["inst"], np.repeat([0, 1], n))
    mtime = path.stat().st_mtime_ns
    assert selfplay.collect(MECHANISM, macro, demo.roles, tmp_path, cfg) == [path]
    assert path.stat().st_mtime_ns == mtime, "an instance on disk was collected again"
    # scorers refit on this dataset keep the shipped networks, bit for bit
    ck = add_scorers(MECHANISM, default_checkpoint(MECHANISM), tmp_path / "ck",
                     LearnConfig(selfplay=cfg), data_dir=tmp_path, log=lambda *_: None)
    assert path.stat().st_mtime_ns == mtime, "the dataset on disk was collected again"
    base, _, _ = checkpoint.load_with_scorers(default_checkpoint(MECHANISM), MECHANISM)
    models, scorers, meta = checkpoint.load_with_scorers(ck, MECHANISM)
    assert meta["scorers_from"]["selfplay"]["seeds"] == [100]
    assert set(scorers) <= set(models)  # 2 solutions: too few winners to fit any
    for key in base:
        for a, b in zip(jax.tree_util.tree_leaves(base[key].params),
                        jax.tree_util.tree_leaves(models[key].params), strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    with pytest.raises(CheckpointError, match="not 'center_of_mass'"):
        add_scorers(MECHANISM, default_checkpoint("lever"), tmp_path / "bad",
                    LearnConfig(selfplay=cfg), data_dir=tmp_path, log=lambda *_: None)
    # the same directory under other settings is refused, not silently reused
    other = dataclasses.replace(cfg, solutions=3)
    with pytest.raises(ConfigError, match="solutions differ"):
        selfplay.collect(MECHANISM, macro, demo.roles, tmp_path, other)
    (tmp_path / selfplay.MANIFEST).unlink()
    with pytest.raises(ConfigError, match="no selfplay.json"):
        selfplay.collect(MECHANISM, macro, demo.roles, tmp_path, cfg)


@pytest.mark.parametrize("field, value, match", [("seeds", (), "at least one seed"),
                                                 ("max_attempts", 0, "at least one attempt")])
def test_self_play_settings_that_collect_nothing_are_refused(field, value, match):
    with pytest.raises(ConfigError, match=match):
        dataclasses.replace(selfplay.SelfPlayConfig(), **{field: value})


@pytest.mark.parametrize("argv, match", [
    (["--attempts", "0"], "at least one attempt"),
    (["--refine-seeds", "-1"], "--refine-seeds must be >= 0"),
    (["--refine-seeds", "2", "--refine-solutions", "0"], "--refine-solutions >= 1"),
    (["--refine-seeds", "2", "--scorers-for", "x"], "use one or the other")])
def test_the_training_script_refuses_bad_settings_with_a_message(capsys, argv, match):
    assert main(["--mechanism", "hook", *argv]) == 2
    assert match in capsys.readouterr().err


def test_procedural_objects_take_their_own_seeds_and_only_when_named():
    base = selfplay.SelfPlayConfig(seeds=(100, 101))
    assert selfplay.instances("edge", base) == [
        (o, s) for o in ("plate", "calculator", "caliper", "document") for s in (100, 101)]
    cfg = dataclasses.replace(base, objects=("plate", "random_flat"),
                              procedural_seeds=(100, 101, 102, 103))
    assert selfplay.instances("edge", cfg) == [
        ("plate", 100), ("plate", 101), *[("random_flat", s) for s in range(100, 104)]]
    same = dataclasses.replace(cfg, procedural_seeds=())
    assert selfplay.instances("edge", same)[-1] == ("random_flat", 101)


def test_rounds_merge_with_the_refinement_numbered_after_the_first():
    def rows(n, inst, slot="grasp"):
        return {"slot": slot, "ctx": np.zeros((n, 2)), "par": np.zeros((n, 3)),
                "ok": np.ones(n, bool), "win": np.arange(n) % 2 == 0, "inst": np.asarray(inst)}

    merged = merge_rounds({0: rows(3, [0, 1, 1])}, {0: rows(2, [0, 1]), 1: rows(1, [0])})
    np.testing.assert_array_equal(merged[0]["inst"], [0, 1, 1, 2, 3])
    np.testing.assert_array_equal(merged[0]["round"], [0, 0, 0, 1, 1])
    np.testing.assert_array_equal(merged[0]["win"], [True, False, True, True, False])
    assert merged[0]["ctx"].shape == (5, 2) and merged[1]["inst"].tolist() == [2]
    with pytest.raises(ConfigError, match="disagree on step 0"):
        merge_rounds({0: rows(1, [0])}, {0: rows(1, [0], slot="placement")})


@pytest.mark.slow
def test_a_refinement_round_draws_from_the_learned_samplers_and_refits_on_both(tmp_path):
    """Round 1 (generic) fits the samplers, round 2 draws from them: its placements succeed
    more often than round 1's, every step is refit on both rounds, and the round-2 data is
    tied to the weights that drew it."""
    base = selfplay.SelfPlayConfig()
    small = dataclasses.replace(base.planner, particles=8, budget=400)
    first = dataclasses.replace(base, seeds=(100, 101), objects=("plate",), solutions=3,
                                planner=small)
    refine = dataclasses.replace(first, seeds=(102,))
    cfg = LearnConfig(selfplay=first, refine=refine, scorers=False,
                      train=TrainConfig(epochs=30, patience=10))
    ck = train_mechanism(MECHANISM, tmp_path / "ck", cfg, data_dir=tmp_path / "sp",
                         log=lambda *_: None)
    _, _, meta = checkpoint.load_with_scorers(ck, MECHANISM)
    spec = json.loads((tmp_path / "sp" / "refine" / selfplay.MANIFEST).read_text())
    assert meta["refine"]["seeds"] == [102]
    assert spec["samplers_from"] == meta["refine"]["samplers_from"] != meta["weights_sha256"]
    assert {"refine_selfplay_s", "refine_training_s"} <= set(meta["timing"])
    first_rows = selfplay.load(sorted((tmp_path / "sp").glob("*.npz")))
    second = selfplay.load(sorted((tmp_path / "sp" / "refine").glob("*.npz")))
    for key, m in meta["metrics"].items():
        k = int(key.split(":")[0])
        assert m["n_samples"] == len(first_rows[k]["ok"]) + len(second[k]["ok"])
        assert m["n_winners_refine"] == int(second[k]["win"].sum())
    place = [k for k, d in second.items() if d["slot"] == "placement"][0]
    assert second[place]["ok"].mean() > first_rows[place]["ok"].mean(), (
        second[place]["ok"].mean(), first_rows[place]["ok"].mean())
    # round-2 data drawn by other samplers is never reused
    macro, samplers = load_mechanism(ck, MECHANISM)
    roles = demo_problem(Recording.load(DEMOS / f"{MECHANISM}.npz")).roles
    with pytest.raises(ConfigError, match="samplers_from differ"):
        selfplay.collect(MECHANISM, macro, roles, tmp_path / "sp" / "refine", refine,
                         samplers=samplers, samplers_from="0" * 64)
    with pytest.raises(ConfigError, match="needs samplers_from"):
        selfplay.collect(MECHANISM, macro, roles, tmp_path / "other", refine, samplers=samplers)
    # a first round may draw from a checkpoint's samplers instead (training over a family)
    cfg = LearnConfig(selfplay=refine, scorers=False, train=TrainConfig(epochs=30, patience=10),
                      samplers_from=ck)
    ck2 = train_mechanism(MECHANISM, tmp_path / "ck2", cfg, data_dir=tmp_path / "sp2",
                          log=lambda *_: None)
    drawn = json.loads((tmp_path / "sp2" / selfplay.MANIFEST).read_text())["samplers_from"]
    assert drawn == checkpoint.read_meta(ck2)["selfplay"]["samplers_from"] == meta["weights_sha256"]
    third = selfplay.load(sorted((tmp_path / "sp2").glob("*.npz")))
    assert third[place]["ok"].mean() > first_rows[place]["ok"].mean(), third[place]["ok"].mean()
