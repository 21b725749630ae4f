"""Geometry shared by every target, backend and adapter (numpy; batched functions also take torch)."""
from .camera import (Camera, check_intrinsics, decompose_projection, resize_matrix, resize_pixels, rq_decompose,
                     validate_K)
from .canvas import expand_canvas, footprint, make_canvas, valid_canvas
from .cuboids import (EDGES, clip_boxes, clipped_projection_boxes, cuboid_corners, cuboid_similarity,
                      omni3d_extent, omni3d_size, pose_from_corners)
from .homography import MIN_W, apply_homography, corner_w, exact_flip, homography, may_fall_behind, w_plane
from .mirrors import (CORNER_SIGNS, FREE_AXIS, check_free_axis, chirality_fix, corner_permutation, mirror_matrix,
                      mirrored_camera)
from .sampling import INTERPOLATIONS, Interpolation, check_interpolation, inside_canvas
from .rotations import angles_from_rotation, camera_orientation, camera_rotation, is_rotation, rot_x, rot_y, rot_z

__all__ = [
    "Camera", "check_intrinsics", "decompose_projection", "resize_matrix", "resize_pixels", "rq_decompose",
    "validate_K",
    "expand_canvas", "footprint", "make_canvas", "valid_canvas",
    "EDGES", "clip_boxes", "clipped_projection_boxes", "cuboid_corners", "cuboid_similarity", "omni3d_extent",
    "omni3d_size", "pose_from_corners",
    "MIN_W", "apply_homography", "corner_w", "exact_flip", "homography", "may_fall_behind", "w_plane",
    "INTERPOLATIONS", "Interpolation", "check_interpolation", "inside_canvas",
    "CORNER_SIGNS", "FREE_AXIS", "check_free_axis", "chirality_fix", "corner_permutation", "mirror_matrix",
    "mirrored_camera",
    "angles_from_rotation", "camera_orientation", "camera_rotation", "is_rotation", "rot_x", "rot_y", "rot_z",
]
