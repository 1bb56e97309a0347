"""The command line: listing, rendering, errors, the demo's PNGs, solving several seeds."""

import json

import numpy as np
import pytest
from PIL import Image

import envs
from mjx_tamp.cli import main, parse_seeds
from mjx_tamp.errors import MjxTampError
from mjx_tamp.planner import Failure, OpStats, PlanResult


def test_envs_lists_every_environment(capsys):
    assert main(["envs", "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert tuple(listed) == envs.TASKS
    assert listed["edge_lever"]["mechanisms"] == ["edge", "lever"]
    assert listed["hook"]["variants"] == ["l_stick", "ladle", "hammer", "spoon", "caliper"]


def test_render_writes_a_png_of_the_scene(tmp_path):
    out = tmp_path / "hook.png"
    assert main(["render", "hook", "--obj", "ladle", "--seed", "1", "--out", str(out),
                 "--width", "320", "--height", "240"]) == 0
    img = np.asarray(Image.open(out))
    assert img.shape == (240, 320, 3)
    assert img.std() > 10  # a lit scene, not a blank frame
    assert main(["render", "hook", "--out", str(tmp_path / "scenes"), "--width", "64",
                 "--height", "48"]) == 0  # a folder: the PNG gets its default name in it
    assert Image.open(tmp_path / "scenes" / "hook_l_stick_s0.png").size == (64, 48)


@pytest.mark.parametrize("argv, message", [
    (["render", "nope"], "allowed: center_of_mass, edge, edge_lever, hook, hook_center_of_mass"),
    (["render", "hook", "--obj", "teapot"],
     "allowed: caliper, hammer, hook_tool, l_stick, ladle, spoon"),
    (["render", "hook", "--seed", "-1"], "non-negative integer"),
    (["render", "hook", "--out", "scene.jpg"], "--out must end in .png or name a folder"),
    (["solve", "hook", "--particles", "8", "--first-batch", "16"],
     "first_batch must be unset or an integer in [1, particles=8]"),
    (["solve", "hook", "--particles", "8", "--survivors", "0"],
     "survivors must be unset or an integer in [1, particles=8]"),
])
def test_bad_input_is_a_clear_error(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_demo_writes_one_png_per_environment(tmp_path):
    assert main(["demo", "--out", str(tmp_path), "--scenes", "--task", "none"]) == 0
    record = json.loads((tmp_path / "demo.json").read_text())
    assert [r["env"] for r in record] == list(envs.ALL)
    for name in envs.ALL:
        assert (tmp_path / f"{name}.png").stat().st_size > 10_000


def test_seed_specs_are_parsed_and_bad_ones_refused():
    assert parse_seeds("0-3,5,2") == [0, 1, 2, 3, 5]
    assert parse_seeds("7") == [7]
    for bad in ("a-b", "3-1", "-2"):
        with pytest.raises(MjxTampError, match="--seeds"):
            parse_seeds(bad)


def test_the_step_that_stopped_most_tries_is_named():
    def stats(op, survived):
        return OpStats(op, "generic", survived=survived)

    a, b = ["hook(l_stick, target, table)"], ["push(target, table)"]
    result = PlanResult(False, Failure.TIMEOUT, "time limit reached", [], [], None,
                        [[stats("grasp(l_stick)", 3), stats("place(l_stick, table)", 0)],
                         [stats("push(target, table)", 0)],
                         [stats("grasp(l_stick)", 2), stats("place(l_stick, table)", 0)]],
                        [a, b, a], {}, 0, 1.0)
    assert result.blocking_step() == ("place(l_stick, table)", 2, a)
    assert result.to_json()["blocking_step"]["tries"] == 2


@pytest.mark.slow
def test_solving_several_seeds_in_one_process_writes_a_result_each(tmp_path, capsys):
    assert main(["solve", "center_of_mass", "--sampler", "learned", "--seeds", "7-8",
                 "--backend", "mujoco", "--out", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    assert "2 of 2 solved" in printed
    for seed in (7, 8):
        d = tmp_path / f"center_of_mass_plate_s{seed}"
        record = json.loads((d / "plan.json").read_text())
        assert record["validation"]["goal_reached"] and record["seed"] == seed
        assert record["config"]["first_batch"] == 2  # the learned sampler's defaults
        assert record["render_s"] > 0 and record["timings"]["physics_s"] > 0
        strip = np.asarray(Image.open(d / "plan.png"))
        width = strip.shape[1] // 3  # start and two steps
        assert strip[2:12, 2:40].mean() < 60  # each key frame's caption sits on a dark band
        assert strip[2:12, width + 2:width + 40].mean() < 60
        assert Image.open(d / "plan.gif").n_frames > 10
