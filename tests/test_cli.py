"""The command line: listing, rendering, errors and the demo's PNGs."""

import json

import numpy as np
import pytest
from PIL import Image

import envs
from mjx_tamp.cli import main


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


@pytest.mark.parametrize("argv, message", [
    (["render", "nope"], "allowed: center_of_mass, edge, edge_lever, hook, hook_center_of_mass"),
    (["render", "hook", "--obj", "teapot"], "allowed: caliper, hammer, l_stick, ladle, spoon"),
    (["render", "hook", "--seed", "-1"], "non-negative integer"),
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
    assert main(["demo", "--out", str(tmp_path), "--env", "none"]) == 0
    record = json.loads((tmp_path / "demo.json").read_text())
    assert [r["env"] for r in record] == list(envs.ALL)
    for name in envs.ALL:
        assert (tmp_path / f"{name}.png").stat().st_size > 10_000
