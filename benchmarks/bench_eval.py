"""`evaluate_omni3d` at Omni3D scale on one thread: seconds per 5k images (goal < 10 s).

Synthetic data at the scale of an Omni3D test split: 6 GT boxes and 100 detections per image,
5 categories, boxes with random yaw in a 12 m x 40 m area in front of the camera. A third of the
detections are jittered copies of a GT box (so pairs overlap and match), the rest are scattered.
Ids, categories and scores are drawn once from a fixed seed, so runs are comparable.

Run:
python benchmarks/bench_eval.py [--images 5000 50000] [--repeats 1] [--profile] [--against DIR]

``--profile`` prints the top of a cProfile of one 5k run (stage timings to find what to cut).
``--against DIR`` times another checkout's ``DIR/src`` on the same data, A-B-B-A interleaved, each run in
its own process, and prints the same-run ratio (on a loaded machine the ratio is the figure to read).
"""
from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

_SRC = Path(__file__).resolve().parents[1] / "src"
if "--src" in sys.argv:                          # time another checkout's camrot (see --against)
    _SRC = Path(sys.argv[sys.argv.index("--src") + 1]).resolve()
sys.path.insert(0, str(_SRC))
from camrot.metrics.omni3d_eval import evaluate_omni3d  # noqa: E402

GOAL_S_PER_5K = 10.0
CATS = ["car", "chair", "table", "pedestrian", "lamp"]


def _yaw(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    R = np.zeros((len(a), 3, 3))
    R[:, 0, 0], R[:, 0, 2], R[:, 1, 1], R[:, 2, 0], R[:, 2, 2] = c, s, 1.0, -s, c
    return R


def synthetic(n_images: int, n_gt: int = 6, n_det: int = 100, seed: int = 0, form: str = "pose") -> tuple[dict, list]:
    """-> (Omni3D GT dict, predictions list) in the centre + dimensions + rotation form; ``form="corners"``
    adds the 8 corners as Omni3D's files and Cube R-CNN's outputs carry them (``bbox3D_cam``, ``bbox3D``),
    which the evaluator prefers over the pose."""
    rng = np.random.default_rng(seed)
    ng, nd = n_images * n_gt, n_images * n_det
    g_img = np.repeat(np.arange(n_images), n_gt)
    g_cat = rng.integers(0, len(CATS), ng)
    g_c = np.c_[rng.uniform(-6, 6, ng), rng.uniform(-1, 1, ng), rng.uniform(2, 42, ng)]
    g_d = rng.uniform(0.5, 4.0, (ng, 3))
    g_R = _yaw(rng.uniform(-np.pi, np.pi, ng))
    d_img = np.repeat(np.arange(n_images), n_det)
    near = rng.random(nd) < 1 / 3
    src = d_img * n_gt + rng.integers(0, n_gt, nd)               # a gt of the same image
    d_cat = np.where(near, g_cat[src], rng.integers(0, len(CATS), nd))
    d_c = np.where(near[:, None], g_c[src] + rng.normal(0, 0.3, (nd, 3)),
                   np.c_[rng.uniform(-6, 6, nd), rng.uniform(-1, 1, nd), rng.uniform(2, 42, nd)])
    d_d = np.where(near[:, None], g_d[src] * rng.uniform(0.8, 1.2, (nd, 3)), rng.uniform(0.5, 4.0, (nd, 3)))
    d_R = np.where(near[:, None, None], g_R[src] @ _yaw(rng.normal(0, 0.2, nd)),
                   _yaw(rng.uniform(-np.pi, np.pi, nd)))
    score = rng.random(nd)
    if form == "corners":
        from camrot.geometry import cuboid_corners
        g_k = cuboid_corners(g_R, g_c, g_d[:, [2, 1, 0]])         # Omni3D [W, H, L] -> object (x, y, z) = [L, H, W]
        d_k = cuboid_corners(d_R, d_c, d_d[:, [2, 1, 0]])
    gt = {"images": [{"id": int(i)} for i in range(n_images)],
          "categories": [{"id": k, "name": n} for k, n in enumerate(CATS)],
          "annotations": [{"id": int(j), "image_id": int(g_img[j]), "category_id": int(g_cat[j]),
                           "center_cam": g_c[j].tolist(), "dimensions": g_d[j].tolist(),
                           "R_cam": g_R[j].tolist()} for j in range(ng)]}
    preds = [{"image_id": int(d_img[i]), "category_id": int(d_cat[i]), "score": float(score[i]),
              "center_cam": d_c[i].tolist(), "dimensions": d_d[i].tolist(), "pose": d_R[i].tolist()}
             for i in range(nd)]
    if form == "corners":
        for j, a in enumerate(gt["annotations"]):
            a["bbox3D_cam"] = g_k[j].tolist()
        for i, p in enumerate(preds):
            p["bbox3D"] = d_k[i].tolist()
    return gt, preds


def _timed(n: int, form: str = "pose") -> dict:
    gt, preds = synthetic(n, form=form)
    w, c = time.perf_counter(), time.process_time()
    r = evaluate_omni3d(gt, preds)
    return {"wall": time.perf_counter() - w, "cpu": time.process_time() - c, "AP3D": r["overall"]["AP3D"]}


def _against(ref: Path, images: list[int], repeats: int, form: str = "pose") -> None:
    """A-B-B-A: ``ref``'s camrot (A) and this checkout's (B), one process per run."""
    def run(src: Path, n: int) -> dict:
        out = subprocess.run([sys.executable, __file__, "--src", str(src), "--one", str(n), "--form", form], check=True,
                             capture_output=True, text=True).stdout
        return json.loads(out.strip().splitlines()[-1])
    here = Path(__file__).resolve().parents[1] / "src"
    print(f"{'images':>7} {'ref CPU/5k':>10} {'this CPU/5k':>11} {'ratio':>6} {'ref wall/5k':>11} {'this wall/5k':>12} {'goal':>6}")
    for n in images:
        a: list[dict] = []
        b: list[dict] = []
        for _ in range(repeats):
            a.append(run(ref / "src", n))
            b.append(run(here, n))
            b.append(run(here, n))
            a.append(run(ref / "src", n))
        k = 5000 / n
        ca, cb = (float(np.median([r["cpu"] for r in x])) * k for x in (a, b))
        wa, wb = (float(np.median([r["wall"] for r in x])) * k for x in (a, b))
        same = all(r["AP3D"] == a[0]["AP3D"] for r in a + b)
        print(f"{n:7d} {ca:10.2f} {cb:11.2f} {cb / ca:6.2f} {wa:11.2f} {wb:12.2f} {'<' + str(GOAL_S_PER_5K):>6} "
              f"{'ok' if cb < GOAL_S_PER_5K else 'MISSED'} (CPU){'' if same else '   AP3D DIFFERS'}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--images", type=int, nargs="+", default=[5000, 50000])
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--against", type=Path, help="another checkout's root, timed on the same data, interleaved")
    ap.add_argument("--form", choices=("pose", "corners"), default="pose",
                    help="pose: centre + dimensions + rotation only; corners: also the 8 corners, as Omni3D's GT "
                         "files and Cube R-CNN's predictions have them (the evaluator then fits the corners)")
    ap.add_argument("--src", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--one", type=int, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one is not None:                     # one timed run, as JSON (for --against)
        print(json.dumps(_timed(args.one, args.form)))
        return
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{os.cpu_count()} CPUs, load average {load:.1f}, OMP_NUM_THREADS={os.environ['OMP_NUM_THREADS']}")
    if args.against is not None:
        _against(args.against, args.images, args.repeats, args.form)
        return
    if args.profile:
        import cProfile
        import pstats
        gt, preds = synthetic(args.images[0], form=args.form)
        pr = cProfile.Profile()
        pr.enable()
        evaluate_omni3d(gt, preds)
        pr.disable()
        pstats.Stats(pr).sort_stats("cumulative").print_stats(25)
        return
    print(f"{'images':>7} {'gts':>8} {'dets':>9} {'wall s':>8} {'CPU s':>8} {'wall/5k':>8} {'CPU/5k':>7} {'goal':>6}"
          "  (the goal is wall time on a quiet machine; on a loaded one read the CPU time)")
    for n in args.images:
        gt, preds = synthetic(n, form=args.form)
        walls, cpus = [], []
        for _ in range(args.repeats):
            w, c = time.perf_counter(), time.process_time()
            r = evaluate_omni3d(gt, preds)
            walls.append(time.perf_counter() - w)
            cpus.append(time.process_time() - c)
        wall, cpu = float(np.median(walls)), float(np.median(cpus))
        per5k, cpu5k = wall * 5000 / n, cpu * 5000 / n
        print(f"{n:7d} {len(gt['annotations']):8d} {len(preds):9d} {wall:8.2f} {cpu:8.2f} {per5k:8.2f} {cpu5k:7.2f} "
              f"{'<' + str(GOAL_S_PER_5K):>6} {'ok' if per5k < GOAL_S_PER_5K else 'MISSED'}"
              f"   (AP3D {r['overall']['AP3D']:.3f}, {int(r['overall']['matched_pairs'])} pairs)")


if __name__ == "__main__":
    main()
