"""The synthetic 3DRot experiment (experiments/synthetic_3drot): renderer, physical check, arms, determinism."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))     # the repo root holds experiments/

torch = pytest.importorskip("torch")

from camrot.baselines import rot2d_vs_roll  # noqa: E402
from experiments.synthetic_3drot import report  # noqa: E402
from experiments.synthetic_3drot.data import BOX_ARMS, Augmenter, train_set  # noqa: E402
from experiments.synthetic_3drot.physics import physical_check  # noqa: E402
from experiments.synthetic_3drot.scene import NYU_CAMERA, random_room, render  # noqa: E402
from experiments.synthetic_3drot.train import RunConfig, run  # noqa: E402


def test_render_floor_and_wall_depth_closed_form():
    # a level camera (R = I) in an empty room: floor pixels have z = h fy / (v - cy), the far wall z = hi_z
    rng = np.random.default_rng(3)
    room = random_room(rng, n_boxes=0)
    img, z = render(room, np.eye(3))
    assert img.shape == (48, 64, 3) and z.shape == (48, 64) and (z > 0).all()
    u, v = np.meshgrid(np.arange(64.0), np.arange(48.0))
    X = NYU_CAMERA.unproject(np.stack([u, v], -1), z.astype(np.float64))
    floor = np.isclose(X[..., 1], room.hi[1], atol=1e-4)
    far = np.isclose(X[..., 2], room.hi[2], atol=1e-4)
    assert floor.sum() > 50 and far.sum() > 50
    np.testing.assert_allclose(z[floor], room.hi[1] * NYU_CAMERA.fy / (v[floor] - NYU_CAMERA.cy), rtol=1e-5)
    # every hit lies on the room's boundary
    inside = (X >= room.lo - 1e-4) & (X <= room.hi + 1e-4)
    on = np.isclose(X, room.lo, atol=1e-4) | np.isclose(X, room.hi, atol=1e-4)
    assert inside.all() and on.any(-1).all()


def test_3drot_of_a_render_is_the_render_from_the_rotated_camera():
    r = physical_check(n=12, seed=1)
    assert r["depth_rel_3drot"] < 0.01                 # nearest sampling: median relative error < 1%
    assert r["cuboid_err_3drot"] < 1e-9
    # 2DRot cannot pitch or yaw: its depth is off by much more
    assert r["depth_rel_2drot"] > 0.02 and r["depth_rel_2drot"] > 5 * r["depth_rel_3drot"]
    assert r["image_mae_3drot"] < 0.5 * r["image_mae_2drot"]


def test_roll_only_2drot_nearly_equals_3drot_on_nyu_intrinsics():
    # the principal point is ~1.5 px from the image centre: 2DRot is a camera roll up to ~0.3 px
    assert rot2d_vs_roll(NYU_CAMERA, 10.0)["max_px"] < 0.5
    r = physical_check(n=8, seed=2, roll_only=True)
    assert r["depth_rel_3drot"] < 0.01 and r["depth_rel_2drot"] < 0.01


@pytest.mark.parametrize("arm", BOX_ARMS)
def test_arms_mark_invalid_pixels_and_do_not_mutate(arm):
    f = train_set(0, 6, 2.0, "box")
    before = (f.images.copy(), f.depth.copy(), f.box_R.copy())
    aug = Augmenter(arm, seed=0)
    fired = 0
    for i in range(len(f)):
        s = aug(f, i)
        assert s.image.shape == (48, 64, 3) and s.depth.shape == s.valid.shape == (48, 64)
        assert (s.depth[s.valid] > 0).all()
        assert np.allclose(s.box_R.T @ s.box_R, np.eye(3), atol=1e-9)
        fired += not s.valid.all()
    for a, b in zip(before, (f.images, f.depth, f.box_R)):
        np.testing.assert_array_equal(a, b)
    assert (fired == 0) == (arm == "none")


def test_3drot_arm_box_label_matches_a_render_of_the_box():
    # the 3DRot box label after augmentation projects where the rotated camera sees the box centre
    f = train_set(1, 4, 2.0, "box")
    aug = Augmenter("3drot", seed=5)
    s = aug(f, 0)
    R = s.box_R @ f.box_R[0].T                          # the sampled point transform
    uv, z = NYU_CAMERA.project(R @ f.box_center[0])
    np.testing.assert_allclose(s.uvz, [uv[0], uv[1], z], atol=1e-9)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-9)


def test_training_is_deterministic_and_seed_dependent():
    cfg = RunConfig(task="depth", arm="3drot", iters=12, n_train=40, n_test=16, log_every=4, test_tilts=(10.0,))
    a, b = run(cfg), run(cfg)
    assert a.losses == b.losses and a.metrics == b.metrics
    c = run(RunConfig(**{**cfg.__dict__, "seed": 1}))
    assert c.losses != a.losses
    assert 150_000 < a.n_params < 200_000


def test_box_run_reports_pose_metrics():
    r = run(RunConfig(task="box", arm="2drot", iters=6, n_train=32, n_test=16, log_every=3, test_tilts=(2.0,)))
    m = r.metrics["2"]
    assert {"TRANS", "GRAV", "5GRAV"} <= set(m) and 0 <= m["5GRAV"] <= 100 and m["TRANS"] > 0


def test_report_paired_deltas_and_table():
    def rec(arm, seed, v):
        return {"config": {"task": "depth", "arm": arm, "seed": seed},
                "metrics": {"2": {"abs_rel": v, "rmse": 1.0, "a1": 0.9}, "10": {"abs_rel": 2 * v, "rmse": 1.0, "a1": 0.9}}}
    runs = [rec("none", 0, 0.10), rec("none", 1, 0.20), rec("3drot", 0, 0.08), rec("3drot", 1, 0.19)]
    d = report.paired_delta(runs, "depth", "3drot", "none", "10", "abs_rel")
    assert d == pytest.approx({0: -0.2, 1: -0.05})
    assert "-12.5%" in report.delta_table(runs, "depth")
    assert "| 3DRot | 2 |" in report.table(runs, "depth")
