"""Speed of the batched torch backend against baselines measured in the same run (medians).

    python benchmarks/bench_torch.py [--device cpu|cuda] [--batch 1 16] [--reps 15] [--json out.json]

Workload: 640x480 RGB float32 images + float32 z-depth, per-sample K, the Omni3D preset
(yaw 10, pitch 5, roll 5, mirror 0.5, p=1 so every sample rotates), canvas 'same'.

- camrot: the full policy ``RandomCameraRotation.forward`` (angle sampling, transform build,
  sampling grid, bilinear image, nearest depth with the z' = z / w update, valid mask).
  All candidates cycle through the same 4 drawn transforms (the policy is re-seeded per call),
  since grid_sample's speed depends on the warp (mirrors read rows backwards).
- grid_sample: a bare ``F.grid_sample`` of the image (bilinear) and of the depth (nearest) with a
  precomputed grid (the least any warper must do); also the image alone, for reference.
- kornia: ``kornia.geometry.warp_perspective`` of the image (bilinear) and the depth (nearest)
  with the same homographies (no depth value update).

Each timed repetition runs the candidates interleaved, so load drift hits them alike. Prints
ms per batch and the ratios; targets (CPU): camrot / grid_sample <= 1.3, kornia / camrot >= 3.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from typing import Callable

import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src"))  # runs from a bare checkout
import camrot.torch as ct  # noqa: E402

try:
    from kornia.geometry.transform import warp_perspective
except ImportError:  # pragma: no cover
    warp_perspective = None


N_DRAWS = 4  # distinct transforms every candidate cycles through


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize()


def interleaved(fns: dict[str, Callable[[], object]], reps: int, device: torch.device, warmup: int = 3) -> dict:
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
          image_dtype: torch.dtype = torch.float32) -> dict:
    batch = make_batch(B, device, image_dtype=image_dtype)
    aug = ct.RandomCameraRotation(yaw=10, pitch=5, roll=5, p=1.0, mirror=0.5, seed=0)
    img, depth = batch["image"], batch["depth"]
    hw = tuple(img.shape[-2:])
    # every candidate cycles through the same N_DRAWS transforms (grid_sample's speed depends on the warp):
    # call k of the policy draws with generator seed k % N_DRAWS, the baselines use that draw's grid / H
    seeds = [torch.Generator(device=device).manual_seed(j) for j in range(N_DRAWS)]
    gens = [g.get_state() for g in seeds]
    Ts = [aug.sample_transform(batch["K"], hw, generator=g) for g in seeds]
    grids32 = [T.grid().clone() for T in Ts]
    grids = [g.to(img.dtype) for g in grids32]  # a half image batch gets a half grid (grid_sample needs one dtype)
    Hs = [T.H.to(torch.float32).clone() for T in Ts]
    step = {"camrot": 0, "bare": 0, "bare_image": 0, "kornia": 0}

    def nxt(name: str) -> int:
        k = step[name] % N_DRAWS
        step[name] += 1
        return k

    gen = torch.Generator(device=device)

    def camrot_full():
        gen.set_state(gens[nxt("camrot")])
        out, _ = aug(batch, generator=gen)
        return out["image"], out["depth"], out["valid_mask"]

    def bare():
        k = nxt("bare")
        return (F.grid_sample(img, grids[k], mode="bilinear", padding_mode="zeros", align_corners=False),
                F.grid_sample(depth, grids32[k], mode="nearest", padding_mode="zeros", align_corners=False))

    def bare_image():
        return F.grid_sample(img, grids[nxt("bare_image")], mode="bilinear", padding_mode="zeros",
                             align_corners=False)

    if warp_perspective is not None:
        def kornia_warp():
            k = nxt("kornia")
            return (warp_perspective(img, Hs[k], hw, mode="bilinear", align_corners=False),
                    warp_perspective(depth, Hs[k], hw, mode="nearest", align_corners=False))

    fns = {"camrot": camrot_full, "grid_sample": bare, "grid_sample_image": bare_image}
    if warp_perspective is not None:
        try:
            kornia_warp()
            fns["kornia"] = kornia_warp
        except RuntimeError as e:  # e.g. kornia's float16 path on the CPU
            print(f"       (kornia baseline skipped for {img.dtype} on {device}: {str(e)[:80]})")
    if compile_:
        fns["camrot_compiled"] = torch.compile(camrot_full, dynamic=False)
    ms, cpu_ms = interleaved(fns, reps, device)
    res = {"B": B, "device": str(device), "ms": ms, "cpu_ms": cpu_ms,
           "cpu_camrot_vs_grid_sample": cpu_ms["camrot"] / cpu_ms["grid_sample"],
           "cpu_kornia_vs_camrot_speedup": cpu_ms.get("kornia", float("nan")) / cpu_ms["camrot"],
           "camrot_vs_grid_sample": ms["camrot"] / ms["grid_sample"],
           "camrot_vs_grid_sample_image_only": ms["camrot"] / ms["grid_sample_image"],
           "images_per_s": B / ms["camrot"] * 1e3}
    if "kornia" in ms:
        res["kornia_vs_camrot_speedup"] = ms["kornia"] / ms["camrot"]
        res["kornia_images_per_s"] = B / ms["kornia"] * 1e3
    if "camrot_compiled" in ms:
        res["compiled_images_per_s"] = B / ms["camrot_compiled"] * 1e3
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--batch", type=int, nargs="+", default=[1, 16])
    ap.add_argument("--reps", type=int, default=15)
    ap.add_argument("--compile", action="store_true", help="also time torch.compile of the full policy")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    device = torch.device(a.device)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"torch {torch.__version__}, device {device}, threads {torch.get_num_threads()}, "
          f"kornia {'yes' if warp_perspective is not None else 'not installed'}, load average {load:.1f} "
          f"on {os.cpu_count()} CPUs")
    results = []
    for B in a.batch:
        r = bench(B, device, a.reps, a.compile)
        results.append(r)
        ms = "  ".join(f"{k} {v:.2f} ms" for k, v in r["ms"].items())
        print(f"B={B:3d}  {ms}")
        line = (f"       camrot/grid_sample = {r['camrot_vs_grid_sample']:.2f}x (target <= 1.3; image-only baseline "
                f"{r['camrot_vs_grid_sample_image_only']:.2f}x)")
        if "kornia_vs_camrot_speedup" in r:
            line += f"   kornia/camrot = {r['kornia_vs_camrot_speedup']:.2f}x faster (target >= 3)"
        print(line + f"   {r['images_per_s']:.0f} images/s")
        if device.type == "cpu":  # process CPU time: robust when other jobs share the cores
            print(f"       CPU time: camrot/grid_sample = {r['cpu_camrot_vs_grid_sample']:.2f}x   "
                  f"kornia/camrot = {r['cpu_kornia_vs_camrot_speedup']:.2f}x")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(results, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
