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
from collections.abc import Callable
from itertools import chain, repeat
from operator import is_, is_not
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ..geometry.checks import real_array, real_number, whole_number
from ..geometry.cuboids import omni3d_extent, pose_from_corners
from .ap import DEPTH_BINS, IOU_THRESHOLDS_3D, ImageEval, accumulate, average_precision
from .iou3d import Fitted, fitted, fitted_pose, iou_from_volumes, pair_intersections
from .pose import OMNI3D, AxisConvention, pose_errors, summarize_pose_errors

__all__ = ["evaluate_omni3d", "format_table", "load_json"]


def load_json(path_or_obj: Any) -> Any:
    if isinstance(path_or_obj, (str, Path)):
        with open(path_or_obj) as f:
            return json.load(f)
    return path_or_obj


class _Boxes(NamedTuple):
    """Boxes of N entries as arrays: corners (N, 8, 3) (where ``given``, else zeros), R (N, 3, 3),
    center (N, 3), dims [W, H, L] (N, 3); ``given`` (N,) marks the entries given by corners."""
    corners: np.ndarray
    R: np.ndarray
    center: np.ndarray
    dims: np.ndarray
    given: np.ndarray


def _first(entries: list[dict[str, Any]], keys: tuple[str, ...]) -> list[Any]:
    """Per entry, the value of the first of ``keys`` that it has (not None), else None."""
    out = [d.get(keys[0]) for d in entries]
    for k in keys[1:]:
        if any(v is None for v in out):
            out = [d.get(k) if v is None else v for v, d in zip(out, entries)]
    return out


def _has_none(values: list[Any]) -> bool:
    return any(map(is_, values, repeat(None)))          # by identity: values may be arrays


def _label(d: dict[str, Any]) -> str:
    return f"entry {d.get('id', '?')} of image {d.get('image_id', '?')}"


_SEQ = {list, tuple}


def _stack(values: list[Any], shape: tuple[int, ...], entries: list[dict[str, Any]], what: str) -> np.ndarray:
    """values -> float64 (n, *shape) in one conversion; on a bad entry, name it."""
    items = values
    for k, s in enumerate(shape):                     # fast path: nested lists/tuples of numbers
        if not set(map(type, items)) <= _SEQ or set(map(len, items)) != {s}:
            break
        if k < len(shape) - 1:
            items = list(chain.from_iterable(items))
    else:
        try:
            return np.fromiter(chain.from_iterable(items), np.float64, len(items) * shape[-1]
                               ).reshape((len(values),) + shape)
        except (ValueError, TypeError):
            pass
    try:
        a = np.asarray(values, dtype=np.float64)
        if a.shape == (len(values),) + shape:
            return a
    except (ValueError, TypeError):
        pass
    for v, d in zip(values, entries):
        try:
            ok = np.asarray(v, dtype=np.float64).shape == shape
        except (ValueError, TypeError):
            ok = False
        if not ok:
            raise ValueError(f"{_label(d)}: bad {what} (needs shape {shape})")
    raise ValueError(f"bad {what} values")                                 # pragma: no cover


def _boxes(entries: list[dict[str, Any]], corner_keys: tuple[str, ...], rot_keys: tuple[str, ...]) -> _Boxes:
    """Boxes of ``entries`` (the corners, or center_cam + dimensions + rotation, each converted in one
    vectorised call per form; the pose of entries given only by corners is read from them; entries
    given only in pose form get no corners: :func:`_fitted` fits them from the pose)."""
    n = len(entries)
    corners = _first(entries, corner_keys)
    rots = _first(entries, rot_keys)
    centers = [d.get("center_cam") for d in entries]
    dims = [d.get("dimensions") for d in entries]
    if any(_has_none(v) for v in (rots, centers, dims)):
        pose_form = np.fromiter(map(lambda r, c, w: r is not None and c is not None and w is not None,
                                    rots, centers, dims), bool, n)
    else:
        pose_form = np.ones(n, dtype=bool)
    if not _has_none(corners):
        has_c = np.ones(n, dtype=bool)
    elif any(map(is_not, corners, repeat(None))):
        has_c = np.fromiter(map(is_not, corners, repeat(None)), bool, n)
    else:
        has_c = np.zeros(n, dtype=bool)
    bad = np.flatnonzero(~pose_form & ~has_c)
    if len(bad):
        raise ValueError(f"{_label(entries[bad[0]])} has no 3D box: needs one of {list(corner_keys)} or "
                         f"center_cam + dimensions + one of {list(rot_keys)}")

    def sub(values: list[Any], idx: np.ndarray) -> list[Any]:
        return values if len(idx) == n else [values[i] for i in idx.tolist()]

    def fill(part: np.ndarray | None, idx: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
        """``part`` at the rows ``idx`` of an (n, *shape) array of zeros (``part`` itself when idx is all)."""
        if part is not None and len(idx) == n:
            return part
        out = np.zeros((n,) + shape)
        if part is not None:
            out[idx] = part
        return out

    ic = np.flatnonzero(has_c)
    C = None
    if len(ic):
        try:
            C = _stack(sub(corners, ic), (8, 3), sub(entries, ic), "3D box corners")
        except ValueError as e:
            raise ValueError(f"3D box corners must be 8x3: {e}") from None
    ip = np.flatnonzero(pose_form)
    pR = pc = pd = None
    if len(ip):
        ents = sub(entries, ip)
        what = "rotation, center_cam or dimensions shape"
        pR = _stack(sub(rots, ip), (3, 3), ents, what)
        pc = _stack(sub(centers, ip), (3,), ents, what)
        pd = _stack(sub(dims, ip), (3,), ents, what)
    out = _Boxes(fill(C, ic, (8, 3)), fill(pR, ip, (3, 3)), fill(pc, ip, (3,)), fill(pd, ip, (3,)), has_c)
    only_c = np.flatnonzero(has_c & ~pose_form)
    if len(only_c):
        R, center, extent = pose_from_corners(out.corners[only_c])
        out.R[only_c], out.center[only_c], out.dims[only_c] = R, center, extent[:, [2, 1, 0]]
    return out


def _fitted(boxes: _Boxes, who: str, idx: np.ndarray | None = None) -> Fitted:
    """The boxes ``idx`` (default all) fitted for :func:`pair_intersections`: from their corners where
    given, else straight from the pose (E = R diag(size), the box whose corners the pose defines)."""
    sel = np.arange(len(boxes.given)) if idx is None else idx
    given = boxes.given[sel]
    if given.all():
        return fitted(boxes.corners if idx is None else boxes.corners[sel], f"{who} corners", sel)
    if not given.any():
        R, c, d = (boxes.R, boxes.center, boxes.dims) if idx is None else (boxes.R[sel], boxes.center[sel],
                                                                             boxes.dims[sel])
        return fitted_pose(R, c, omni3d_extent(d), f"{who} boxes", sel)
    ic, ip = sel[given], sel[~given]
    fc = fitted(boxes.corners[ic], f"{who} corners", ic)
    fp = fitted_pose(boxes.R[ip], boxes.center[ip], omni3d_extent(boxes.dims[ip]), f"{who} boxes", ip)
    parts = []
    for a, b in zip(fc, fp):
        x = np.empty((len(sel),) + a.shape[1:])
        x[given], x[~given] = a, b
        parts.append(x)
    return Fitted(*parts)


def _depths(entries: list[dict[str, Any]], boxes: _Boxes) -> np.ndarray:
    """(N,) ``depth`` where given, else the box centre's z."""
    z = boxes.center[:, 2].copy()
    given: list[Any] = [d.get("depth") for d in entries]
    for i in [i for i, v in enumerate(given) if v is not None]:
        z[i] = float(given[i])
    return z


def _entry_categories(entries: list[dict[str, Any]], id2name: dict[Any, str]) -> list[str]:
    """Each entry's category name: ``category_name``, else the GT name of its ``category_id``."""
    cats: list[Any] = [d.get("category_name") for d in entries]
    if any(n is None for n in cats):
        try:
            cats = [id2name[d.get("category_id")] if n is None else n for n, d in zip(cats, entries)]
        except KeyError:
            bad = next(d.get("category_id") for n, d in zip(cats, entries)
                       if n is None and d.get("category_id") not in id2name)
            raise ValueError(f"category_id {bad} is not in the GT categories") from None
    return cats


def _category_maps(gt: dict[str, Any], preds: list[dict[str, Any]]) -> tuple[list[str], list[str], list[str]]:
    """(the category of each GT annotation, of each prediction, all names: the GT's, then new ones
    in first-seen order)."""
    id2name = {c["id"]: c["name"] for c in gt.get("categories", [])}
    names: list[str] = [c["name"] for c in gt.get("categories", [])]
    acat = _entry_categories(list(gt.get("annotations", [])), id2name)
    pcat = _entry_categories(preds, id2name)
    known = set(names)
    names += [n for n in dict.fromkeys(chain(acat, pcat)) if n not in known]
    return acat, pcat, names


def _groups(image_ids: list[Any], cats: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """Group index of each entry by (image id, category index), groups numbered in first-seen order;
    and the category index of each group."""
    n = len(image_ids)
    if n and set(map(type, image_ids)) == {int}:        # integer ids: one np.unique
        try:
            ids = np.array(image_ids, dtype=np.int64)
        except OverflowError:
            ids = None
        if ids is not None:
            _, code = np.unique(ids, return_inverse=True)
            c = np.array(cats, dtype=np.int64)
            key = code.astype(np.int64) * (int(c.max()) + 1) + c
            _, first, inv = np.unique(key, return_index=True, return_inverse=True)
            rank = np.empty(len(first), dtype=np.int64)
            rank[np.argsort(first, kind="stable")] = np.arange(len(first))
            return rank[inv.reshape(-1)], c[np.sort(first)]
    group_of: dict[tuple[Any, int], int] = {}
    grp = np.array([group_of.setdefault(k, len(group_of)) for k in zip(image_ids, cats)], dtype=np.int64)
    return grp, np.array([k[1] for k in group_of], dtype=np.int64)


def _scores(preds: list[dict[str, Any]]) -> np.ndarray:
    """(N,) float64 scores: real, finite numbers (not bools); a bad or missing one is named."""
    raw = [p.get("score", _MISSING) for p in preds]
    if set(map(type, raw)) <= {float, int}:
        try:
            s = np.array(raw, dtype=np.float64)
            if np.isfinite(s).all():
                return s
        except OverflowError:
            pass
    for i, v in enumerate(raw):
        if v is _MISSING:
            raise ValueError(f"prediction {i} has no score")
    return np.array([real_number(f"prediction {i} score", v) for i, v in enumerate(raw)], dtype=np.float64)


_MISSING = object()


def _pair_ious(pb: _Boxes, gb: _Boxes, pair_p: np.ndarray, pair_g: np.ndarray, subset: bool = False) -> np.ndarray:
    """IoU3D of the pairs (pb[pair_p[i]], gb[pair_g[i]]) -> (P,); each box is fitted once (all boxes,
    or with ``subset`` only those in a pair)."""
    if not len(pair_p):
        return np.zeros(0)
    if subset:
        up, pair_p = np.unique(pair_p, return_inverse=True)
        ug, pair_g = np.unique(pair_g, return_inverse=True)
        fp, fg = _fitted(pb, "prediction", up), _fitted(gb, "gt", ug)
    else:
        fp, fg = _fitted(pb, "prediction"), _fitted(gb, "gt")
    inter = pair_intersections(fp, fg, pair_p, pair_g)
    return iou_from_volumes(inter, fp.volume[pair_p], fg.volume[pair_g])


def _last_argmax(s: np.ndarray) -> np.ndarray:
    """Index of the last maximum along the last axis."""
    return s.shape[-1] - 1 - np.argmax(s[..., ::-1], axis=-1)


def _match_all(cand_iou: np.ndarray, n_cand: np.ndarray, gt_ign: np.ndarray, lo: np.ndarray) -> np.ndarray:
    """:func:`camrot.metrics.ap.match_image`'s greedy rule for many groups, bins and thresholds at once.

    Args:
        cand_iou: (K, C, G) IoU of each group's candidate detections (score order) with its gts
            (padding: any value; padded gts must be flagged in ``gt_ign`` as -1).
        n_cand: (K,) candidate detections per group, non-increasing (groups sorted by it).
        gt_ign: (K, B, G) int8: 0 regular, 1 ignored, -1 padding (never matched), per depth bin.
        lo: (T,) thresholds min(t, 1 - 1e-10).
    Returns:
        (K, C, B, T) index of the matched gt, -1 for none.
    A detection takes, among the untaken gts with IoU >= t, the regular one with the highest IoU
    (on a tie the last, as pycocotools' scan with ``<``), or else the ignored one likewise.
    """
    K, C, G = cand_iou.shape
    B, T = gt_ign.shape[1], len(lo)
    out = np.full((K, C, B, T), -1, dtype=np.int64)
    taken = np.broadcast_to(gt_ign[:, :, None, :] < 0, (K, B, T, G)).copy()
    regular = (gt_ign == 0)[:, :, None, :]
    ignored = (gt_ign == 1)[:, :, None, :]
    for c in range(C):
        k = int((n_cand > c).sum())                         # groups with more than c candidates
        if k == 0:
            break
        iou = cand_iou[:k, c][:, None, None, :]
        ok = ~taken[:k] & (iou >= lo[None, None, :, None])
        reg = ok & regular[:k]
        pick = np.where(reg.any(-1, keepdims=True), reg, ok & ignored[:k])    # the regular gts, else the ignored
        if G == 1:
            m = pick[..., 0].astype(np.int64) - 1
        else:
            m = np.where(pick.any(-1), _last_argmax(np.where(pick, iou, -np.inf)), -1)
        out[:k, c] = m
        kk, bb, tt = np.nonzero(m >= 0)
        taken[kk, bb, tt, m[kk, bb, tt]] = True
    return out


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

    The matching is :func:`camrot.metrics.ap.match_image`'s, run for all images, categories,
    depth bins and thresholds at once; each IoU3D pair is computed once.
    """
    gt = load_json(gt_json)
    preds = load_json(predictions)
    if isinstance(preds, dict) and "annotations" in preds:
        preds = preds["annotations"]
    if not isinstance(gt, dict) or not isinstance(gt.get("images"), list):
        raise ValueError("gt must be an Omni3D JSON document with an 'images' list (and 'annotations', "
                         f"'categories'), got {sorted(gt) if isinstance(gt, dict) else type(gt).__name__}")
    preds = list(preds)
    thr = real_array("iou_thresholds", iou_thresholds).reshape(-1)
    if thr.size == 0 or not ((thr >= 0) & (thr <= 1)).all():
        raise ValueError(f"iou_thresholds must be a non-empty list of IoUs in [0, 1], got {thr.tolist()}")
    max_dets = whole_number("max_dets", max_dets)
    bins = dict(DEPTH_BINS if depth_bins is None else depth_bins)
    acat, pcat, names = _category_maps(gt, preds)
    cat_index = {n: k for k, n in enumerate(names)}

    # annotations without a valid 3D box (Omni3D stores -1 corners for them) take no part in 3D evaluation
    valid = [a.get("valid3D", True) is not False for a in gt.get("annotations", [])]
    anns = [a for a, v in zip(gt.get("annotations", []), valid) if v]
    acat = [c for c, v in zip(acat, valid) if v]
    image_ids = {im["id"] for im in gt.get("images", [])}
    pred_images = [p["image_id"] for p in preds]
    if image_ids:
        unknown = sorted(set(pred_images) - image_ids, key=str)
        if unknown:
            raise ValueError(f"predictions refer to image_ids not in the GT: {unknown[:10]}")
    gboxes = _boxes(anns, ("bbox3D_cam", "bbox3D"), ("R_cam", "pose"))
    pboxes = _boxes(preds, ("bbox3D", "bbox3D_cam"), ("pose", "R_cam"))
    scores = _scores(preds)
    gdepth, ddepth = _depths(anns, gboxes), _depths(preds, pboxes)

    def gt_ignored(a: dict[str, Any]) -> bool:
        return bool(a.get("ignore3D", False) or a.get("ignore", False) or a.get("behind_camera", False)
                    or (ignore_fn is not None and ignore_fn(a)))
    gign = np.array([gt_ignored(a) for a in anns], dtype=bool)

    # groups (image, category) in first-seen order: annotations, then predictions
    grp, group_cat = _groups([a["image_id"] for a in anns] + pred_images,
                             [cat_index[c] for c in chain(acat, pcat)])
    ggrp, pgrp = grp[:len(anns)], grp[len(anns):]
    n_groups = len(group_cat)
    g_order = np.argsort(ggrp, kind="stable")                      # gts grouped, in input order
    ng = np.bincount(ggrp, minlength=n_groups)
    g_start = np.concatenate([[0], np.cumsum(ng)])[:-1]
    p_order = np.argsort(pgrp, kind="stable")
    npg = np.bincount(pgrp, minlength=n_groups)

    # every (prediction, gt) pair of a group, in group order, row-major, in one call
    rows_len = ng[pgrp[p_order]]                                   # pairs of each prediction's row
    row_start = np.zeros(len(preds), dtype=np.int64)               # flat offset of each prediction's row
    row_start[p_order] = np.concatenate([[0], np.cumsum(rows_len)])[:-1]
    n_pairs = int(rows_len.sum())
    pair_p = np.repeat(p_order, rows_len)
    within = np.arange(n_pairs) - np.repeat(row_start[p_order], rows_len)
    pair_g = g_order[np.repeat(g_start[pgrp[p_order]], rows_len) + within]
    flat = _pair_ious(pboxes, gboxes, pair_p, pair_g)

    # detections per group by score (stable), at most max_dets; groups in order
    det = np.argsort(-scores, kind="stable")                       # two stable sorts: lexsort's order, faster
    det = det[np.argsort(pgrp[det], kind="stable")]
    det_start = np.concatenate([[0], np.cumsum(npg)])[:-1]
    rank = np.arange(len(det)) - det_start[pgrp[det]]
    det = det[rank < max_dets]
    rank = rank[rank < max_dets]
    dgrp = pgrp[det]

    T, Bn = len(thr), len(bins)
    lo = np.minimum(thr, 1 - 1e-10)
    Gmax = int(ng.max()) if n_groups else 0
    # per group and bin: gt flags in slot order (0 regular, 1 ignored, -1 padding)
    slot_gt = np.full((n_groups, max(Gmax, 1)), -1, dtype=np.int64)
    if len(anns):
        slot_gt[ggrp[g_order], np.arange(len(anns)) - g_start[ggrp[g_order]]] = g_order
    has = slot_gt >= 0
    flags = np.full((n_groups, Bn, max(Gmax, 1)), -1, dtype=np.int8)
    safe = np.maximum(slot_gt, 0)
    for b, (blo, bhi) in enumerate(bins.values()):
        if len(anns):
            gd = gdepth[safe]
            ig = gign[safe] | (gd < blo) | (gd > bhi)
            flags[:, b] = np.where(has, ig.astype(np.int8), -1)

    # candidates: detections with an IoU >= the lowest threshold somewhere in their group
    matched = np.zeros((len(det), Bn, T), dtype=bool)
    dt_ig = np.zeros((len(det), Bn, T), dtype=bool)                  # matched to an ignored gt, or outside the bin
    if n_pairs and T:
        cand_p = np.zeros(len(preds), dtype=bool)
        cand_p[pair_p[flat >= lo.min()]] = True
        cand = cand_p[det]
        nd = ng[dgrp]
        # groups bucketed by their number of gts, so that the matching carries no padding slots
        for n_gt in np.unique(nd[cand]).tolist():
            ci = np.flatnonzero(cand & (nd == n_gt))
            cg = dgrp[ci]                                            # non-decreasing: det is group-major
            groups_c, first, n_c = np.unique(cg, return_index=True, return_counts=True)
            by = np.argsort(-n_c, kind="stable")
            pos = np.empty(len(groups_c), dtype=np.int64)
            pos[by] = np.arange(len(groups_c))
            at = np.searchsorted(groups_c, cg)
            k_of = pos[at]
            c_of = np.arange(len(ci)) - first[at]
            cube = np.zeros((len(groups_c), int(n_c.max()), n_gt))
            cube[k_of, c_of] = flat[row_start[det[ci]][:, None] + np.arange(n_gt)]
            m = _match_all(cube, n_c[by], flags[groups_c[by], :, :n_gt], lo)[k_of, c_of]   # (len(ci), B, T)
            hit = m >= 0
            matched[ci] = hit
            dt_ig[ci] = hit & (np.take_along_axis(flags[cg, :, :n_gt], np.maximum(m, 0), axis=2) == 1)
    for b, (blo, bhi) in enumerate(bins.values()):
        outside = (ddepth[det] < blo) | (ddepth[det] > bhi)
        dt_ig[:, b] |= ~matched[:, b] & outside[:, None]

    per_cat: dict[str, dict[str, float]] = {}
    dcat = group_cat[dgrp]
    for ci_, name in enumerate(names):
        present = bool((group_cat == ci_).any())
        sel = np.flatnonzero(dcat == ci_)
        sel = sel[np.argsort(-scores[det[sel]], kind="mergesort")]  # sorted once per category
        row: dict[str, float] = {}
        s_sel, m_sel, i_sel = scores[det[sel]], matched[sel].T, dt_ig[sel].T    # (T, B, n) views
        for b, bname in enumerate(bins):
            n_regular = int((flags[group_cat == ci_, b] == 0).sum())
            ev = [ImageEval(s_sel, m_sel[:, b], i_sel[:, b], np.zeros(n_regular, bool))] if present else []
            prec, _ = accumulate(ev)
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
    pair_iou_of: dict[tuple[int, int], float] = {}
    if any("gt_id" in p for p in preds):
        ann_index = {a.get("id"): j for j, a in enumerate(anns)}
        used: set[int] = set()
        for i, p in enumerate(preds):
            j = ann_index.get(p.get("gt_id"))
            if j is not None and j not in used:
                used.add(j)
                matches.append((i, j))
    elif n_pairs:
        # greedy by decreasing IoU within each group (ties: first in row-major order, as np.argmax)
        pos_ = np.flatnonzero((flat > 0) & ~gign[pair_g])
        pos_ = pos_[np.lexsort((pos_, -flat[pos_]))]
        used_p: set[int] = set()
        used_g: set[int] = set()
        for q, i, j in zip(pos_.tolist(), pair_p[pos_].tolist(), pair_g[pos_].tolist()):
            if i in used_p or j in used_g:
                continue
            used_p.add(i)
            used_g.add(j)
            matches.append((i, j))
            pair_iou_of[(i, j)] = float(flat[q])
    matches.sort()
    if matches:
        mi = np.array([i for i, _ in matches])
        mj = np.array([j for _, j in matches])
        errs = pose_errors(pboxes.R[mi], pboxes.center[mi], pboxes.dims[mi], gboxes.R[mj], gboxes.center[mj],
                           gboxes.dims[mj], convention)
        if pair_iou_of:
            pair_iou = np.array([pair_iou_of[m] for m in matches])
        else:
            pair_iou = _pair_ious(pboxes, gboxes, mi, mj, subset=True)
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
    overall["gt_count"] = float((~gign).sum())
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
