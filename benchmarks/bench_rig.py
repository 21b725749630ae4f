"""Multi-camera rig speed against raw OpenCV, measured in the same run, one thread, medians.

The nuScenes sample (6 x 1600x900 RGB, 34,688 LiDAR points, 69 LiDAR boxes and their per-camera
labels), every camera turned (independent draws, canvas 'expand'). Prints

  RandomRigRotation(sample) / six raw cv2.warpPerspective calls   [goal <= 1.30, with the six valid masks]

and the same with ``valid_mask=False`` (masks left to ``transform.valid_mask()``). The rig call includes drawing,
building the six transforms, every extrinsic, lidar2img and the per-camera labels with entering
objects. Then a breakdown, and the cost of the optional per-camera LiDAR depth maps.

Ratios are medians of per-iteration ratios (raw and rig runs interleaved), in wall time and in this
process's CPU time (user + system, so page faults count): on a machine loaded by other processes the
CPU-time ratio is the steadier one (the run is single-threaded). ``--no-mask-pool`` turns off the
recycling of footprint-mask buffers (camrot.backends.opencv.set_mask_pool_bytes(0)), for comparison.
Run: python benchmarks/bench_rig.py [--repeats N] [--data DIR] [--no-mask-pool]
"""
from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import cv2
import numpy as np

from camrot.backends.opencv import set_mask_pool_bytes
from camrot.io.nuscenes import load_sample
from camrot.rig import RandomRigRotation, Rig, camera_labels

DATA = Path(__file__).resolve().parents[1] / "tests" / "data" / "nuscenes_demo"


def median_ms(fn, repeats: int) -> float:
    """Median wall time [ms] of ``repeats`` calls after one warm-up call."""
    fn()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts) * 1e3)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--data", default=str(DATA))
    ap.add_argument("--no-mask-pool", action="store_true")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    if args.no_mask_pool:
        set_mask_pool_bytes(0)
    sample = load_sample(args.data)
    n_pts, n_box = len(sample["points"]), len(sample["boxes_3d"])
    aug = RandomRigRotation(yaw=5, pitch=5, roll=5, p=1.0, seed=0)
    rig = Rig.from_sample(sample)
    T = aug.sample_transform(rig, key=0)
    imgs = {n: sample["cameras"][n]["image"] for n in rig.names}

    def raw():  # keeps its six outputs, as a sample does (freed ones would be reused without page faults)
        return [cv2.warpPerspective(imgs[n], np.asarray(t.H), t.dst_size, flags=cv2.INTER_LINEAR,
                                    borderMode=cv2.BORDER_CONSTANT) for n, t in T.transforms.items()]

    def full():
        aug(sample, key=0)

    def full_nomask():
        aug(sample, key=0, valid_mask=False)

    def build():
        aug.sample_transform(Rig.from_sample(sample), key=0)

    def images():
        for n, t in T.transforms.items():
            t.warp_image(imgs[n])

    def masks():
        for t in T.transforms.values():
            t.valid_mask()

    def labels():
        for n, t in T.transforms.items():
            c = sample["cameras"][n]
            camera_labels(t, c["instances"], boxes=sample["boxes_3d"], lidar2cam=c["lidar2cam"],
                          objects=sample["objects"])

    def depth_maps():
        aug(sample, key=0, valid_mask=False, depth_from_points=True)

    # interleave raw and rig runs in every iteration, so both share the machine's load; the ratio is
    # the median of the per-iteration ratios (robust to load that drifts during the run)
    runs: dict = {"raw": [], "lazy": [], "full": [], "depth": []}
    cpu: dict = {k: [] for k in runs}
    full_nomask()
    full()
    raw()
    load0 = os.getloadavg()[0]
    for _ in range(args.repeats * 3):
        for k, fn in (("raw", raw), ("lazy", full_nomask), ("full", full), ("depth", depth_maps)):
            c = time.process_time()
            t = time.perf_counter()
            fn()
            runs[k].append(time.perf_counter() - t)
            cpu[k].append(time.process_time() - c)
    r = {k: np.asarray(v) * 1e3 for k, v in runs.items()}
    rc = {k: np.asarray(v) * 1e3 for k, v in cpu.items()}
    t_raw, t_lazy, t_full = (float(np.median(r[k])) for k in ("raw", "lazy", "full"))
    q_lazy, q_full, q_depth = (float(np.median(r[k] / r["raw"])) for k in ("lazy", "full", "depth"))
    c_lazy, c_full, c_depth = (float(np.median(rc[k] / rc["raw"])) for k in ("lazy", "full", "depth"))
    parts = {"draw + build 6 transforms + extrinsics": median_ms(build, args.repeats),
             "6 image warps (camrot)": median_ms(images, args.repeats),
             "6 valid masks": median_ms(masks, args.repeats),
             f"labels ({n_box} LiDAR boxes, entering/leaving rule)": median_ms(labels, args.repeats)}
    sizes = sorted({t.dst_size for t in T.transforms.values()})
    print(f"6 x 1600x900 RGB -> canvases {sizes[0]}..{sizes[-1]}, {n_pts} points, {n_box} boxes, 1 thread, "
          f"load average {load0:.1f} -> {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs"
          + (", mask pool off" if args.no_mask_pool else ""))
    print(f"six raw cv2.warpPerspective      {t_raw:8.1f} ms wall, {float(np.median(rc['raw'])):6.1f} ms CPU")
    print(f"RandomRigRotation(sample, valid_mask=False) {t_lazy:8.1f} ms   ratio {q_lazy:.3f} wall, {c_lazy:.3f} CPU")
    print(f"RandomRigRotation(sample) (+ 6 valid masks) {t_full:8.1f} ms   ratio {q_full:.3f} wall, {c_full:.3f} CPU"
          "  [<= 1.30]")
    print("breakdown (each measured alone):")
    for k, v in parts.items():
        print(f"  {k:<48s} {v:8.2f} ms")
    print(f"valid_mask=False plus 6 LiDAR depth maps (depth_from_points=True) {float(np.median(r['depth'])):8.1f} ms   "
          f"ratio {q_depth:.3f} wall, {c_depth:.3f} CPU")


if __name__ == "__main__":
    main()
