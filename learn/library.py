"""The mechanisms a task plans with: the reference macro of a mechanism environment, or, for a
composite task, every mechanism induced from its single demonstration, with generic samplers or
with the learned samplers of the shipped checkpoints."""

from __future__ import annotations

import functools

import envs
from envs.macros import reference_macro
from learn.induction import induce
from learn.train import DEMOS, default_checkpoint, demo_problem, load_mechanism
from mjx_tamp.errors import CheckpointError
from mjx_tamp.sim.recording import Recording
from mjx_tamp.symbolic import Macro


@functools.cache
def induced_macro(mechanism: str) -> Macro:
    """The macro induced from ``envs/demos/<mechanism>.npz``."""
    rec = Recording.load(DEMOS / f"{mechanism}.npz")
    return induce(mechanism, demo_problem(rec).scene, rec)


def mechanism_macros(task: str, learned: bool = False, candidates: int = 8,
                     checkpoints: dict[str, str] | None = None, use_scorers: bool = True
                     ) -> tuple[list[Macro], dict]:
    """(macros, learned samplers) to plan ``task`` with.

    A mechanism environment gets its own mechanism (the hand-written reference macro, or its
    checkpoint's macro with learned samplers); a composite task gets all six mechanisms, as
    induced from their demonstrations or from their checkpoints, so that the skeleton search
    has to find the composition itself.
    """
    names = envs.ALL if task in envs.COMPOSITES else (task,)
    macros, samplers = [], {}
    for name in names:
        if learned:
            path = (checkpoints or {}).get(name) or default_checkpoint(name)
            try:
                macro, s = load_mechanism(path, name, candidates, use_scorers=use_scorers)
            except CheckpointError as exc:
                raise CheckpointError(f"{exc} (train it with `mjx-tamp learn {name}`)") from exc
            macros.append(macro)
            samplers.update(s)
        elif task in envs.COMPOSITES:
            macros.append(induced_macro(name))
        else:
            macros.append(reference_macro(name))
    return macros, samplers
