"""Arm collision checking with MuJoCo's native collision detection.

The checker compiles the scene once more with the arm's link capsules colliding
(``SceneSpec(..., arm_collides=True)``) and then rewrites the copy's contact bits so that only
robot-versus-obstacle pairs are ever tested: the robot (arm links, hand, fingers) collides with
the table, the fixtures and the movable objects, except the ``allowed`` ones (the held object and
the object to contact), which are ignored entirely, as are obstacle-obstacle pairs (objects
resting on the table). The floor plane counts as an obstacle. Self-collision of the arm is
left to the joint limits.
"""

from __future__ import annotations

import copy
import dataclasses
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from mjx_tamp.errors import ParameterError, UnknownNameError
from mjx_tamp.robot import panda

if TYPE_CHECKING:  # mjx_tamp.sim imports mjx_tamp.robot; import it lazily to keep no cycle
    from mjx_tamp.sim.scene import Scene

PENETRATION_TOL = 1e-4
"""A contact counts as a collision when its signed distance is below minus this (m)."""


@dataclasses.dataclass(frozen=True, eq=False)
class CollisionChecker:
    """A configuration-space collision test for one scene, one state of the other bodies and
    one set of allowed bodies. Build it with :func:`make_checker`.

    ``qpos`` (nq,) holds the objects' poses (the arm entries are overwritten per query).
    """

    model: mujoco.MjModel
    data: mujoco.MjData
    qpos: np.ndarray
    arm_adr: np.ndarray
    allowed: tuple[str, ...]

    def collides(self, q: np.ndarray) -> bool:
        """True when the arm at ``q`` (7,) penetrates an obstacle."""
        d = self.data
        d.qpos[:] = self.qpos
        d.qpos[self.arm_adr] = q
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_collision(self.model, d)
        if d.ncon == 0:
            return False
        return bool(np.any(d.contact.dist[: d.ncon] < -PENETRATION_TOL))

    def collides_batch(self, qs: np.ndarray) -> np.ndarray:
        """(n,) bool for configurations ``qs`` (n, 7)."""
        return np.array([self.collides(q) for q in np.asarray(qs)], bool)

    def segment_free(self, a: np.ndarray, b: np.ndarray, resolution: float = 0.02) -> bool:
        """True when the straight joint-space segment a -> b (both (7,)) is collision-free,
        checked every ``resolution`` rad of the largest joint change (end points included)."""
        steps = max(1, int(np.ceil(np.max(np.abs(b - a)) / resolution)))
        for t in np.linspace(0.0, 1.0, steps + 1)[1:]:
            if self.collides(a + t * (b - a)):
                return False
        return True

    def path_free(self, path: np.ndarray, resolution: float = 0.02) -> bool:
        """True when every segment of ``path`` (n, 7) is free and its first point too."""
        path = np.asarray(path)
        return not self.collides(path[0]) and all(
            self.segment_free(path[i], path[i + 1], resolution) for i in range(len(path) - 1))


def collision_scene(scene: Scene) -> Scene:
    """``scene`` recompiled with the arm's links colliding."""
    from mjx_tamp.sim.scene import build_scene

    return build_scene(dataclasses.replace(scene.spec, arm_collides=True))


def make_checker(scene: Scene, qpos: np.ndarray, allowed: tuple[str, ...] = (),
                 arm_scene: Scene | None = None) -> CollisionChecker:
    """A checker for the arm among the bodies of ``scene`` at ``qpos`` (nq,).

    ``allowed``: movable objects the robot may touch (the held object, the object to contact).
    ``arm_scene``: a precompiled :func:`collision_scene` of ``scene`` (compiled here if None).
    """
    qpos = np.asarray(qpos, np.float64)
    if qpos.shape != (scene.nq,):
        raise ParameterError(f"qpos must have shape ({scene.nq},), got {qpos.shape}")
    for name in allowed:
        if name not in scene.object_names:
            raise UnknownNameError("allowed object", name, scene.object_names)
    arm_scene = arm_scene or collision_scene(scene)
    model = copy.deepcopy(arm_scene.model)
    robot_bodies = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) for n in
                    [f"link{i}" for i in range(panda.N_ARM + 1)] +
                    ["hand", "left_finger", "right_finger"]}
    ignored = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) for n in allowed}
    for g in range(model.ngeom):
        body = int(model.geom_bodyid[g])
        if body in robot_bodies:  # robot: tested against obstacles only
            model.geom_contype[g], model.geom_conaffinity[g] = 0, 1
        elif body in ignored:
            model.geom_contype[g], model.geom_conaffinity[g] = 0, 0
        else:  # obstacle: table, fixtures, other objects, the floor
            model.geom_contype[g], model.geom_conaffinity[g] = 1, 0
    return CollisionChecker(model, mujoco.MjData(model), qpos.copy(), arm_scene.arm_qpos_adr,
                            tuple(allowed))
