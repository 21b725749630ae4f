"""Train one (task, arm, seed) run and evaluate it on the fixed test sets.

Determinism: torch runs with one thread and ``torch.use_deterministic_algorithms(True)``, the model is initialised from ``torch.manual_seed(seed)``,
the training renders, the batch order and the augmentation streams come from seeded numpy
generators, so a run is a pure function of its :class:`RunConfig`. For a given seed every arm
sees the same renders, the same initial weights and the same batch order: only the augmentation
differs, which is what makes the per-seed deltas paired. Each run records the library versions,
the CPU model and the thread count (:func:`environment`), since float results may still differ
across CPUs and builds (docs/experiments.md gives the spread measured).
"""
from __future__ import annotations

import math
import os
import platform
import subprocess
import time
from dataclasses import asdict, dataclass, field
from typing import Callable

import numpy as np
import torch

from camrot.metrics import evaluate_depth, gravity_error, trans_error

from .data import Augmenter, Frames, Sample, box_uvz, camera, test_set, train_set
from .detection import DetNet, evaluate_det, rot_target, targets
from .detection import loss as det_loss
from .models import BoxNet, TinyUNet, rotation_from_6d
MAX_DEPTH = 10.0


@dataclass(frozen=True)
class RunConfig:
    """One run. The defaults are the published experiment's (docs/experiments.md: its size was chosen
    so that the whole table fits in about 50 minutes of one CPU core)."""
    task: str = "depth"
    arm: str = "none"
    seed: int = 0
    iters: int = 800
    batch: int = 16
    lr: float = 2e-3
    n_train: int = 1500
    train_tilt: float = 2.0
    n_test: int = 300
    test_tilts: tuple[float, ...] = (2.0, 10.0, 15.0)
    log_every: int = 50
    p: float = 0.8                    # probability that a rotation arm fires (not nyu_bts: its own)
    width: int = 0                    # image size; 0: 32 x 24 for depth, 64 x 48 (its network's) for box
    aug: float = 8.0                  # pitch / roll range of the rotation arms (data.AUG; round one: 10)
    aug_yaw: float = 0.0              # yaw range of the 3DRot arms (round one: 10)
    height: int = 0

    def __post_init__(self) -> None:
        if not self.width and not self.height:
            w, h = (32, 24) if self.task == "depth" else (64, 48)          # box, det: 64 x 48
            object.__setattr__(self, "width", w)
            object.__setattr__(self, "height", h)

    @property
    def size(self) -> tuple[int, int]:
        return self.width, self.height


@dataclass
class RunResult:
    config: dict
    losses: list[float]               # mean training loss of each log_every-iteration window
    metrics: dict[str, dict[str, float]] = field(default_factory=dict)   # test tilt -> metric -> value
    train_s: float = 0.0
    cpu_s: float = 0.0                # process CPU time of the whole run (training, renders, evaluation)
    n_params: int = 0
    env: dict = field(default_factory=dict)


def _cpu_model() -> str:
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _git_commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10,
                              cwd=os.path.dirname(__file__)).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""


def environment() -> dict:
    """What a run's floats depend on besides its config: library versions, CPU and its SIMD kernels,
    threads, commit."""
    import cv2

    import camrot
    return {"torch": torch.__version__, "numpy": np.__version__, "opencv": cv2.__version__,
            "camrot": getattr(camrot, "__version__", ""), "python": platform.python_version(),
            "cpu": _cpu_model(), "torch_threads": torch.get_num_threads(),
            "deterministic": torch.are_deterministic_algorithms_enabled(), "commit": _git_commit(),
            # the SIMD kernels in use (ATEN_CPU_CAPABILITY and OPENCV_CPU_DISABLE change them; '?': not used)
            "kernels": f"torch {torch.backends.cpu.get_cpu_capability()}; cv2 {cv2.getCPUFeaturesLine()}"}


def _images(samples: list[Sample]) -> torch.Tensor:
    x = torch.from_numpy(np.stack([s.image for s in samples])).permute(0, 3, 1, 2)
    return x.contiguous(memory_format=torch.channels_last)


def _log_depth(samples: list[Sample]) -> tuple[torch.Tensor, torch.Tensor]:
    d = np.stack([s.depth for s in samples])
    v = np.stack([s.valid for s in samples])
    return torch.from_numpy(np.log(np.where(v, d, 1.0))), torch.from_numpy(v)


def _box_targets(samples: list[Sample], cam) -> torch.Tensor:
    """(B, 9): u / W, v / H, log z, gravity axis (y column), length axis (x column, sign-canonical)."""
    rows = [np.r_[s.uvz[0] / cam.width, s.uvz[1] / cam.height, math.log(s.uvz[2]), rot_target(s.box_R[None])[0]]
            for s in samples]
    return torch.tensor(np.array(rows), dtype=torch.float32)


def _loss(task: str, model: torch.nn.Module, samples: list[Sample], cam) -> torch.Tensor:
    out = model(_images(samples))
    if task == "depth":
        target, valid = _log_depth(samples)
        return (out[:, 0] - target).abs()[valid].mean()          # L1 on log depth over valid pixels
    if task == "det":
        t = [targets(s.uvz, s.box_R, s.box_size, out.shape[2:]) for s in samples]
        heat, reg, mask = (torch.from_numpy(np.stack(x)) for x in zip(*t))
        return det_loss(out, heat, reg, mask)
    return (out - _box_targets(samples, cam)).abs().mean()


@torch.no_grad()
def _predict(model: torch.nn.Module, f: Frames, chunk: int = 200) -> np.ndarray:
    model.eval()
    outs = []
    for i in range(0, len(f), chunk):
        x = torch.from_numpy(f.images[i:i + chunk]).permute(0, 3, 1, 2).contiguous(memory_format=torch.channels_last)
        outs.append(model(x).numpy())
    return np.concatenate(outs).astype(np.float64)


def evaluate(task: str, model: torch.nn.Module, f: Frames) -> dict[str, float]:
    """Depth: ``camrot.metrics.evaluate_depth`` (max depth 10 m). Box: TRANS (cm), GRAV (deg), 5GRAV (%).
    Detection: AP3D, AP3D@25 (%), TRANS (cm), HEAD (deg) (``detection.evaluate_det``)."""
    out = _predict(model, f)
    if task == "depth":
        return evaluate_depth(f.depth, np.exp(out[:, 0]), max_depth=MAX_DEPTH)
    if task == "det":
        assert f.box_R is not None and f.box_center is not None and f.box_size is not None
        return evaluate_det(out, f.box_R, f.box_center, f.box_size, f.cam)
    uv = out[:, :2] * np.array([f.cam.width, f.cam.height])
    centre = f.cam.unproject(uv, np.exp(out[:, 2]))
    R = rotation_from_6d(torch.from_numpy(out[:, 3:])).numpy()
    grav = gravity_error(R, f.box_R)
    uvz = np.array([box_uvz(c, f.cam) for c in f.box_center])
    return {"TRANS": float(trans_error(centre, f.box_center).mean()), "GRAV": float(grav.mean()),
            "5GRAV": float(100.0 * (grav < 5).mean()),
            "uv_px": float(np.linalg.norm(uv - uvz[:, :2], axis=1).mean())}


def run(cfg: RunConfig, progress: Callable[[int, float], None] | None = None) -> RunResult:
    """Train ``cfg`` from scratch and evaluate it at every test tilt. ``progress(iteration, loss)``
    is called every ``cfg.log_every`` iterations."""
    if cfg.task in ("box", "det") and cfg.size != (64, 48):
        raise ValueError(f"the {cfg.task} task's network needs width=64, height=48, got {cfg.size}")
    cpu0 = time.process_time()
    torch.set_num_threads(1)
    torch.use_deterministic_algorithms(True)
    torch.manual_seed(cfg.seed)
    train = train_set(cfg.seed, cfg.n_train, cfg.train_tilt, cfg.task, cfg.size, oracle=cfg.arm == "oracle",
                      p=cfg.p, aug=cfg.aug, aug_yaw=cfg.aug_yaw)
    cam = camera(*cfg.size)
    model = {"depth": TinyUNet, "box": BoxNet, "det": DetNet}[cfg.task]().to(memory_format=torch.channels_last)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=cfg.lr, total_steps=cfg.iters, pct_start=0.1)
    order = np.random.default_rng(np.random.SeedSequence([2, cfg.seed]))
    aug = Augmenter(cfg.arm, seed=1000 * cfg.seed + 7, p=cfg.p, aug=cfg.aug, aug_yaw=cfg.aug_yaw)
    losses, window = [], []
    t0 = time.perf_counter()
    model.train()
    for it in range(cfg.iters):
        idx = order.integers(0, len(train), cfg.batch)
        loss = _loss(cfg.task, model, [aug(train, int(i)) for i in idx], cam)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        window.append(loss.item())
        if len(window) == cfg.log_every or it == cfg.iters - 1:
            losses.append(float(np.mean(window)))
            window = []
            if progress is not None:
                progress(it + 1, losses[-1])
    res = RunResult(config=asdict(cfg), losses=losses, train_s=time.perf_counter() - t0,
                    n_params=sum(p.numel() for p in model.parameters()), env=environment())
    for tilt in cfg.test_tilts:
        res.metrics[f"{tilt:g}"] = evaluate(cfg.task, model, test_set(cfg.n_test, tilt, cfg.task, cfg.size))
    res.cpu_s = time.process_time() - cpu0
    return res
