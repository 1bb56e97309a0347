"""Arm collision checking with MuJoCo's native collision detection.

A checker (built from a scene by :func:`mjx_tamp.sim.collision.make_checker`) holds a copy of
the scene compiled with the arm's link capsules colliding (``SceneSpec(..., arm_collides=True)``)
whose contact bits are rewritten the copy's contact bits so that only
robot-versus-obstacle pairs are ever tested: the robot (arm links, hand, fingers) collides with
the table, the fixtures and the movable objects, except the ``allowed`` ones (the held object and
the object to contact), which are ignored entirely, as are obstacle-obstacle pairs (objects
resting on the table). The floor plane counts as an obstacle. Self-collision of the arm is
left to the joint limits.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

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
