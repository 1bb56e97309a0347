"""mjx-tamp probe: every rolled-out candidate of the probed steps gets an outcome."""

import json

import numpy as np
import pytest
from PIL import Image

from mjx_tamp.cli import main

SMALL = ["--particles", "8", "--draw", "32", "--rollouts", "8", "--backend", "mujoco"]


def _record(out):
    return json.loads((out / "probe.json").read_text())


def test_probe_counts_every_rollout_and_films_them(tmp_path, capsys):
    out = tmp_path / "stick"
    assert main(["probe", "poke", "--steps", "grasp(wooden_stick)", "--show", "2",
                 "--out", str(out), *SMALL]) == 0
    step = _record(out)["probes"][0]
    assert step["op"] == "grasp(wooden_stick)" and step["object"] == "wooden_stick"
    assert 0 < step["rolled_out"] <= 8
    assert step["rolled_out"] == len(step["samples"]) == sum(step["outcomes"].values())
    assert step["survived"] == step["outcomes"].get("survived", 0) >= 1
    assert step["drawn"] == 8 * 32
    # a kept grasp lifts the stick; each sample keeps its grasp pose (7 numbers)
    assert all(len(s["values"]["grasp"]) == 7 for s in step["samples"])
    assert any(s["moved_m"] > 0.05 for s in step["samples"] if s["outcome"] == "survived")
    assert Image.open(out / "probe.png").size == (6 * 240, 2 * 180)
    assert "survived" in capsys.readouterr().out


def test_probe_of_a_step_nothing_passes_says_so(tmp_path):
    """The cube in the tunnel has no grasp the fingers fit (an environment fact): nothing is
    rolled out, the exit code says the steps did not go through, the JSON says where."""
    out = tmp_path / "cube"
    assert main(["probe", "poke", "--steps", "grasp(target)", "--show", "0", "--out", str(out),
                 *SMALL]) == 1
    step = _record(out)["probes"][0]
    assert step["rolled_out"] == 0 and step["survived"] == 0
    assert not (out / "probe.png").exists()


@pytest.mark.parametrize("steps, message", [
    ("grab(wooden_stick)", "unknown basis operator 'grab'; allowed: grasp, move-with-contact"),
    ("grasp(teapot)", "unknown body 'teapot'; allowed:"),
    ("place(wooden_stick)", "place takes 2 arguments (?o, ?s), got 1"),
    ("grasp wooden_stick", "steps must read like"),
])
def test_probe_bad_steps_are_clear_errors(steps, message, capsys):
    assert main(["probe", "poke", "--steps", steps]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_probe_of_a_learned_skeleton_runs_its_steps_with_their_samplers(tmp_path):
    """A skeleton as the solver prints it expands to its macro's basis steps, each probed with
    the learned sampler the macro names for it."""
    out = tmp_path / "poke"
    code = main(["probe", "poke", "--skeleton", "poke[:3](wooden_stick, target, table)",
                 "--sampler", "learned", "--show", "0", "--out", str(out), *SMALL])
    rec = _record(out)
    assert rec["steps"] == ["grasp(wooden_stick)", "move-with-contact(wooden_stick, target, table)",
                            "place(wooden_stick, table)"]
    probes = rec["probes"]
    assert [p["sampler"] for p in probes] == [f"learned:poke/{k}" for k in range(len(probes))]
    assert probes[0]["survived"] >= 1 and code == (0 if len(probes) == 3
                                                   and probes[-1]["survived"] else 1)


@pytest.mark.parametrize("args, message", [
    (["--skeleton", "grab(wooden_stick)"], "unknown operator 'grab'; allowed: grasp, "
                                           "move-with-contact, place, poke, poke[1:], poke[:3]"),
    (["--skeleton", "poke(wooden_stick, target)"],
     "poke(wooden_stick, target) is not an operator of this scene: poke takes (?tool - movable, "
     "?target - movable, ?support - support) (movable: wooden_stick, target; support:"),
    (["--skeleton", "poke[:3](wooden_stick, target, table) place(target, table)"],
     "a skeleton must read like"),
    (["--steps", "grasp(target)", "--sampler", "learned"], "--sampler learned needs --skeleton"),
])
def test_probe_bad_skeletons_are_clear_errors(args, message, capsys):
    assert main(["probe", "poke", *args]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_a_film_is_framed_on_the_table_not_on_an_object_fallen_through_the_floor():
    from mjx_tamp.probe import film_framing

    start = np.array([0.55, 0.25, 0.03])
    # the cube carried to the slope, slid off it, off the table, and fell on below the floor
    where = np.array([start, [0.3, 0.4, 0.1], [0.12, 0.55, -0.6], [0.1, 0.6, -6.0],
                      [np.nan, 0.0, 0.0]])
    look, distance = film_framing(where, start)
    np.testing.assert_allclose(look, [0.335, 0.4, -0.25])
    assert 0.8 <= distance <= 2.0
    look, _ = film_framing(where[3:], start)  # nothing usable: the object's start
    np.testing.assert_allclose(look, start)
