"""Core speed against raw OpenCV, measured in the same run, one thread, medians of repeats.

Prints three ratios (target in brackets):
  warp_image / cv2.warpPerspective                                  [<= 1.10]
  NYU-style sample (RGB + depth value update) / two raw cv2 warps    [<= 1.15]
  KITTI-style sample (RGB, 120k LiDAR pts, 20 cuboids) / raw RGB warp [<= 1.30]
at 640x480 and 1242x375. Each camrot timing includes building the transform (a fresh one per
sample, as a data loader does). Run: python benchmarks/bench_core.py [--repeats N]
"""
from __future__ import annotations

import argparse
import time
import timeit

import cv2
import numpy as np

import camrot
import camrot.backends.opencv
import camrot.geometry.dense


def median_ms(fn, repeats: int) -> float:
    fn()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts) * 1e3)


def best_ms(fn, number: int = 20, repeat: int = 15) -> float:
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e3


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=200)
    args = ap.parse_args()
    cv2.setNumThreads(1)
    rng = np.random.default_rng(0)
    angles = dict(yaw=3.0, pitch=-2.0, roll=4.0)
    rows = []
    breakdown: dict = {}
    for W, H in ((640, 480), (1242, 375)):
        cam = camrot.Camera.from_fxfycxcy(0.8 * W, 0.8 * W, W / 2 - 3.3, H / 2 + 2.1, W, H)
        img = rng.integers(0, 255, (H, W, 3), dtype=np.uint8)
        depth = rng.uniform(0.5, 10, (H, W)).astype(np.float32)
        pts = np.c_[rng.uniform(-20, 20, (120_000, 2)), rng.uniform(2, 60, 120_000)].astype(np.float32)  # KITTI .bin dtype
        R = np.repeat(np.eye(3)[None], 20, 0)
        c = np.c_[rng.uniform(-10, 10, (20, 2)), rng.uniform(5, 50, 20)]
        s = rng.uniform(1, 4, (20, 3))
        T = camrot.rotation(cam, **angles)
        Hm, size = np.asarray(T.H), T.dst_size

        def raw_rgb():
            cv2.warpPerspective(img, Hm, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)

        def raw_rgbd():
            raw_rgb()
            cv2.warpPerspective(depth, Hm, size, flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT)

        def cr_image():
            T.warp_image(img)

        def cr_nyu():
            t = camrot.rotation(cam, **angles)
            t.warp_image(img)
            t.warp_depth(depth)

        def cr_kitti():
            t = camrot.rotation(cam, **angles)
            t.warp_image(img)
            t.apply_points(pts)
            r2, c2, s2 = t.apply_cuboids(R, c, s)
            t.boxes2d_from_cuboids(r2, c2, s2)

        # interleave to share the machine's noise
        base_rgb, base_rgbd, a, b, k = [], [], [], [], []
        for _ in range(5):
            base_rgb.append(median_ms(raw_rgb, args.repeats // 5))
            a.append(median_ms(cr_image, args.repeats // 5))
            base_rgbd.append(median_ms(raw_rgbd, args.repeats // 5))
            b.append(median_ms(cr_nyu, args.repeats // 5))
            k.append(median_ms(cr_kitti, args.repeats // 5))
        br, bd = np.median(base_rgb), np.median(base_rgbd)
        T2 = camrot.rotation(cam, **angles)
        z_nn = T2.warp_mask(depth)
        breakdown[(W, H)] = {
            "raw RGB warp": best_ms(raw_rgb), "raw depth warp": best_ms(lambda: cv2.warpPerspective(
                depth, Hm, size, flags=cv2.INTER_NEAREST)),
            "build transform": best_ms(lambda: camrot.rotation(cam, **angles)),
            "depth value update": best_ms(lambda: camrot.backends.opencv.update_by_w(
                z_nn, T2.H_inv, camrot.geometry.dense.update_depth)),
            "120k points": best_ms(lambda: T2.apply_points(pts)),
            "20 cuboids + 2D boxes": best_ms(lambda: T2.boxes2d_from_cuboids(*T2.apply_cuboids(R, c, s))),
        }
        rows += [(f"{W}x{H}", "warp_image vs cv2.warpPerspective", np.median(a), br, 1.10),
                 (f"{W}x{H}", "NYU sample (RGB+depth) vs 2 raw warps", np.median(b), bd, 1.15),
                 (f"{W}x{H}", "KITTI sample (RGB+120k pts+20 cuboids) vs raw RGB", np.median(k), br, 1.30)]
    print(f"{'size':>9}  {'case':<50} {'camrot ms':>9} {'base ms':>8} {'ratio':>6} {'target':>7}")
    for size, name, t, base, target in rows:
        print(f"{size:>9}  {name:<50} {t:9.3f} {base:8.3f} {t / base:6.3f} {'<=' + str(target):>7}"
              f" {'ok' if t / base <= target else 'MISS'}")
    print("\nWhere the extra time goes (best of repeats, ms; end-to-end medians above include the machine's"
          " allocation and page-fault noise):")
    for (W, H), parts in breakdown.items():
        print(f"  {W}x{H}: " + ", ".join(f"{k} {v:.3f}" for k, v in parts.items()))


if __name__ == "__main__":
    main()
