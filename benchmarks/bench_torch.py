"""Speed of the batched torch backend against baselines measured in the same run (medians).

    python benchmarks/bench_torch.py [--device cpu|cuda] [--batch 1 4 16 64] [--sizes 640x480 ...]
                                     [--threads 1] [--reps 15] [--json out.json]

Workload: RGB float32 images + float32 z-depth, per-sample K, the Omni3D preset (yaw 10, pitch 5,
roll 5, mirror 0.5, p=1 so every sample rotates), canvas 'same'.

- camrot: the full policy ``RandomCameraRotation.forward`` (angle sampling, transform build,
  bilinear image, nearest depth with the z' = z / w update, valid mask) with its default
  ``sampling='auto'`` (on the CPU: the core's OpenCV warps per sample; on a GPU: grid_sample).
- camrot_grid: the same policy with ``sampling='grid_sample'`` (sampling grid + grid_sample: the
  path of autograd and GPUs); on the CPU its ratio is printed too.
  All candidates cycle through the same 4 drawn transforms (the policy is re-seeded per call),
  since grid_sample's speed depends on the warp (mirrors read rows backwards).
- grid_sample: a bare ``F.grid_sample`` of the image (bilinear) and of the depth (nearest) with a
  precomputed grid (the least any warper must do).
- kornia: ``kornia.geometry.warp_perspective`` of the image (bilinear) and the depth (nearest)
  with the same homographies (no depth value update). kornia is in the ``bench`` extra; without
  it its rows say so.

Each timed repetition runs the candidates interleaved, so load drift hits them alike. Prints one
table, by the wall clock and by this process's CPU time: ms per batch, each ratio with its goal
(CPU, 640x480: camrot / grid_sample <= 1.3 at B=1 and <= 1.15 at B=16, kornia / camrot >= 3 at
every batch size), images/s, then a batch-size and an image-size sweep. ``--parts`` adds the B=1
policy's per-call parts (drawing, building, image, depth, valid mask) by CPU time.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from typing import Callable

import cv2
import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src"))  # runs from a bare checkout
import camrot.torch as ct  # noqa: E402

try:
    import kornia
    from kornia.geometry.transform import warp_perspective
except ImportError:  # pragma: no cover
    kornia, warp_perspective = None, None


N_DRAWS = 4  # distinct transforms every candidate cycles through
GOALS = {1: 1.3, 16: 1.15}  # B -> camrot / grid_sample <= this, at 640x480 on CPU (wall and CPU time)
KORNIA_GOAL = 3.0  # kornia / camrot >= this at every batch size, at 640x480 on CPU


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize()


def interleaved(fns: dict[str, Callable[[], object]], reps: int, device: torch.device, warmup: int = 2) -> dict:
    for _ in range(warmup):
        for f in fns.values():
            f()
    _sync(device)
    times: dict[str, list[float]] = {k: [] for k in fns}
    cpu: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(reps):
        for k, f in fns.items():
            _sync(device)
            t, c = time.perf_counter(), time.process_time()
            f()
            _sync(device)
            times[k].append(time.perf_counter() - t)
            cpu[k].append(time.process_time() - c)
    return ({k: statistics.median(v) * 1e3 for k, v in times.items()},
            {k: statistics.median(v) * 1e3 for k, v in cpu.items()})


def make_batch(B: int, device: torch.device, h: int = 480, w: int = 640,
               image_dtype: torch.dtype = torch.float32) -> dict:
    g = torch.Generator().manual_seed(0)
    img = torch.rand((B, 3, h, w), generator=g).to(device=device, dtype=image_dtype)
    depth = (0.5 + 5 * torch.rand((B, 1, h, w), generator=g)).to(device)
    f = 500 + 100 * torch.rand(B, generator=g, dtype=torch.float64)
    K = torch.zeros(B, 3, 3, dtype=torch.float64)
    K[:, 0, 0], K[:, 1, 1] = f, f * 1.01
    K[:, 0, 2], K[:, 1, 2], K[:, 2, 2] = (w - 1) / 2 + 5, (h - 1) / 2 - 3, 1.0
    return {"image": img, "depth": depth, "K": K.to(torch.float32).to(device)}


def bench(B: int, device: torch.device, reps: int, compile_: bool = False,
          image_dtype: torch.dtype = torch.float32, size: tuple[int, int] = (640, 480)) -> dict:
    """Time the candidates for a batch of B images of ``size`` = (W, H); returns ms and ratios."""
    w, h = size
    batch = make_batch(B, device, h, w, image_dtype=image_dtype)
    aug = ct.RandomCameraRotation(yaw=10, pitch=5, roll=5, p=1.0, mirror=0.5, canvas="same", seed=0)
    aug_grid = ct.RandomCameraRotation(yaw=10, pitch=5, roll=5, p=1.0, mirror=0.5, canvas="same", seed=0,
                                       sampling="grid_sample")
    img, depth = batch["image"], batch["depth"]
    # every candidate cycles through the same N_DRAWS transforms (grid_sample's speed depends on the warp):
    # call k of the policy draws with generator seed k % N_DRAWS, the baselines use that draw's grid / H
    seeds = [torch.Generator(device=device).manual_seed(j) for j in range(N_DRAWS)]
    gens = [g.get_state() for g in seeds]
    Ts = [aug.sample_transform(batch["K"], (w, h), generator=g) for g in seeds]
    grids32 = [T.grid().clone() for T in Ts]
    grids = [g.to(img.dtype) for g in grids32]  # a half image batch gets a half grid (grid_sample needs one dtype)
    Hs = [T.H.to(torch.float32).clone() for T in Ts]
    step = {"camrot": 0, "camrot_grid": 0, "grid_sample": 0, "kornia": 0}

    def nxt(name: str) -> int:
        k = step[name] % N_DRAWS
        step[name] += 1
        return k

    gen = torch.Generator(device=device)

    def camrot_full():
        gen.set_state(gens[nxt("camrot")])
        out, _ = aug(batch, generator=gen)
        return out["image"], out["depth"], out["valid_mask"]

    def camrot_grid():
        gen.set_state(gens[nxt("camrot_grid")])
        out, _ = aug_grid(batch, generator=gen)
        return out["image"], out["depth"], out["valid_mask"]

    def bare():
        k = nxt("grid_sample")
        return (F.grid_sample(img, grids[k], mode="bilinear", padding_mode="zeros", align_corners=False),
                F.grid_sample(depth, grids32[k], mode="nearest", padding_mode="zeros", align_corners=False))

    def kornia_warp():
        k = nxt("kornia")
        return (warp_perspective(img, Hs[k], (h, w), mode="bilinear", align_corners=False),
                warp_perspective(depth, Hs[k], (h, w), mode="nearest", align_corners=False))

    fns = {"camrot": camrot_full, "grid_sample": bare}
    if device.type == "cpu":  # on other devices 'auto' is grid_sample already
        fns["camrot_grid"] = camrot_grid
    note = None if warp_perspective is not None else "kornia not installed (pip install 'camrot[bench]')"
    if warp_perspective is not None:
        try:
            kornia_warp()
            fns["kornia"] = kornia_warp
        except RuntimeError as e:  # e.g. kornia's float16 path on the CPU
            note = f"kornia failed for {img.dtype} on {device}: {str(e)[:60]}"
    if compile_:
        fns["camrot_compiled"] = torch.compile(camrot_full, dynamic=False)
    ms, cpu_ms = interleaved(fns, reps, device)
    res = {"B": B, "size": [w, h], "device": str(device), "ms": ms, "cpu_ms": cpu_ms,
           "camrot_vs_grid_sample": ms["camrot"] / ms["grid_sample"], "images_per_s": B / ms["camrot"] * 1e3,
           "cpu_camrot_vs_grid_sample": cpu_ms["camrot"] / cpu_ms["grid_sample"], "kornia_note": note}
    if "camrot_grid" in ms:
        res["camrot_grid_vs_grid_sample"] = ms["camrot_grid"] / ms["grid_sample"]
        res["cpu_camrot_grid_vs_grid_sample"] = cpu_ms["camrot_grid"] / cpu_ms["grid_sample"]
    if "kornia" in ms:
        res["kornia_vs_camrot_speedup"] = ms["kornia"] / ms["camrot"]
        res["cpu_kornia_vs_camrot_speedup"] = cpu_ms["kornia"] / cpu_ms["camrot"]
        res["kornia_images_per_s"] = B / ms["kornia"] * 1e3
    if "camrot_compiled" in ms:
        res["compiled_images_per_s"] = B / ms["camrot_compiled"] * 1e3
    return res


def _goal(r: dict, device: torch.device) -> tuple[float | None, float] | None:
    """(camrot / grid_sample goal or None, kornia / camrot goal) of a result, None off the goal's setting."""
    return (GOALS.get(r["B"]), KORNIA_GOAL) if device.type == "cpu" and tuple(r["size"]) == (640, 480) else None


def _verdict(key: str, value: float, goal: tuple[float | None, float] | None) -> str:
    """'<= 1.30 ok' / '>= 3x MISSED' for a ratio ``key`` (a grid_sample ratio or a kornia speed-up, either
    clock) against its goal (:func:`_goal`), or '' where it has none."""
    if goal is None:
        return ""
    if "grid_sample" in key:
        return "" if goal[0] is None else f"<= {goal[0]:.2f} {'ok' if value <= goal[0] else 'MISSED'}"
    return f">= {goal[1]:.0f}x {'ok' if value >= goal[1] else 'MISSED'}"


def row(r: dict, device: torch.device, clock: str = "wall") -> str:
    """One table line: sizes, times, ratios with their goals (and whether they are met), by the
    wall clock or by this process's CPU time (steadier when other jobs share the cores)."""
    g = _goal(r, device)
    pre, ms = ("", r["ms"]) if clock == "wall" else ("cpu_", r["cpu_ms"])
    ratio = r[pre + "camrot_vs_grid_sample"]
    goal1 = _verdict("camrot_vs_grid_sample", ratio, g) or "-"
    if "kornia_vs_camrot_speedup" in r:
        k = r[pre + "kornia_vs_camrot_speedup"]
        kornia_ms, kcol = f"{ms['kornia']:9.2f}", f"{k:6.2f}x"
        goal2 = _verdict("kornia_vs_camrot_speedup", k, g) or "-"
    else:
        kornia_ms, kcol, goal2 = f"{'n/a':>9s}", f"{'n/a':>7s}", r["kornia_note"] or "-"
    grid = f"{r[pre + 'camrot_grid_vs_grid_sample']:5.2f}" if "camrot_grid_vs_grid_sample" in r else f"{'-':>5s}"
    return (f"{clock:5s}{r['B']:4d} {r['size'][0]:5d}x{r['size'][1]:<5d}{ms['camrot']:9.2f} {ms['grid_sample']:9.2f} "
            f"{kornia_ms}   {ratio:5.2f}  {goal1:14s} {kcol}  {goal2:14s} {B_per_s(r, ms):8.0f}   {grid}")


def B_per_s(r: dict, ms: dict) -> float:
    return r["B"] / ms["camrot"] * 1e3


HEADER = (f"{'clock':5s}{'B':>4s} {'size':11s}{'camrot':>9s} {'grid_smp':>9s} {'kornia':>9s}   "
          f"{'camrot/grid_sample':<21s}{'kornia/camrot':<23s}{'img/s':>8s}   {'camrot_grid/grid_sample'}\n" + "-" * 130)


def parts(reps: int, size: tuple[int, int] = (640, 480)) -> dict:
    """CPU time (ms, medians of ``reps`` interleaved rounds) of the B=1 policy's parts, the fixed cost
    apart: drawing, building the transform, the image, the depth (nearest + z' = z / w), the valid
    mask, the whole forward, and the two bare grid_sample calls."""
    w, h = size
    batch = make_batch(1, torch.device("cpu"), h, w)
    aug = ct.RandomCameraRotation(yaw=10, pitch=5, roll=5, p=1.0, mirror=0.5, canvas="same", seed=0)
    gen = torch.Generator().manual_seed(0)
    K, img, depth = batch["K"], batch["image"], batch["depth"]
    prm = aug.sample_params(1, "cpu", K.dtype, gen)
    T0 = aug.build(K, (w, h), prm)
    grid = T0.grid().clone()
    fns = {"draw": lambda: aug.sample_params(1, "cpu", K.dtype, gen),
           "build": lambda: aug.build(K, (w, h), prm),
           "image": lambda: aug.build(K, (w, h), prm).warp_image(img),
           "depth": lambda: aug.build(K, (w, h), prm).warp_depth(depth),
           "mask": lambda: aug.build(K, (w, h), prm).valid_mask(),
           "forward": lambda: aug(batch, generator=gen),
           "grid_sample x2": lambda: (F.grid_sample(img, grid, align_corners=False),
                                      F.grid_sample(depth, grid, mode="nearest", align_corners=False))}
    _, cpu = interleaved(fns, reps, torch.device("cpu"))
    for k in ("image", "depth", "mask"):  # each of these timed its own build
        cpu[k] -= cpu["build"]
    return cpu


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--batch", type=int, nargs="+", default=[1, 4, 16, 64])
    ap.add_argument("--sizes", nargs="*", default=["1242x375", "1920x1080"],
                    help="image-size sweep at B=1 besides 640x480 (WxH)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (CPU)")
    ap.add_argument("--reps", type=int, default=15)
    ap.add_argument("--compile", action="store_true", help="also time torch.compile of the full policy")
    ap.add_argument("--parts", action="store_true", help="also print the B=1 policy's per-call parts (CPU time)")
    ap.add_argument("--json", default=None)
    ap.add_argument("--processes", type=int, default=1,
                    help="repeat the whole run in this many fresh processes and add the median of each ratio over "
                         "them (the baselines' times differ more between processes than within one)")
    a = ap.parse_args(argv)
    if a.processes > 1:
        return _over_processes(a, sys.argv[1:] if argv is None else list(argv))
    device = torch.device(a.device)
    if device.type == "cpu":
        torch.set_num_threads(a.threads)
        cv2.setNumThreads(a.threads)  # the OpenCV sampler's warps get the same thread count
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"torch {torch.__version__}, device {device}, threads {torch.get_num_threads()} "
          f"(cv2 {cv2.__version__}: {cv2.getNumThreads()}), "
          f"kornia {kornia.__version__ if kornia is not None else 'not installed'}, load average {load:.1f} "
          f"on {os.cpu_count()} CPUs; ms per batch, medians of {a.reps} interleaved runs (fewer for B >= 32); clock 'cpu': this process's CPU time")
    print(HEADER)
    results = []
    for B in a.batch:
        r = bench(B, device, a.reps if B < 32 else max(5, a.reps // 3), a.compile)
        results.append(r)
        print(row(r, device), flush=True)
        if device.type == "cpu":
            print(row(r, device, "cpu"), flush=True)
    for s in a.sizes:
        w, h = (int(v) for v in s.lower().split("x"))
        r = bench(1, device, a.reps, size=(w, h))
        results.append(r)
        print(row(r, device), flush=True)
        if device.type == "cpu":
            print(row(r, device, "cpu"), flush=True)
    if a.parts and device.type == "cpu":
        p = parts(max(a.reps, 40))
        print("B=1 640x480 parts, CPU ms (image / depth / mask: minus their build): "
              + ", ".join(f"{k} {v:.3f}" for k, v in p.items()), flush=True)
        results.append({"parts_cpu_ms": p})
    if a.json:
        with open(a.json, "w") as f:
            json.dump(results, f, indent=1)
    return 0


RATIOS = ("camrot_vs_grid_sample", "cpu_camrot_vs_grid_sample", "kornia_vs_camrot_speedup",
          "cpu_kornia_vs_camrot_speedup")


def _over_processes(a: argparse.Namespace, argv: list[str]) -> int:
    """Run this script ``a.processes`` times (each its own process, printing its table), then print per
    setting the median over processes of every ratio, with the goal it is held to."""
    import subprocess
    import tempfile
    rest, skip = [], False
    for x in argv:                      # this run's arguments without --processes / --json
        if skip:
            skip = False
        elif x in ("--processes", "--json"):
            skip = True
        elif not x.startswith(("--processes=", "--json=")):
            rest.append(x)
    runs = []
    with tempfile.TemporaryDirectory() as d:
        for i in range(a.processes):
            out = os.path.join(d, f"{i}.json")
            print(f"-- process {i + 1} of {a.processes}", flush=True)
            subprocess.run([sys.executable, os.path.abspath(__file__), *rest, "--json", out], check=True)
            with open(out) as f:
                runs.append([r for r in json.load(f) if "B" in r])
    print(f"\nmedian over {a.processes} processes (min-max):")
    summary = []
    for j, r0 in enumerate(runs[0]):
        g = _goal(r0, torch.device(a.device))
        vals = {k: [run[j][k] for run in runs if k in run[j]] for k in RATIOS if k in r0}
        med = {k: statistics.median(v) for k, v in vals.items()}
        cells = []
        for k, v in vals.items():
            verdict = _verdict(k, med[k], g)
            cells.append(f"{k} {med[k]:.2f} ({min(v):.2f}-{max(v):.2f})" + (f" ({verdict})" if verdict else ""))
        print(f"B={r0['B']} {r0['size'][0]}x{r0['size'][1]}: " + "; ".join(cells))
        summary.append({"B": r0["B"], "size": r0["size"], "median": med, "values": vals})
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"processes": runs, "median": summary}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
