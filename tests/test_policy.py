"""Random policy: ranges, probabilities, presets, seeding (also across DataLoader workers)."""
from __future__ import annotations

import numpy as np
import pytest

import camrot

K = np.array([[500.0, 0, 319.5], [0, 500.0, 239.5], [0, 0, 1]])
CAM = camrot.Camera(K, 640, 480)


def _draws(aug, n=400):
    return [aug.sample_params() for _ in range(n)]


def test_ranges_probabilities_and_mirror():
    aug = camrot.RandomCameraRotation(yaw=(2, 4), pitch=3, roll=0, p=0.5, mirror=0.25, seed=0)
    ps = _draws(aug, 4000)
    fired = [q for q in ps if q.fired]
    assert 0.45 < len(fired) / len(ps) < 0.55
    assert 0.22 < np.mean([q.mirrored for q in ps]) < 0.28
    assert all(2 <= q.yaw <= 4 and -3 <= q.pitch <= 3 and q.roll == 0 for q in fired)
    assert all(q.yaw == q.pitch == q.roll == 0 for q in ps if not q.fired)
    assert np.std([q.pitch for q in fired]) == pytest.approx(6 / np.sqrt(12), rel=0.1)  # uniform


def test_same_seed_same_stream_different_seed_different_stream():
    a = [q.yaw for q in _draws(camrot.RandomCameraRotation(yaw=10, seed=3), 50)]
    b = [q.yaw for q in _draws(camrot.RandomCameraRotation(yaw=10, seed=3), 50)]
    c = [q.yaw for q in _draws(camrot.RandomCameraRotation(yaw=10, seed=4), 50)]
    assert a == b and a != c


def test_keyed_draws_are_order_independent():
    aug = camrot.RandomCameraRotation(yaw=10, pitch=5, seed=7)
    x = aug.sample_params(aug.rng_for(12))
    aug.sample_params()
    assert aug.sample_params(aug.rng_for(12)) == x != aug.sample_params(aug.rng_for(13))


def test_output_carries_the_sampled_transform_and_mirror_composes():
    aug = camrot.RandomCameraRotation(yaw=10, pitch=5, roll=5, p=1.0, mirror=1.0, seed=0)
    img = np.zeros((480, 640, 3), np.uint8)
    out = aug({"image": img, "K": K, "tag": "keep-me"})
    T = out["transform"]
    assert isinstance(T, camrot.CameraTransform) and T.is_mirror
    assert out["image"].shape[:2] == (T.dst.height, T.dst.width) == out["valid_mask"].shape
    np.testing.assert_allclose(out["K"], T.dst.K)
    assert out["tag"] == "keep-me"
    # mirror after rotation: the point transform is M R
    yaw, pitch, roll = camrot.geometry.angles_from_rotation(np.diag([-1.0, 1, 1]) @ T.R)
    assert abs(yaw) <= 10 and abs(pitch) <= 5 and abs(roll) <= 5


def test_unfired_sample_is_untouched():
    aug = camrot.RandomCameraRotation(yaw=10, p=0.0, seed=0)
    img = np.random.default_rng(0).integers(0, 255, (480, 640, 3), dtype=np.uint8)
    out = aug({"image": img, "K": K})
    assert out["transform"].is_identity and np.array_equal(out["image"], img)


@pytest.mark.parametrize("name, expect", [
    ("omni3d_sunrgbd", dict(p=0.8, yaw=(-10, 10), pitch=(-5, 5), roll=(-5, 5), mirror=0.5)),
    ("nyu_bts", dict(p=0.7, yaw=(-2, 2), pitch=(-2, 2), roll=(-5, 5), mirror=0.0)),
    ("kitti_mvxnet", dict(p=0.3, yaw=(-3, 3), pitch=(-3, 3), roll=(0, 0), mirror=0.0)),
])
def test_presets_are_the_paper_settings(name, expect):
    aug = camrot.preset(name, seed=0)
    for k, v in expect.items():
        assert getattr(aug, k) == v, k
    assert camrot.preset(name, p=1.0).p == 1.0  # overridable


def test_dataloader_workers_get_different_reproducible_streams():
    torch = pytest.importorskip("torch")
    from torch.utils.data import DataLoader, Dataset

    class DS(Dataset):
        def __init__(self):
            self.aug = camrot.RandomCameraRotation(yaw=10, pitch=5, roll=5, seed=11)

        def __len__(self):
            return 8

        def __getitem__(self, i):
            q = self.aug.sample_params()
            info = torch.utils.data.get_worker_info()
            return torch.tensor([q.yaw, q.pitch, q.roll, info.id if info else -1])

    def run(seed):
        torch.manual_seed(seed)
        dl = DataLoader(DS(), batch_size=1, num_workers=2, multiprocessing_context="fork")
        return torch.cat(list(dl)).numpy()

    a, b, c = run(0), run(0), run(1)
    np.testing.assert_array_equal(a, b)            # reproducible
    w0, w1 = a[a[:, 3] == 0, :3], a[a[:, 3] == 1, :3]
    assert len(w0) == len(w1) == 4
    assert not np.isin(w0, w1).any()              # workers draw different streams
    assert not np.array_equal(a[:, :3], c[:, :3])  # the torch seed (e.g. per epoch) changes them
