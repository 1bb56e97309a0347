"""Evaluating a checkpoint on validation seeds, and choosing per step between its learned
sampler and the generic one (learn.evaluate)."""

import json
import shutil

import pytest

from learn import evaluate
from learn.train import default_checkpoint, load_mechanism
from mjx_tamp.errors import CheckpointError, ConfigError
from mjx_tamp.symbolic import Macro, SlotKind, Step


def _macro() -> Macro:
    return Macro("m", (("?a", "movable"),), tuple(
        Step(schema, ("?a",), ((slot, f"learned:m/{k}"),))
        for k, (schema, slot) in enumerate([("grasp", SlotKind.GRASP),
                                            ("place", SlotKind.PLACEMENT),
                                            ("grasp", SlotKind.GRASP)])))


def test_a_step_goes_generic_only_where_that_spends_fewer_samples_and_solves_as_many():
    """Step 0 on the generic sampler cuts the median from 40 to 30: kept. Step 1 then gives
    29, less than the 10% gain asked: learned. Step 2 gives 20 but loses an instance:
    learned."""
    by_generic = {(): (0, 40), (0,): (0, 30), (0, 1): (0, 29), (0, 2): (1, 20)}
    seen = []

    def evaluate_macro(macro, label):
        generic = tuple(k for k, s in enumerate(macro.steps) if not s.samplers)
        seen.append(generic)
        failed, median = by_generic[generic]
        return ([{"success": True, "samples": median}] * 3
                + [{"success": False, "samples": 5}] * failed)

    chosen, report = evaluate.select_steps(evaluate_macro, _macro(), budget=2000,
                                           log=lambda _: None)
    assert seen == [(), (0,), (0, 1), (0, 2)]
    assert report["generic_steps"] == [0]
    assert [bool(s.samplers) for s in chosen.steps] == [False, True, True]
    assert chosen.steps[1:] == _macro().steps[1:]
    assert [t.get("kept") for t in report["tried"]] == [None, True, False, False]

    seen.clear()  # a step the checkpoint already leaves generic is not tried again
    by_generic.update({(1,): (0, 40), (0, 1): (0, 30), (0, 1, 2): (0, 35)})
    chosen, _ = evaluate.select_steps(evaluate_macro, evaluate.with_generic(_macro(), [1]),
                                      budget=2000, log=lambda _: None)
    assert seen == [(1,), (0, 1), (0, 1, 2)]
    assert [bool(s.samplers) for s in chosen.steps] == [False, False, True]


def test_the_objects_evaluated_are_the_named_ones_trained_on():
    named = ["plate", "calculator", "caliper", "document"]
    assert evaluate.evaluated_objects({"selfplay": {"objects": []}}, "edge") == tuple(named)
    assert evaluate.evaluated_objects({"selfplay": {"objects": ["document", "random_flat"]}},
                                      "edge") == ("document",)
    assert evaluate.evaluated_objects({"selfplay": {"objects": ["random_flat"]}},
                                      "edge") == tuple(named)


def test_an_unsolved_instance_counts_as_the_whole_budget():
    runs = [{"success": True, "samples": 10}, {"success": False, "samples": 3},
            {"success": False, "samples": 7}]
    assert evaluate.cost(runs, budget=2000) == (2, 2000.0)


def test_the_median_over_every_instance_is_bounded_by_what_the_unsolved_spent():
    """Solved 10, 20, 30 and unsolved after 700 and 800: the middle one is 30 whether the
    unsolved would have needed just what they spent or never finished. Over the solved alone
    it would be 20, which flatters a sampler that fails the hard instances. With half of them
    unsolved the median could be anything from the lower bound up."""
    runs = [{"success": True, "samples": n} for n in (10, 20, 30)] + [
        {"success": False, "samples": n} for n in (700, 800)]
    assert evaluate.median_bounds(runs) == (30.0, 30.0)
    half = runs[:2] + runs[3:]
    assert evaluate.median_bounds(half) == (360.0, None)
    learned = [{"success": True, "samples": n} for n in (2, 3, 4, 5, 6)]
    assert evaluate.fewer_at_least(runs, learned) == 7.5
    assert evaluate.fewer_at_least(half, learned[:4]) == 102.86  # 360 over 3.5
    assert evaluate.fewer_at_least(learned[:4], half) is None
    with pytest.raises(ValueError, match="5 baseline runs against 4"):
        evaluate.fewer_at_least(runs, learned[:4])


def test_the_ratio_comes_with_a_paired_bootstrap_interval():
    generic = [{"success": True, "samples": n} for n in (500, 700, 800, 900, 1500, 3000)]
    learned = [{"success": True, "samples": n} for n in (30, 60, 40, 90, 2000, 50)]
    point = evaluate.fewer_at_least(generic, learned)  # 850 over 55
    low, high = evaluate.ratio_interval(generic, learned)
    assert low < point < high
    assert evaluate.ratio_interval(generic, learned) == [low, high]  # seeded
    assert evaluate.against_generic(generic, learned)["fewer_interval_90"] == [low, high]
    # the instances are drawn with both of their runs: where every learned run needs a tenth
    # of its generic one, every draw says 10 (unpaired draws would scatter)
    tenth = [{"success": True, "samples": r["samples"] / 10} for r in generic]
    assert evaluate.ratio_interval(generic, tenth) == [10.0, 10.0]
    # half the learned unsolved: draws with an unsolved median count as 0
    unsolved = [dict(r, success=i % 2 == 0) for i, r in enumerate(learned)]
    assert evaluate.ratio_interval(generic, unsolved)[0] == 0.0
    assert evaluate.ratio_interval(generic[:4], learned[:4]) is None
    with pytest.raises(ValueError, match="6 baseline runs against 5"):
        evaluate.ratio_interval(generic, learned[:5])
    with pytest.raises(ConfigError, match="confidence in"):
        evaluate.ratio_interval(generic, learned, confidence=90)


def test_the_floor_is_what_a_solve_spends_when_every_rollout_succeeds():
    """Where a precise sampler's median sits: for 2 steps (center_of_mass), 16 at 8
    particles (each step's first round of 8 holds the 2 survivors a step needs), 4 at a first
    batch of 1 (rounds of 1 and 2 for the first step, 1 for the last), 2 at a first batch of 1
    and 1 survivor; for 4 steps (slope_blocker) at a first batch of 2 and 2 survivors, 2 a
    step."""
    assert evaluate.floor_samples(2, 8) == 16
    assert evaluate.floor_samples(2, 8, first_batch=1) == 4
    assert evaluate.floor_samples(2, 8, first_batch=1, survivors=1) == 2
    assert evaluate.floor_samples(4, 8, first_batch=2, survivors=2) == 8
    assert evaluate.floor_samples(3, 32, first_batch=2) == 2 * (2 + 4 + 8) + 2  # 8 survivors
    assert evaluate.floor_samples(1, 8) == 8
    generic = [{"success": s, "samples": n} for s, n in ((True, 20), (True, 40), (False, 90))]
    assert evaluate.against_floor(generic, 2, 8, None, None) == {"floor_samples": 16,
                                                                  "fewer_at_floor": 2.5}
    with pytest.raises(ValueError, match="positive"):
        evaluate.floor_samples(0, 8)


@pytest.mark.slow
def test_an_evaluation_is_written_beside_the_same_weights(tmp_path):
    """The shipped center_of_mass on one validation seed per object: every instance solved,
    the report in the copy's meta.json, the weights and the macro unchanged."""
    src = default_checkpoint("center_of_mass")
    out = tmp_path / "ck"
    report = evaluate.evaluate_checkpoint(src, "center_of_mass", seeds=1, out=out,
                                          log=lambda _: None)
    assert report["objects"] == ["plate", "calculator", "document"]
    assert report["seeds"] == [evaluate.EVAL_SEEDS]
    assert report["tried"][0]["failed"] == 0 and report["tried"][0]["median"] < 2000
    assert report["generic_steps"] == []
    assert (out / "weights.msgpack").read_bytes() == (src / "weights.msgpack").read_bytes()
    assert json.loads((out / "meta.json").read_text())["evaluation"] == report
    assert load_mechanism(out, "center_of_mass")[0] == load_mechanism(src, "center_of_mass")[0]


def test_a_meta_of_other_weights_is_not_written(tmp_path):
    ck = tmp_path / "ck"
    shutil.copytree(default_checkpoint("lever"), ck)
    meta = json.loads((ck / "meta.json").read_text())
    meta["weights_sha256"] = "0" * 64
    with pytest.raises(CheckpointError, match="other weights"):
        evaluate.checkpoint.write_meta(ck, meta)


def test_bad_evaluation_settings_are_refused(capsys):
    from learn import train

    assert train.main(["--mechanism", "lever", "--select-steps", "--eval-seeds", "0"]) == 2
    assert "--eval-seeds must be >= 1" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        evaluate.main(["--mechanism", "lever", "--select"])
    assert "--select needs --out" in capsys.readouterr().err
