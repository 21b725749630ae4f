"""IoU3D throughput on one core: camrot.metrics.iou3d vs our brute-force reference.

Plain script: ``python benchmarks/bench_iou3d.py [--quick]``. Pin to one core for the
official number, e.g. ``taskset -c 0`` and OMP/OPENBLAS/MKL_NUM_THREADS=1 (set below).

Workloads (Omni3D corner order, random full 3D rotations, sizes 0.3-2.5 m):
  (a) realistic: 200 x 200 boxes spread over a 10 m room, so most pairs are disjoint
      (target >= 50k pairs/s);
  (b) dense: every pair overlaps (centres within 0.25 m, sizes 1-2 m) (target >= 10k pairs/s).
The brute-force reference (vertex enumeration of the 12 half-spaces, one pair at a time) is timed
on a random subset of pairs, interleaved with the iou3d runs, and its pairs/s extrapolated; the
two results are also compared there.
"""
from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
from camrot.geometry.cuboids import cuboid_corners  # noqa: E402
from camrot.metrics.iou3d import iou3d, iou3d_bruteforce  # noqa: E402


def random_rotations(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], axis=1)


def boxes(rng: np.random.Generator, n: int, spread: float, size: tuple[float, float]) -> np.ndarray:
    c = rng.uniform(-spread / 2, spread / 2, (n, 3)) + np.array([0.0, 0.0, 5.0])
    return cuboid_corners(random_rotations(rng, n), c, rng.uniform(*size, (n, 3)))


def best_time(fn, repeat: int) -> float:
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return min(ts)


def run(name: str, A: np.ndarray, B: np.ndarray, target: float, n_ref: int, repeat: int,
        rng: np.random.Generator) -> bool:
    """Interleave timings of iou3d (all pairs) and of the brute force (a slice of random pairs per
    round) so that both see the same machine load; report the best round of each."""
    pairs = len(A) * len(B)
    iou = iou3d(A, B)                                     # warm-up, and the values to compare
    ii = rng.integers(0, len(A), n_ref)
    jj = rng.integers(0, len(B), n_ref)
    ref = np.empty(n_ref)
    per = max(1, n_ref // repeat)
    t_fast, t_slow = [], []
    for r in range(repeat):
        t = time.perf_counter()
        iou3d(A, B)
        t_fast.append((time.perf_counter() - t) / pairs)
        sl = slice(r * per, n_ref if r == repeat - 1 else (r + 1) * per)
        t = time.perf_counter()
        ref[sl] = [iou3d_bruteforce(A[i:i + 1], B[j:j + 1])[0, 0] for i, j in zip(ii[sl], jj[sl])]
        t_slow.append((time.perf_counter() - t) / len(ref[sl]))
    fast, slow = 1.0 / min(t_fast), 1.0 / min(t_slow)
    err = np.abs(ref - iou[ii, jj]).max()
    ok = fast >= target
    print(f"{name:10s} pairs={pairs:6d} overlapping={np.mean(iou > 0):6.1%}  "
          f"iou3d {fast:10.0f} pairs/s  brute-force {slow:8.0f} pairs/s  ratio {fast / slow:7.1f}x  "
          f"max|diff| {err:.1e}  target {target:.0f} -> {'OK' if ok else 'MISSED'}")
    return ok


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    repeat = 2 if args.quick else 5
    n_ref = 100 if args.quick else 500
    A = boxes(rng, 200, 10.0, (0.3, 2.5))
    B = boxes(rng, 200, 10.0, (0.3, 2.5))
    ok = run("realistic", A, B, 50_000, n_ref, repeat, rng)
    A = boxes(rng, 100, 0.25, (1.0, 2.0))
    B = boxes(rng, 100, 0.25, (1.0, 2.0))
    ok &= run("dense", A, B, 10_000, n_ref, repeat, rng)
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
