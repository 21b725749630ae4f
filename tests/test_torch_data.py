"""torch_data: the Dataset wrapper, pad / resize collation on real NYU frames, DataLoader worker seeding."""
from __future__ import annotations

import numpy as np
import pytest
import torch

import camrot
from camrot.io import nyu
from camrot.torch_data import CamRotDataset, collate, make_collate


class NYUSamples:
    """A tiny map-style dataset of camrot sample dicts (module level, so workers can pickle it)."""

    def __init__(self, frames, n):
        self.frames, self.n = frames, n

    def __len__(self):
        return self.n

    def __getitem__(self, i):
        f = self.frames[i % len(self.frames)]
        return {"image": f.image, "K": f.K, "depth": f.depth, "index": i}


class Tiny:
    def __len__(self):
        return 8

    def __getitem__(self, i):
        K = np.array([[60.0, 0, 31.5], [0, 60.0, 23.5], [0, 0, 1]])
        return {"image": np.full((48, 64, 3), i, np.uint8), "K": K}


@pytest.fixture(scope="module")
def frames(camrot_data):
    return nyu.load_frames(camrot_data / "nyu" / "nyu_annotations.json")


def _backproject_ok(depth, K, depth_src, K_src, R):
    v, u = np.nonzero(depth > 0)
    X = (np.stack([u, v, np.ones_like(u)], 1) @ np.linalg.inv(K).T) * depth[v, u][:, None]
    X = X @ R                                   # back to the source camera
    p = X @ K_src.T
    ij = np.rint(p[:, :2] / p[:, 2:3]).astype(int)
    ok = (ij[:, 0] >= 0) & (ij[:, 0] < depth_src.shape[1]) & (ij[:, 1] >= 0) & (ij[:, 1] < depth_src.shape[0])
    return np.abs(depth_src[ij[ok, 1], ij[ok, 0]] - X[ok, 2])


def test_pad_collate(frames):
    ds = CamRotDataset(NYUSamples(frames, 4), camrot.RandomCameraRotation(yaw=5, pitch=5, roll=8, p=1.0, seed=0))
    items = [ds[i] for i in range(4)]
    b = collate(items, mode="pad")
    Wm = max(s["image"].shape[1] for s in items)
    Hm = max(s["image"].shape[0] for s in items)
    assert b["image"].shape == (4, 3, Hm, Wm) and b["image"].dtype == torch.uint8
    assert b["depth"].shape == (4, Hm, Wm) and b["valid_mask"].shape == (4, Hm, Wm)
    assert b["K"].shape == (4, 3, 3) and b["index"].tolist() == [0, 1, 2, 3]
    for i, s in enumerate(items):
        h, w = s["image"].shape[:2]
        assert b["image_size"][i].tolist() == [w, h]
        assert torch.equal(b["image"][i, :, :h, :w], torch.from_numpy(s["image"]).permute(2, 0, 1))
        assert not b["valid_mask"][i, h:].any() and not b["valid_mask"][i, :, w:].any()
        assert torch.equal(b["valid_mask"][i, :h, :w], torch.from_numpy(s["valid_mask"]))
        assert np.allclose(b["K"][i].numpy(), s["K"])             # padding bottom/right keeps K
        assert isinstance(b["transform"][i], camrot.CameraTransform)


def test_resize_collate_updates_K(frames):
    ds = CamRotDataset(NYUSamples(frames, 2), camrot.RandomCameraRotation(yaw=4, roll=6, p=1.0, seed=1))
    items = [ds[i] for i in range(2)]
    b = collate(items, mode="resize", size=(320, 256))
    assert b["image"].shape == (2, 3, 256, 320) and b["depth"].shape == (2, 256, 320)
    for i, s in enumerate(items):
        h, w = s["image"].shape[:2]
        expect = camrot.Camera(s["K"], w, h).resized(320, 256).K
        assert np.allclose(b["K"][i].numpy(), expect)
        # the resized depth with the resized K still back-projects onto the source frame
        f = frames[i % 2]
        err = _backproject_ok(b["depth"][i].numpy(), b["K"][i].numpy(), f.depth, f.K, s["transform"].R)
        assert np.median(err) < 0.02 and len(err) > 20000
    with pytest.raises(ValueError, match="size"):
        collate(items, mode="resize")


def test_resize_collate_moves_keypoints_and_boxes_with_K():
    """Resized keypoints and 2D boxes are where the resized K projects the same 3D points."""
    rng = np.random.default_rng(3)
    X = rng.uniform([-1, -1, 2], [1, 1, 6], (12, 3))
    rows = []
    for K, (w, h) in ((np.array([[500.0, 0.7, 310.2], [0, 480.0, 250.9], [0, 0, 1]]), (640, 480)),
                      (np.array([[300.0, 0, 200.0], [0, 310.0, 140.0], [0, 0, 1]]), (400, 300))):
        uv = X @ K.T
        uv = uv[:, :2] / uv[:, 2:]
        rows.append({"image": np.zeros((h, w, 3), np.uint8), "K": K, "keypoints": np.c_[uv, np.ones(12)],
                     "cuboids": {"box2d": np.c_[uv[:6], uv[6:]]}})
    before = [r["keypoints"].copy() for r in rows]
    b = collate(rows, mode="resize", size=(333, 217))
    for i in range(2):
        p = X @ b["K"][i].numpy().T
        p = p[:, :2] / p[:, 2:]
        kp = b["keypoints"][i].numpy()
        np.testing.assert_allclose(kp[:, :2], p, atol=1e-9)
        assert (kp[:, 2] == 1).all()
        np.testing.assert_allclose(b["cuboids"][i]["box2d"].reshape(-1, 2, 2), np.stack([p[:6], p[6:]], 1), atol=1e-9)
        np.testing.assert_array_equal(rows[i]["keypoints"], before[i])  # the caller's arrays are not mutated


def _draw(num_workers, seed, per_index=False):
    torch.manual_seed(seed)
    ds = CamRotDataset(Tiny(), camrot.RandomCameraRotation(yaw=10, pitch=5, roll=5, p=1.0, seed=7),
                       per_index=per_index)
    dl = torch.utils.data.DataLoader(ds, batch_size=1, num_workers=num_workers, collate_fn=make_collate("pad"))
    return [np.round(b["transform"][0].R, 12) for b in dl]


def test_workers_get_different_reproducible_streams():
    a = _draw(2, seed=0)
    b = _draw(2, seed=0)
    c = _draw(2, seed=1)
    assert len(a) == 8
    assert all(np.array_equal(x, y) for x, y in zip(a, b))             # reproducible
    assert not np.allclose(a[0], a[1])                                 # worker 0 vs worker 1, first draw
    assert len({x.tobytes() for x in a}) == 8                          # no repeated draws across workers
    assert not all(np.allclose(x, y) for x, y in zip(a, c))            # another torch seed, other streams


def test_per_index_is_worker_independent():
    a = _draw(0, seed=0, per_index=True)
    b = _draw(2, seed=5, per_index=True)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))


def test_docs_example_runs(camrot_data, tmp_path, monkeypatch):
    """The README-ready example in docs/torch_data.md runs as written (it reads camrot.sample_data)."""
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "torch_data.md").read_text()
    code = re.findall(r"```python\n(.*?)```", text, re.S)[0]
    assert len(code.strip().splitlines()) <= 12
    monkeypatch.chdir(tmp_path)
    assert "../shared" not in code
    exec(compile(code, "torch_data.md", "exec"), {})
