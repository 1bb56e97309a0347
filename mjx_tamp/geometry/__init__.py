"""Poses, shapes and surface sampling; objects from mesh and description files."""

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

# isort: split

from mjx_tamp.geometry.description import (
    DESCRIPTION_SUFFIXES,
    load_description,
    load_object,
)
from mjx_tamp.geometry.mesh_import import (
    DEFAULT_DENSITY,
    DEFAULT_FRICTION,
    LIMITS,
    MAX_HULLS,
    MESH_SUFFIXES,
    Limits,
    load_mesh,
    simplify_hull,
    upright_transform,
)

__all__ = [
    "DEFAULT_DENSITY",
    "DEFAULT_FRICTION",
    "DESCRIPTION_SUFFIXES",
    "LIMITS",
    "Limits",
    "MAX_HULLS",
    "MESH_SUFFIXES",
    "load_description",
    "load_mesh",
    "load_object",
    "simplify_hull",
    "upright_transform",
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
