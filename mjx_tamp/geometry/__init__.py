"""Poses, shapes and surface sampling."""

from mjx_tamp.geometry.pose import (
    Pose,
    axis_angle_to_quat,
    matrix_to_quat,
    quat_conj,
    quat_mul,
    quat_rotate,
    quat_to_matrix,
    yaw_to_quat,
)
from mjx_tamp.geometry.shapes import (
    GeomKind,
    Part,
    Shape,
    SurfaceCloud,
    box,
    capsule,
    convex,
    frustum_vertices,
    prism_vertices,
    sample_surface,
    sphere,
)

__all__ = [
    "box",
    "capsule",
    "convex",
    "frustum_vertices",
    "prism_vertices",
    "sphere",
    "GeomKind",
    "Part",
    "Pose",
    "Shape",
    "SurfaceCloud",
    "axis_angle_to_quat",
    "matrix_to_quat",
    "quat_conj",
    "quat_mul",
    "quat_rotate",
    "quat_to_matrix",
    "sample_surface",
    "yaw_to_quat",
]
