"""Scene-aware construction of the arm's collision checker
(:class:`mjx_tamp.robot.collision.CollisionChecker`): the scene compiled with the arm's links
colliding, and the contact bits that leave only robot-versus-obstacle pairs."""

from __future__ import annotations

import copy
import dataclasses

import mujoco
import numpy as np

from mjx_tamp.errors import ParameterError, UnknownNameError
from mjx_tamp.robot import panda
from mjx_tamp.robot.collision import CollisionChecker
from mjx_tamp.sim.scene import Scene, build_scene


def collision_scene(scene: Scene) -> Scene:
    """``scene`` recompiled with the arm's links colliding."""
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
