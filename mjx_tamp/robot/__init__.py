"""The arm and gripper model."""

from mjx_tamp.robot.panda import (
    DH,
    HOME,
    JOINT_LIMITS,
    MAX_OPENING,
    N_ARM,
    TCP_OFFSET,
    Gains,
    forward_kinematics_np,
    panda_xml,
)

__all__ = [
    "DH",
    "HOME",
    "JOINT_LIMITS",
    "MAX_OPENING",
    "N_ARM",
    "TCP_OFFSET",
    "Gains",
    "forward_kinematics_np",
    "panda_xml",
]

# isort: split
# Batched IK, collision checking and BiRRT.
from mjx_tamp.robot.birrt import BiRRTConfig, MotionPlan, PlanStatus, plan_birrt, resample, shortcut
from mjx_tamp.robot.collision import CollisionChecker
from mjx_tamp.robot.ik import IKConfig, IKResult, fk, fk_pose, jacobian, solve_ik

__all__ += [
    "BiRRTConfig",
    "CollisionChecker",
    "IKConfig",
    "IKResult",
    "MotionPlan",
    "PlanStatus",
    "plan_birrt",
    "fk",
    "fk_pose",
    "jacobian",
    "resample",
    "shortcut",
    "solve_ik",
]
