"""A real training run of the shipped SMOKE recipe: mmengine's Runner, a few iterations, finite losses (CPU).

The recipe is reduced only in size (a 320x96 input instead of 1280x384, no ImageNet checkpoint, no
validation or checkpoints); the pipeline, with CameraRotation3D and CameraMirror3D firing on every
sample, the model and the optimiser are the recipe's. MVX-Net cannot train on CPU (mmcv 2.1 has no
CPU DynamicScatter and its sparse convolution needs CUDA): docs/mmdet3d.md.
"""
from __future__ import annotations

import math
from pathlib import Path

import pytest
from mmengine.config import Config
from mmengine.hooks import Hook

CONFIGS = Path(__file__).resolve().parents[2] / "configs" / "mmdet3d"


class _Losses(Hook):
    """Collects every iteration's log variables (the losses)."""

    def __init__(self) -> None:
        self.iters: list[dict[str, float]] = []

    def after_train_iter(self, runner, batch_idx, data_batch=None, outputs=None) -> None:
        self.iters.append({k: float(v) for k, v in (outputs or {}).items()})


def small_smoke_config(kitti_root: Path, kitti_pkl: Path, work_dir: Path, iters: int = 2) -> Config:
    cfg = Config.fromfile(str(CONFIGS / "smoke_kitti-mono3d_3drot.py"))
    cfg.work_dir = str(work_dir)
    cfg.log_level = "WARNING"
    cfg.randomness = dict(seed=0)
    cfg.model.backbone.init_cfg = None                     # no ImageNet download
    ds = cfg.train_dataloader.dataset
    ds.update(data_root=str(kitti_root), ann_file=str(kitti_pkl), data_prefix=dict(img="training/image_2"))
    for t in ds.pipeline:
        if t["type"] == "AffineResize":
            t["img_scale"] = (320, 96)
        if t["type"] in ("CameraRotation3D", "CameraMirror3D"):
            t.update(prob=1.0, seed=0)
    cfg.train_dataloader.update(batch_size=2, num_workers=0, persistent_workers=False)
    cfg.train_cfg = dict(type="IterBasedTrainLoop", max_iters=iters, val_interval=10 ** 6)
    cfg.param_scheduler = []
    for k in ("val_dataloader", "val_cfg", "val_evaluator", "test_dataloader", "test_cfg", "test_evaluator"):
        cfg[k] = None
    cfg.default_hooks = dict(timer=dict(type="IterTimerHook"), logger=dict(type="LoggerHook", interval=1),
                             checkpoint=None)
    cfg.log_processor = dict(type="LogProcessor", window_size=1, by_epoch=False)
    return cfg


@pytest.mark.slow
def test_smoke_recipe_trains_with_finite_losses(kitti_root, kitti_pkl, tmp_path, consistency_report):
    from mmengine.runner import Runner

    cfg = small_smoke_config(kitti_root, kitti_pkl, tmp_path)
    runner = Runner.from_cfg(cfg)
    losses = _Losses()
    runner.register_hook(losses, priority="LOWEST")
    before = {k: v.detach().clone() for k, v in runner.model.state_dict().items()}
    runner.train()
    assert len(losses.iters) == 2
    for it in losses.iters:
        assert "loss" in it and all(math.isfinite(v) for v in it.values()), it
    changed = [k for k, v in runner.model.state_dict().items() if not (v == before[k]).all()]
    assert changed, "the optimiser did not update the model"
    consistency_report["SMOKE Runner (320x96, 2 iterations)"] = [round(it["loss"], 4) for it in losses.iters]
