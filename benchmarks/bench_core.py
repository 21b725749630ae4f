"""Core speed against raw OpenCV, measured in the same run, one thread, medians of repeats.

Prints one table, the goal next to each ratio:
  warp_image / cv2.warpPerspective                                   [<= 1.10]
  NYU-style sample (RGB + depth with value update) / two raw cv2 warps [<= 1.15, moonshot < 1.0]
  KITTI-style sample (RGB, 120k LiDAR pts, 20 cuboids) / raw RGB warp  [<= 1.30]
at 640x480 and 1242x375 (the goals), then the same ratios over an image-size sweep up to 1920x1080.
Each camrot timing builds its transform once per sample (as a data loader does); the KITTI sample
writes its float32 points into a buffer reused across samples. The thread count and the machine's
load are printed: ratios are only comparable within one run.

RGB + depth in one sampling pass was measured and rejected on the CPU: building the map once
(cv2.transform of the pixel grid, two divisions, cv2.convertMaps to fixed point) costs about twice
the two cv2.warpPerspective calls it would replace (they generate their maps internally, block by
block), and one remap of a stacked image cannot mix bilinear RGB with nearest depth. The NYU
sample's floor is therefore the two warps plus the depth value update (~0.17 ms at 640x480 quiet).
Run:
python benchmarks/bench_core.py [--repeats N] [--no-sweep]
"""
from __future__ import annotations

import argparse
import os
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


GOALS = {"image": 1.10, "nyu": 1.15, "kitti": 1.30}


def measure(W: int, H: int, repeats: int, rng: np.random.Generator) -> tuple[dict, dict]:
    """Ratios (camrot ms, baseline ms) per case at W x H, and a best-of breakdown of the parts."""
    cam = camrot.Camera.from_fxfycxcy(0.8 * W, 0.8 * W, W / 2 - 3.3, H / 2 + 2.1, W, H)
    img = rng.integers(0, 255, (H, W, 3), dtype=np.uint8)
    depth = rng.uniform(0.5, 10, (H, W)).astype(np.float32)
    pts = np.c_[rng.uniform(-20, 20, (120_000, 2)), rng.uniform(2, 60, 120_000)].astype(np.float32)  # KITTI .bin
    buf = np.empty_like(pts)  # the loader's reused point buffer
    R = np.repeat(np.eye(3)[None], 20, 0)
    c = np.c_[rng.uniform(-10, 10, (20, 2)), rng.uniform(5, 50, 20)]
    s = rng.uniform(1, 4, (20, 3))
    angles = dict(yaw=3.0, pitch=-2.0, roll=4.0)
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
        t.apply_points(pts, out=buf)
        t.boxes2d_from_cuboids(*t.apply_cuboids(R, c, s))

    runs: dict = {k: [] for k in ("rgb", "rgbd", "image", "nyu", "kitti")}
    for _ in range(5):  # interleaved, to share the machine's noise
        for k, fn in (("rgb", raw_rgb), ("image", cr_image), ("rgbd", raw_rgbd), ("nyu", cr_nyu),
                      ("kitti", cr_kitti)):
            runs[k].append(median_ms(fn, max(1, repeats // 5)))
    med = {k: float(np.median(v)) for k, v in runs.items()}
    cases = {"image": (med["image"], med["rgb"]), "nyu": (med["nyu"], med["rgbd"]),
             "kitti": (med["kitti"], med["rgb"])}
    T2 = camrot.rotation(cam, **angles)
    z_nn = T2.warp_mask(depth)
    parts = {
        "raw RGB warp": best_ms(raw_rgb), "raw depth warp": best_ms(lambda: cv2.warpPerspective(
            depth, Hm, size, flags=cv2.INTER_NEAREST)),
        "build transform": best_ms(lambda: camrot.rotation(cam, **angles)),
        "depth value update": best_ms(lambda: camrot.backends.opencv.update_by_w(
            z_nn, T2.H_inv, camrot.geometry.dense.update_depth)),
        "120k points (reused buffer)": best_ms(lambda: T2.apply_points(pts, out=buf)),
        "20 cuboids + 2D boxes": best_ms(lambda: T2.boxes2d_from_cuboids(*T2.apply_cuboids(R, c, s))),
    }
    return cases, parts


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--no-sweep", action="store_true",
                    help="only the two goal sizes (no 1024x768, 1280x720, 1920x1080)")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    rng = np.random.default_rng(0)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"OpenCV {cv2.__version__}, cv2 threads {cv2.getNumThreads()}, {os.cpu_count()} CPUs, "
          f"load average {load:.1f} (ratios are comparable only within one run)")
    names = {"image": "warp_image / cv2.warpPerspective", "nyu": "NYU sample (RGB+depth+update) / 2 raw warps",
             "kitti": "KITTI sample (RGB+120k pts+20 cuboids) / raw RGB"}
    sizes = [(640, 480), (1242, 375)] + ([] if args.no_sweep else [(1024, 768), (1280, 720), (1920, 1080)])
    print(f"\n{'size':>9}  {'case':<46} {'camrot ms':>9} {'base ms':>8} {'ratio':>6} {'goal':>6}")
    breakdown = {}
    for W, H in sizes:
        cases, breakdown[(W, H)] = measure(W, H, args.repeats, rng)
        for key, (t, base) in cases.items():
            goal = GOALS[key]
            extra = " (moonshot < 1.0)" if key == "nyu" else ""
            print(f"{f'{W}x{H}':>9}  {names[key]:<46} {t:9.3f} {base:8.3f} {t / base:6.3f} {'<=' + str(goal):>6} "
                  f"{'ok' if t / base <= goal else 'MISSED'}{extra}")
    print("\nWhere the extra time goes (best of repeats, ms; end-to-end medians above include the machine's"
          " allocation and page-fault noise):")
    for (W, H), parts in breakdown.items():
        print(f"  {W}x{H}: " + ", ".join(f"{k} {v:.3f}" for k, v in parts.items()))


if __name__ == "__main__":
    main()
