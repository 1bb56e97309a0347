"""The held-out object suites of ``benchmarks/novel_objects.py`` are what the benchmark says:
at least five objects a task, each loading in that task's varying role, none of them an object
that training draws by name or from a family."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import envs
from envs.objects import PROCEDURAL

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:  # benchmarks/ is not an installed package
    sys.path.insert(0, str(REPO))

from benchmarks import novel_objects  # noqa: E402

TASKS = [*envs.ALL, *novel_objects.COMPOSITE_SUITE]
TRAINING_NAMES = {v for t in envs.TASKS for v in envs.variants(t)} | set(PROCEDURAL)


@pytest.mark.parametrize("task", TASKS)
def test_each_task_has_five_held_out_objects_that_load_in_its_role(task):
    files = novel_objects.suite(task)
    assert len(files) >= 5, [f.name for f in files]
    for f in files:
        problem = envs.make(task, str(f), 2000)
        assert problem.variant not in TRAINING_NAMES, (f.name, problem.variant)
        assert problem.variant in problem.scene.object_names, (f.name, problem.scene.object_names)


def test_edge_lever_weights_are_flat_and_fit_between_the_guides():
    """edge_lever's weight is pushed over the table's edge to be grasped, then laid between
    the board's guides: the edge's own suite (19-31 cm across) does not fit there."""
    from envs.lever import GUIDE_GAP, _min_width, is_flat
    from envs.objects import BOARD_HALF

    gap = 2 * (BOARD_HALF[1] + GUIDE_GAP)
    for f in novel_objects.suite("edge_lever"):
        problem = envs.make("edge_lever", str(f), 2000)
        shape = problem.scene.shape(problem.variant)
        xy = np.concatenate([m.vertices[:, :2] for m in shape.meshes])
        assert is_flat(shape), f.name
        assert _min_width(xy) < gap - 0.02, (f.name, _min_width(xy), gap)
        assert shape.mass >= 0.15, (f.name, shape.mass)  # the named weights' mass tips the board
