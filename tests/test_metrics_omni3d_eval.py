"""evaluate_omni3d's vectorised matching against the per-image reference (match_image + accumulate).

The oracle below runs :func:`camrot.metrics.ap.match_image` once per (image, category, depth bin),
as the evaluator did before it was vectorised, and merges with :func:`accumulate`; match_image
itself is checked against pycocotools' COCOeval in test_metrics_ap.py. Greedy pose pairs are
checked against a plain argmax loop over each group's IoU matrix.
"""
from __future__ import annotations

from collections import defaultdict

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from camrot.geometry.cuboids import cuboid_corners
from camrot.metrics.ap import (
    DEPTH_BINS,
    IOU_THRESHOLDS_3D,
    accumulate,
    average_precision,
    match_image,
)
from camrot.metrics.iou3d import iou3d
from camrot.metrics.omni3d_eval import evaluate_omni3d

CATS = [{"id": 1, "name": "car"}, {"id": 2, "name": "chair"}, {"id": 3, "name": "lamp"}]


def _yaw(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def make_case(seed, n_img, n_gt, n_det, score_levels):
    """A small Omni3D-style case: clustered boxes so that pairs overlap, score ties when
    ``score_levels`` is small, ignored gts, explicit depths and both box forms."""
    rng = np.random.default_rng(seed)
    anns, preds = [], []
    for img in range(n_img):
        centres = []
        for _ in range(int(rng.integers(0, n_gt + 1))):
            c = np.array([rng.uniform(-2, 2), 0.0, rng.uniform(3, 45)])
            centres.append(c)
            a = {"id": len(anns) + 1, "image_id": img, "category_id": int(rng.integers(1, 4))}
            R, d = _yaw(rng.uniform(-3, 3)), rng.uniform(0.8, 2.0, 3)
            if rng.random() < 0.5:
                a.update(center_cam=c.tolist(), dimensions=d.tolist(), R_cam=R.tolist())
            else:
                a["bbox3D_cam"] = cuboid_corners(R, c, d[[2, 1, 0]]).tolist()
            r = rng.random()
            if r < 0.15:
                a["ignore3D"] = True
            elif r < 0.25:
                a["depth"] = float(rng.uniform(0, 50))
            anns.append(a)
        for _ in range(int(rng.integers(0, n_det + 1))):
            base = centres[int(rng.integers(len(centres)))] if centres and rng.random() < 0.7 else \
                np.array([rng.uniform(-3, 3), 0.0, rng.uniform(3, 45)])
            c = base + rng.normal(0, 0.4, 3)
            p = {"image_id": img, "category_id": int(rng.integers(1, 4)),
                 "score": float(rng.integers(0, score_levels) / score_levels) if score_levels else float(rng.random()),
                 "center_cam": c.tolist(), "dimensions": rng.uniform(0.8, 2.0, 3).tolist(),
                 "pose": _yaw(rng.uniform(-3, 3)).tolist()}
            if rng.random() < 0.1:
                p["depth"] = float(rng.uniform(0, 50))
            preds.append(p)
    return {"images": [{"id": i} for i in range(n_img)], "categories": CATS, "annotations": anns}, preds


def _all_corners(b):
    """Corners of every entry: as given, else built from the pose (the evaluator fits those from the pose)."""
    c = b.corners.copy()
    todo = ~b.given
    c[todo] = cuboid_corners(b.R[todo], b.center[todo], b.dims[todo][:, [2, 1, 0]])
    return c


def reference(gt, preds, thr=IOU_THRESHOLDS_3D, max_dets=100):
    """Per-image evaluation: match_image per (image, category, bin), accumulate per (category, bin)."""
    from camrot.metrics.omni3d_eval import _boxes, _depths
    id2name = {c["id"]: c["name"] for c in gt["categories"]}
    anns = gt["annotations"]
    gb = _boxes(anns, ("bbox3D_cam", "bbox3D"), ("R_cam", "pose"))
    pb = _boxes(preds, ("bbox3D", "bbox3D_cam"), ("pose", "R_cam"))
    gd, pd = _depths(anns, gb), _depths(preds, pb)
    gc, pc = _all_corners(gb), _all_corners(pb)
    groups = defaultdict(lambda: ([], []))
    for j, a in enumerate(anns):
        groups[(a["image_id"], id2name[a["category_id"]])][1].append(j)
    for i, p in enumerate(preds):
        groups[(p["image_id"], id2name[p["category_id"]])][0].append(i)
    evals = defaultdict(list)
    matches = []
    for (_img, cat), (pi, gj) in groups.items():
        ious = iou3d(pc[pi], gc[gj]) if pi and gj else np.zeros((len(pi), len(gj)))
        gig = [bool(anns[j].get("ignore3D", False)) for j in gj]
        for bname, rng in DEPTH_BINS.items():
            evals[(cat, bname)].append(match_image(ious, [preds[i]["score"] for i in pi], gig, gd[gj], pd[pi],
                                                   rng, thr, max_dets))
        m = ious.copy()
        m[:, np.array(gig, bool)] = 0.0
        while m.size and m.max() > 0:                         # plain greedy argmax (first in row-major order)
            r, c = np.unravel_index(np.argmax(m), m.shape)
            matches.append((pi[r], gj[c]))
            m[r, :] = 0.0
            m[:, c] = 0.0
    out = {}
    for cat in [c["name"] for c in gt["categories"]]:
        for bname in DEPTH_BINS:
            prec, _ = accumulate(evals.get((cat, bname), []))
            out[(cat, bname)] = 100.0 * average_precision(prec)
    return out, sorted(matches)


def check(gt, preds, thr=IOU_THRESHOLDS_3D, max_dets=100):
    res = evaluate_omni3d(gt, preds, thr, max_dets=max_dets)
    ref, matches = reference(gt, preds, np.asarray(thr, float), max_dets)
    for (cat, bname), ap in ref.items():
        row = res["per_category"][cat]
        if len(ap) != len(thr):
            ap = np.full(len(thr), np.nan)
        if bname == "all":
            got = np.array([row[f"AP3D@{int(round(t * 100))}"] for t in thr])
            np.testing.assert_allclose(got, ap, rtol=0, atol=1e-12, err_msg=f"{cat} @ thresholds")
        else:
            np.testing.assert_allclose(row[f"AP3D-{bname}"], np.mean(ap), rtol=0, atol=1e-12, err_msg=f"{cat} {bname}")
    assert res["matches"] == matches
    return res


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), n_img=st.integers(1, 5), n_gt=st.integers(0, 5), n_det=st.integers(0, 14),
       score_levels=st.sampled_from([0, 2, 3]), max_dets=st.sampled_from([100, 3]))
def test_vectorised_matching_equals_per_image_reference(seed, n_img, n_gt, n_det, score_levels, max_dets):
    gt, preds = make_case(seed, n_img, n_gt, n_det, score_levels)
    check(gt, preds, max_dets=max_dets)


def test_threshold_edge_cases_equal_reference():
    # threshold 0 (every untaken gt qualifies) and 1 (only IoU >= 1 - 1e-10), on a case with ties
    gt, preds = make_case(3, 4, 4, 12, 2)
    check(gt, preds, thr=[0.0, 0.3, 1.0])
    assert check(gt, preds)["overall"]["matched_pairs"] > 0


def test_exact_duplicates_tie_on_iou_and_score():
    # two identical gts and three identical detections: every IoU and score ties, so the result
    # depends only on the tie rules (pycocotools': last gt on an IoU tie, stable score order)
    box = {"center_cam": [0.0, 0.0, 5.0], "dimensions": [1.0, 1.0, 1.0], "R_cam": np.eye(3).tolist()}
    gt = {"images": [{"id": 0}], "categories": CATS,
          "annotations": [dict(box, id=k + 1, image_id=0, category_id=1) for k in range(2)]}
    preds = [{"image_id": 0, "category_id": 1, "score": 0.5, "center_cam": box["center_cam"],
              "dimensions": box["dimensions"], "pose": box["R_cam"]} for _ in range(3)]
    res = check(gt, preds)
    assert res["per_category"]["car"]["AP3D"] == pytest.approx(100.0)   # the third is a false positive after both
    assert res["matches"] == [(0, 0), (1, 1)]


def test_bad_prediction_entry_is_named():
    gt, preds = make_case(1, 4, 3, 10, 0)
    assert len(preds) >= 2
    bad = [dict(p) for p in preds]
    bad[1]["center_cam"] = [1.0, 2.0]
    with pytest.raises(ValueError, match="entry .* of image"):
        evaluate_omni3d(gt, bad)
    bad[1]["center_cam"] = "abc"
    with pytest.raises(ValueError, match="entry .* of image"):
        evaluate_omni3d(gt, bad)
    bad[1] = {k: v for k, v in preds[1].items() if k not in ("pose",)}
    with pytest.raises(ValueError, match="has no 3D box"):
        evaluate_omni3d(gt, bad)
    assert preds[1]["center_cam"] != [1.0, 2.0]               # the caller's list is untouched


@settings(max_examples=40, deadline=None)
@given(ids=st.lists(st.integers(-3, 6), max_size=30), data=st.data())
def test_groups_integer_path_equals_first_seen_dict(ids, data):
    # integer image ids take a vectorised path; it must number groups as a first-seen dict does
    from camrot.metrics.omni3d_eval import _groups
    cats = data.draw(st.lists(st.integers(0, 3), min_size=len(ids), max_size=len(ids)))
    want: dict = {}
    grp_want = [want.setdefault(k, len(want)) for k in zip(ids, cats)]
    grp, group_cat = _groups(ids, cats)
    assert grp.tolist() == grp_want
    assert group_cat.tolist() == [c for _, c in want]
    grp_s, cat_s = _groups([f"im{i}" for i in ids], cats)            # string ids: the dict path
    assert grp_s.tolist() == grp_want and cat_s.tolist() == group_cat.tolist()


def test_string_image_ids_give_the_same_result():
    gt, preds = make_case(7, 5, 4, 12, 0)
    res = evaluate_omni3d(gt, preds)
    name = {i: f"img-{i}" for i in range(5)}
    gt_s = dict(gt, images=[{"id": name[im["id"]]} for im in gt["images"]],
                annotations=[dict(a, image_id=name[a["image_id"]]) for a in gt["annotations"]])
    res_s = evaluate_omni3d(gt_s, [dict(p, image_id=name[p["image_id"]]) for p in preds])
    np.testing.assert_equal(res_s["per_category"], res["per_category"])      # NaN == NaN here
    assert res_s["matches"] == res["matches"]
    assert res["overall"]["matched_pairs"] > 0


@pytest.mark.parametrize("score, err", [(True, TypeError), ("0.5", TypeError), (float("nan"), ValueError),
                                        (None, TypeError)])
def test_bad_score_is_named(score, err):
    gt, preds = make_case(1, 4, 3, 10, 0)
    bad = [dict(p) for p in preds]
    bad[2]["score"] = score
    with pytest.raises(err, match="prediction 2 score"):
        evaluate_omni3d(gt, bad)
    del bad[2]["score"]
    with pytest.raises(ValueError, match="prediction 2 has no score"):
        evaluate_omni3d(gt, bad)
    ok = [dict(p, score=np.float32(p["score"])) for p in preds]        # numpy scalars take the slow path
    same = [dict(p, score=float(np.float32(p["score"]))) for p in preds]
    np.testing.assert_equal(evaluate_omni3d(gt, ok)["per_category"], evaluate_omni3d(gt, same)["per_category"])


def test_numpy_array_boxes_equal_lists():
    # array-valued boxes skip the nested-list fast path; the result must not depend on the container
    gt, preds = make_case(5, 4, 4, 12, 0)
    res = evaluate_omni3d(gt, preds)
    arr = [{k: (np.asarray(v) if isinstance(v, list) else v) for k, v in p.items()} for p in preds]
    gt_arr = dict(gt, annotations=[{k: (np.asarray(v) if isinstance(v, list) else v) for k, v in a.items()}
                                   for a in gt["annotations"]])
    res_arr = evaluate_omni3d(gt_arr, arr)
    np.testing.assert_equal(res_arr["per_category"], res["per_category"])
    assert res_arr["matches"] == res["matches"] and res["overall"]["matched_pairs"] > 0
