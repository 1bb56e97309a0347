"""Bilevel search (Algorithm 2 of the seed), batched: skeletons x particle-based continuous search.

The discrete level enumerates skeletons over basis operators and mechanism macros, shortest
first (:func:`mjx_tamp.symbolic.skeletons`), one per sequence of basis steps: operators that
expand to the same steps with other samplers are its variants (:func:`sampler_variants`); a
try of a skeleton that failed at its last step is followed by one with the same variant, any
other by the best of the others (:func:`next_variant`).
For each skeleton, the continuous level keeps N particles (states). Per basis operator (a macro
contributes its steps, with the samplers its steps name): the operator's samplers draw
candidates for every particle, the cheap checks drop those without IK solutions or a
collision-free approach (:mod:`mjx_tamp.actions`), the rest are simulated in one batched
rollout, and the particles whose settled state shows the operator's effects (its add effects,
the gripper state it predicts, a moved target for move-with-contact, and, with the hand empty,
no object left touching the hand, which might be propping it up) go on, resampled back to N. The
first particle whose final state satisfies the goal is the plan.

Every sampler call, cheap-check rejection and rollout is counted per operator and sampler, and
the search stops when the sample budget (rolled-out samples) or the time limit is spent.
"""

from __future__ import annotations

import dataclasses
import enum
import logging
import time
from collections import Counter
from collections.abc import Callable, Mapping, Sequence

import jax
import numpy as np

from mjx_tamp import keys
from mjx_tamp.actions import Motion, Proposer, slot_of
from mjx_tamp.errors import ConfigError, PlanningError, UnknownNameError
from mjx_tamp.playback import stands_without_the_arm
from mjx_tamp.robot.control import Program
from mjx_tamp.samplers import ContactSampler, GraspSampler, PlacementSampler
from mjx_tamp.samplers.base import Mixture, SampleCounter, Sampler
from mjx_tamp.sim.collision import collision_scene
from mjx_tamp.sim.rollout import rollout as default_rollout
from mjx_tamp.sim.scene import Scene
from mjx_tamp.sim.state import State
from mjx_tamp.symbolic import (
    Atom,
    GroundOp,
    Macro,
    OpKind,
    Pred,
    Schema,
    SlotKind,
    abstract,
    basis_schemas,
    graspable,
    ground_all,
    ground_op,
    leaning_on_hand,
    macro_parts,
    object_types,
    planning_atoms,
    reachable,
    skeletons,
    symbolic_state,
)
from mjx_tamp.symbolic.search import movables

_log = logging.getLogger(__name__)

GENERIC = "generic"
MOVED = 0.01
"""move-with-contact must displace its target by at least this much (m) to count."""
GRASP_CHECK_DRAWS = 32
"""Generic grasps drawn per rolled-out state to confirm that a step left an object graspable
(:func:`left_graspable`): one valid in 32 means roughly 3% of grasps are, enough for the next
step to find some. More draws would also pass states where only a sliver of grasps is valid
(a cube barely out of a tunnel), whose grasps then fail at the next step. Where the next step
grasps the object with a learned sampler, as many of its draws count too: it finds the grasps
generic draws miss."""
MAX_VARIANTS = 4
"""Sampler variants of one skeleton (:func:`sampler_variants`) its tries choose from."""
SEGMENTATIONS = 256
"""Operator sequences of a skeleton's basis steps looked at for its variants."""


class Failure(enum.Enum):
    NO_SKELETON = "no skeleton within the length bound reaches the goal"
    BUDGET = "sample budget spent"
    TIMEOUT = "time limit reached"
    EXHAUSTED = "every skeleton failed in continuous search, and no sample passed the cheap checks"


@dataclasses.dataclass(frozen=True)
class PlannerConfig:
    """``particles`` N; ``candidates`` drawn per particle per round; ``rounds`` per operator
    before the skeleton is abandoned; ``budget`` rolled-out samples for the whole solve;
    ``max_skeletons`` skeletons in the first round, and as many more in each later one unless
    ``grow_skeletons`` is off (then the first ones are retried until the budget is spent).
    ``first_batch`` set, an operator's first round rolls out that many candidates and each
    later round twice as many, up to N: a precise sampler then spends a few rollouts on a
    step where a full batch would have held a success many times over (unset, every round
    rolls out up to N). An operator's rounds stop once ``survivors`` samples pass it (default
    N // 4): the next operator starts from that many distinct states, so fewer cost fewer
    rollouts where a sampler is precise and leave less to choose from where it is not.
    ``backtracks``: where an operator passes nothing from its start states, a try may draw
    the operators before it again this many times (the first time the one before it, then
    one more each time the same operator fails) instead of being given up: with few
    survivors a step, one bad start state (a blocker placed where no cube can be set against
    it) otherwise throws away every step of the try that came before."""

    particles: int = 64
    candidates: int = 8
    rounds: int = 6
    budget: int = 20_000
    time_limit_s: float = 1200.0
    max_skeleton_length: int = 4
    max_skeletons: int = 8
    grow_skeletons: bool = True
    macro_parts: bool = True  # offer the macros' prefixes and suffixes as operators too
    generic_share: float = 0.25  # beside a learned sampler's candidates, this many generic ones
    backend: str = "auto"
    seed: int = 0
    motion: Motion = Motion()
    collect_all: bool = False  # self-play: keep rolling the last operator for more successes
    first_batch: int | None = None
    survivors: int | None = None
    backtracks: int = 0

    def __post_init__(self):
        for f in ("particles", "candidates", "rounds", "budget", "max_skeleton_length",
                  "max_skeletons"):
            v = getattr(self, f)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"{f} must be a positive integer, got {v!r}")
        for f in ("first_batch", "survivors"):
            v = getattr(self, f)
            if v is not None and (isinstance(v, bool) or not isinstance(v, int)
                                  or not 1 <= v <= self.particles):
                raise ConfigError(f"{f} must be unset or an integer in [1, particles="
                                  f"{self.particles}], got {v!r}")
        if isinstance(self.backtracks, bool) or not isinstance(self.backtracks, int) \
                or self.backtracks < 0:
            raise ConfigError(f"backtracks must be a non-negative integer, got "
                              f"{self.backtracks!r}")
        if not 0 <= self.generic_share <= 1:
            raise ConfigError(f"generic_share must be in [0, 1], got {self.generic_share}")
        if not self.time_limit_s > 0:
            raise ConfigError(f"time_limit_s must be positive, got {self.time_limit_s}")

    def round_width(self, r: int) -> int:
        """The most candidates an operator's round ``r`` (from 0) rolls out."""
        n = self.particles
        return n if self.first_batch is None else min(n, self.first_batch << r)

    @property
    def survivors_needed(self) -> int:
        """Samples that must pass an operator before its rounds stop."""
        return self.survivors or max(1, self.particles // 4)


@dataclasses.dataclass(frozen=True)
class StepPlan:
    """One executed basis operator of the plan: its program (unbatched) and slot values."""

    op: str
    schema: str
    args: tuple[str, ...]
    program: Program
    values: dict[str, list[float]]
    sampler: str
    steps: int  # control steps the search's rollout simulated (motion and settling)


@dataclasses.dataclass
class OpStats:
    """Accounting of one operator of one skeleton."""

    op: str
    sampler: str
    rounds: int = 0
    drawn: int = 0
    sampler_rejected: int = 0
    ik_rejected: int = 0
    path_rejected: int = 0
    rolled_out: int = 0
    not_graspable: int = 0  # showed the effects but left the target with no valid grasp
    survived: int = 0
    runs: int = 1  # more where a backtrack drew it again; the counts are over all its runs
    failed_runs: int = 0  # runs that passed nothing from their start states, then backtracked
    propose_s: float = 0.0
    rollout_s: float = 0.0
    sample_s: float = 0.0  # parts of propose_s: drawing candidates, IK, path checks
    ik_s: float = 0.0
    path_s: float = 0.0
    effects_s: float = 0.0  # checking rolled-out states: effects, goal, graspable


@dataclasses.dataclass
class PlanResult:
    success: bool
    failure: Failure | None
    message: str
    skeleton: list[str]
    steps: list[StepPlan]
    end_state: State | None
    accounting: list[list[OpStats]]  # per skeleton tried, per operator
    skeletons_tried: list[list[str]]
    sampler_counts: dict
    rolled_out: int
    wall_s: float
    success_ids: list[int] = dataclasses.field(default_factory=list)

    def seconds(self, field: str) -> float:
        """An :class:`OpStats` time field (``rollout_s``, ``ik_s``, ...) summed over every
        operator of every try."""
        return sum(getattr(o, field) for sk in self.accounting for o in sk)

    def blocking_step(self) -> tuple[str, int, list[str]] | None:
        """Where the tries stopped most often: (the operator that passed nothing, how many
        tries it stopped, the skeleton of the last such try); None without a try that
        stopped at an operator."""
        stops = [(acc[-1].op, names) for acc, names in zip(self.accounting,
                                                             self.skeletons_tried, strict=False)
                 if acc and acc[-1].survived == 0]
        if not stops:
            return None
        op, count = Counter(op for op, _ in stops).most_common(1)[0]
        return op, count, next(names for o, names in reversed(stops) if o == op)

    def to_json(self) -> dict:
        return {
            "success": self.success,
            "failure": None if self.failure is None else self.failure.name,
            "message": self.message,
            "skeleton": self.skeleton,
            "steps": [{"op": s.op, "schema": s.schema, "args": list(s.args),
                       "sampler": s.sampler, "values": s.values, "steps": s.steps,
                       "waypoints": np.asarray(s.program.q).round(5).tolist(),
                       "times": np.asarray(s.program.t).round(4).tolist(),
                       "grip": np.asarray(s.program.grip).round(4).tolist()}
                      for s in self.steps],
            "skeletons_tried": self.skeletons_tried,
            "accounting": [[dataclasses.asdict(o) for o in sk] for sk in self.accounting],
            "sampler_counts": self.sampler_counts,
            "rolled_out": self.rolled_out,
            "wall_s": round(self.wall_s, 3),
            "blocking_step": (None if (blk := self.blocking_step()) is None else
                              {"op": blk[0], "tries": blk[1], "skeleton": blk[2]}),
        }


def expand(op: GroundOp, macros: Mapping[str, Macro], basis: Mapping[str, Schema]
           ) -> list[tuple[GroundOp, dict[SlotKind, str]]]:
    """A ground operator as ground basis steps, each with its sampler names per slot."""
    if op.schema.kind is not OpKind.MACRO:
        return [(op, {})]
    macro = macros[op.schema.name]
    b = op.binding
    out = []
    for st in macro.steps:
        args = tuple(b.get(a, a) for a in st.args)
        out.append((ground_op(basis[st.schema], args), dict(st.samplers)))
    return out


def ground_operators(scene: Scene, macros: Sequence[Macro], basis: Mapping[str, Schema],
                     parts: bool = True) -> tuple[list[GroundOp], dict[str, Macro]]:
    """The ground operators a solve in ``scene`` searches over: the basis operators and
    ``macros``, with their parts (:func:`macro_parts`) unless ``parts`` is off; and those macros
    by name, for :func:`expand`."""
    if parts:
        macros = list(macros) + [p for m in macros for p in macro_parts(m, basis)]
    schemas = list(basis.values()) + [m.to_schema(basis) for m in macros]
    return ground_all(schemas, object_types(scene)), {m.name: m for m in macros}


def _steps_of(op: GroundOp, macros: Mapping[str, Macro], basis: Mapping[str, Schema]
              ) -> tuple[str, ...]:
    return tuple(str(b) for b, _ in expand(op, macros, basis))


def _steps_of_all(skel: Sequence[GroundOp], macros: Mapping[str, Macro],
                  basis: Mapping[str, Schema]) -> tuple[str, ...]:
    return tuple(b for o in skel for b in _steps_of(o, macros, basis))


def _samplers_of(skel: Sequence[GroundOp], macros: Mapping[str, Macro],
                 basis: Mapping[str, Schema]) -> tuple:
    return tuple((str(op), tuple(sorted((k.value, v) for k, v in names.items())))
                 for o in skel for op, names in expand(o, macros, basis))


def by_basis_steps(ops: Sequence[GroundOp], macros: Mapping[str, Macro],
                   basis: Mapping[str, Schema]
                   ) -> dict[str, list[tuple[tuple[str, ...], list[GroundOp]]]]:
    """``ops`` grouped by the basis steps they expand to, the groups keyed by their first step,
    the longest first."""
    groups: dict[tuple[str, ...], list[GroundOp]] = {}
    for o in ops:
        groups.setdefault(_steps_of(o, macros, basis), []).append(o)
    out: dict[str, list[tuple[tuple[str, ...], list[GroundOp]]]] = {}
    for sig, group in sorted(groups.items(), key=lambda e: -len(e[0])):
        if sig:
            out.setdefault(sig[0], []).append((sig, group))
    return out


def sampler_variants(skel: Sequence[GroundOp],
                     by_steps: Mapping[str, Sequence[tuple[tuple[str, ...], Sequence[GroundOp]]]],
                     macros: Mapping[str, Macro], basis: Mapping[str, Schema],
                     limit: int = MAX_VARIANTS,
                     samplers: Mapping[str, Mapping[SlotKind, Sampler]] | None = None,
                     init: frozenset[Atom] | None = None, scene: Scene | None = None
                     ) -> list[list[GroundOp]]:
    """``skel`` and other operator sequences (``by_steps``, from
    :func:`by_basis_steps`) of the same basis steps whose samplers differ: a hook's pull and a
    poke's push are both grasp, move-with-contact and place, and only their learned samplers
    tell them apart; an edge push followed by the lever's place and grasp covers a plain push
    and a lever. ``skel`` and at most ``limit - 1`` others, the fewest steps left to generic
    samplers first (none with more than ``skel`` leaves to them: generic candidates join every
    learned step anyway), then the fewest learned steps bound to objects their samplers never
    saw in training (:func:`untrained_steps`, with ``samplers``, judged by the geometry of
    ``scene``'s objects), then the fewest operators,
    ``skel`` first among equals. Given the symbolic state ``init`` the skeleton starts from,
    only sequences whose every operator applies in turn (a suffix of slope_blocker needs the
    blocker on the slope first)."""
    target = _steps_of_all(skel, macros, basis)
    found: list[list[GroundOp]] = []

    def cover(i: int, prefix: list[GroundOp], state: frozenset[Atom] | None) -> None:
        if len(found) >= SEGMENTATIONS:
            return
        if i == len(target):
            found.append(list(prefix))
            return
        for sig, ops in by_steps.get(target[i], ()):
            if target[i:i + len(sig)] == sig:
                for o in ops:
                    if state is None:
                        cover(i + len(sig), prefix + [o], None)
                    elif o.applicable(state):
                        cover(i + len(sig), prefix + [o], o.apply(state))

    cover(0, [], init)

    def rank(seq) -> tuple[int, int, int]:
        generic = sum(all(v == GENERIC for v in names.values())
                      for o in seq for _, names in expand(o, macros, basis))
        return generic, untrained_steps(seq, macros, basis, samplers or {}, scene), len(seq)

    most = rank(skel)[0]
    ranked = sorted(((rank(q), q) for q in found), key=lambda e: e[0])
    others, seen = [], {_samplers_of(skel, macros, basis)}
    for r, seq in ranked:
        sig = _samplers_of(seq, macros, basis)
        if len(others) < limit - 1 and sig not in seen and r[0] <= most:
            seen.add(sig)
            others.append(seq)
    # a stable sort: ``skel``, listed first, stays before the others of its rank
    return sorted([list(skel)] + others, key=rank)


def untrained_steps(seq: Sequence[GroundOp], macros: Mapping[str, Macro],
                    basis: Mapping[str, Schema],
                    samplers: Mapping[str, Mapping[SlotKind, Sampler]],
                    scene: Scene | None = None) -> int:
    """The steps of ``seq`` whose learned sampler binds an object unlike those its training
    bound there (the sampler's ``unfamiliar``: by geometry in ``scene``, else by name): a
    sampler asked about an object far from any it saw (the L-stick-trained hook pulling with a
    straight stick) proposes mostly candidates that fail the cheap checks. A new object whose
    geometry training covered counts as known, whatever its name."""
    n = 0
    for op in seq:
        for step, names in expand(op, macros, basis):
            for slot, name in names.items():
                unfamiliar = getattr(samplers.get(name, {}).get(slot), "unfamiliar", None)
                if unfamiliar is not None and unfamiliar(scene, step.args):
                    n += 1
                    break
    return n


def success_estimate(tries: Sequence[Sequence[OpStats]], n_steps: int) -> float:
    """One more try's chance of passing all ``n_steps`` steps, from the accounting of the tries
    so far (each the :class:`OpStats` of the steps it reached): per step, (tries that passed it
    + 1) / (tries that reached it + 2), multiplied. An untried variant scores 2^-n_steps; one
    whose try failed at its first or second step scores less, one that passed at least two
    steps more."""
    est = 1.0
    for k in range(n_steps):
        reached = [t[k] for t in tries if len(t) > k]
        est *= (sum(st.survived > 0 for st in reached) + 1) / (len(reached) + 2)
    return est


def next_variant(tries: Sequence[Sequence[Sequence[OpStats]]], n_steps: int,
                 last: int | None) -> int:
    """The variant of a skeleton its next try takes, from each variant's tries so far
    (``tries[i]``, as for :func:`success_estimate`) and the variant ``last`` tried (None before
    the first try): ``last`` again if its try failed only at its last step; otherwise the
    highest :func:`success_estimate` among the others, the lowest index among equals."""
    if last is not None and len(tries[last][-1]) == n_steps:
        return last
    others = [i for i in range(len(tries)) if i != last] or [last]
    return max(others, key=lambda i: (success_estimate(tries[i], n_steps), -i))


def _depth(t: Sequence[OpStats]) -> int:
    """Steps a try passed before the one it failed at."""
    n = 0
    for st in t:
        if st.survived <= 0:
            break
        n += 1
    return n


def next_skeleton(tries: Sequence[Sequence[Sequence[OpStats]]], n_steps: Sequence[int],
                  untrained: Sequence[int]) -> tuple[int, bool]:
    """The found skeleton the next try takes, from each one's tries so far (``tries[i]``, in
    the order made, each as for :func:`success_estimate`), its basis steps and its
    :func:`untrained_steps`; and whether it is worth a try before more skeletons are found
    (False: every found skeleton has been tried and keeps failing).

    First a skeleton whose last try passed at least one step and got further than its earlier
    tries: it failed for want of samples (the step it lost started from states the next try
    draws anew), not for want of a mechanism. Then untried skeletons, then the rest. Within
    each, the highest :func:`success_estimate` relative to an untried skeleton's of the same
    length (a long composition is not ranked down for its length once tried), then the fewest
    untrained steps, then the order found."""
    def key(i: int):
        t = tries[i]
        if not t:
            tier = 1
        else:
            d = [_depth(x) for x in t]
            tier = 0 if d[-1] > 0 and d[-1] > max(d[:-1], default=0) else 2
        ratio = success_estimate(t, n_steps[i]) * 2.0 ** n_steps[i]
        return tier, -ratio, untrained[i], i

    best = min(range(len(tries)), key=key)
    return best, key(best)[0] < 2


def _distinct(gen, init: frozenset[Atom], macros: Mapping[str, Macro],
              basis: Mapping[str, Schema]):
    """The skeletons of ``gen`` worth a continuous search, judged on their basis steps: steps
    different from every earlier skeleton's (a macro's prefix followed by its last step is the
    macro itself; which samplers draw them does not count, :func:`sampler_variants` gives the
    alternatives), no step repeated back to back, and a step that changes no atom followed by
    one that acts on what it moved (inside macros too). A return to an earlier state is
    allowed here: putting a tool down between two mechanisms is a composition."""

    seen = set()
    for skel in gen:
        steps = [op for o in skel for op, _ in expand(o, macros, basis)]
        sig = tuple(map(str, steps))
        if sig in seen:
            continue
        seen.add(sig)
        state, ok = init, True
        for op, nxt in zip(steps, steps[1:] + [None], strict=True):
            after = op.apply(state)
            if nxt is not None and (str(nxt) == str(op) or (
                    after == state and not set(movables(op)) & set(nxt.args))):
                ok = False
                break
            state = after
        if ok:
            yield skel


def _survival(st: OpStats) -> str:
    return f"operator {st.op}: {st.survived} of {st.rolled_out} rolled out survived"


def left_graspable(op: GroundOp, nxt: GroundOp | None) -> tuple[str, ...]:
    """The objects ``op`` must leave graspable, checked in its rolled-out end states: the
    target of a push (its effect graspable(target) is a claim: the flat object overhangs the
    edge, the cube is out of the tunnel; unchecked, the particles filled with pokes that moved
    the cube 7 cm inside the tunnel), and what ``nxt`` grasps if ``op`` acted on it (the board
    the weight was placed on must be tipped; the tool put down must be within a grasp). With
    no ``nxt``, only the push's own claim."""
    out = []
    if op.schema.kind is OpKind.MOVE_WITH_CONTACT:
        out += [a.args[0] for a in op.add if a.pred is Pred.GRASPABLE]
    if nxt is not None and nxt.schema.kind is OpKind.GRASP and nxt.args[0] in op.args:
        out.append(nxt.args[0])
    return tuple(dict.fromkeys(out))


def effects_failure(op: GroundOp, before: frozenset[Atom], after: frozenset[Atom],
                    q_before: np.ndarray, end: State, scene: Scene) -> str | None:
    """Why a rolled-out sample does not show ``op``'s effects (None when it does): an add
    effect missing, an object leaning on the empty hand, the hand holding other than ``op``
    says, a pushed target that did not move, or a hand-empty end that does not stand by itself
    once the arm is gone (the last test simulates, so last)."""
    q_after = end.qpos
    now = symbolic_state(after)
    missing = op.add - planning_atoms(op.add) - now
    if missing:
        return "missing " + " ".join(sorted(str(a) for a in missing))
    leaning = leaning_on_hand(after, scene.object_names)
    if leaning:
        return "leaning on the hand: " + " ".join(leaning)
    expected = op.apply(symbolic_state(before))
    grip = (Pred.HOLDING, Pred.HAND_EMPTY)
    want = {a for a in expected if a.pred in grip}
    got = {a for a in now if a.pred in grip}
    if want != got:
        return (f"hand: {' '.join(sorted(map(str, got))) or 'nothing'} instead of "
                f"{' '.join(sorted(map(str, want)))}")
    if op.schema.kind is OpKind.MOVE_WITH_CONTACT:
        target = op.binding["?target"]
        p0, _ = scene.object_pose(q_before, target)
        p1, _ = scene.object_pose(q_after, target)
        if np.linalg.norm(p1 - p0) < MOVED:
            return f"{target} moved less than {MOVED * 100:.0f} cm"
    if not stands_without_the_arm(scene, end, after):
        return "does not stand once the arm is gone"
    return None


def atoms_after(op: GroundOp, before: frozenset[Atom], observed: frozenset[Atom]
                ) -> frozenset[Atom]:
    """A surviving sample's atoms: those observed in its end state, and the planning-only atoms
    ``op`` claims from ``before`` (they guide the search and are not observed)."""
    return observed | planning_atoms(op.apply(symbolic_state(before)))


def _effects_hold(op: GroundOp, before: frozenset[Atom], after: frozenset[Atom],
                  q_before: np.ndarray, end: State, scene: Scene) -> bool:
    return effects_failure(op, before, after, q_before, end, scene) is None


@dataclasses.dataclass(eq=False)
class _Try:
    """One try of a skeleton in continuous search: its random stream, its particles, the steps
    it has passed, and the solve's sample count it adds to.

    ``states`` (N,) and ``atoms`` (N) are the particles the current step ``k`` starts from;
    ``rec_idx`` (N,) each particle's record among the previous step's survivors (-1 at the
    first step); ``history`` per passed step its survivors' (parent record, StepPlan, sample
    id); ``starts`` per step reached the particles it started from, kept for a backtrack."""

    key: jax.Array
    steps: list[tuple[GroundOp, dict[SlotKind, str]]]
    stats: list[OpStats]
    counter: SampleCounter
    rolled: int
    t0: float
    states: State
    atoms: list[frozenset[Atom]]
    rec_idx: np.ndarray
    backtracks: int
    k: int = 0
    history: list[list[tuple[int, StepPlan, int]]] = dataclasses.field(default_factory=list)
    starts: list[tuple[State, list, np.ndarray]] = dataclasses.field(default_factory=list)

    @classmethod
    def start(cls, key: jax.Array, steps, stats: list[OpStats], counter: SampleCounter,
              rolled: int, t0: float, init: State, atoms0: frozenset[Atom], n: int,
              backtracks: int) -> _Try:
        """A try whose N particles all stand in ``init``."""
        states = State(np.repeat(init.qpos[None], n, 0), np.repeat(init.qvel[None], n, 0))
        return cls(key, steps, stats, counter, rolled, t0, states, [atoms0] * n,
                   np.full(n, -1), backtracks)

    def split(self) -> jax.Array:
        """A fresh key from the try's stream."""
        self.key, sub = keys.split(self.key)
        return sub


@dataclasses.dataclass(eq=False)
class _Step:
    """One basis step of a try while it is searched, and the survivors its rounds found."""

    op: GroundOp
    slot: SlotKind
    sampler_name: str
    sampler: Sampler
    st: OpStats
    ready: np.ndarray  # (N,) the particles whose state meets the step's preconditions
    last: bool
    must_grasp: tuple[str, ...]  # objects the step must leave graspable for the next one
    survivors: list[tuple[np.ndarray, np.ndarray]] = dataclasses.field(default_factory=list)
    surv_atoms: list[frozenset[Atom]] = dataclasses.field(default_factory=list)
    records: list[tuple[int, StepPlan, int]] = dataclasses.field(default_factory=list)

    def summary(self) -> str:
        """The progress line of the step's search."""
        st = self.st
        after = f", {st.not_graspable} left it ungraspable" if st.not_graspable else ""
        again = f" (run {st.runs}; rolled out, drawn: all runs)" if st.runs > 1 else ""
        return (f"  {self.op}{again}: {st.survived} survived of {st.rolled_out} rolled out "
                f"({st.drawn} drawn, {st.sampler_rejected} invalid, {st.ik_rejected} no IK, "
                f"{st.path_rejected} path blocked{after})")


class Planner:
    """Plans in one scene. ``samplers`` maps sampler names to Sampler objects; the generic
    G, P and C are added under ``"generic"`` per slot kind unless given."""

    def __init__(self, scene: Scene, config: PlannerConfig = PlannerConfig(),
                 samplers: Mapping[str, Mapping[SlotKind, Sampler]] | None = None,
                 rollout: Callable | None = None, recorder: Callable | None = None):
        self.scene, self.config = scene, config
        k = config.candidates
        generic = {SlotKind.GRASP: GraspSampler(n=k), SlotKind.PLACEMENT: PlacementSampler(n=k),
                   SlotKind.CONTACT: ContactSampler(n=k)}
        self.samplers = {GENERIC: generic, **(samplers or {})}
        self.proposer = Proposer(scene, collision_scene(scene), config.motion)
        self._rollout = rollout or default_rollout
        # recorder(step, op, slot, start_qpos (M, nq), values {slot: (M, ...)}, ok (M,), ids (M,))
        # sees every rolled-out batch: the self-play data of learned samplers.
        self._recorder = recorder
        self._next_id = 0
        self._initial: dict[tuple[bytes, int], frozenset[Atom]] = {}
        self.basis = basis_schemas()

    def _samplers_for(self, names: dict[SlotKind, str], slot: SlotKind) -> tuple[str, Sampler]:
        name = names.get(slot, GENERIC)
        if name not in self.samplers:
            raise UnknownNameError("sampler", name, self.samplers)
        table = self.samplers[name]
        generic = self.samplers[GENERIC][slot]
        if name == GENERIC or slot not in table:
            return name, generic
        if self.config.generic_share == 0:
            return name, table[slot]
        n = max(1, round(self.config.candidates * self.config.generic_share))
        return name, Mixture(table[slot], dataclasses.replace(generic, n=n))

    def initial_atoms(self, init: State) -> frozenset[Atom]:
        """The atoms of ``init``: observed ones, and ``graspable`` for the reachable objects of
        which a generic grasp passes the cheap checks. Kept per state and seed: self-play and
        the sequential baseline search one initial state many times, and the grasp checks cost
        seconds."""
        q = np.asarray(init.qpos, np.float64)
        memo = (q.tobytes(), self.config.seed)
        if memo not in self._initial:
            atoms = abstract(self.scene, init)[0]
            near = [o for o in self.scene.object_names if reachable(o) in atoms]
            key = keys.seeded(self.config.seed, 7919)
            ok = self.proposer.graspable(key, init, near,
                                         self.samplers[GENERIC][SlotKind.GRASP])
            self._initial[memo] = atoms | {graspable(o) for o in ok}
        return self._initial[memo]

    def solve(self, init: State, goal: frozenset[Atom], macros: Sequence[Macro] = (),
              progress: Callable[[str], None] | None = None) -> PlanResult:
        """Searches for a plan from ``init`` (single state) to ``goal`` with the basis operators
        and ``macros``."""
        cfg = self.config
        t0 = time.perf_counter()
        init = State(np.asarray(init.qpos, np.float64).reshape(-1),
                     np.asarray(init.qvel, np.float64).reshape(-1))
        if init.qpos.shape != (self.scene.nq,):
            raise PlanningError(f"the initial state must have qpos ({self.scene.nq},), got "
                                f"{init.qpos.shape}")
        atoms0 = self.initial_atoms(init)
        ops, macro_map = ground_operators(self.scene, macros, self.basis, cfg.macro_parts)
        counter = SampleCounter()
        key = keys.key(cfg.seed)
        tried: list[list[str]] = []
        try_skeleton: list[int] = []  # per try, the index of its skeleton among those found
        accounting: list[list[OpStats]] = []
        rolled = 0
        failure = Failure.NO_SKELETON
        s0 = symbolic_state(atoms0)
        gen = _distinct(skeletons(s0, goal, ops, cfg.max_skeleton_length), s0, macro_map,
                        self.basis)
        # Each try of a found skeleton takes the variant of :func:`next_variant`: the same one
        # after a try that failed at its last step, else the best of the others. (Taken in
        # turn, a variant that failed only at its last step would wait rounds for its next
        # try; always the best estimate, a variant that got far once would keep every try
        # while failing early, and the others would never be tried.)
        by_steps = by_basis_steps(ops, macro_map, self.basis)
        found: list[list[list[GroundOp]]] = []
        variant_tries: list[list[list[list[OpStats]]]] = []
        last_variant: list[int | None] = []
        untrained: list[int] = []
        n_steps: list[int] = []
        skeleton_tries: list[list[list[OpStats]]] = []  # per skeleton, over its variants

        def find(pool: int) -> None:
            while len(found) < pool and (skel := next(gen, None)) is not None:
                found.append(sampler_variants(skel, by_steps, macro_map, self.basis,
                                              samplers=self.samplers, init=s0,
                                              scene=self.scene))
                variant_tries.append([[] for _ in found[-1]])
                last_variant.append(None)
                skeleton_tries.append([])
                n_steps.append(len(_steps_of_all(found[-1][0], macro_map, self.basis)))
                untrained.append(untrained_steps(found[-1][0], macro_map, self.basis,
                                                 self.samplers, self.scene))

        # Skeletons are found shortest first, max_skeletons at a time. Each try takes the
        # skeleton of :func:`next_skeleton`: among untried ones, those with the fewest learned
        # steps bound to objects their samplers never saw in training come first (a hook's pull
        # with the poke's stick, a placement trained onto a block used on a slope). Once every
        # skeleton found keeps failing, max_skeletons more are found (unless grow_skeletons is
        # off) and tried before those are tried again: a fixed pool would keep a skeleton
        # ranked past it out of reach for good.
        find(cfg.max_skeletons)
        while found:
            i, worth = next_skeleton(skeleton_tries, n_steps, untrained)
            if not worth and cfg.grow_skeletons:
                before = len(found)
                find(before + cfg.max_skeletons)
                if len(found) > before:
                    i, worth = next_skeleton(skeleton_tries, n_steps, untrained)
            variants, per_variant = found[i], variant_tries[i]
            v = next_variant(per_variant, n_steps[i], last_variant[i])
            last_variant[i] = v
            skel = variants[v]
            names = [str(o) for o in skel]
            tried.append(names)
            try_skeleton.append(i)
            if progress:
                which = f", variant {v + 1} of {len(variants)}" if len(variants) > 1 else ""
                progress(f"skeleton {i + 1} (try {len(tried)}{which}): {' -> '.join(names)}")
            key, sub = keys.split(key)
            steps = [s for op in skel for s in expand(op, macro_map, self.basis)]
            stats: list[OpStats] = []
            accounting.append(stats)
            per_variant[v].append(stats)
            skeleton_tries[i].append(stats)
            tr = _Try.start(sub, steps, stats, counter, rolled, t0, init, atoms0,
                            cfg.particles, cfg.backtracks)
            out, why = self._continuous(tr, init, goal, progress)
            rolled = tr.rolled
            if out is not None:
                return PlanResult(True, None, "solved", names, out[0], out[1], accounting,
                                  tried, counter.as_dict(), rolled, time.perf_counter() - t0,
                                  out[2])
            failure = Failure.EXHAUSTED
            if why in (Failure.BUDGET, Failure.TIMEOUT):
                failure = why
                break
            if rolled == 0 and len(tried) >= 4 * len(found):
                break  # nothing survives even the cheap checks: more tries cannot help
            if time.perf_counter() - t0 > cfg.time_limit_s:
                failure = Failure.TIMEOUT
                break
        msg = failure.value
        if tried:
            msg += (f" after {len(tried)} tr{'y' if len(tried) == 1 else 'ies'} of "
                    f"{len(set(try_skeleton))} skeleton{'s' * (len(set(try_skeleton)) != 1)}")
            if accounting[-1]:
                msg += (f" (last: skeleton {try_skeleton[-1] + 1}, try {len(tried)}, "
                        f"{_survival(accounting[-1][-1])})")
        return PlanResult(False, failure, msg, [], [], None, accounting, tried,
                          counter.as_dict(), rolled, time.perf_counter() - t0)

    def solve_skeleton(self, init: State, goal: frozenset[Atom], skeleton: Sequence[GroundOp],
                       macros: Sequence[Macro] = (), progress: Callable[[str], None] | None = None,
                       attempt: int = 0, budget: int | None = None) -> PlanResult:
        """Continuous search on one given skeleton (self-play runs a mechanism this way).
        ``attempt`` varies the random stream between retries; ``budget`` (default the
        config's) bounds this call's rolled-out samples."""
        t0 = time.perf_counter()
        init = State(np.asarray(init.qpos, np.float64).reshape(-1),
                     np.asarray(init.qvel, np.float64).reshape(-1))
        atoms0 = self.initial_atoms(init)
        macro_map = {m.name: m for m in macros}
        steps = [s for op in skeleton for s in expand(op, macro_map, self.basis)]
        counter, stats = SampleCounter(), []
        key = keys.seeded(self.config.seed, attempt)
        spent = self.config.budget - (self.config.budget if budget is None else budget)
        tr = _Try.start(key, steps, stats, counter, spent, t0, init, atoms0,
                        self.config.particles, self.config.backtracks)
        out, why = self._continuous(tr, init, goal, progress)
        rolled = tr.rolled - spent
        names = [str(o) for o in skeleton]
        if out is not None:
            return PlanResult(True, None, "solved", names, out[0], out[1], [stats], [names],
                              counter.as_dict(), rolled, time.perf_counter() - t0, out[2])
        failure = why or Failure.EXHAUSTED
        msg = failure.value if why or not rolled else "no particle survived every operator"
        if stats:
            msg += f" ({_survival(stats[-1])})"
        return PlanResult(False, failure, msg, [], [], None, [stats], [names],
                          counter.as_dict(), rolled, time.perf_counter() - t0)

    def _continuous(self, tr: _Try, init: State, goal: frozenset[Atom],
                    progress: Callable[[str], None] | None
                    ) -> tuple[tuple[list[StepPlan], State, list[int]] | None, Failure | None]:
        """Searches the try's steps in turn: (plan steps, end state, winning sample ids) of the
        first particle that reaches the goal, or None; and the failure that ended the solve's
        search (budget or time), if one did."""
        while tr.k < len(tr.steps):
            step = self._begin_step(tr)
            if not step.ready.any():
                return None, None
            why = self._search_step(tr, step, init, goal)
            if why is not None:
                return None, why
            if progress:
                progress(step.summary())
            if not step.records:
                if not self._backtrack(tr, step, progress):
                    return None, None
                continue
            tr.history.append(step.records)
            if step.last:
                plan, end = self._extract(tr.history, 0, step.survivors[0])
                winners = {sid for j in range(len(step.records))
                           for sid in self._lineage(tr.history, j)}
                return (plan, end, sorted(winners)), None
            self._resample(tr, step)
        return None, None

    def _begin_step(self, tr: _Try) -> _Step:
        """The try's step ``tr.k``: its sampler, its accounting, the particles ready for it."""
        op, names = tr.steps[tr.k]
        if len(tr.starts) == tr.k:
            tr.starts.append((tr.states, tr.atoms, tr.rec_idx))
        slot = slot_of(op)
        sname, sampler = self._samplers_for(names, slot)
        if tr.k == len(tr.stats):
            tr.stats.append(OpStats(str(op), sname))
        else:
            tr.stats[tr.k].runs += 1
        # planning-only atoms guide the skeleton search; here the step's own checks decide
        need = op.pre - planning_atoms(op.pre)
        ready = np.array([need <= symbolic_state(a) for a in tr.atoms])
        last = tr.k == len(tr.steps) - 1
        must_grasp = () if last else left_graspable(op, tr.steps[tr.k + 1][0])
        return _Step(op, slot, sname, sampler, tr.stats[tr.k], ready, last, must_grasp)

    def _search_step(self, tr: _Try, step: _Step, init: State, goal: frozenset[Atom]
                     ) -> Failure | None:
        """Rounds of candidates for the step until enough survive (or, at the last step, one
        reaches the goal), or its rounds are spent; the budget or time failure that stops it."""
        cfg = self.config
        for r in range(cfg.rounds):
            if tr.rolled >= cfg.budget:
                return Failure.BUDGET
            if time.perf_counter() - tr.t0 > cfg.time_limit_s:
                return Failure.TIMEOUT
            self._round(tr, step, cfg.round_width(r), init, goal)
            if step.last and step.records and not cfg.collect_all:
                break
            if len(step.records) >= cfg.survivors_needed:
                break
        step.st.survived = len(step.records)
        return None

    def _round(self, tr: _Try, step: _Step, width: int, init: State, goal: frozenset[Atom]
               ) -> None:
        """One round: up to ``width`` candidates drawn from the ready particles, checked,
        rolled out in one batch; those whose end states show the step's effects (and, at the
        last step, the goal) join the step's survivors."""
        cfg, scene, st, op = self.config, self.scene, step.st, step.op
        n = cfg.particles
        st.rounds += 1
        sub = tr.split()
        ts = time.perf_counter()
        pick = np.flatnonzero(step.ready)
        batch = pick[np.resize(np.arange(len(pick)), n)]
        prop = self.proposer.propose(sub, op, tr.states[batch], {step.slot: step.sampler},
                                     tr.counter, min(width, cfg.budget - tr.rolled))
        st.propose_s += time.perf_counter() - ts
        for f in ("drawn", "sampler_rejected", "ik_rejected", "path_rejected"):
            setattr(st, f, getattr(st, f) + prop.stats[f])
        for f, v in prop.times.items():
            setattr(st, f, getattr(st, f) + v)
        if prop.call is None:
            return
        tb = time.perf_counter()
        res = self._rollout(scene, prop.call, cfg.backend)
        st.rollout_s += time.perf_counter() - tb
        m = prop.call.batch
        st.rolled_out += m
        tr.rolled += m
        te = time.perf_counter()
        parents = batch[prop.parent]
        end_q, end_v = np.asarray(res.state.qpos), np.asarray(res.state.qvel)
        ids = self._next_id + np.arange(m)
        self._next_id += m
        good = np.zeros(m, bool)
        for i in range(m):
            p = int(parents[i])
            good[i] = bool(res.ok[i]) and _effects_hold(
                op, tr.atoms[p], res.atoms[i], tr.states.qpos[p], State(end_q[i], end_v[i]),
                scene)
            good[i] &= not step.last or goal <= res.atoms[i]
        if good.any() and step.must_grasp:
            sub = tr.split()
            shown = int(good.sum())
            good[good] = self._left_graspable(sub, step.must_grasp, op, init, end_q[good],
                                              end_v[good], tr.steps[tr.k + 1])
            st.not_graspable += shown - int(good.sum())
        st.effects_s += time.perf_counter() - te
        if self._recorder is not None:
            self._recorder(tr.k, op, step.slot, tr.states.qpos[parents], prop.values, good, ids)
        for i in np.flatnonzero(good):
            p = int(parents[i])
            step.survivors.append((end_q[i], end_v[i]))
            step.surv_atoms.append(atoms_after(op, tr.atoms[p], res.atoms[i]))
            values = {kk: np.asarray(v[i]).round(6).tolist() for kk, v in prop.values.items()}
            step.records.append((int(tr.rec_idx[p]),
                                 StepPlan(str(op), op.schema.name, op.args,
                                          prop.call.program[i], values, step.sampler_name,
                                          int(res.steps[i])),
                                 int(ids[i])))

    def _backtrack(self, tr: _Try, step: _Step, progress: Callable[[str], None] | None
                   ) -> bool:
        """After a step passed nothing: its start states may be what failed it, so the steps
        before it are drawn again, one more of them each time this step fails. False where no
        backtrack is left (or the step is the first)."""
        if tr.k == 0 or tr.backtracks == 0:
            return False
        step.st.failed_runs += 1
        tr.backtracks -= 1
        back = tr.k - min(tr.k, step.st.failed_runs)
        if progress:
            progress(f"  back to {tr.steps[back][0]} ({tr.backtracks} backtracks left)")
        del tr.history[back:], tr.starts[back + 1:]
        tr.states, tr.atoms, tr.rec_idx = tr.starts[back]
        tr.k = back
        return True

    def _resample(self, tr: _Try, step: _Step) -> None:
        """The next step's N particles, drawn from this step's survivors with the try's own
        key: seeded by the solve's running sample count, the resampling of one skeleton would
        shift with every sample spent on the others."""
        sub = tr.split()
        choice = np.asarray(jax.random.randint(sub, (self.config.particles,), 0,
                                               len(step.records)))
        tr.states = State(np.stack([step.survivors[c][0] for c in choice]),
                          np.stack([step.survivors[c][1] for c in choice]))
        tr.atoms = [step.surv_atoms[c] for c in choice]
        tr.rec_idx = choice
        tr.k += 1

    def _left_graspable(self, key, objects: tuple[str, ...], op: GroundOp, init: State, qpos,
                        qvel, nxt: tuple[GroundOp, dict[SlotKind, str]] | None = None
                        ) -> np.ndarray:
        """Per end state of ``op``, whether each of ``objects`` has a grasp that passes the
        cheap checks with the hand free: the arm at its initial pose, a tool that ``op`` holds
        taken out of the scene (it is put down before the grasp). The grasps are generic ones
        and, for the object that the next step ``nxt`` (its op and sampler names) grasps, that
        step's own sampler's too, GRASP_CHECK_DRAWS of each."""
        held = tuple(op.binding[v] for v in ("?tool",) if v in op.binding)
        generic = dataclasses.replace(self.samplers[GENERIC][SlotKind.GRASP],
                                      n=GRASP_CHECK_DRAWS)
        home = init.qpos[self.scene.arm_qpos_adr]
        ok = np.ones(len(qpos), bool)
        for i, obj in enumerate(objects):
            sampler = generic
            if nxt is not None and nxt[0].schema.kind is OpKind.GRASP and nxt[0].args[0] == obj:
                name, own = self._samplers_for(nxt[1], SlotKind.GRASP)
                if name != GENERIC:
                    own = own.primary if isinstance(own, Mixture) else own
                    sampler = Mixture(dataclasses.replace(own, n=GRASP_CHECK_DRAWS), generic)
            ok &= self.proposer.graspable_in(keys.fold_in(key, i), State(qpos, qvel), obj,
                                             sampler, home, held)
        return ok

    @staticmethod
    def _extract(history, index, end):
        steps = []
        for k in range(len(history) - 1, -1, -1):
            parent, step, _ = history[k][index]
            steps.append(step)
            index = parent
        return steps[::-1], State(end[0], end[1])

    @staticmethod
    def _lineage(history, index) -> list[int]:
        """Sample ids of the rollouts on the path to final record ``index``."""
        out = []
        for k in range(len(history) - 1, -1, -1):
            parent, _, sid = history[k][index]
            out.append(sid)
            index = parent
        return out
