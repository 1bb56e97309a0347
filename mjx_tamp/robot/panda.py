"""A 7-DoF arm with the Franka Emika Panda's published kinematics and a parallel-jaw gripper.

Kinematics are the manufacturer's modified (Craig) Denavit-Hartenberg parameters; the links
are collision capsules between consecutive joint frames, the hand a box, the fingers two slide
joints of 0-4 cm each (8 cm opening). Joint-space position actuators drive all joints; the arm's
bodies are gravity-compensated (``gravcomp``) so that position gains need not fight gravity.
"""

from __future__ import annotations

import dataclasses

import numpy as np

# (a_{i-1}, d_i, alpha_{i-1}) for joints 1..7, then the flange (fixed).
DH = np.array(
    [
        [0.0, 0.333, 0.0],
        [0.0, 0.0, -np.pi / 2],
        [0.0, 0.316, np.pi / 2],
        [0.0825, 0.0, np.pi / 2],
        [-0.0825, 0.384, -np.pi / 2],
        [0.0, 0.0, np.pi / 2],
        [0.088, 0.0, np.pi / 2],
    ]
)
FLANGE_D = 0.107
JOINT_LIMITS = np.array(
    [
        [-2.8973, 2.8973],
        [-1.7628, 1.7628],
        [-2.8973, 2.8973],
        [-3.0718, -0.0698],
        [-2.8973, 2.8973],
        [-0.0175, 3.7525],
        [-2.8973, 2.8973],
    ]
)
HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
HAND_YAW = -np.pi / 4  # the hand is mounted rotated about the flange z axis
TCP_OFFSET = 0.1034  # flange to the point between the finger pads, along the flange z axis
FINGER_BASE = 0.0584  # flange to the fingers' base
FINGER_TRAVEL = 0.04  # per finger: the gripper opens to 2 * 0.04 = 8 cm
FINGER_HALF = (0.009, 0.011, 0.025)  # finger box half extents: x, y (closing), z (length);
# the tips end 5 mm past the TCP, so a grasp centred 5 mm or more above a surface clears it
MAX_OPENING = 2 * FINGER_TRAVEL
HAND_HALF = (0.03, 0.1, 0.029)  # the hand's collision box half extents, hand frame
HAND_Z = 0.029  # its centre's offset along the hand's z axis
SQUEEZE = 0.03  # how far past the closed stop a closing finger aims (m): ~30 N of grip
FINGER_KV = 150.0
"""The finger servo's damping (N s/m). With the force capped at ``finger_force`` the fingers
close at about 0.36 m/s (1.8 mm a 5 ms step; at 50 they reached 0.56 m/s and more): a pad that
meets a thin tool's side near its top stops there instead of driving into it until the contact
turns over the top and presses the tool into the table."""
PAD_SOLIMP = (0.99, 0.999, 0.001)
"""The finger pads' contact impedance (MuJoCo's solimp dmin, dmax, width; the default is 0.9,
0.95, 0.001). MuJoCo's soft friction lets a contact under a steady tangential load creep at a
rate that grows with 1 - d: at the default, a 550 g hook held near the end of its handle slid
out of the fingers within a pull, and stiffer pad contacts keep it (docs/simulation.md)."""
PAD_SOLMIX = 30.0
"""The pads' solmix: their solimp outweighs an object's (MuJoCo's default solmix of 1) 30 to 1,
while an object with its own contact time constant (``scene.SOLMIX_OWN``) still outweighs the
pads."""
N_ARM = 7
REACH = 0.80
"""Horizontal distance (m) from the base within which IK finds a top-down hand pose at table
height, in some heading (``tests/test_ik.py`` checks a pose on either side of it)."""
SHOULDER_Z = 0.333
"""Height (m) of joint 2's axis above the base: the shoulder the arm's span is measured from."""
SPAN = 0.95
"""No TCP pose lies farther than this (m) from the shoulder (the arm's farthest reach over the
joint limits, with a little margin), so IK is not tried beyond it."""
LINK_RADIUS = 0.055
LINK_MASSES = (2.7, 2.7, 2.5, 2.5, 2.6, 1.5, 0.5)  # kg, links 1-7 (approximate)

# Collision bits: contact happens where (contype_a & conaffinity_b) | (contype_b & conaffinity_a).
WORLD_BIT, OBJECT_BIT, GRIPPER_BIT, ARM_BIT = 1, 2, 4, 8


@dataclasses.dataclass(frozen=True)
class Gains:
    """Position-servo gains: arm kp (N m/rad) and damping, finger kp (N/m) and force limit (N)."""

    arm_kp: float = 2000.0
    arm_kv: float = 120.0
    finger_kp: float = 1000.0
    finger_force: float = 20.0  # per finger; soft contacts squeeze light objects out above this


def _body_frame(a: float, d: float, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """Modified DH: RotX(alpha) TransX(a) [RotZ(theta)] TransZ(d) -> body pos, quat at theta=0."""
    pos = np.array([a, -np.sin(alpha) * d, np.cos(alpha) * d])
    quat = np.array([np.cos(alpha / 2), np.sin(alpha / 2), 0.0, 0.0])
    return pos, quat


def _fmt(v) -> str:
    return " ".join(f"{x:.12g}" for x in np.asarray(v, dtype=float).ravel())


def panda_xml(base_pos=(0.0, 0.0, 0.0), gains: Gains = Gains(), arm_collides: bool = False
              ) -> tuple[str, str]:
    """The arm's worldbody and actuator MJCF fragments.

    Bodies ``link1``..``link7``, ``hand``, ``left_finger``, ``right_finger``; joints ``joint1``..
    ``joint7``, ``finger_left``, ``finger_right``; site ``tcp``. With ``arm_collides`` the link
    capsules collide with the world and objects (collision checking); otherwise only the hand and
    fingers do, which keeps MJX's contact set small during rollouts.
    """
    link_aff = (WORLD_BIT | OBJECT_BIT) if arm_collides else 0
    link_geom = (f'contype="{ARM_BIT}" conaffinity="{link_aff}" group="0" '
                 'rgba="0.92 0.92 0.95 1"')
    frames = [_body_frame(*row) for row in DH]
    body_pos = [f[0] for f in frames] + [np.array([0.0, 0.0, FLANGE_D])]
    open_tags: list[str] = []
    # Base: a capsule from the floor of the base to the shoulder.
    parts = [
        f'<body name="link0" pos="{_fmt(base_pos)}">',
        f'<geom name="link0_col" type="capsule" size="0.07" fromto="0 0 0.03 0 0 0.2" '
        f'{link_geom}/>',
    ]
    for i in range(N_ARM):
        pos, quat = frames[i]
        lo, hi = JOINT_LIMITS[i]
        nxt = body_pos[i + 1]
        parts.append(f'<body name="link{i + 1}" pos="{_fmt(pos)}" quat="{_fmt(quat)}" '
                     f'gravcomp="1">')
        parts.append(f'<inertial pos="{_fmt(nxt / 2)}" mass="{LINK_MASSES[i]}"'
                     ' diaginertia="0.02 0.02 0.01"/>')
        parts.append(f'<joint name="joint{i + 1}" axis="0 0 1" range="{lo} {hi}" '
                     'damping="1" armature="0.1"/>')
        if np.linalg.norm(nxt) > 1e-6:
            parts.append(f'<geom name="link{i + 1}_col" type="capsule" size="{LINK_RADIUS}" '
                         f'fromto="0 0 0 {_fmt(nxt)}" {link_geom}/>')
        open_tags.append("</body>")
    hand_quat = [np.cos(HAND_YAW / 2), 0, 0, np.sin(HAND_YAW / 2)]
    grip = f'contype="{GRIPPER_BIT}" conaffinity="{WORLD_BIT | OBJECT_BIT}"'
    fx, fy, fz = FINGER_HALF
    fzc = FINGER_BASE + fz
    parts += [
        f'<body name="hand" pos="0 0 {FLANGE_D}" quat="{_fmt(hand_quat)}" gravcomp="1">',
        '<inertial pos="0 0 0.03" mass="0.7" diaginertia="0.003 0.0005 0.003"/>',
        f'<geom name="hand_col" type="box" size="{_fmt(HAND_HALF)}" pos="0 0 {HAND_Z}" {grip} '
        'rgba="0.95 0.95 0.97 1"/>',
        f'<site name="tcp" pos="0 0 {TCP_OFFSET}" size="0.005" rgba="1 0 0 0.5"/>',
    ]
    for side, sign in (("left", 1), ("right", -1)):
        parts += [
            f'<body name="{side}_finger" pos="0 0 0" gravcomp="1">',
            '<inertial pos="0 0 0.08" mass="0.05" diaginertia="1e-5 1e-5 1e-5"/>',
            f'<joint name="finger_{side}" type="slide" axis="0 {sign} 0" '
            f'range="0 {FINGER_TRAVEL}" damping="5" armature="1.0"/>',
            f'<geom name="{side}_finger_col" type="box" size="{fx} {fy} {fz}" '
            f'pos="0 {sign * fy} {fzc}" {grip} friction="1.2 0.02 0.001" condim="4" '
            f'solimp="{_fmt(PAD_SOLIMP)}" solmix="{PAD_SOLMIX:g}" rgba="0.25 0.25 0.28 1"/>',
            "</body>",
        ]
    parts.append("</body>")  # hand
    parts += open_tags[::-1]
    parts.append("</body>")  # link0
    act = [
        f'<position name="act{i + 1}" joint="joint{i + 1}" kp="{gains.arm_kp}" '
        f'kv="{gains.arm_kv}" ctrlrange="{lo} {hi}"/>'
        for i, (lo, hi) in enumerate(JOINT_LIMITS)
    ]
    # The finger servo's target is stretched so that command 0 ("closed") aims SQUEEZE past
    # the closed stop: a closed gripper then presses with ~kp * SQUEEZE whatever the object's
    # width, like the real hand's force-controlled grasp, while command FINGER_TRAVEL is open.
    scale = (FINGER_TRAVEL + SQUEEZE) / FINGER_TRAVEL
    kp, kv = gains.finger_kp, FINGER_KV
    act += [
        f'<general name="act_finger_{side}" joint="finger_{side}" ctrlrange="0 {FINGER_TRAVEL}" '
        f'gainprm="{kp * scale:.12g}" biasprm="{-kp * SQUEEZE:.12g} {-kp:.12g} {-kv:.12g}" '
        f'biastype="affine" forcerange="-{gains.finger_force} {gains.finger_force}"/>'
        for side in ("left", "right")
    ]
    return "\n".join(parts), "\n".join(act)


def forward_kinematics_np(q: np.ndarray, base_pos=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The TCP's homogeneous pose (4, 4) in the world for joint angles ``q`` (7,); a reference."""
    mat = np.eye(4)
    mat[:3, 3] = base_pos
    for (a, d, alpha), theta in zip(DH, q, strict=True):
        ca, sa, ct, st = np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta)
        mat = mat @ np.array(
            [[ct, -st, 0, a], [st * ca, ct * ca, -sa, -sa * d], [st * sa, ct * sa, ca, ca * d],
             [0, 0, 0, 1]]
        )
    ch, sh = np.cos(HAND_YAW), np.sin(HAND_YAW)
    tail = np.array([[ch, -sh, 0, 0], [sh, ch, 0, 0], [0, 0, 1, FLANGE_D + TCP_OFFSET],
                     [0, 0, 0, 1]])
    return mat @ tail
