"""Camera-model warps against raw OpenCV, measured in the same run, one thread, medians of repeats.

Prints, per model at 1280x966 (WoodScape's size) and 640x480:
  cached-map warp_image / raw cv2.remap with the same map          [<= 1.15]
  cached-map warp_depth / raw cv2.remap (nearest) with the same map (value rule included; reported)
  map build time (ms): cold (the destination's unprojection included) and for a new R (the
  destination's rays are cached, so one closed-form projection); a repeated R reuses the map
and, with ``--torch``, the batched grid_sample warp (B images/s) on the CPU or on CUDA if present.

Run: python benchmarks/bench_models.py [--repeats N] [--torch] [--batch B]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from camrot import model_transform as mt  # noqa: E402
from camrot.geometry.models import DoubleSphere, KannalaBrandt, RadialPoly, RadTan, Unified  # noqa: E402


def interleaved_ms(fns: list, repeats: int) -> list[float]:
    """Median ms of each callable, called in turn within every repeat (so all see the same load)."""
    for f in fns:
        f()
    ts: list[list[float]] = [[] for _ in fns]
    for _ in range(repeats):
        for i, f in enumerate(fns):
            t = time.perf_counter()
            f()
            ts[i].append(time.perf_counter() - t)
    return [float(np.median(t) * 1e3) for t in ts]


def models(W: int, H: int) -> dict:
    s = W / 1280
    K = lambda f: [[f * s, 0, W / 2 + 3.9 * s - 0.5], [0, f * s, H / 2 - 3.1 * s - 0.5], [0, 0, 1]]  # noqa: E731
    return {
        "radtan": RadTan(K(900), W, H, k1=-0.25, k2=0.07, p1=1e-3, p2=-5e-4, k3=-0.008),
        "kannala_brandt": KannalaBrandt(K(400), W, H, k1=0.05, k2=-0.01, k3=0.002, k4=-3e-4),
        "radial_poly": RadialPoly(K(1.0 / s), W, H, k1=340 * s, k2=-32 * s, k3=48.3 * s, k4=-7.2 * s),
        "unified": Unified(K(800), W, H, xi=1.3, k1=-0.1, k2=0.02, p1=5e-4, p2=-5e-4),
        "double_sphere": DoubleSphere(K(260), W, H, xi=-0.2, alpha=0.57),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=100)
    ap.add_argument("--torch", action="store_true", help="also time camrot.torch.remap (grid_sample)")
    ap.add_argument("--batch", type=int, default=16)
    args = ap.parse_args()
    cv2.setNumThreads(1)
    rng = np.random.default_rng(0)
    rows = []
    for W, H in ((1280, 966), (640, 480)):
        img = rng.integers(0, 255, (H, W, 3), dtype=np.uint8)
        depth = rng.uniform(0.5, 10, (H, W)).astype(np.float32)
        for name, m in models(W, H).items():
            mt.clear_map_cache()
            t0 = time.perf_counter()
            T = mt.model_rotation(m, yaw=12, pitch=-5, roll=8, canvas="same")
            rm = T.map
            cold = (time.perf_counter() - t0) * 1e3
            t0 = time.perf_counter()
            mt.model_rotation(m, yaw=-7, pitch=3, roll=-2, canvas="same").map  # new R, cached rays of dst
            warm = (time.perf_counter() - t0) * 1e3
            m1, m2 = rm.fixed
            nn = rm.nearest_index
            r, o, rn, d = interleaved_ms([
                lambda: cv2.remap(img, m1, m2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT),
                lambda: T.warp_image(img),
                lambda: cv2.remap(depth, nn, None, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT),
                lambda: T.warp_depth(depth)], args.repeats)
            rows.append((f"{W}x{H}", name, cold, warm, r, o, o / r, rn, d, d / rn))
    print(f"{'size':>9} {'model':>15} {'map: cold':>10} {'new R':>7} {'remap':>7} {'warp':>7} {'ratio':>6} "
          f"{'nn':>7} {'depth':>7} {'ratio':>6}   (ms)")
    for size, name, cold, warm, r, o, ratio, rn, d, dr in rows:
        print(f"{size:>9} {name:>15} {cold:10.0f} {warm:7.0f} {r:7.3f} {o:7.3f} {ratio:6.3f} {rn:7.3f} {d:7.3f} {dr:6.2f}")
    worst = max(row[6] for row in rows)
    print(f"worst warp_image / cv2.remap ratio: {worst:.3f} (target <= 1.15): {'OK' if worst <= 1.15 else 'OVER'}")
    if args.torch:
        bench_torch(args)


def bench_torch(args: argparse.Namespace) -> None:
    import torch

    from camrot.torch.remap import BatchedModelTransform

    dev = "cuda" if torch.cuda.is_available() else "cpu"
    W, H = 1280, 966
    m = models(W, H)["radial_poly"]
    angles = np.random.default_rng(1).uniform(-15, 15, (args.batch, 3))
    t0 = time.perf_counter()
    Ts = [mt.model_rotation(m, *a, canvas="same") for a in angles]
    bt = BatchedModelTransform(Ts, device=dev)
    build = (time.perf_counter() - t0) * 1e3
    x = torch.rand(args.batch, 3, H, W, device=dev)
    grid = bt.grid

    def sync():
        if dev == "cuda":
            torch.cuda.synchronize()

    def ours():
        bt.warp_image(x)
        sync()

    def raw():
        torch.nn.functional.grid_sample(x, grid, mode="bilinear", padding_mode="zeros", align_corners=False)
        sync()

    o, r = interleaved_ms([ours, raw], max(5, args.repeats // 10))
    print(f"torch ({dev}, B={args.batch}, {W}x{H}, radial_poly): maps for the batch {build:.0f} ms (numpy, once); "
          f"warp {o:.2f} ms = {args.batch / o * 1e3:.0f} images/s; bare grid_sample {r:.2f} ms; ratio {o / r:.3f}")


if __name__ == "__main__":
    main()
