"""Generic samplers G, P, C and T, and the Sampler protocol learned samplers also satisfy."""

from mjx_tamp.samplers.base import SampleCounter, Sampler, SamplerKind, Samples
from mjx_tamp.samplers.bodies import Boxes, box_separation, depth_in_boxes, gripper_boxes
from mjx_tamp.samplers.contact import PERP_TOL, ContactSampler, contact_object, sample_contacts
from mjx_tamp.samplers.grasp import (
    AntipodalPairs,
    GraspConfig,
    GraspParams,
    GraspSampler,
    antipodal_pairs,
    grasp_object,
    reachable_grasps,
    sample_grasps,
)
from mjx_tamp.samplers.placement import (
    PENETRATION_TOL,
    PLACE_NORMAL_Z,
    PlacementSampler,
    SurfaceParams,
    place_object,
    place_transform,
    sample_placements,
)
from mjx_tamp.samplers.trajectory import (
    PUSH_RANGE,
    PushConfig,
    PushTrajectory,
    plan_to_pose,
    sample_push,
)

__all__ = [
    "PENETRATION_TOL",
    "PERP_TOL",
    "PLACE_NORMAL_Z",
    "PUSH_RANGE",
    "AntipodalPairs",
    "Boxes",
    "ContactSampler",
    "GraspConfig",
    "GraspParams",
    "GraspSampler",
    "PlacementSampler",
    "PushConfig",
    "PushTrajectory",
    "SampleCounter",
    "Sampler",
    "SamplerKind",
    "Samples",
    "SurfaceParams",
    "antipodal_pairs",
    "box_separation",
    "contact_object",
    "depth_in_boxes",
    "grasp_object",
    "gripper_boxes",
    "place_object",
    "place_transform",
    "plan_to_pose",
    "reachable_grasps",
    "sample_contacts",
    "sample_grasps",
    "sample_placements",
    "sample_push",
]
