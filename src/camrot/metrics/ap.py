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

from ..geometry.checks import real_array, real_number, whole_number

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
                depth_range: tuple[float, float] = (0.0, 1e5), iou_thresholds: Sequence[float] | np.ndarray = IOU_THRESHOLDS_3D,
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
    scores = real_array("scores", scores, (None,))
    D = len(scores)
    ious = real_array("ious", ious)
    if ious.ndim != 2 or ious.shape[0] != D:
        if D or ious.size:
            raise ValueError(f"ious must have shape (D, G) with D = len(scores) = {D}, got {ious.shape}")
        ious = np.zeros((0, 0 if gt_ignore is None else len(np.asarray(gt_ignore))))
    G = ious.shape[1]
    thr = real_array("iou_thresholds", iou_thresholds, (None,))
    if ((thr < 0) | (thr > 1)).any():
        raise ValueError(f"iou_thresholds must lie in [0, 1], got {thr.tolist()}")
    T = len(thr)
    max_dets = whole_number("max_dets", max_dets)
    if not isinstance(depth_range, (tuple, list)) or len(depth_range) != 2:
        raise ValueError(f"depth_range must be a (low, high) pair, got {depth_range!r}")
    lo, hi = (real_number("depth_range", v, finite=False) for v in depth_range)
    if not lo <= hi:
        raise ValueError(f"depth_range must have low <= high, got {depth_range!r}")
    if gt_ignore is None:
        gi = np.zeros(G, bool)
    else:
        gi = np.asarray(gt_ignore)
        if gi.dtype != bool and (gi.dtype.kind not in "iuf" or not np.isin(gi, (0, 1)).all()):
            raise TypeError(f"gt_ignore must be a bool array (G,), got {gi.dtype} {gi.reshape(-1)[:5].tolist()}")
        gi = gi.astype(bool).reshape(-1)
    if len(gi) != G:
        raise ValueError(f"gt_ignore has {len(gi)} entries for {G} ground truths")
    if gt_depth is not None:
        gd = real_array("gt_depth", gt_depth, (G,), finite=False)
        gi |= (gd < lo) | (gd > hi)
    if dt_depth is not None:
        dt_depth = real_array("dt_depth", dt_depth, (D,), finite=False)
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
    if isinstance(evals, (str, bytes)) or not hasattr(evals, "__iter__"):
        raise TypeError(f"evals must be a sequence of ImageEval (from match_image), got {type(evals).__name__}")
    evals = [e for e in evals if e is not None]
    wrong = next((e for e in evals if not isinstance(e, ImageEval)), None)
    if wrong is not None:
        raise TypeError(f"evals must hold ImageEval results of match_image, got {type(wrong).__name__}")
    recall_thresholds = real_array("recall_thresholds", recall_thresholds, (None,))
    R = len(recall_thresholds)
    T = max((e.dt_matched.shape[0] for e in evals), default=0)
    npig = int(sum(int((~e.gt_ignore).sum()) for e in evals))
    if T == 0 or npig == 0:
        return np.full((max(T, 1), R), np.nan), np.full(max(T, 1), np.nan)
    scores = np.concatenate([e.scores for e in evals])
    dtm = np.concatenate([e.dt_matched for e in evals], axis=1)
    dti = np.concatenate([e.dt_ignore for e in evals], axis=1)
    if not (scores[1:] <= scores[:-1]).all():          # not yet in score order (stable: ties keep their order)
        inds = np.argsort(-scores, kind="mergesort")
        dtm, dti = dtm[:, inds], dti[:, inds]
    # integer counts, then float64: exact (integers far below 2**53), and faster than a float cumsum
    tps = np.cumsum(dtm & ~dti, axis=1, dtype=np.int64).astype(np.float64)
    fps = np.cumsum(~(dtm | dti), axis=1, dtype=np.int64).astype(np.float64)
    precision = np.zeros((T, R))
    recall = np.zeros(T)
    if tps.shape[1] == 0:
        return precision, recall
    rcs = tps / npig
    prs = tps / (tps + fps + np.spacing(1))
    recall[:] = rcs[:, -1]
    for t in range(T):
        rc = rcs[t]
        pr = np.maximum.accumulate(prs[t, ::-1])[::-1]    # non-increasing envelope
        idx = np.searchsorted(rc, recall_thresholds, side="left")
        ok = idx < len(pr)
        precision[t, ok] = pr[idx[ok]]
    return precision, recall


def average_precision(precision: np.ndarray) -> np.ndarray:
    """AP per threshold (T,) from (T, R) interpolated precision (NaN stays NaN)."""
    p = real_array("precision", precision, (None, None), finite=False)
    if (p[np.isfinite(p)] < 0).any() or (p[np.isfinite(p)] > 1).any() or np.isinf(p).any():
        raise ValueError("precision must hold values in [0, 1] (or NaN for a category without ground truth)")
    return p.mean(axis=-1)
