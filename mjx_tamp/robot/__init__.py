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
