"""Average precision in the Omni3D (COCO-style) protocol, for any IoU matrix. numpy only.

Per (image, category): detections sorted by score (stable, highest first), at most ``max_dets``;
ground truths that are ignored (flag, or depth outside the bin) sorted last. For each IoU threshold
t, each detection in turn takes the unmatched ground truth with the highest IoU >= t, preferring
non-ignored ones (once matched to a regular gt it never moves to an ignored one). A detection
matched to an ignored gt, or unmatched with its own depth outside the bin, is ignored.
Per category, all images' detections are merged by score (stable); precision is made
monotonically non-increasing from the right and read at 101 recall points linspace(0, 1, 101)
(0 beyond the last recall reached); AP = mean of those 101 values. A category without any
non-ignored gt has no AP (NaN, excluded from means).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

__all__ = ["IOU_THRESHOLDS_3D", "RECALL_THRESHOLDS", "DEPTH_BINS", "ImageEval", "match_image",
           "accumulate", "average_precision"]

#: Omni3D 3D IoU thresholds 0.05, 0.10, ..., 0.50; AP3D is the mean over them.
IOU_THRESHOLDS_3D = np.linspace(0.05, 0.5, 10)
#: 101-point interpolation.
RECALL_THRESHOLDS = np.linspace(0.0, 1.0, 101)
#: Omni3D depth bins in metres (object centre z in the camera frame), bounds inclusive.
DEPTH_BINS = {"all": (0.0, 1e5), "near": (0.0, 10.0), "medium": (10.0, 35.0), "far": (35.0, 1e5)}


@dataclass
class ImageEval:
    """Matching result of one (image, category) for T thresholds."""
    scores: np.ndarray                 # (D,) detection scores, sorted descending
    dt_matched: np.ndarray             # (T, D) bool
    dt_ignore: np.ndarray              # (T, D) bool
    gt_ignore: np.ndarray              # (G,) bool
    dt_match_index: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), int))  # (T, D) gt idx or -1


def match_image(ious: Any, scores: Any, gt_ignore: Any = None, gt_depth: Any = None, dt_depth: Any = None,
                depth_range: tuple[float, float] = (0.0, 1e5), iou_thresholds: Sequence[float] = IOU_THRESHOLDS_3D,
                max_dets: int = 100) -> ImageEval:
    """Greedy score-ordered matching for one image and category.

    Args:
        ious: (D, G) IoU of detection i with ground truth j (any order of detections).
        scores: (D,) detection scores.
        gt_ignore: (G,) bool; ignored gts can absorb detections but do not count.
        gt_depth, dt_depth: (G,), (D,) depths used for the bin ``depth_range`` (inclusive).
    Returns:
        :class:`ImageEval` with detections re-sorted by score (gt order is the input order).
    """
    scores = np.asarray(scores, dtype=np.float64).reshape(-1)
    D = len(scores)
    ious = np.asarray(ious, dtype=np.float64).reshape(D, -1) if D else np.zeros((0, 0))
    G = ious.shape[1] if D else (0 if gt_ignore is None else len(np.asarray(gt_ignore)))
    thr = np.asarray(iou_thresholds, dtype=np.float64)
    T = len(thr)
    lo, hi = depth_range
    gi = np.zeros(G, bool) if gt_ignore is None else np.asarray(gt_ignore, bool).reshape(-1).copy()
    if len(gi) != G:
        raise ValueError(f"gt_ignore has {len(gi)} entries for {G} ground truths")
    if gt_depth is not None:
        gd = np.asarray(gt_depth, dtype=np.float64).reshape(-1)
        gi |= (gd < lo) | (gd > hi)
    order = np.argsort(-scores, kind="mergesort")[:max_dets]
    scores_s = scores[order]
    D = len(order)
    iou_s = ious[order] if D else np.zeros((0, G))
    gorder = np.argsort(gi, kind="mergesort").tolist()   # regular gts first
    gil = gi.tolist()
    rows = iou_s.tolist()
    dtm = np.full((T, D), -1, dtype=int)
    for t, th in enumerate(thr.tolist()):
        taken = [False] * G
        lo_t = min(th, 1 - 1e-10)
        for d in range(D):
            row = rows[d]
            best, m = lo_t, -1
            for g in gorder:
                if taken[g]:
                    continue
                if m > -1 and not gil[m] and gil[g]:
                    break                                # holds a regular gt: never move to an ignored one
                if row[g] < best:
                    continue
                best, m = row[g], g
            if m > -1:
                dtm[t, d] = m
                taken[m] = True
    matched = dtm >= 0
    dt_ig = np.zeros((T, D), bool)
    dt_ig[matched] = gi[dtm[matched]]
    if dt_depth is not None and D:
        dd = np.asarray(dt_depth, dtype=np.float64).reshape(-1)[order]
        outside = (dd < lo) | (dd > hi)
        dt_ig |= ~matched & outside[None, :]
    return ImageEval(scores_s, matched, dt_ig, gi, dtm)


def accumulate(evals: Sequence[ImageEval], recall_thresholds: np.ndarray = RECALL_THRESHOLDS
               ) -> tuple[np.ndarray, np.ndarray]:
    """Merge one category's image evaluations -> (precision (T, R), recall (T,)); NaN if no gt."""
    evals = [e for e in evals if e is not None]
    R = len(recall_thresholds)
    T = max((e.dt_matched.shape[0] for e in evals), default=0)
    npig = int(sum(int((~e.gt_ignore).sum()) for e in evals))
    if T == 0 or npig == 0:
        return np.full((max(T, 1), R), np.nan), np.full(max(T, 1), np.nan)
    scores = np.concatenate([e.scores for e in evals])
    inds = np.argsort(-scores, kind="mergesort")
    dtm = np.concatenate([e.dt_matched for e in evals], axis=1)[:, inds]
    dti = np.concatenate([e.dt_ignore for e in evals], axis=1)[:, inds]
    tps = np.cumsum(dtm & ~dti, axis=1).astype(np.float64)
    fps = np.cumsum(~dtm & ~dti, axis=1).astype(np.float64)
    precision = np.zeros((T, R))
    recall = np.zeros(T)
    for t in range(T):
        tp, fp = tps[t], fps[t]
        rc = tp / npig
        pr = tp / (tp + fp + np.spacing(1))
        recall[t] = rc[-1] if len(rc) else 0.0
        pr = np.maximum.accumulate(pr[::-1])[::-1] if len(pr) else pr    # non-increasing envelope
        idx = np.searchsorted(rc, recall_thresholds, side="left")
        ok = idx < len(pr)
        precision[t, ok] = pr[idx[ok]]
    return precision, recall


def average_precision(precision: np.ndarray) -> np.ndarray:
    """AP per threshold (T,) from (T, R) interpolated precision (NaN stays NaN)."""
    return np.asarray(precision, dtype=np.float64).mean(axis=-1)
