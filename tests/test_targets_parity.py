"""One targets table, two backends: every entry of camrot.targets.TARGETS on the numpy
CameraTransform and on camrot.torch's BatchedCameraTransform (the same A, K_src, K_dst) agrees.

The sample is the bundled NYU frame (RGB, depth and what follows from them) plus sparse labels.
Dense nearest targets are compared where both backends pick the same source pixel (a float32
index map warped by each says which); sparse targets to float64 precision.
"""
from __future__ import annotations

import cv2
import numpy as np
import pytest

torch = pytest.importorskip("torch")

import camrot  # noqa: E402
import camrot.torch as ct  # noqa: E402
from camrot.geometry.rotations import camera_rotation  # noqa: E402
from camrot.io.nyu import load_frame  # noqa: E402
from camrot.targets import BUILTIN_TARGETS, TARGETS, apply  # noqa: E402

CV5 = int(cv2.__version__.split(".")[0]) >= 5
U8_TOL = 1 if CV5 else 6  # OpenCV 4.x quantises bilinear positions to 1/32 px


@pytest.fixture(scope="module")
def frame():
    return load_frame(camrot.sample_data("nyu") / "nyu_annotations.json", 0)


def numpy_sample(frame) -> dict:
    rng = np.random.default_rng(0)
    cam, z = frame.camera, frame.depth.astype(np.float32)
    h, w = z.shape
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    X = cam.unproject(np.stack([u, v], -1), z.astype(np.float64))
    n = frame.image.astype(np.float32) - 127.5
    n /= np.linalg.norm(n, axis=-1, keepdims=True) + 1e-6
    R_obj = np.stack([camera_rotation(a, 3 * a, -a) for a in (-20.0, 5.0, 40.0)])
    centers = np.array([[0.3, 0.2, 3.0], [-1.0, 0.5, 5.0], [0.2, 0.0, 0.3]])  # the last one straddles z = near
    sizes = np.array([[1.0, 0.8, 0.5], [2.0, 1.0, 1.0], [1.0, 1.0, 1.0]])
    E = np.eye(4)
    E[:3, :3], E[:3, 3] = camera_rotation(10, -5, 3), [0.5, -1.0, 2.0]
    return {
        "image": frame.image, "K": cam.K.copy(), "depth": z,
        "disparity": np.where(z > 0, 1 / np.maximum(z, 1e-6), 0).astype(np.float32),
        "range": np.linalg.norm(X, axis=-1).astype(np.float32), "mask": z > 0,
        "segmentation": (z * 10).astype(np.int64), "nocs": frame.image.astype(np.float32) / 255,
        "normals": n, "pointmap": X.astype(np.float32), "gravity": np.array([0.0, 1.0, 0.0]),
        "points": X[::23, ::31].reshape(-1, 3), "points_mask": rng.random(X[::23, ::31].size // 3) > 0.2,
        "keypoints": np.c_[rng.uniform(-20, w + 20, 30), rng.uniform(-20, h + 20, 30), rng.random(30) > 0.3],
        "keypoints_mask": rng.random(30) > 0.1, "extrinsics": E,
        "cuboids": {"R": R_obj, "center": centers, "size": sizes, "mask": np.array([True, True, False]),
                    "corners": camrot.geometry.cuboid_corners(R_obj, centers, sizes), "label": ["a", "b", "c"]},
        "name": frame.name,
    }


def to_batch(sample: dict) -> dict:
    """The same sample as a batch of one in camrot.torch layouts (channel-first dense maps)."""
    def t(a):
        a = torch.from_numpy(np.ascontiguousarray(a))
        return a.permute(2, 0, 1)[None] if a.ndim == 3 and a.shape[0] > 8 else a[None]
    out = {}
    for k, v in sample.items():
        if k == "cuboids":
            out[k] = {kk: (t(vv) if isinstance(vv, np.ndarray) else vv) for kk, vv in v.items()}
        elif isinstance(v, np.ndarray):
            out[k] = t(v)
        else:
            out[k] = v
    return out


def back(a):
    """A batch-of-one torch result in the core's layout."""
    a = a[0].numpy()
    return np.moveaxis(a, 0, -1) if a.ndim == 3 and a.shape[0] == 3 and a.shape[1] > 8 else a


TRANSFORMS = {"rotation": lambda cam: camrot.rotation(cam, 8.0, -5.0, 6.0),
              "rotation+mirror": lambda cam: (lambda T: T.then(camrot.mirror(T.dst)))(
                  camrot.rotation(cam, -6.0, 4.0, -9.0, canvas="same"))}


@pytest.mark.parametrize("name", sorted(TRANSFORMS))
def test_every_table_entry_agrees_on_both_backends(frame, name):
    sample = numpy_sample(frame)
    assert set(BUILTIN_TARGETS) <= set(sample)  # walks every built-in entry
    Tc = TRANSFORMS[name](frame.camera)
    Tt = ct.BatchedCameraTransform(torch.tensor(Tc.R)[None], torch.tensor(Tc.src.K)[None],
                                   torch.tensor(Tc.dst.K)[None], (Tc.src.width, Tc.src.height), Tc.dst_size)
    batch = to_batch(sample)
    oc = apply(Tc, sample, free_axis=2, chirality="safe")
    ot = apply(Tt, batch, free_axis=2, chirality="safe")
    assert oc["transform"] is Tc and ot["transform"] is Tt and oc["name"] == ot["name"] == frame.name
    h, w = frame.depth.shape
    idx = np.arange(h * w, dtype=np.float32).reshape(h, w)
    same = Tc.warp_image(idx, "nearest") == back(Tt.warp_image(torch.from_numpy(idx)[None, None], "nearest"))[0]
    vm, vt = oc["valid_mask"], back(ot["valid_mask"])
    same &= vm & vt
    idx3 = np.repeat(idx[..., None], 3, -1)  # 3-channel maps take OpenCV's 3-channel path: its own picks
    same3 = (Tc.warp_image(idx3, "nearest") == back(Tt.warp_image(torch.from_numpy(idx3).permute(2, 0, 1)[None],
                                                                  "nearest"))).all(-1) & vm & vt
    assert same3.sum() >= 0.999 * vm.sum()
    assert same.sum() >= 0.999 * vm.sum() and (vm ^ vt).sum() <= 0.002 * vm.size
    for key in BUILTIN_TARGETS:
        a, b = oc[key], ot[key]
        if key == "image":
            d = np.abs(a.astype(int) - back(b).astype(int)).max(-1)
            interior = cv2.erode(vm.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
            assert d[interior].max() <= U8_TOL
        elif key in ("depth", "disparity", "range", "mask", "segmentation", "nocs", "normals", "pointmap"):
            bb = back(b)
            assert a.dtype == bb.dtype and a.shape == bb.shape, key
            m = same3 if a.ndim == 3 else same
            np.testing.assert_allclose(a[m], bb[m], rtol=1e-5, atol=1e-6, err_msg=key)
        elif key == "cuboids":
            assert a["label"] == b["label"]
            for k in ("R", "center", "size", "corners", "box2d"):
                np.testing.assert_allclose(a[k], back(b[k]), rtol=0, atol=1e-8, err_msg=k)
            np.testing.assert_array_equal(a["in_front"], back(b["in_front"]))
            np.testing.assert_array_equal(a["R"][2], sample["cuboids"]["R"][2])  # padding stays as it was
        else:
            np.testing.assert_allclose(a, back(b), rtol=0, atol=1e-8, err_msg=key)
    np.testing.assert_array_equal(oc["keypoints_visible"], back(ot["keypoints_visible"]))
    assert not oc["keypoints_visible"][~sample["keypoints_mask"]].any()


def test_cuboids_get_2d_boxes_and_refuse_a_shear_on_both_backends(frame):
    cam = frame.camera
    A = np.array([[1.0, 0.2, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    Tc = camrot.linear(cam, A)
    Tt = ct.BatchedCameraTransform(torch.tensor(A)[None], torch.tensor(cam.K)[None],
                                   torch.tensor(Tc.dst.K)[None], (cam.width, cam.height), Tc.dst_size)
    cub = numpy_sample(frame)["cuboids"]
    for T, c in ((Tc, cub), (Tt, to_batch({"cuboids": cub})["cuboids"])):
        with pytest.raises(ValueError, match="Loss of Cuboid Structure"):
            apply(T, {"cuboids": c})
    # a uniform scale is a similarity: sizes scale, boxes follow
    S = 1.5 * camera_rotation(5, 0, 0)
    Tc = camrot.linear(cam, S)
    Tt = ct.BatchedCameraTransform(torch.tensor(S)[None], torch.tensor(cam.K)[None],
                                   torch.tensor(Tc.dst.K)[None], (cam.width, cam.height), Tc.dst_size)
    oc, ot = apply(Tc, {"cuboids": cub})["cuboids"], apply(Tt, to_batch({"cuboids": cub}))["cuboids"]
    np.testing.assert_allclose(oc["size"][:2], 1.5 * cub["size"][:2])
    for k in ("size", "box2d"):
        np.testing.assert_allclose(oc[k], back(ot[k]), atol=1e-8)


def test_register_target_serves_both_backends(frame):
    cam = frame.camera
    try:
        camrot.register_target("rays_z", method="apply_points")

        @camrot.register_target("double_image", options=("fill",))
        def _double(T, img, fill=0):
            return {"double_image": T.warp_image(img, fill=fill) * 2}

        Tc = camrot.rotation(cam, yaw=3)
        X = np.array([[0.0, 0.0, 1.0]])
        out = apply(Tc, {"rays_z": X, "double_image": np.ones((cam.height, cam.width), np.float32)}, fill=0)
        np.testing.assert_allclose(out["rays_z"], Tc.apply_points(X))
        assert out["double_image"].max() == 2
        Tt = ct.BatchedCameraTransform(torch.tensor(Tc.R)[None], torch.tensor(cam.K)[None],
                                       torch.tensor(Tc.dst.K)[None], (cam.width, cam.height), Tc.dst_size)
        np.testing.assert_allclose(back(apply(Tt, {"rays_z": torch.from_numpy(X)[None]})["rays_z"]), out["rays_z"])
        with pytest.raises(TypeError, match="unknown target options"):
            apply(Tc, {"rays_z": X}, interpolaton="nearest")
    finally:
        TARGETS.pop("rays_z", None)
        TARGETS.pop("double_image", None)
