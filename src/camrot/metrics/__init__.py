"""Evaluation metrics of the paper: exact IoU3D, pose errors, Omni3D AP3D, depth metrics (numpy only).

Definitions: docs/metrics.md.
"""
from .ap import DEPTH_BINS, IOU_THRESHOLDS_3D, RECALL_THRESHOLDS, accumulate, average_precision, match_image
from .depth import METRIC_NAMES, crop_mask, depth_metrics, eval_mask, evaluate_depth, kb_crop
from .iou3d import box_volume, fit_boxes, intersection_volume, iou3d, iou3d_bruteforce
from .omni3d_eval import evaluate_omni3d, format_table
from .pose import (BOX_SYMMETRIES, OMNI3D, OMNINOCS, AxisConvention, gravity_error, heading_error, pose_errors,
                   rot_error, rot_error_symmetric, size_error, summarize_pose_errors, trans_error)

__all__ = [
    "iou3d", "intersection_volume", "box_volume", "fit_boxes", "iou3d_bruteforce",
    "AxisConvention", "OMNI3D", "OMNINOCS", "BOX_SYMMETRIES", "trans_error", "rot_error", "rot_error_symmetric",
    "size_error", "gravity_error", "heading_error", "pose_errors", "summarize_pose_errors",
    "IOU_THRESHOLDS_3D", "RECALL_THRESHOLDS", "DEPTH_BINS", "match_image", "accumulate", "average_precision",
    "evaluate_omni3d", "format_table",
    "METRIC_NAMES", "depth_metrics", "eval_mask", "crop_mask", "evaluate_depth", "kb_crop",
]
