"""Omni3D-format evaluation: AP3D (exact IoU3D) by depth bin, plus pose errors of matched pairs.

Inputs
- GT: an Omni3D JSON dict (``images``, ``annotations``, optional ``categories``). Each annotation
  needs ``image_id``, a category (``category_id`` with ``categories``, or ``category_name``) and a
  box: ``bbox3D_cam`` (8x3 corners, Omni3D order) or ``center_cam`` + ``dimensions`` [W, H, L] +
  ``R_cam``. Annotations with ``valid3D`` false have no 3D box (Omni3D stores -1 corners) and
  take no part. A gt is *ignored* (can absorb a detection, does not count) when ``ignore3D`` or
  ``ignore`` or ``behind_camera`` is true. Its depth is ``depth`` if given, else ``center_cam[2]``.
  Predictions for image ids that the GT's ``images`` do not list are an error.
- Predictions: a list of dicts with ``image_id``, ``category_id`` or ``category_name``, ``score``
  and a box: ``bbox3D`` / ``bbox3D_cam`` corners, or ``center_cam`` + ``dimensions`` + ``pose`` /
  ``R_cam`` (Cube R-CNN's output keys). Depth as for gts.

Pose errors (IoU3D, TRANS, ROT, SIZE, 5GRAV, 10HEAD) are computed on one-to-one matched pairs:
if predictions carry ``gt_id`` (an explicit association, e.g. through a shared 2D box), those
pairs are used; otherwise, per image and category, pairs are taken greedily by decreasing 3D IoU
among non-ignored gts (IoU > 0 only). Each gt has at most one prediction.
"""
from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..geometry.cuboids import cuboid_corners, omni3d_extent, pose_from_corners
from .ap import DEPTH_BINS, IOU_THRESHOLDS_3D, accumulate, average_precision, match_image
from .iou3d import iou3d
from .pose import OMNI3D, AxisConvention, pose_errors, summarize_pose_errors

__all__ = ["evaluate_omni3d", "format_table", "load_json"]


def load_json(path_or_obj: Any) -> Any:
    if isinstance(path_or_obj, (str, Path)):
        with open(path_or_obj) as f:
            return json.load(f)
    return path_or_obj


def _boxes(entries: list[dict[str, Any]], corner_keys: tuple[str, ...], rot_keys: tuple[str, ...]
           ) -> list[dict[str, np.ndarray]]:
    """-> per entry dict(corners (8,3), R (3,3), center (3,), dims [W,H,L] (3,)); corners of
    entries given as (center_cam, dimensions, rotation) are built in one vectorised call."""
    out: list[dict[str, np.ndarray]] = []
    todo: list[int] = []
    for d in entries:
        corners = next((np.asarray(d[k], float) for k in corner_keys if d.get(k) is not None), None)
        R = next((np.asarray(d[k], float) for k in rot_keys if d.get(k) is not None), None)
        if R is not None and d.get("center_cam") is not None and d.get("dimensions") is not None:
            box = {"corners": corners, "R": R, "center": np.asarray(d["center_cam"], float),
                   "dims": np.asarray(d["dimensions"], float)}
            if R.shape != (3, 3) or box["center"].shape != (3,) or box["dims"].shape != (3,):
                raise ValueError(f"entry {d.get('id', '?')} of image {d.get('image_id', '?')}: bad rotation, "
                                 "center_cam or dimensions shape")
            if corners is None:
                todo.append(len(out))
        elif corners is not None:
            R, center, extent = (x[0] for x in pose_from_corners(corners[None]))
            box = {"corners": corners, "R": R, "center": center, "dims": extent[[2, 1, 0]]}
        else:
            raise ValueError(f"entry {d.get('id', '?')} of image {d.get('image_id', '?')} has no 3D box: needs "
                             f"one of {list(corner_keys)} or center_cam + dimensions + one of {list(rot_keys)}")
        if box["corners"] is not None and box["corners"].shape != (8, 3):
            raise ValueError(f"3D box corners must be 8x3, got {box['corners'].shape}")
        out.append(box)
    if todo:
        C = cuboid_corners(np.stack([out[i]["R"] for i in todo]), np.stack([out[i]["center"] for i in todo]),
                           omni3d_extent(np.stack([out[i]["dims"] for i in todo])))
        for i, c in zip(todo, C):
            out[i]["corners"] = c
    return out


def _depth(d: dict[str, Any], box: dict[str, np.ndarray]) -> float:
    if d.get("depth") is not None:
        return float(d["depth"])
    return float(box["center"][2])


def _category_maps(gt: dict[str, Any], preds: list[dict[str, Any]]) -> tuple[dict[Any, str], list[str]]:
    id2name = {c["id"]: c["name"] for c in gt.get("categories", [])}
    names: list[str] = [c["name"] for c in gt.get("categories", [])]
    for a in list(gt.get("annotations", [])) + list(preds):
        n = a.get("category_name")
        if n is None:
            if a.get("category_id") not in id2name:
                raise ValueError(f"category_id {a.get('category_id')} is not in the GT categories")
            continue
        if n not in names:
            names.append(n)
    return id2name, names


def _cat(a: dict[str, Any], id2name: dict[Any, str]) -> str:
    return a["category_name"] if a.get("category_name") is not None else id2name[a["category_id"]]


def evaluate_omni3d(gt_json: Any, predictions: Any, iou_thresholds: Any = IOU_THRESHOLDS_3D,
                    depth_bins: dict[str, tuple[float, float]] | None = None, max_dets: int = 100,
                    convention: AxisConvention = OMNI3D,
                    ignore_fn: Callable[[dict[str, Any]], bool] | None = None) -> dict[str, Any]:
    """Evaluate predictions against an Omni3D-format GT (dicts, or paths to JSON files).

    ``ignore_fn(annotation) -> bool`` marks further gts as ignored (e.g. Omni3D's truncation /
    visibility filters, which its loader turns into ignore flags), on top of the flags in the file.

    Returns a dict with ``per_category`` {name: {"AP3D", "AP3D@15", "AP3D@25", "AP3D@50",
    "AP3D-near", ...}} in percent, ``overall`` (the same keys averaged over categories that have
    a value, plus the pose summary of :func:`camrot.metrics.pose.summarize_pose_errors`),
    ``pose_errors`` (per matched pair) and ``matches`` [(pred index, gt annotation index)].
    """
    gt = load_json(gt_json)
    preds = load_json(predictions)
    if isinstance(preds, dict) and "annotations" in preds:
        preds = preds["annotations"]
    preds = list(preds)
    thr = np.asarray(iou_thresholds, dtype=np.float64)
    bins = dict(DEPTH_BINS if depth_bins is None else depth_bins)
    id2name, names = _category_maps(gt, preds)

    # annotations without a valid 3D box (Omni3D stores -1 corners for them) take no part in 3D evaluation
    anns = [a for a in gt.get("annotations", []) if a.get("valid3D", True) is not False]
    image_ids = {im["id"] for im in gt.get("images", [])}
    if image_ids:
        unknown = sorted({p["image_id"] for p in preds} - image_ids, key=str)
        if unknown:
            raise ValueError(f"predictions refer to image_ids not in the GT: {unknown[:10]}")
    gboxes = _boxes(anns, ("bbox3D_cam", "bbox3D"), ("R_cam", "pose"))
    pboxes = _boxes(preds, ("bbox3D", "bbox3D_cam"), ("pose", "R_cam"))
    for i, p in enumerate(preds):
        if "score" not in p:
            raise ValueError(f"prediction {i} has no score")

    groups: dict[tuple[Any, str], tuple[list[int], list[int]]] = defaultdict(lambda: ([], []))
    for j, a in enumerate(anns):
        groups[(a["image_id"], _cat(a, id2name))][1].append(j)
    for i, p in enumerate(preds):
        groups[(p["image_id"], _cat(p, id2name))][0].append(i)

    def gt_ignored(a: dict[str, Any]) -> bool:
        return bool(a.get("ignore3D", False) or a.get("ignore", False) or a.get("behind_camera", False)
                    or (ignore_fn is not None and ignore_fn(a)))

    # all (prediction, gt) pairs of all groups in one vectorised call
    pc = np.stack([b["corners"] for b in pboxes]) if pboxes else np.zeros((0, 8, 3))
    gc = np.stack([b["corners"] for b in gboxes]) if gboxes else np.zeros((0, 8, 3))
    pair_p = [i for pi, gj in groups.values() for i in pi for _ in gj]
    pair_g = [j for pi, gj in groups.values() for _ in pi for j in gj]
    flat = iou3d(pc[pair_p], gc[pair_g], aligned=True) if pair_p else np.zeros(0)
    evals: dict[tuple[str, str], list[Any]] = defaultdict(list)
    ious_by_group: dict[tuple[Any, str], np.ndarray] = {}
    start = 0
    for key, (pi, gj) in groups.items():
        ious = flat[start:start + len(pi) * len(gj)].reshape(len(pi), len(gj))
        start += len(pi) * len(gj)
        ious_by_group[key] = ious
        scores = [float(preds[i]["score"]) for i in pi]
        gig = [gt_ignored(anns[j]) for j in gj]
        gd = [_depth(anns[j], gboxes[j]) for j in gj]
        dd = [_depth(preds[i], pboxes[i]) for i in pi]
        for bname, rng in bins.items():
            evals[(key[1], bname)].append(match_image(ious, scores, gig, gd, dd, rng, thr, max_dets))

    per_cat: dict[str, dict[str, float]] = {}
    for name in names:
        row: dict[str, float] = {}
        for bname in bins:
            prec, _ = accumulate(evals.get((name, bname), []))
            ap = 100.0 * average_precision(prec)
            if len(ap) != len(thr):                      # no detections and no gts at all
                ap = np.full(len(thr), np.nan)
            if bname == "all":
                row["AP3D"] = float(np.mean(ap))
                for t, v in zip(thr, ap):
                    row[f"AP3D@{int(round(t * 100))}"] = float(v)
            else:
                row[f"AP3D-{bname}"] = float(np.mean(ap))
        per_cat[name] = row

    # one-to-one pairs for pose errors
    matches: list[tuple[int, int]] = []
    if any("gt_id" in p for p in preds):
        ann_index = {a.get("id"): j for j, a in enumerate(anns)}
        used: set[int] = set()
        for i, p in enumerate(preds):
            j = ann_index.get(p.get("gt_id"))
            if j is not None and j not in used:
                used.add(j)
                matches.append((i, j))
    else:
        for key, (pi, gj) in groups.items():
            ious = ious_by_group[key].copy()
            if ious.size == 0:
                continue
            for c, j in enumerate(gj):
                if gt_ignored(anns[j]):
                    ious[:, c] = 0.0
            while True:
                r, c = np.unravel_index(np.argmax(ious), ious.shape)
                if ious[r, c] <= 0:
                    break
                matches.append((pi[r], gj[c]))
                ious[r, :] = 0.0
                ious[:, c] = 0.0
    matches.sort()
    if matches:
        P = [pboxes[i] for i, _ in matches]
        G = [gboxes[j] for _, j in matches]
        errs = pose_errors(np.stack([p["R"] for p in P]), np.stack([p["center"] for p in P]),
                           np.stack([p["dims"] for p in P]), np.stack([g["R"] for g in G]),
                           np.stack([g["center"] for g in G]), np.stack([g["dims"] for g in G]), convention)
        pair_iou = iou3d(np.stack([p["corners"] for p in P]), np.stack([g["corners"] for g in G]), aligned=True)
    else:
        errs = {k: np.zeros(0) for k in ("trans_cm", "rot_deg", "rot_sym_deg", "size_cm", "grav_deg", "head_deg")}
        pair_iou = np.zeros(0)
    overall: dict[str, float] = {}
    keys = next(iter(per_cat.values())).keys() if per_cat else []
    for k in keys:
        vals = np.array([r[k] for r in per_cat.values()], dtype=np.float64)
        overall[k] = float(np.nanmean(vals)) if np.isfinite(vals).any() else float("nan")
    overall.update(summarize_pose_errors(errs, pair_iou))
    overall["matched_pairs"] = float(len(matches))
    overall["gt_count"] = float(sum(not gt_ignored(a) for a in anns))
    return {"per_category": per_cat, "overall": overall, "pose_errors": errs, "pair_iou": pair_iou,
            "matches": matches}


def _fmt(v: float, nd: int = 2) -> str:
    return "-" if not np.isfinite(v) else f"{v:.{nd}f}"


def format_table(results: dict[str, Any]) -> str:
    """A plain-text table in the paper's layout, then AP3D per category."""
    o = results["overall"]
    cols = [("IoU3D", "IoU3D"), ("TRANS[cm]", "trans_cm"), ("ROT[deg]", "rot_deg"), ("ROTsym[deg]", "rot_sym_deg"),
            ("SIZE[cm]", "size_cm"), ("5GRAV", "5GRAV"), ("10HEAD", "10HEAD"), ("mAP0.5(AP3D)", "AP3D")]
    head = " | ".join(f"{c:>12s}" for c, _ in cols)
    lines = [head, "-" * len(head), " | ".join(f"{_fmt(o.get(k, float('nan'))):>12s}" for _, k in cols),
             f"matched pairs: {int(o['matched_pairs'])} of {int(o['gt_count'])} non-ignored gts", ""]
    ap_cols = ["AP3D", "AP3D@15", "AP3D@25", "AP3D@50", "AP3D-near", "AP3D-medium", "AP3D-far"]
    ap_cols = [c for c in ap_cols if c in o]
    width = max([len("category")] + [len(n) for n in results["per_category"]])
    lines.append(f"{'category':<{width}s} | " + " | ".join(f"{c:>11s}" for c in ap_cols))
    lines.append("-" * len(lines[-1]))
    for name, row in results["per_category"].items():
        lines.append(f"{name:<{width}s} | " + " | ".join(f"{_fmt(row.get(c, float('nan'))):>11s}" for c in ap_cols))
    lines.append(f"{'mean':<{width}s} | " + " | ".join(f"{_fmt(o.get(c, float('nan'))):>11s}" for c in ap_cols))
    return "\n".join(lines)
