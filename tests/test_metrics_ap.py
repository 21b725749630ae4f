"""AP in the Omni3D protocol: hand-made cases whose answers are worked out in the comments."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from camrot.geometry.cuboids import cuboid_corners
from camrot.metrics.ap import IOU_THRESHOLDS_3D, accumulate, average_precision, match_image
from camrot.metrics.omni3d_eval import evaluate_omni3d, format_table


def cube(x=0.0, z=5.0, size=1.0):
    """Axis-aligned cube corners (8, 3) centred at (x, 0, z)."""
    return cuboid_corners(np.eye(3), np.array([x, 0.0, z]), np.full(3, size)).tolist()


def shift_for_iou(iou):
    """Shift along x of a unit cube so that IoU with the original is ``iou``: (1-d)/(1+d) = iou."""
    return (1 - iou) / (1 + iou)


def gt_doc(boxes, cats=None, extra=None):
    anns = []
    for i, (img, b) in enumerate(boxes):
        a = {"id": i + 1, "image_id": img, "category_id": 1 if cats is None else cats[i], "bbox3D_cam": b}
        if extra and i in extra:
            a.update(extra[i])
        anns.append(a)
    images = sorted({1, 2} | {img for img, _ in boxes})
    return {"images": [{"id": i} for i in images], "categories": [{"id": 1, "name": "car"}, {"id": 2, "name": "chair"}],
            "annotations": anns}


def pred(img, b, score, cat=1):
    return {"image_id": img, "category_id": cat, "score": score, "bbox3D": b}


def test_thresholds():
    np.testing.assert_allclose(IOU_THRESHOLDS_3D, [0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5])


def test_perfect():
    gt = gt_doc([(1, cube(0)), (1, cube(3)), (2, cube(0, 20))])
    preds = [pred(1, cube(0), 0.9), pred(1, cube(3), 0.8), pred(2, cube(0, 20), 0.7)]
    r = evaluate_omni3d(gt, preds)
    assert r["overall"]["AP3D"] == pytest.approx(100.0)
    assert r["per_category"]["car"]["AP3D@50"] == pytest.approx(100.0)
    assert r["overall"]["IoU3D"] == pytest.approx(100.0)
    assert r["overall"]["trans_cm"] == pytest.approx(0.0, abs=1e-9)
    assert r["overall"]["5GRAV"] == 100.0 and r["overall"]["10HEAD"] == 100.0
    assert np.isnan(r["per_category"]["chair"]["AP3D"])     # no gt: no AP, not in the mean
    # depth bins: the two near cars (z = 5) and the medium one (z = 20)
    assert r["per_category"]["car"]["AP3D-near"] == pytest.approx(100.0)
    assert r["per_category"]["car"]["AP3D-medium"] == pytest.approx(100.0)
    assert np.isnan(r["per_category"]["car"]["AP3D-far"])


def test_shifted_detection():
    # IoU = (1-d)/(1+d) = 1/3 for d = 0.5: a TP at thresholds 0.05..0.30 (6 of 10), FP above
    gt = gt_doc([(1, cube(0))])
    r = evaluate_omni3d(gt, [pred(1, cube(0.5), 0.9)])
    row = r["per_category"]["car"]
    assert row["AP3D@30"] == pytest.approx(100.0) and row["AP3D@35"] == 0.0 and row["AP3D@50"] == 0.0
    assert row["AP3D"] == pytest.approx(60.0)
    assert r["overall"]["IoU3D"] == pytest.approx(100 / 3)
    assert r["overall"]["trans_cm"] == pytest.approx(50.0)


def test_duplicate_detections():
    # gts g1, g2; d1 (0.9) on g1, d2 (0.8) duplicate on g1 -> FP, d3 (0.7) on g2.
    # tp = [1, 1, 2], fp = [0, 1, 1]; recall [.5, .5, 1]; precision [1, .5, 2/3] -> envelope [1, 2/3, 2/3].
    # recall points 0.00..0.50 (51) read 1, 0.51..1.00 (50) read 2/3: AP = (51 + 50 * 2/3) / 101.
    gt = gt_doc([(1, cube(0)), (1, cube(3))])
    preds = [pred(1, cube(0), 0.9), pred(1, cube(0), 0.8), pred(1, cube(3), 0.7)]
    r = evaluate_omni3d(gt, preds)
    want = 100 * (51 + 50 * 2 / 3) / 101
    assert r["per_category"]["car"]["AP3D"] == pytest.approx(want)
    # a lower-scored duplicate after all TPs does not change AP: precision envelope stays 1
    r2 = evaluate_omni3d(gt, [pred(1, cube(0), 0.9), pred(1, cube(3), 0.8), pred(1, cube(0), 0.7)])
    assert r2["per_category"]["car"]["AP3D"] == pytest.approx(100.0)


def test_missed_gt_and_false_positive_first():
    # 2 gts, only one found: recall 0.5 at precision 1 -> 51 of 101 points
    gt = gt_doc([(1, cube(0)), (1, cube(3))])
    r = evaluate_omni3d(gt, [pred(1, cube(0), 0.9)])
    assert r["per_category"]["car"]["AP3D"] == pytest.approx(100 * 51 / 101)
    # a higher-scored FP first: precision 1/2 at recall 1/2
    r = evaluate_omni3d(gt, [pred(1, cube(10), 0.95), pred(1, cube(0), 0.9)])
    assert r["per_category"]["car"]["AP3D"] == pytest.approx(100 * 51 * 0.5 / 101)


def test_evalmono3d_readme_scenario():
    # Rebuilt from the EvalMono3D README's *description* only (not its data): two gt cars, two
    # detections; the most confident one has 3D IoU 0.43 < 0.5 (a false positive at 0.5), the other
    # matches. The README states AP3D@0.5 = 25.25 (25.2475) for its example.
    gt = gt_doc([(1, cube(0)), (1, cube(4))])
    preds = [pred(1, cube(shift_for_iou(0.43)), 0.9), pred(1, cube(4.02), 0.8)]
    r = evaluate_omni3d(gt, preds)
    assert r["per_category"]["car"]["AP3D@50"] == pytest.approx(25.2475, abs=5e-5)


def test_ignored_gt_and_depth_bins():
    # an ignored gt absorbs its detection (neither TP nor FP)
    gt = gt_doc([(1, cube(0)), (1, cube(3))], extra={1: {"ignore3D": True}})
    r = evaluate_omni3d(gt, [pred(1, cube(3), 0.95), pred(1, cube(0), 0.9)])
    assert r["per_category"]["car"]["AP3D"] == pytest.approx(100.0)
    assert r["overall"]["gt_count"] == 1
    # a caller's filter (e.g. truncation) adds ignores
    gt = gt_doc([(1, cube(0)), (1, cube(3))], extra={1: {"truncation": 0.9}})
    r = evaluate_omni3d(gt, [pred(1, cube(3), 0.95), pred(1, cube(0), 0.9)],
                        ignore_fn=lambda a: a.get("truncation", 0.0) > 0.33)
    assert r["overall"]["AP3D"] == pytest.approx(100.0) and r["overall"]["gt_count"] == 1
    # behind_camera also ignores
    gt = gt_doc([(1, cube(0)), (1, cube(3))], extra={1: {"behind_camera": True}})
    assert evaluate_omni3d(gt, [pred(1, cube(3), 0.95), pred(1, cube(0), 0.9)])["overall"]["AP3D"] == pytest.approx(100)
    # valid3D=False: no 3D box (Omni3D writes -1 corners): left out, so a detection there is a FP
    gt = gt_doc([(1, cube(0)), (1, [[-1.0] * 3] * 8)], extra={1: {"valid3D": False}})
    r = evaluate_omni3d(gt, [pred(1, cube(3), 0.95), pred(1, cube(0), 0.9)])
    assert r["overall"]["gt_count"] == 1 and r["overall"]["AP3D"] == pytest.approx(50.0)
    with pytest.raises(ValueError, match="image_ids"):
        evaluate_omni3d(gt, [pred(7, cube(0), 0.9)])
    # near bin: a far gt is ignored there; an unmatched detection outside the bin is ignored too
    gt = gt_doc([(1, cube(0, 5)), (1, cube(0, 50))])
    preds = [pred(1, cube(5, 60), 0.99), pred(1, cube(0, 5), 0.9), pred(1, cube(0, 50), 0.8)]
    row = evaluate_omni3d(gt, preds)["per_category"]["car"]
    assert row["AP3D-near"] == pytest.approx(100.0)
    # far bin: the FP at z=60 comes first -> precision 1/2 at recall 1
    assert row["AP3D-far"] == pytest.approx(50.0)


def test_multi_image_merge_by_score():
    # image 1: TP at 0.9; image 2: FP at 0.95 and TP at 0.5. Merged: FP(.95), TP(.9), TP(.5)
    # tp [0,1,2], fp [1,1,1]; recall [0,.5,1]; precision [0,.5,2/3] -> envelope [2/3,2/3,2/3] -> AP 2/3
    gt = gt_doc([(1, cube(0)), (2, cube(0))])
    preds = [pred(1, cube(0), 0.9), pred(2, cube(10), 0.95), pred(2, cube(0), 0.5)]
    assert evaluate_omni3d(gt, preds)["overall"]["AP3D"] == pytest.approx(100 * 2 / 3)


def test_match_image_prefers_regular_gt_and_max_dets():
    ious = np.array([[0.6, 0.9]])          # best IoU is with the ignored gt, but regular gts come first
    ev = match_image(ious, [1.0], gt_ignore=[False, True], iou_thresholds=[0.5])
    assert ev.dt_match_index[0, 0] == 0 and not ev.dt_ignore[0, 0]
    ev = match_image(np.ones((3, 1)), [0.1, 0.9, 0.5], max_dets=2, iou_thresholds=[0.5])
    np.testing.assert_allclose(ev.scores, [0.9, 0.5])
    prec, rec = accumulate([ev])
    assert average_precision(prec)[0] == pytest.approx(1.0) and rec[0] == 1.0


def test_real_frame_and_table(camrot_data, tmp_path):
    path = camrot_data / "omni3d_sunrgbd" / "omni3d_sunrgbd.json"
    gt = json.loads(path.read_text())
    preds = [{"image_id": a["image_id"], "category_name": a["category_name"], "score": 0.5 + 0.05 * i,
              "center_cam": a["center_cam"], "dimensions": a["dimensions"], "pose": a["R_cam"]}
             for i, a in enumerate(gt["annotations"])]
    r = evaluate_omni3d(path, preds)
    assert r["overall"]["AP3D"] == pytest.approx(100.0)
    assert r["overall"]["rot_deg"] == pytest.approx(0.0, abs=1e-6)
    table = format_table(r)
    assert "mAP0.5" in table and "bed" in table
    pf = tmp_path / "pred.json"
    pf.write_text(json.dumps(preds))
    jf = tmp_path / "out.json"
    out = subprocess.run([sys.executable, "-m", "camrot.cli.eval_cmd", "omni3d", str(path), str(pf), "--json", str(jf)],
                         capture_output=True, text=True, check=True).stdout
    assert "100.00" in out and "IoU3D" in out
    saved = json.loads(jf.read_text())
    assert saved["overall"]["AP3D"] == pytest.approx(100.0) and saved["per_category"]["bed"]["AP3D-far"] is None


def test_console_script_if_wired(camrot_data, tmp_path):
    pytest.importorskip("camrot.cli")
    path = camrot_data / "omni3d_sunrgbd" / "omni3d_sunrgbd.json"
    gt = json.loads(path.read_text())
    preds = [{"image_id": a["image_id"], "category_name": a["category_name"], "score": 0.9,
              "bbox3D": a["bbox3D_cam"]} for a in gt["annotations"]]
    pf = tmp_path / "pred.json"
    pf.write_text(json.dumps(preds))
    res = subprocess.run([sys.executable, "-m", "camrot", "eval", "omni3d", str(path), str(pf)],
                         capture_output=True, text=True)
    if res.returncode != 0 and "invalid choice" in res.stderr:
        pytest.skip("the eval subcommand is not wired into the camrot CLI yet")
    assert res.returncode == 0, res.stderr
    assert "mAP0.5" in res.stdout


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 6), st.integers(0, 5))
def test_properties_order_and_score_transform(seed, n_gt, n_fp):
    # AP depends on the ranking only: it is invariant to the order of the prediction list and to a
    # monotone transform of the scores; extra detections ranked below every TP leave a perfect AP at 100.
    rng = np.random.default_rng(seed)
    gts = [(int(rng.integers(1, 3)), cube(3.0 * k, 5 + 20 * rng.random())) for k in range(n_gt)]
    gt = gt_doc(gts)
    scores = rng.uniform(0.5, 1.0, n_gt)
    preds = [pred(img, cube(3.0 * k + rng.uniform(-0.3, 0.3), b[0][2] + 0.5), float(s))
             for k, ((img, b), s) in enumerate(zip(gts, scores))]
    preds += [pred(int(rng.integers(1, 3)), cube(-20.0 - 3 * k), float(rng.uniform(0, 1))) for k in range(n_fp)]
    base = evaluate_omni3d(gt, preds)["per_category"]["car"]
    perm = [preds[i] for i in rng.permutation(len(preds))]
    moved = [dict(p, score=float(np.exp(3 * p["score"]))) for p in perm]
    again = evaluate_omni3d(gt, moved)["per_category"]["car"]
    for k in base:
        assert again[k] == pytest.approx(base[k], nan_ok=True)
    exact = [pred(img, b, 1.0) for img, b in gts] + [pred(1, cube(-50.0), 0.5) for _ in range(n_fp)]
    assert evaluate_omni3d(gt, exact)["overall"]["AP3D"] == pytest.approx(100.0)


def test_matches_pycocotools_cocoeval_with_3d_ious():
    # Oracle: pycocotools' COCOeval (the code Omni3D's evaluator derives from) with its IoU replaced
    # by our exact IoU3D and its area ranges used as depth bins (area := depth). No ignored gts here:
    # COCOeval._prepare overwrites 'ignore' with 'iscrowd'.
    cocoeval = pytest.importorskip("pycocotools.cocoeval")
    from pycocotools.coco import COCO

    from camrot.metrics.iou3d import iou3d

    rng = np.random.default_rng(7)
    anns, preds = [], []
    for img in range(1, 13):
        for k in range(int(rng.integers(0, 5))):
            z = float(rng.choice([5.0, 20.0, 50.0])) + rng.uniform(-3, 3)
            anns.append({"id": len(anns) + 1, "image_id": img, "category_id": int(rng.integers(1, 3)),
                         "bbox3D_cam": cube(3.0 * k, z)})
        for a in [a for a in anns if a["image_id"] == img]:
            for _ in range(int(rng.integers(0, 3))):          # 0-2 detections per gt (duplicates too)
                c = np.array(a["bbox3D_cam"]) + rng.normal(0, 0.25, 3)
                preds.append(pred(img, c.tolist(), float(rng.random()), a["category_id"]))
        for _ in range(int(rng.integers(0, 3))):              # false positives, some at other depths
            preds.append(pred(img, cube(rng.uniform(-5, 15), rng.uniform(2, 60)), float(rng.random()),
                              int(rng.integers(1, 3))))
    gt = {"images": [{"id": i} for i in range(1, 13)], "categories": [{"id": 1, "name": "car"}, {"id": 2, "name": "chair"}],
          "annotations": anns}
    ours = evaluate_omni3d(gt, preds)["per_category"]

    def coco(anns_):
        c = COCO()
        c.dataset = {"images": gt["images"], "categories": gt["categories"], "annotations": anns_}
        c.createIndex()
        return c
    depth = lambda b: float(np.mean(np.array(b)[:, 2]))      # noqa: E731
    cg = coco([dict(a, area=depth(a["bbox3D_cam"]), iscrowd=0, bbox=[0, 0, 1, 1]) for a in anns])
    cd = coco([dict(p, id=i + 1, area=depth(p["bbox3D"]), iscrowd=0, bbox=[0, 0, 1, 1]) for i, p in enumerate(preds)])
    E = cocoeval.COCOeval(cg, cd, iouType="bbox")
    E.params.iouThrs = np.linspace(0.05, 0.5, 10)
    E.params.areaRng = [[0, 1e5], [0, 10], [10, 35], [35, 1e5]]
    E.params.areaRngLbl = ["all", "near", "medium", "far"]
    E.params.maxDets = [100]

    def compute_iou(img_id, cat_id):
        g, d = E._gts[img_id, cat_id], E._dts[img_id, cat_id]
        if not g or not d:
            return []
        d = [d[i] for i in np.argsort([-x["score"] for x in d], kind="mergesort")]
        return iou3d(np.array([x["bbox3D"] for x in d]), np.array([x["bbox3D_cam"] for x in g]))
    E.computeIoU = compute_iou
    E.evaluate()
    E.accumulate()
    prec = E.eval["precision"]                                # (T, R, K, A, M)
    for k, name in enumerate(["car", "chair"]):
        for a, key in enumerate(["AP3D", "AP3D-near", "AP3D-medium", "AP3D-far"]):
            p = prec[:, :, k, a, 0]
            want = 100 * p[p > -1].mean() if (p > -1).any() else float("nan")
            assert ours[name][key] == pytest.approx(want, abs=1e-9, nan_ok=True), (name, key)
