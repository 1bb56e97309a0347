"""The cheap geometric checks shared by the generic samplers and the learned ones.

Each check works on the N candidates of one state (shapes below) so that a sampler maps it over
its batch of states with ``jax.lax.map`` (bounded memory); :func:`per_state` does that mapping
for callers holding (B, N) candidates. Every function here is pure and jittable.

- :func:`grasp_clear`: the hand and the swept fingers keep ``clearance`` from every obstacle box
  and no point of the grasped object lies deeper than ``self_tol`` inside them;
- :func:`grip_depth`: how much of the object a grasp holds between its pads along the approach;
- :func:`closing_width`: how far apart the fingers stop when they close at a TCP pose (the
  outermost object points in the fingers' footprint), for grasps that do not come from a pair;
- :func:`points_clear`: no check point of a posed body lies deeper than ``tol`` inside an
  obstacle box (P and C);
- :func:`hull_depth`: how deep posed points go into a body's convex pieces, exactly (C's target);
- :func:`first_touch`: how far a body moved along a line goes before it first touches another
  body's convex pieces (to bring a learned contact onto the target's face), and
  :func:`touch_point` where it touches;
- :func:`support_top`: where a vertical line leaves a support's convex pieces upwards (to rest a
  placed object on it).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mjx_tamp.geometry import Pose
from mjx_tamp.robot import panda
from mjx_tamp.samplers import bodies

Array = jax.Array


def per_state(fn, *batched):
    """``fn`` applied to each state's slice of the (B, ...) pytrees ``batched``, one state at a
    time (``jax.lax.map``); returns the stacked results (B, ...)."""
    return jax.lax.map(lambda args: fn(*args), batched)


def grasp_clear(tcp: Pose, width: Array, self_points: Array, obj_pose: Pose,
                obstacles: bodies.Boxes, clearance: float, self_tol: float) -> Array:
    """(N,) bool: the gripper at ``tcp`` (Pose (N,), object frame) closed on ``width`` (N,) m
    clears the obstacles (Boxes (K,), world) by ``clearance`` and the object's own points
    ``self_points`` (S, 3) (object frame) by ``self_tol``; ``obj_pose`` Pose () world."""
    grip = bodies.gripper_boxes(width)  # (N, 3) in the TCP frame
    local = grip.transform(Pose(tcp.pos[:, None], tcp.quat[:, None]))  # object frame
    depth = bodies.depth_in_boxes(self_points[None, None], bodies.Boxes(
        local.center[..., None, :], local.rot[..., None, :, :], local.half[..., None, :]))
    self_ok = jnp.all(depth <= self_tol, axis=(-1, -2))
    world = local.transform(Pose(obj_pose.pos, obj_pose.quat))
    sep = bodies.box_separation(
        bodies.Boxes(world.center[..., None, :], world.rot[..., None, :, :],
                     world.half[..., None, :]),
        bodies.Boxes(obstacles.center, obstacles.rot, obstacles.half))  # (N, 3, K)
    return self_ok & jnp.all(sep >= clearance, axis=(-1, -2))


GRIP_SIDE_TOL = 5e-4
"""Points this far (m) outside the closed fingers' inner faces still count as between them."""


def grip_depth(tcp: Pose, width: Array, points: Array) -> Array:
    """(N,): the length (m) along the approach over which the pads of the gripper at ``tcp``
    (Pose (N,), object frame) closed on ``width`` (N,) have the object between them: from the
    finger tips back to the object point between the pads (``points`` (S, 3), object frame)
    nearest the palm, at most the pads' length; 0 where no point lies between them."""
    fx, _, fz = panda.FINGER_HALF
    z0 = panda.FINGER_BASE - panda.TCP_OFFSET
    tip = z0 + 2 * fz
    local = jnp.einsum("nji,nsj->nsi", tcp.rotation(), points[None] - tcp.pos[:, None])
    between = ((jnp.abs(local[..., 0]) <= fx)
               & (jnp.abs(local[..., 1]) <= width[:, None] / 2 + GRIP_SIDE_TOL)
               & (local[..., 2] <= tip))
    nearest = jnp.min(jnp.where(between, jnp.maximum(local[..., 2], z0), jnp.inf), -1)
    return jnp.where(jnp.isfinite(nearest), tip - nearest, 0.0)


def closing_width(tcp: Pose, points: Array) -> tuple[Array, Array]:
    """Where the fingers stop when they close at ``tcp`` (Pose (N,), object frame) on an object
    with surface ``points`` (S, 3), object frame.

    The fingers' footprint is the finger box's x-z extent (TCP frame); the fingers slide along y
    and stop at the outermost object points in it: width (N,) = 2 max |y| over those points.
    ``between`` (N,) is True when the footprint holds object points on both sides of the TCP
    (the object lies between the fingers); otherwise the width is 0.
    """
    fx, _, fz = panda.FINGER_HALF
    z0 = panda.FINGER_BASE - panda.TCP_OFFSET
    local = jnp.einsum("nji,nsj->nsi", tcp.rotation(), points[None] - tcp.pos[:, None])
    inside = ((jnp.abs(local[..., 0]) <= fx) & (local[..., 2] >= z0)
              & (local[..., 2] <= z0 + 2 * fz))
    y = local[..., 1]
    pos = jnp.any(inside & (y > 0), -1)
    neg = jnp.any(inside & (y < 0), -1)
    width = 2 * jnp.max(jnp.where(inside, jnp.abs(y), 0.0), -1)
    between = pos & neg
    return jnp.where(between, width, 0.0), between


def posed_points(world: Pose, points: Array) -> Array:
    """Points (S, 3) of a body in its frame, posed by ``world`` (N,): (N, S, 3)."""
    return jnp.einsum("nij,sj->nsi", world.rotation(), points) + world.pos[:, None]


def points_clear(world: Pose, points: Array, obstacles: bodies.Boxes, tol: float) -> Array:
    """(N,) bool: no point (S, 3) of the body posed by ``world`` (Pose (N,)) lies deeper than
    ``tol`` inside an obstacle box (Boxes (K,), world)."""
    depth = bodies.depth_in_boxes(posed_points(world, points)[..., None, :], obstacles)
    return jnp.all(depth <= tol, axis=(-1, -2))


def hull_depth(world: Pose, points: Array, hull_pose: Pose, planes: Array) -> Array:
    """(N,): the deepest any point (S, 3) of the body posed by ``world`` (Pose (N,)) lies inside
    a convex piece (``planes`` (P, F, 4): outward unit normal, offset; n . x + d <= 0 inside)
    of the body posed by ``hull_pose`` (Pose ()). Negative when every point is outside: then
    minus a lower bound on the gap (the distance to the nearest face plane)."""
    pts = posed_points(world, points)  # (N, S, 3) world
    local = hull_pose.inverse().apply(pts)
    signed = jnp.einsum("pfj,nsj->nspf", planes[..., :3], local) + planes[..., 3]
    return jnp.max(-jnp.max(signed, -1), axis=(-1, -2))


def first_touch(pose: Pose, points: Array, direction: Array, planes: Array) -> tuple[Array, Array]:
    """(t (N,), hit (N,)): swept along ``direction`` (N, 3, unit) from far behind, the body
    whose points (S, 3) ``pose`` (Pose (N,)) places in the frame of the convex pieces
    ``planes`` (P, F, 4) first touches one when moved by t from its pose: negative when it
    touched before getting there (it penetrates a piece, or lies past one). ``hit`` is False,
    and t 0, where no point's line crosses any piece."""
    t, hit, _, _ = touch_point(pose, points, direction, planes)
    return t, hit


TOUCH_BAND = 1e-3
"""Points within this (m) of the first to touch touch together (a flat face meets a flat side)."""


def touch_point(pose: Pose, points: Array, direction: Array, planes: Array
                ) -> tuple[Array, Array, Array, Array]:
    """:func:`first_touch`'s (t, hit), where the body touches (N, 3) and the outward normal
    of the face it first touches (N, 3), in the pieces' frame: the mean of the points that
    touch within TOUCH_BAND of the first, moved by t (both meaningless where ``hit`` is
    False)."""
    local = posed_points(pose, points)  # (N, S, 3)
    g = jnp.einsum("pfj,nsj->nspf", planes[..., :3], local) + planes[..., 3]
    h = jnp.einsum("pfj,nj->npf", planes[..., :3], direction)[:, None]  # (N, 1, P, F)
    safe = jnp.where(jnp.abs(h) > 1e-9, h, 1.0)
    cross = -g / safe  # where the line meets each face plane
    entering = jnp.where(h < -1e-9, cross, -jnp.inf)
    t_in = jnp.max(entering, -1)  # (N, S, P): enters the piece
    face = jnp.argmax(entering, -1)
    t_out = jnp.min(jnp.where(h > 1e-9, cross, jnp.inf), -1)
    along = jnp.all(jnp.where(jnp.abs(h) <= 1e-9, g <= 0, True), -1)  # inside parallel faces
    meets = along & (t_in <= t_out) & jnp.isfinite(t_in)
    n, s, p = t_in.shape
    per = jnp.where(meets, t_in, jnp.inf).reshape(n, s * p)
    first = jnp.argmin(per, -1)
    t = jnp.take_along_axis(per, first[:, None], -1)[:, 0]
    hit = jnp.isfinite(t)
    t = jnp.where(hit, t, 0.0)
    band = (jnp.min(per.reshape(n, s, p), -1) <= t[:, None] + TOUCH_BAND)[..., None]  # (N, S, 1)
    at = (jnp.sum(jnp.where(band, local, 0.0), 1) / jnp.maximum(jnp.sum(band, 1), 1)
          + t[:, None] * direction)
    f = jnp.take_along_axis(face.reshape(n, s * p), first[:, None], -1)[:, 0]
    return t, hit, at, planes[first % p, f, :3]


def support_top(planes: Array, xy: Array) -> tuple[Array, Array, Array]:
    """Where vertical lines through ``xy`` (n, 2) leave convex pieces (``planes`` (P, F, 4),
    world) upwards: the highest top over the pieces they cross, z (n,), its face normal
    (n, 3), and whether any piece is crossed (n,)."""
    nrm, d = planes[..., :3], planes[..., 3]  # (P, F, 3), (P, F)
    lin = jnp.einsum("pfj,nj->npf", nrm[..., :2], xy) + d  # n_xy . xy + d
    nz = nrm[..., 2]
    up, down = nz > 1e-6, nz < -1e-6
    bound = -lin / jnp.where(jnp.abs(nz) > 1e-6, nz, 1.0)  # z where the line meets the plane
    top = jnp.min(jnp.where(up, bound, jnp.inf), -1)  # (n, P)
    bottom = jnp.max(jnp.where(down, bound, -jnp.inf), -1)
    side_ok = jnp.all(jnp.where(up | down, True, lin <= 1e-6), -1)
    crossed = side_ok & (bottom <= top) & jnp.isfinite(top)
    z = jnp.where(crossed, top, -jnp.inf)
    piece = jnp.argmax(z, -1)  # (n,)
    z_top = jnp.take_along_axis(z, piece[:, None], -1)[:, 0]
    face = jnp.argmin(jnp.where(up, bound, jnp.inf)[jnp.arange(xy.shape[0]), piece], -1)
    return z_top, nrm[piece, face], jnp.any(crossed, -1)


def world_planes(planes: Array, pose: Pose) -> Array:
    """Face planes (P, F, 4) in a body's frame -> the world, for the body at ``pose`` ()."""
    n = pose.rotate(planes[..., :3])
    return jnp.concatenate([n, planes[..., 3:] - jnp.sum(n * pose.pos, -1, keepdims=True)], -1)
