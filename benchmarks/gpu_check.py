"""GPU check of camrot.torch: parity with the numpy/OpenCV reference, then throughput. About 1-3 minutes.

    python3 benchmarks/gpu_check.py [--quick] [--no-compile] [--out DIR]

Self-contained: it puts ``<repo>/src`` on ``sys.path`` (camrot need not be installed), needs
torch with CUDA, numpy and opencv-python-headless (all in the lent machines' image), and
exits non-zero if any check fails. Steps:

1. built-in parity on a synthetic textured batch (no data files needed): sampling locations
   (1e-3 px), uint8 images (max abs diff <= 1 inside the valid mask less its 1-px edge band),
   depth (exactly equal wherever both pick the same nearest pixel), labels (1e-9 float64,
   1e-5 float32), K; batches mixing mirrors and non-mirrors with a different K per sample;
   float16 / bfloat16 images; a gradient reaching the image and the angles.
2. the real-frame parity tests (tests/test_torch_parity.py, test_torch_cuda.py,
   test_torch_grad.py) with ``CAMROT_TEST_DEVICE=cuda``, on the frames in ``tests/data``
   (or ``$CAMROT_TEST_DATA``).
3. throughput at B=64, 640x480, RGB + depth (benchmarks/bench_torch.py): the full policy vs a
   bare grid_sample and vs kornia.geometry.warp_perspective (if kornia imports; carry its wheels
   to install it there), images/s, and torch.compile of the policy unless ``--no-compile``.

Prints a summary table; with ``--out DIR`` also writes DIR/gpu_check.json.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))
sys.path.insert(0, str(REPO / "benchmarks"))

RESULTS: list[tuple[str, bool, str]] = []


def step(name: str):
    def deco(fn):
        def run(*a, **k):
            t = time.perf_counter()
            try:
                msg = fn(*a, **k) or ""
                ok = True
            except Exception as e:  # report and go on: every step gets its line in the summary
                traceback.print_exc()
                msg, ok = f"{type(e).__name__}: {e}"[:300], False
            RESULTS.append((name, ok, f"{msg} ({time.perf_counter() - t:.1f} s)"))
            print(f"[{'PASS' if ok else 'FAIL'}] {name}: {msg}", flush=True)
            return ok
        return run
    return deco


def synthetic(h: int = 480, w: int = 640, B: int = 4, seed: int = 0):
    """A textured uint8 RGB batch, z-depth, per-sample K and mixed mirrors (deterministic)."""
    import numpy as np
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    imgs, depths, Ks = [], [], []
    for b in range(B):
        f = [rng.uniform(0.01, 0.2, 2) for _ in range(6)]
        base = sum(np.sin(fx * xx + fy * yy + rng.uniform(0, 6)) for fx, fy in f)
        rgb = np.stack([base + 0.5 * np.cos(0.05 * (c + 1) * xx) for c in range(3)], -1)
        rgb = (rgb - rgb.min()) / (rgb.max() - rgb.min()) * 255
        imgs.append(np.clip(rgb + rng.normal(0, 4, rgb.shape), 0, 255).astype(np.uint8))
        z = 2.0 + 0.002 * xx + 0.001 * yy + 0.3 * np.sin(0.03 * xx) * np.cos(0.02 * yy)
        z[rng.random((h, w)) < 0.05] = 0.0  # holes stay holes
        depths.append(z.astype(np.float32))
        fx = rng.uniform(450, 650)
        Ks.append(np.array([[fx, rng.uniform(-1, 1), w / 2 + rng.uniform(-20, 20)],
                            [0, fx * rng.uniform(0.95, 1.05), h / 2 + rng.uniform(-15, 15)], [0, 0, 1.0]]))
    angles = [(7.3, -4.1, 5.2, False), (-3.0, 2.5, -8.0, True), (0.0, 0.0, 0.0, True), (9.5, 4.0, -4.5, False)][:B]
    return imgs, depths, Ks, angles


@step("parity: synthetic batch on the GPU vs the numpy/OpenCV reference")
def parity_synthetic(device: str) -> str:
    import cv2
    import numpy as np
    import torch

    import camrot
    import camrot.torch as ct
    from camrot.geometry.canvas import centred_intrinsics

    imgs, depths, Ks, angles = synthetic()
    h, w = imgs[0].shape[:2]
    worst = {"loc_px": 0.0, "img_u8": 0, "depth_same_frac": 1.0, "label64": 0.0, "label32": 0.0}
    k3 = np.ones((3, 3), np.uint8)
    for canvas in ("same", (500, 700)):
        K = torch.tensor(np.stack(Ks), device=device)
        y, p, r = (torch.tensor([a[i] for a in angles], dtype=torch.float64, device=device) for i in range(3))
        m = torch.tensor([a[3] for a in angles], device=device)
        T = ct.rotation(K, (h, w), y, p, r, mirror=m, canvas=canvas)
        hd, wd = T.dst_size
        img_t = torch.from_numpy(np.stack(imgs)).permute(0, 3, 1, 2).contiguous().to(device)
        out = T.warp_image(img_t).permute(0, 2, 3, 1).cpu().numpy()
        dep = T.warp_depth(torch.from_numpy(np.stack(depths)).to(device)).cpu().numpy()
        idx = np.arange(h * w, dtype=np.float32).reshape(h, w)
        t_idx = T.warp_image(torch.from_numpy(idx).to(device)[None, None].expand(len(Ks), 1, h, w).contiguous(),
                             "nearest")[:, 0].cpu().numpy()
        g = T.grid(torch.float32).double().cpu().numpy()
        X = np.random.default_rng(1).normal(size=(50, 3)) + [0, 0, 4]
        X64 = T.apply_points(torch.tensor(np.stack([X] * len(Ks)), device=device)).cpu().numpy()
        T32 = ct.rotation(K.float(), (h, w), y.float(), p.float(), r.float(), mirror=m, canvas=canvas)
        X32 = T32.apply_points(torch.tensor(np.stack([X] * len(Ks)), dtype=torch.float32, device=device)).cpu().numpy()
        for b, (Kb, (yy, pp, rr, mm)) in enumerate(zip(Ks, angles)):
            cam = camrot.Camera(Kb, w, h)
            dst = cam if canvas == "same" else camrot.Camera(centred_intrinsics(Kb, wd, hd), wd, hd)
            Tc = camrot.rotation(cam, yy, pp, rr, canvas=dst)
            Tc = Tc.then(camrot.mirror(Tc.dst)) if mm else Tc
            vm = Tc.valid_mask()
            inner = cv2.erode(vm.astype(np.uint8), k3, borderValue=0).astype(bool)
            uu, vv = np.meshgrid(np.arange(wd, dtype=np.float64), np.arange(hd, dtype=np.float64))
            q = np.stack([uu, vv, np.ones_like(uu)], -1) @ Tc.H_inv.T
            u = ((g[b, ..., 0] + 1) * w - 1) / 2
            v = ((g[b, ..., 1] + 1) * h - 1) / 2
            loc = max(np.abs(u - q[..., 0] / q[..., 2])[vm].max(), np.abs(v - q[..., 1] / q[..., 2])[vm].max())
            worst["loc_px"] = max(worst["loc_px"], float(loc))
            d = np.abs(out[b].astype(int) - Tc.warp_image(imgs[b]).astype(int)).max(-1)
            worst["img_u8"] = max(worst["img_u8"], int(d[inner].max()))
            same = (Tc.warp_image(idx, "nearest") == t_idx[b]) & vm
            worst["depth_same_frac"] = min(worst["depth_same_frac"], float(same.sum() / vm.sum()))
            ref = Tc.warp_depth(depths[b])
            if not np.array_equal(ref[same], dep[b][same]):
                raise AssertionError(f"depth differs at the same nearest pixel (sample {b}, canvas {canvas})")
            worst["label64"] = max(worst["label64"], float(np.abs(X64[b] - Tc.apply_points(X)).max()),
                                   float(np.abs(T.K_dst[b].cpu().numpy() - Tc.dst.K).max()))
            ref_x = Tc.apply_points(X)
            worst["label32"] = max(worst["label32"], float((np.abs(X32[b] - ref_x) / np.maximum(1, np.abs(ref_x))).max()))
    ok = (worst["loc_px"] < 1e-3 and worst["img_u8"] <= 1 and worst["depth_same_frac"] > 0.999
          and worst["label64"] < 1e-9 and worst["label32"] < 1e-5)
    msg = ", ".join(f"{k}={v:.3g}" for k, v in worst.items())
    if not ok:
        raise AssertionError(msg)
    # half precision images and gradients
    x = torch.from_numpy(np.stack(imgs)).permute(0, 3, 1, 2).float().div(255).to(device)
    ref = T.warp_image(x)
    for dt, tol in ((torch.float16, 2e-3), (torch.bfloat16, 1.6e-2)):
        o = T.warp_image(x.to(dt))
        assert o.dtype == dt and (o.float() - ref).abs().max() <= tol, dt
    yaw = torch.tensor([3.0, -2.0, 1.0, 4.0], device=device, requires_grad=True)
    xi = x.clone().requires_grad_()
    o = ct.rotation(K.float(), (h, w), yaw=yaw, mirror=m).warp_image(xi)
    (o * torch.rand_like(o)).sum().backward()
    assert xi.grad.abs().sum() > 0 and yaw.grad.abs().min() > 0
    return msg + "; fp16/bf16 ok; grads reach image and angles"


def find_data() -> Path | None:
    for c in (os.environ.get("CAMROT_TEST_DATA"), REPO / "tests" / "data"):
        if c and (Path(c) / "nyu").is_dir():
            return Path(c)
    return None


@step("parity: real-frame pytest suites with CAMROT_TEST_DEVICE=cuda")
def parity_pytest(timeout: float) -> str:
    data = find_data()
    if data is None:
        return "SKIPPED: no test data found (tests/data or $CAMROT_TEST_DATA)"
    env = dict(os.environ, CAMROT_TEST_DEVICE="cuda", CAMROT_TEST_DATA=str(data),
               PYTHONPATH=os.pathsep.join([str(REPO / "src"), os.environ.get("PYTHONPATH", "")]))
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-x",
           "tests/test_torch_parity.py", "tests/test_torch_cuda.py", "tests/test_torch_grad.py"]
    r = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=timeout)
    tail = (r.stdout + r.stderr).strip().splitlines()
    print("\n".join(tail[-25:]))
    if r.returncode != 0:
        raise AssertionError(f"pytest exit {r.returncode}: {tail[-1] if tail else ''}")
    return tail[-1] if tail else "ok"


@step("throughput: B=64 (CUDA), 640x480, RGB + depth")
def throughput(device: str, reps: int, compile_: bool, out: dict, compile_timeout: float = 75) -> str:
    import torch

    import bench_torch
    B = 64 if device == "cuda" else 2
    res = bench_torch.bench(B, torch.device(device), reps, compile_=False)
    msg = (f"camrot {res['images_per_s']:.0f} img/s ({res['ms']['camrot']:.2f} ms), "
           f"bare grid_sample x{res['camrot_vs_grid_sample']:.2f}")
    if "kornia_vs_camrot_speedup" in res:
        msg += f", kornia {res['kornia_images_per_s']:.0f} img/s (camrot {res['kornia_vs_camrot_speedup']:.2f}x faster)"
    else:
        msg += ", kornia not installed"
    half = bench_torch.bench(B, torch.device(device), reps, compile_=False, image_dtype=torch.float16)
    msg += f", fp16 images {half['images_per_s']:.0f} img/s"
    if compile_:  # in a subprocess with a time limit: compilation time is not bounded otherwise
        js = Path(out.get("dir") or tempfile.mkdtemp()).resolve() / "bench_compiled.json"
        cmd = [sys.executable, str(REPO / "benchmarks" / "bench_torch.py"), "--device", device, "--batch", str(B),
               "--reps", str(reps), "--compile", "--json", str(js)]
        try:
            subprocess.run(cmd, cwd=REPO, timeout=compile_timeout, capture_output=True, text=True, check=True)
            rc = json.loads(js.read_text())[0]
            res["compiled_images_per_s"] = rc.get("compiled_images_per_s")
            msg += (f", torch.compile {rc['compiled_images_per_s']:.0f} img/s vs eager {rc['images_per_s']:.0f} "
                    "in that run")
        except subprocess.TimeoutExpired:
            msg += f", torch.compile skipped (over {compile_timeout:.0f} s)"
        except (subprocess.CalledProcessError, OSError, ValueError, KeyError) as e:
            err = getattr(e, "stderr", "") or str(e)
            msg += f", torch.compile failed ({err.strip().splitlines()[-1][:120] if err.strip() else type(e).__name__})"
    out["throughput"] = {"float32": res, "float16": half}
    return msg


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer benchmark repetitions")
    ap.add_argument("--no-compile", action="store_true")
    ap.add_argument("--out", default=os.environ.get("OUT"))
    ap.add_argument("--device", default="cuda", help=argparse.SUPPRESS)  # 'cpu': dry run of this script
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    try:
        import torch
    except ImportError:
        print("[FAIL] torch is not installed")
        return 2
    print(f"torch {torch.__version__}, CUDA available: {torch.cuda.is_available()}")
    dev = a.device
    if dev == "cuda" and not torch.cuda.is_available():
        print("[FAIL] no CUDA device: this script checks the GPU path (CPU CI runs the pytest suites)")
        return 2
    name = torch.cuda.get_device_name(0) if dev == "cuda" else "cpu (dry run)"
    print(f"device: {name}")
    out: dict = {"torch": torch.__version__, "device": name}
    parity_synthetic(dev)
    if dev == "cuda":
        parity_pytest(timeout=100)
    if a.out:
        Path(a.out).mkdir(parents=True, exist_ok=True)
        out["dir"] = a.out
    throughput(dev, 10 if a.quick else 25, not a.no_compile, out,
               compile_timeout=max(10.0, 160 - (time.perf_counter() - t0)))
    print("\n== summary ==")
    for name, ok, msg in RESULTS:
        print(f"{'PASS' if ok else 'FAIL'}  {name}: {msg}")
    print(f"total {time.perf_counter() - t0:.0f} s")
    out["results"] = [{"step": n, "ok": ok, "message": m} for n, ok, m in RESULTS]
    if a.out:
        Path(a.out).mkdir(parents=True, exist_ok=True)
        (Path(a.out) / "gpu_check.json").write_text(json.dumps(out, indent=1, default=str))
    return 0 if all(ok for _, ok, _ in RESULTS) else 1


if __name__ == "__main__":
    sys.exit(main())
