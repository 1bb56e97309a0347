"""Contact-mode abstraction: which atoms hold in a state, computed from simulated contacts and
the objects' geometry.

:func:`atoms_from_contacts` turns one state's contact list (from native MuJoCo or MJX) and its
qpos into atoms, so both backends share one definition; :func:`abstract` runs MuJoCo's collision
detection on a batch of states and applies it to each. Besides the contact atoms (on, holding,
hand-empty, in-contact) every object whose nearest point lies within the arm's top-down reach
(:data:`~mjx_tamp.robot.panda.REACH`) is ``reachable``: it is what a tool's pull changes, and
what a grasp or a gripper push needs.
"""

from __future__ import annotations

from collections.abc import Iterable

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from mjx_tamp.robot import panda
from mjx_tamp.sim.scene import GRIPPER, Scene
from mjx_tamp.sim.state import State
from mjx_tamp.symbolic.atoms import Atom, Pred, hand_empty, holding, in_contact, on, reachable

CONTACT_DIST = 2e-3
"""A geom pair counts as touching when its signed distance is below this (m)."""
SUPPORT_NORMAL_Z = 0.87
"""on(a, b) needs the contact normal from b to a within 30 degrees of +z: real supports here
are at most ~13 degrees (the slope), while an object leaning on an edge meets it far steeper."""


def reach_distance(scene: Scene, qpos: np.ndarray) -> np.ndarray:
    """(n_objects,) horizontal distance from the robot's base to each object's nearest hull
    vertex in state ``qpos`` (nq,)."""
    base = np.asarray(scene.spec.robot_base[:2])
    out = np.empty(len(scene.object_names))
    for i, (name, adr) in enumerate(zip(scene.object_names, scene.object_qpos_adr,
                                        strict=True)):
        w, x, y, z = qpos[adr + 3:adr + 7]
        pts = Rotation.from_quat([x, y, z, w]).apply(scene.hull_points[name]) + qpos[adr:adr + 3]
        out[i] = np.linalg.norm(pts[:, :2] - base, axis=1).min()
    return out


def atoms_from_contacts(scene: Scene, geom: np.ndarray, normal: np.ndarray, dist: np.ndarray,
                        qpos: np.ndarray) -> frozenset[Atom]:
    """Atoms of one state from its contacts and its qpos (nq,).

    ``geom`` (k, 2) geom ids, ``normal`` (k, 3) contact normals pointing from geom 0 to geom 1,
    ``dist`` (k,) signed distances.
    """
    qpos = np.asarray(qpos, np.float64)
    gap = float(finger_gap(scene, qpos))
    owner = scene.geom_owner
    names = scene.body_names
    grip = len(names) - 1
    touch = dist < CONTACT_DIST
    geom, normal = geom[touch], normal[touch]
    a, b = owner[geom[:, 0]], owner[geom[:, 1]]
    atoms: set[Atom] = set()
    left, right = set(), set()
    n_static = 1 + len(scene.fixture_names)
    supports: list[tuple[int, int, float]] = []
    for g, ia, ib, n in zip(geom, a, b, normal, strict=True):
        if ia < 0 or ib < 0 or ia == ib or (ia < n_static and ib < n_static):
            continue
        atoms.add(in_contact(names[ia], names[ib]))
        if g[0] == scene.left_finger_geom or g[1] == scene.left_finger_geom:
            left.add(ib if ia == grip else ia)
        if g[0] == scene.right_finger_geom or g[1] == scene.right_finger_geom:
            right.add(ib if ia == grip else ia)
        supports.append((int(ia), int(ib), float(n[2])))
    held = {i for i in left & right if n_static <= i < grip}
    if gap < 1e-3:  # closed on nothing: fingers touching each other is not a grasp
        held = set()
    for i in held:
        atoms.add(holding(names[i]))
    if not held:
        atoms.add(hand_empty())
    for ia, ib, nz in supports:
        # normal points from a to b: b rests on a when it points up, a on b when it points down
        for top, bottom, up in ((ib, ia, nz), (ia, ib, -nz)):
            if (up > SUPPORT_NORMAL_Z and n_static <= top < grip and bottom != grip
                    and top not in held):
                atoms.add(on(names[top], names[bottom]))
    if np.all(np.isfinite(qpos)):
        for name, d in zip(scene.object_names, reach_distance(scene, qpos), strict=True):
            if d <= panda.REACH:
                atoms.add(reachable(name))
    return frozenset(atoms)


def finger_gap(scene: Scene, qpos: np.ndarray) -> np.ndarray:
    """Opening between the finger pads (...,) in metres."""
    return qpos[..., scene.finger_qpos_adr].sum(-1)


def contacts_of(model: mujoco.MjModel, data: mujoco.MjData
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The current contacts of native MuJoCo data as (geom (k, 2), normal (k, 3), dist (k,))."""
    c = data.contact[: data.ncon]
    return np.asarray(c.geom).reshape(-1, 2), np.asarray(c.frame).reshape(-1, 9)[:, :3], \
        np.asarray(c.dist).reshape(-1)


def abstract(scene: Scene, states: State) -> list[frozenset[Atom]]:
    """The atoms of each state in a batch (qpos (B, nq) or a single (nq,)); a state with
    non-finite qpos (a failed sample) has none."""
    qpos = np.atleast_2d(np.asarray(states.qpos, dtype=np.float64))
    data = mujoco.MjData(scene.model)
    out = []
    for q in qpos:
        if not np.all(np.isfinite(q)):
            out.append(frozenset())
            continue
        data.qpos[:] = q
        data.qvel[:] = 0
        mujoco.mj_fwdPosition(scene.model, data)
        geom, normal, dist = contacts_of(scene.model, data)
        out.append(atoms_from_contacts(scene, geom, normal, dist, q))
    return out


def leaning_on_hand(atoms: frozenset[Atom], objects: Iterable[str]) -> tuple[str, ...]:
    """The movable ``objects`` touching the gripper while the hand is empty: they may rest on it,
    so the state they are in would not outlast the hand moving away (a cube released on a slope
    and held up by the open fingers). Empty when the hand holds something; the table and the
    fixtures do not count."""
    if hand_empty() not in atoms:
        return ()
    movable = set(objects)
    return tuple(sorted(o for a in atoms if a.pred is Pred.IN_CONTACT and GRIPPER in a.args
                        for o in a.args if o != GRIPPER and o in movable))


__all__ = ["GRIPPER", "abstract", "atoms_from_contacts", "contacts_of", "finger_gap",
           "leaning_on_hand", "reach_distance"]
