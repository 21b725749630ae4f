"""Geometry shared by every target, backend and adapter (numpy; batched functions also take torch)."""
from .camera import Camera, decompose_projection, rq_decompose, validate_K
from .canvas import expand_canvas, footprint, make_canvas, valid_canvas
from .cuboids import (EDGES, clip_boxes, clipped_projection_boxes, cuboid_corners, omni3d_extent,
                      pose_from_corners)
from .homography import apply_homography, homography, w_plane
from .mirrors import CORNER_SIGNS, chirality_fix, corner_permutation, mirror_matrix, mirrored_camera
from .rotations import angles_from_rotation, camera_orientation, camera_rotation, is_rotation, rot_x, rot_y, rot_z

__all__ = [
    "Camera", "decompose_projection", "rq_decompose", "validate_K",
    "expand_canvas", "footprint", "make_canvas", "valid_canvas",
    "EDGES", "clip_boxes", "clipped_projection_boxes", "cuboid_corners", "omni3d_extent", "pose_from_corners",
    "apply_homography", "homography", "w_plane",
    "CORNER_SIGNS", "chirality_fix", "corner_permutation", "mirror_matrix", "mirrored_camera",
    "angles_from_rotation", "camera_orientation", "camera_rotation", "is_rotation", "rot_x", "rot_y", "rot_z",
]
