"""Omni3D JSON I/O and the per-record augmentation, on the real Omni3D-format SUN RGB-D frame.

Oracles are independent of camrot's cuboid code: corners are rebuilt here from the README's
sign table, projections with plain K @ X, clipping with np.clip, colours by sampling images.
"""
from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import camrot
from camrot.adapters.omni3d import (Omni3DAugment, clip_to_canvas, cubercnn_flip_error, cubercnn_flip_pose,
                                    transform_record)
from camrot.io.sunrgbd import upright_to_camera
from camrot.io.omni3d import (JsonLayout, cuboid_arrays, dataset_from_records, dumps_omni3d, image_camera, is_unknown, read_omni3d,
                              write_omni3d)

# README: local signs (x = L, y = H, z = W), corners = R_cam @ local + center_cam
SIGNS = np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1],
                  [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], float)


def oracle_corners(R, center, dims_whl):
    W, H, L = dims_whl
    local = SIGNS * np.array([L, H, W]) / 2
    return local @ np.asarray(R).T + np.asarray(center)


def oracle_project(K, X):
    p = np.asarray(X) @ np.asarray(K).T
    return p[:, :2] / p[:, 2:3]


@pytest.fixture(scope="module")
def frame(camrot_data):
    path = camrot_data / "omni3d_sunrgbd" / "omni3d_sunrgbd.json"
    ds = read_omni3d(path)
    rec = next(ds.records())
    img = cv2.cvtColor(cv2.imread(str(ds.image_path(rec))), cv2.COLOR_BGR2RGB)
    pts = np.load(camrot_data / "omni3d_sunrgbd" / rec["points_path"])
    return path, ds, rec, img, pts


def transforms(cam):
    r = camrot.rotation(cam, yaw=10, pitch=5, roll=5)
    r2 = camrot.rotation(cam, yaw=-8, pitch=-4, roll=3)
    return {
        "rotation": r,
        "mirror": camrot.mirror(cam),
        "rotation+mirror": r.then(camrot.mirror(r.dst)),
        "mirror+rotation": camrot.mirror(cam).then(camrot.rotation(camrot.mirror(cam).dst, yaw=6, roll=-5)),
        "rotation_same_canvas": camrot.rotation(cam, yaw=-8, pitch=-4, roll=3, canvas="same"),
        "rotation_valid_canvas": camrot.rotation(cam, yaw=5, pitch=3, roll=4, canvas="valid"),
        "expand_then_mirror": r2.then(camrot.mirror(r2.dst)),
    }


NAMES = ["rotation", "mirror", "rotation+mirror", "mirror+rotation", "rotation_same_canvas",
         "rotation_valid_canvas", "expand_then_mirror"]


# -- JSON round trip ----------------------------------------------------------------------

def test_round_trip_is_byte_exact(frame, tmp_path):
    path, ds, *_ = frame
    out = tmp_path / "rt.json"
    write_omni3d(ds, out)
    assert ds.exact_layout
    assert out.read_bytes() == path.read_bytes()
    assert json.loads(out.read_text()) == json.loads(path.read_text())


def test_round_trip_other_layouts(frame, tmp_path):
    _, ds, *_ = frame
    for lay in (JsonLayout(None, (", ", ": ")), JsonLayout(None, (",", ":")), JsonLayout(2, (",", ": "), True)):
        p = tmp_path / "x.json"
        write_omni3d(ds, p, layout=lay)
        again = read_omni3d(p)
        assert again.layout == lay and again.exact_layout
        assert dumps_omni3d(again) == p.read_text()
        assert again.data == ds.data


def test_layout_detection_is_verified(frame, tmp_path):
    """A compact file whose strings contain ", " would fool a heuristic; the verified detector is not fooled."""
    _, ds, *_ = frame
    d = ds.copy()
    d.data["info"]["name"] = "a, b: c"
    p = tmp_path / "c.json"
    p.write_text(json.dumps(d.data, separators=(",", ":")))
    again = read_omni3d(p)
    assert again.exact_layout and dumps_omni3d(again) == p.read_text()
    p.write_text(json.dumps(d.data).replace("0.0,", "0.00,"))        # not json's float style
    odd = read_omni3d(p)
    assert not odd.exact_layout and json.loads(dumps_omni3d(odd)) == json.loads(p.read_text())


def test_records_round_trip_and_offline_augmented_copy(frame, tmp_path):
    _, ds, rec, img, _ = frame
    assert dumps_omni3d(dataset_from_records(list(ds.records()), ds)) == dumps_omni3d(ds)
    T = camrot.rotation(image_camera(rec), yaw=7, roll=-4).then(camrot.mirror(camrot.rotation(
        image_camera(rec), yaw=7, roll=-4).dst))
    new = transform_record(rec, img, T).record
    new["file_path"] = "images/000001_aug.jpg"
    aug = dataset_from_records([new], ds)
    write_omni3d(aug, tmp_path / "aug.json")
    back = next(read_omni3d(tmp_path / "aug.json").records())
    assert back == new and list(read_omni3d(tmp_path / "aug.json").data) == list(ds.data)


def test_types_and_unknowns_survive(frame, tmp_path):
    _, ds, *_ = frame
    d = ds.copy()
    a = d.annotations[0]
    a.update(truncation=-1, visibility=-1, segmentation_pts=-1, lidar_pts=-1, depth_error=-1,
             bbox2D_tight=[-1, -1, -1, -1])
    p = tmp_path / "u.json"
    write_omni3d(d, p)
    b = read_omni3d(p).annotations[0]
    assert b["lidar_pts"] == -1 and isinstance(b["lidar_pts"], int)
    assert is_unknown(b["bbox2D_tight"]) and not is_unknown(b["bbox2D_proj"])
    assert isinstance(read_omni3d(p).images[0]["width"], int)
    d.annotations[0]["depth_error"] = float("nan")
    with pytest.raises(ValueError, match="non-finite"):
        write_omni3d(d, tmp_path / "nan.json")


def test_file_is_self_consistent(frame):
    """The shipped corners agree with pose + dimensions (README convention) and with bbox2D_proj."""
    _, ds, rec, *_ = frame
    for a in rec["annotations"]:
        c = oracle_corners(a["R_cam"], a["center_cam"], a["dimensions"])
        assert np.abs(c - np.array(a["bbox3D_cam"])).max() < 1e-9
        uv = oracle_project(rec["K"], c)
        assert np.allclose([*uv.min(0), *uv.max(0)], a["bbox2D_proj"], atol=1e-9)
    arr = cuboid_arrays(rec["annotations"])
    assert arr["valid"].all() and arr["corners"].shape == (6, 8, 3)


# -- the augmentation -----------------------------------------------------------------------

def test_identity_reproduces_every_field(frame):
    _, _, rec, img, _ = frame
    out = transform_record(rec, img, camrot.identity(image_camera(rec)))
    for a, b in zip(rec["annotations"], out.record["annotations"]):
        for k, v in a.items():
            if isinstance(v, str):
                assert b[k] == v
            else:
                assert np.allclose(np.asarray(v, float), np.asarray(b[k], float), atol=1e-9), k
        assert b["in_canvas"] is True and b["depth"] == a["center_cam"][2]
    assert np.array_equal(out.image, img)


@pytest.mark.parametrize("name", NAMES)
def test_every_field_consistent(frame, name):
    _, _, rec, img, _ = frame
    cam = image_camera(rec)
    T = transforms(cam)[name]
    out = transform_record(rec, img, T)
    assert out.image.shape == (out.record["height"], out.record["width"], 3)
    check_fields(rec, out.record, T)


def check_fields(rec, new, T):
    """Every field of ``new`` recomputed independently from the new pose and K."""
    K = np.array(new["K"])
    W, H = new["width"], new["height"]
    assert (W, H) == T.dst.size
    assert np.allclose(K, T.dst.K)
    assert len(new["annotations"]) == len(rec["annotations"])          # nothing dropped
    for a, b in zip(rec["annotations"], new["annotations"]):
        Rn, cn = np.array(b["R_cam"]), np.array(b["center_cam"])
        Ro, co = np.array(a["R_cam"]), np.array(a["center_cam"])
        # pose: proper, heading and gravity axes follow the point transform, the free axis fixes chirality
        assert np.linalg.det(Rn) > 0.99
        assert np.allclose(Rn[:, 0], T.R @ Ro[:, 0], atol=1e-12)
        assert np.allclose(Rn[:, 1], T.R @ Ro[:, 1], atol=1e-12)
        assert np.allclose(Rn[:, 2], (-1 if T.is_mirror else 1) * T.R @ Ro[:, 2], atol=1e-12)
        assert np.allclose(cn, T.R @ co, atol=1e-12)
        assert b["dimensions"] == a["dimensions"]
        # corners: rebuilt from the new pose (README order) and equal to the moved old corners, re-indexed
        corners = np.array(b["bbox3D_cam"])
        assert np.abs(corners - oracle_corners(Rn, cn, b["dimensions"])).max() < 1e-9
        moved = np.array(a["bbox3D_cam"]) @ T.R.T
        perm = [(i + 4) % 8 for i in range(8)] if T.is_mirror else list(range(8))
        assert np.abs(corners - moved[perm]).max() < 1e-9
        # 2D fields
        assert b["behind_camera"] == bool((corners[:, 2] <= 0).any())
        if b["behind_camera"]:
            continue
        uv = oracle_project(K, corners)
        proj = [*uv.min(0), *uv.max(0)]
        assert np.allclose(b["bbox2D_proj"], proj, atol=1e-6)
        trunc = np.clip(proj, [0, 0, 0, 0], [W, H, W, H])
        inside = trunc[2] > trunc[0] and trunc[3] > trunc[1]
        assert b["in_canvas"] == inside
        if inside:
            assert np.allclose(b["bbox2D_trunc"], trunc, atol=1e-6)
            area = lambda q: (q[2] - q[0]) * (q[3] - q[1])  # noqa: E731
            assert b["truncation"] == pytest.approx(1 - area(trunc) / area(proj), abs=1e-9)
        else:
            assert b["bbox2D_trunc"] == [-1, -1, -1, -1] and b["truncation"] == 1.0
        ccp = oracle_project(K, cn[None])[0]
        assert np.allclose(b["center_cam_proj"], [*ccp, cn[2]], atol=1e-6)
        assert b["depth"] == pytest.approx(cn[2])
        # the annotated tight box follows (exact under a flip, a containing bound under rotation)
        if not is_unknown(b["bbox2D_tight"]):
            t_old = np.array(a["bbox2D_tight"])
            quad = np.array([[t_old[0], t_old[1]], [t_old[2], t_old[1]], [t_old[2], t_old[3]], [t_old[0], t_old[3]]])
            qh = np.c_[quad, np.ones(4)] @ T.H.T
            q = qh[:, :2] / qh[:, 2:]
            lo = np.clip(q.min(0), 0, [W, H])
            hi = np.clip(q.max(0), 0, [W, H])
            assert np.allclose(b["bbox2D_tight"], [*lo, *hi], atol=1e-6)
    # SUN RGB-D Rtilt still maps upright to the new camera frame: gravity (-z up) lands on the new camera's down
    F = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])
    down_up = np.array([0.0, 0.0, -1.0])
    g_old = F @ np.array(rec["Rtilt"]).T @ down_up
    g_new = F @ np.array(new["Rtilt"]).T @ down_up
    assert np.allclose(g_new, T.R @ g_old, atol=1e-9)
    assert np.linalg.det(np.array(new["Rtilt"])) > 0.99
    json.dumps(new, allow_nan=False)                                   # still valid Omni3D JSON


@settings(max_examples=40, deadline=None)
@given(yaw=st.floats(-20, 20), pitch=st.floats(-12, 12), roll=st.floats(-15, 15), mirror=st.booleans(),
       canvas=st.sampled_from(["expand", "same", "valid"]))
def test_every_field_consistent_property(frame, yaw, pitch, roll, mirror, canvas):
    _, _, rec, _, _ = frame
    T = camrot.rotation(image_camera(rec), yaw=yaw, pitch=pitch, roll=roll, canvas=canvas, on_overflow="clamp")
    if mirror:
        T = T.then(camrot.mirror(T.dst))
    out = transform_record(rec, None, T)
    assert out.image is None
    check_fields(rec, out.record, T)


def _sample(img, uv):
    """Bilinear colour of img at pixel-centre coordinates uv (N, 2), float RGB in [0, 1]."""
    im = img.astype(np.float64) / 255.0
    x0, y0 = np.floor(uv[:, 0]).astype(int), np.floor(uv[:, 1]).astype(int)
    fx, fy = (uv[:, 0] - x0)[:, None], (uv[:, 1] - y0)[:, None]
    return (im[y0, x0] * (1 - fx) * (1 - fy) + im[y0, x0 + 1] * fx * (1 - fy)
            + im[y0 + 1, x0] * (1 - fx) * fy + im[y0 + 1, x0 + 1] * fx * fy)


def _colour_error(img, K, X, rgb):
    uv = oracle_project(K, X)
    H, W = img.shape[:2]
    ok = (X[:, 2] > 0.1) & (uv[:, 0] > 1) & (uv[:, 1] > 1) & (uv[:, 0] < W - 2) & (uv[:, 1] < H - 2)
    c = _sample(img, uv[ok])
    return float(np.median(np.abs(c - rgb[ok]).mean(1))), int(ok.sum())


@pytest.mark.parametrize("name", ["rotation", "mirror", "rotation+mirror", "rotation_same_canvas"])
def test_point_cloud_keeps_its_colour(frame, name):
    """The frame's coloured 50k-point cloud projects onto the same colours after the transform.

    The .npy holds SUN RGB-D *upright*-frame points (x right, y forward, z up), not camera-frame
    ones as the data README says: p_cam = F Rtilt^T p_up (median colour error 0.012 this way,
    0.11 if the points are taken as camera-frame).
    """
    _, _, rec, img, pts = frame
    X, rgb = upright_to_camera(pts, rec["Rtilt"]), pts[:, 3:].astype(np.float64)
    base, n0 = _colour_error(img, np.array(rec["K"]), X, rgb)
    T = transforms(image_camera(rec))[name]
    out = transform_record(rec, img, T)
    err, n1 = _colour_error(out.image, np.array(out.record["K"]), T.apply_points(X), rgb)
    assert n0 > 20000 and n1 > 0.5 * n0
    assert base < 0.06
    assert err < base + 0.01, (base, err)
    # negative control: the warped image with the points left where they were does not match
    bad, _ = _colour_error(out.image, np.array(out.record["K"]), X, rgb)
    assert bad > base + 0.03, bad


def test_objects_leaving_the_canvas_are_flagged_not_dropped(frame):
    _, _, rec, img, _ = frame
    T = camrot.rotation(image_camera(rec), yaw=-45, canvas="same")
    recs = dict(rec, annotations=[dict(a, ignore=False, segmentation_pts=100, lidar_pts=50)
                                  for a in rec["annotations"]])
    out = transform_record(recs, img, T).record
    assert len(out["annotations"]) == 6
    gone = [b for b in out["annotations"] if not b["in_canvas"]]
    assert gone, "yaw -45 on the same canvas should push the right-hand objects out"
    for b in gone:
        assert b["bbox2D_trunc"] == [-1, -1, -1, -1] and b["truncation"] == 1.0 and b["ignore"] is True
    for b in out["annotations"]:
        assert b["segmentation_pts"] == -1 and b["lidar_pts"] == -1    # canvas lost pixels: unknown
    # the expand canvas keeps every pixel, so the counts stay
    out2 = transform_record(recs, img, camrot.rotation(image_camera(rec), yaw=-45, max_canvas=10)).record
    assert all(b["in_canvas"] and b["segmentation_pts"] == 100 for b in out2["annotations"])


def test_unreliable_and_2d_only_objects(frame):
    _, _, rec, img, _ = frame
    a0, a1 = rec["annotations"][0], rec["annotations"][1]
    unreliable = dict(a0, valid3D=False)
    only2d = dict(a1, R_cam=[[-1] * 3] * 3, center_cam=[-1, -1, -1], dimensions=[-1, -1, -1],
                  bbox3D_cam=[[-1] * 3] * 8, bbox2D_proj=[-1] * 4, bbox2D_trunc=[-1] * 4)
    T = camrot.mirror(image_camera(rec))
    out = transform_record(dict(rec, annotations=[unreliable, only2d]), img, T).record["annotations"]
    ref = transform_record(dict(rec, annotations=[a0]), img, T).record["annotations"][0]
    assert out[0]["valid3D"] is False and out[0]["R_cam"] == ref["R_cam"] and out[0]["bbox2D_proj"] == ref["bbox2D_proj"]
    t = a1["bbox2D_tight"]
    assert np.allclose(out[1]["bbox2D_tight"], [729 - t[2], t[1], 729 - t[0], t[3]])   # exact under a flip
    assert out[1]["bbox2D_proj"] == [-1] * 4 and out[1]["R_cam"] == only2d["R_cam"] and out[1]["in_canvas"]


def test_cubercnn_bbox_field_follows_its_source(frame):
    _, _, rec, img, _ = frame
    r = dict(rec)
    r["annotations"] = []
    for a in rec["annotations"]:
        t = a["bbox2D_trunc"]
        r["annotations"].append(dict(a, bbox=[t[0], t[1], t[2] - t[0], t[3] - t[1]], bbox_mode=1,
                                     pose=a["R_cam"], area=(t[2] - t[0]) * (t[3] - t[1])))
    out = transform_record(r, img, camrot.rotation(image_camera(rec), roll=7)).record
    for b in out["annotations"]:
        t = b["bbox2D_trunc"]
        assert np.allclose(b["bbox"], [t[0], t[1], t[2] - t[0], t[3] - t[1]])
        assert b["area"] == pytest.approx((t[2] - t[0]) * (t[3] - t[1]))
        assert b["pose"] == b["R_cam"]


def test_cubercnn_flip_vs_camrot(frame):
    _, _, rec, *_ = frame
    e = cubercnn_flip_error(rec)
    assert e["pose_matches"].all()                 # same pose as the chirality-safe mirror
    W, cx, fx = rec["width"], rec["K"][0][2], rec["K"][0][0]
    assert np.allclose(e["metres"], e["depth"] * abs(W - 2 * cx) / fx, atol=1e-12)   # cx = W/2 here: 0 m
    # after a crop (or the expand canvas, or any off-centre K) Cube R-CNN's flip drifts
    cam = image_camera(rec).cropped(40, 25, 600, 480)
    r2 = dict(rec, K=cam.K.tolist(), width=cam.width, height=cam.height)
    e2 = cubercnn_flip_error(r2)
    expect = e2["depth"] * abs(cam.width - 2 * cam.cx) / cam.fx
    assert np.allclose(e2["metres"], expect, atol=1e-12) and e2["metres"].max() > 0.4
    R = np.array(rec["annotations"][0]["R_cam"])
    assert np.allclose(cubercnn_flip_pose(R), np.diag([-1.0, 1, 1]) @ R @ np.diag([1.0, 1, -1]))


def test_augment_reproducible_and_clip_helper(frame):
    _, _, rec, img, _ = frame
    aug = Omni3DAugment(seed=3)
    a, b = aug(rec, img, key=11), aug(rec, img, key=11)
    assert a.record == b.record and np.array_equal(a.image, b.image)
    assert aug.policy.p == 0.8 and aug.policy.mirror == 0.5 and aug.policy.free_axis == 2
    out, ok = clip_to_canvas(np.array([[-5, -5, 5, 5], [20, 20, 30, 30]]), 10, 10)
    assert out.tolist() == [[0, 0, 5, 5], [10, 10, 10, 10]] and ok.tolist() == [True, False]
    out, _ = clip_to_canvas(np.array([[-5, -5, 50, 50]]), 10, 10, "pixel_centres")
    assert out.tolist() == [[-0.5, -0.5, 9.5, 9.5]]
    with pytest.raises(ValueError, match="source camera"):
        transform_record(rec, img, camrot.identity(camrot.Camera(np.diag([500.0, 500, 1]), 64, 48)))


def test_virtual_depth_follows_the_canvas(frame):
    from camrot.adapters.omni3d import record_virtual_depth

    _, _, rec, img, _ = frame
    z = np.array([a["center_cam"][2] for a in rec["annotations"]])
    zv = record_virtual_depth(rec)
    assert np.allclose(zv, z * 512 / 529.5)                       # H_v = H: only the focal ratio
    assert np.allclose(record_virtual_depth(rec, zv, inverse=True), z)
    out = transform_record(rec, img, camrot.rotation(image_camera(rec), yaw=10, pitch=5, roll=5)).record
    z2 = np.array([a["center_cam"][2] for a in out["annotations"]])
    # the network resizes the expanded canvas to 512 rows: same f, new H -> a different factor
    zv2 = record_virtual_depth(out, input_height=512)
    assert np.allclose(zv2, z2 * (512 / out["K"][1][1]) * (out["height"] / 512))
    assert np.allclose(record_virtual_depth(out, zv2, input_height=512, inverse=True), z2)
    assert out["height"] != rec["height"]


def test_docs_example_runs(tmp_path, monkeypatch):
    """The README-ready example in docs/omni3d.md runs as written, on the bundled sample."""
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "omni3d.md").read_text()
    code = re.findall(r"```python\n(.*?)```", text, re.S)[0]
    assert len(code.strip().splitlines()) <= 12
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "omni3d.md", "exec"), {})
