"""Core speed against raw OpenCV, the same work by hand, AlbumentationsX and kornia, in one run.

One thread (cv2, torch), interleaved A-B-B-A rounds, medians; each ratio's baseline is measured in
the same rounds. Prints one table with the goal that must hold next to each ratio:

  warp_image / cv2.warpPerspective (same H)                                     <= 1.10
  valid_mask / nearest warp of a ones image (the mask it equals, pixel for pixel) <= 1.00
  NYU sample (rotation + RGB + depth with value update + valid mask) / same work  <= 1.10
  the same NYU sample through the dict policy (RandomCameraRotation, its angles
    fixed to the sample's: drawing and the dict on top) / same work             <= 1.10
  KITTI sample (rotation + RGB + valid mask + 120k points + 20 cuboids and their
    2D boxes) / same work                                                       <= 1.10
  image + valid mask + 1000 keypoints + 20 2D boxes / AlbumentationsX Perspective
    (image + mask + the same keypoints and boxes), 640x480 in and out           <= 1.00 (moonshot 0.80)
  the same / AlbumentationsX Affine (rotate, keypoints, boxes)                  <= 1.00
  image (float32 CHW) + 1000 keypoints + 20 boxes / kornia warp_perspective +
    transform_points on CPU (the 2D targets both can do)                        <= 1.00

"Same work" is the same outputs written by hand with cv2 + numpy: H = K' R K^-1; the image warp;
depth nearest-warped, then divided by (h3 . p') with h3 the third row of H^-1; the valid mask by
warping a ones image; points by cv2.transform; cuboid corners rotated, projected and boxed.
camrot's outputs equal it (checked below before timing). Albumentations draws its own homography
(Perspective: scale 0.05-0.1; Affine: rotate +-5 deg), so those rows compare the cost of a sample,
not the same H; AlbumentationsX 2.5.1's Perspective fails on a one-channel mask, so its mask there
is (H, W, 3) (one nearest warp either way). Peers that are not installed are skipped
(`pip install .[bench]`).

Run:
python benchmarks/bench_core.py [--rounds N] [--sizes 640x480 1242x375] [--clock wall|cpu]
"""
from __future__ import annotations

import argparse
import os
import time

import cv2
import numpy as np

import camrot
from camrot.geometry.cuboids import cuboid_corners

GOALS = {"image": 1.10, "mask": 1.00, "nyu": 1.10, "policy": 1.10, "kitti": 1.10, "albu_persp": 1.00, "albu_affine": 1.00,
         "kornia": 1.00}
NAMES = {"image": "warp_image / cv2.warpPerspective",
         "mask": "valid_mask / warp of a ones image",
         "nyu": "NYU (RGB+depth+update+mask) / same work",
         "policy": "NYU through the dict policy, fixed angles / same work",
         "kitti": "KITTI (RGB+mask+120k pts+20 cuboids) / same work",
         "albu_persp": "img+mask+1000 kp+20 boxes / Albu Perspective",
         "albu_affine": "img+mask+1000 kp+20 boxes / Albu Affine",
         "kornia": "img+1000 kp+20 boxes / kornia (CPU)"}


def median_rounds(pairs: dict, rounds: int, inner: int, clock=time.perf_counter) -> dict:
    """Interleaved A-B-B-A timing: per round, each function's mean over ``inner`` calls; medians (ms).

    ``clock``: the wall clock, or ``time.process_time`` (this process's CPU time, steadier on shared cores)."""
    ts: dict = {k: [] for k in pairs}
    keys = list(pairs)
    for f in pairs.values():
        f()
    for r in range(rounds):
        for k in (keys if r % 2 == 0 else keys[::-1]):
            t = clock()
            for _ in range(inner):
                pairs[k]()
            ts[k].append((clock() - t) / inner * 1e3)
    return {k: float(np.median(v)) for k, v in ts.items()}


def setup(W: int, H: int, rng: np.random.Generator) -> dict:
    cam = camrot.Camera.from_fxfycxcy(0.8 * W, 0.8 * W, W / 2 - 3.3, H / 2 + 2.1, W, H)
    d = {"cam": cam, "angles": dict(yaw=3.0, pitch=-2.0, roll=4.0)}
    d["img"] = rng.integers(0, 255, (H, W, 3), dtype=np.uint8)
    d["depth"] = rng.uniform(0.5, 10, (H, W)).astype(np.float32)
    d["pts"] = np.c_[rng.uniform(-20, 20, (120_000, 2)), rng.uniform(2, 60, 120_000)].astype(np.float32)
    d["buf"] = np.empty_like(d["pts"])
    d["R"] = np.repeat(np.eye(3)[None], 20, 0)
    d["c"] = np.c_[rng.uniform(-10, 10, (20, 2)), rng.uniform(5, 50, 20)]
    d["s"] = rng.uniform(1, 4, (20, 3))
    d["kp"] = np.c_[rng.uniform(0, W - 1, 1000), rng.uniform(0, H - 1, 1000)]
    x0, y0 = rng.uniform(0, W * 0.7, 20), rng.uniform(0, H * 0.7, 20)
    d["boxes"] = np.c_[x0, y0, x0 + rng.uniform(10, W * 0.3, 20), y0 + rng.uniform(10, H * 0.3, 20)]
    return d


def by_hand(d: dict, canvas: str = "expand") -> dict:
    """The same-work functions (cv2 + numpy, no camrot at sample time) and camrot's."""
    cam, a = d["cam"], d["angles"]
    T0 = camrot.rotation(cam, **a, canvas=canvas)
    K, Kd, A, size = cam.K, T0.dst.K, T0.A, T0.dst_size
    img, depth, pts, buf = d["img"], d["depth"], d["pts"], d["buf"]
    ones = np.ones(depth.shape, np.uint8)
    corners_local = cuboid_corners(d["R"], d["c"], d["s"])          # (20, 8, 3) in the source camera
    Wd, Hd = size
    xs, ys = np.arange(Wd, dtype=np.float32), np.arange(Hd, dtype=np.float32)[:, None]

    def H_of():
        Hm = Kd @ A @ np.linalg.inv(K)
        return Hm, np.linalg.inv(Hm)

    def sw_mask(Hm):
        return cv2.warpPerspective(ones, Hm, size, flags=cv2.INTER_NEAREST).view(bool)

    def sw_nyu():
        Hm, Hi = H_of()
        out = cv2.warpPerspective(img, Hm, size, flags=cv2.INTER_LINEAR)
        z = cv2.warpPerspective(depth, Hm, size, flags=cv2.INTER_NEAREST)
        h3 = Hi[2].astype(np.float32)                             # w = h3 . p (K, K' have last row 0 0 1)
        z /= h3[0] * xs + h3[1] * ys + h3[2]
        return out, z, sw_mask(Hm)

    def sw_kitti():
        Hm, _ = H_of()
        out = cv2.warpPerspective(img, Hm, size, flags=cv2.INTER_LINEAR)
        m = sw_mask(Hm)
        cv2.transform(pts.reshape(-1, 1, 3), A, dst=buf.reshape(-1, 1, 3))
        c = corners_local @ A.T
        p = c @ Kd.T
        uv = p[..., :2] / p[..., 2:3]
        lo, hi = uv.min(1), uv.max(1)
        boxes = np.stack([np.clip(lo[:, 0], -0.5, Wd - 0.5), np.clip(lo[:, 1], -0.5, Hd - 0.5),
                          np.clip(hi[:, 0], -0.5, Wd - 0.5), np.clip(hi[:, 1], -0.5, Hd - 0.5)], 1)
        return out, m, buf, boxes

    def cr_nyu():
        t = camrot.rotation(cam, **a, canvas=canvas)
        return t.warp_image(img), t.warp_depth(depth), t.valid_mask()

    # the dict policy (RandomCameraRotation) with its angles fixed to the sample's: drawing, the dict in
    # and out and the table's rules on top of cr_nyu's work
    aug = camrot.RandomCameraRotation(**{k: (v, v) for k, v in a.items()}, p=1.0, canvas=canvas, seed=0)
    sample = {"image": img, "depth": depth, "K": cam.K}

    def cr_policy():
        out = aug(sample)
        return out["image"], out["depth"], out["valid_mask"]

    def cr_kitti():
        t = camrot.rotation(cam, **a, canvas=canvas)
        out, m = t.warp_image(img), t.valid_mask()
        t.apply_points(pts, out=buf)
        return out, m, buf, t.boxes2d_from_cuboids(*t.apply_cuboids(d["R"], d["c"], d["s"]))[0]

    # the outputs agree (the depth rule's factor is h3 . p' up to its scale, exactly as camrot's)
    for cr in (cr_nyu, cr_policy):
        a_, b_ = cr(), sw_nyu()
        assert np.array_equal(a_[0], b_[0]) and np.array_equal(a_[2], b_[2])
        assert np.allclose(a_[1], b_[1], rtol=1e-5, atol=0)
    a_, b_ = cr_kitti(), sw_kitti()
    assert np.array_equal(a_[0], b_[0]) and np.array_equal(a_[1], b_[1])
    assert np.allclose(a_[3], b_[3], atol=1e-6)                       # no cuboid crosses z = near here (z >= 3 m)
    return {"T": T0, "sw_nyu": sw_nyu, "sw_kitti": sw_kitti, "cr_nyu": cr_nyu, "cr_kitti": cr_kitti,
            "cr_policy": cr_policy}


def peers(d: dict) -> dict:
    """AlbumentationsX and kornia samples, and camrot's equivalent (canvas 'same': size in = size out)."""
    out: dict = {}
    cam, a, img, kp, boxes = d["cam"], d["angles"], d["img"], d["kp"], d["boxes"]

    def cr_2d():
        t = camrot.rotation(cam, **a, canvas="same")
        return t.warp_image(img), t.valid_mask(), t.apply_pixels(kp), t.apply_boxes2d(boxes)
    out["cr_2d"] = cr_2d
    try:
        import albumentations as A
        H, W = img.shape[:2]
        ones = np.ones((H, W), np.uint8)
        ones3 = np.ones((H, W, 3), np.uint8)      # AlbumentationsX 2.5.1's Perspective fails on (H, W[, 1]) masks
        kw = dict(keypoint_params=A.KeypointParams(coord_format="xy", remove_invisible=False),
                  bbox_params=A.BboxParams(coord_format="pascal_voc", label_fields=["labels"]),
                  seed=0, telemetry=False)
        persp = A.Compose([A.Perspective(scale=(0.05, 0.1), keep_size=True, p=1.0)], **kw)
        affine = A.Compose([A.Affine(rotate=(-5, 5), p=1.0)], **kw)
        lab = list(range(len(boxes)))
        out["albu_persp"] = lambda: persp(image=img, mask=ones3, keypoints=kp, bboxes=boxes, labels=lab)
        out["albu_affine"] = lambda: affine(image=img, mask=ones, keypoints=kp, bboxes=boxes, labels=lab)
        out["albu_version"] = A.__version__
    except ImportError:
        pass
    try:
        import kornia
        import torch
        torch.set_num_threads(1)
        x = torch.from_numpy(img).permute(2, 0, 1)[None].float().div(255)
        xf = np.ascontiguousarray(img, np.float32) / 255
        kpt = torch.from_numpy(kp).float()[None]
        bt = torch.from_numpy(boxes).float()
        bc = torch.stack([bt[:, [0, 1]], bt[:, [2, 1]], bt[:, [2, 3]], bt[:, [0, 3]]], 1)[None]   # (1, 20, 4, 2)

        def kornia_2d():
            t = camrot.rotation(cam, **a, canvas="same")                 # the same H (its geometry is camrot's)
            Hm = torch.tensor(t.H, dtype=torch.float32)[None]
            o = kornia.geometry.transform.warp_perspective(x, Hm, (img.shape[0], img.shape[1]), align_corners=True)
            k = kornia.geometry.transform_points(Hm, kpt)
            c = kornia.geometry.transform_points(Hm, bc.reshape(1, -1, 2)).reshape(20, 4, 2)
            return o, k, torch.cat([c.amin(1), c.amax(1)], 1)

        def cr_float():
            t = camrot.rotation(cam, **a, canvas="same")
            return t.warp_image(xf), t.apply_pixels(kp), t.apply_boxes2d(boxes)
        out["kornia"], out["cr_float"] = kornia_2d, cr_float
        out["kornia_version"] = kornia.__version__
    except ImportError:
        pass
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=12)
    ap.add_argument("--inner", type=int, default=10)
    ap.add_argument("--sizes", nargs="+", default=["640x480", "1242x375"])
    ap.add_argument("--clock", choices=["wall", "cpu"], default="wall",
                    help="time by the wall clock, or by this process's CPU time (steadier when other jobs share the cores)")
    args = ap.parse_args()
    clock = time.perf_counter if args.clock == "wall" else time.process_time
    cv2.setNumThreads(1)
    rng = np.random.default_rng(0)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"OpenCV {cv2.__version__}, cv2 threads {cv2.getNumThreads()}, {os.cpu_count()} CPUs, load average "
          f"{load:.1f}; A-B-B-A rounds x{args.rounds}, medians by the {args.clock} clock (ratios are comparable only "
          "within one run)")
    print(f"\n{'size':>9}  {'case':<50} {'camrot ms':>9} {'base ms':>8} {'ratio':>6} {'goal':>6}")
    versions = set()
    for wh in args.sizes:
        W, H = (int(v) for v in wh.split("x"))
        d = setup(W, H, rng)
        f = by_hand(d)
        T, Hm = f["T"], np.asarray(f["T"].H)
        ones = np.ones((H, W), np.uint8)
        p = peers(d)
        fns = {"raw_rgb": lambda: cv2.warpPerspective(d["img"], Hm, T.dst_size, flags=cv2.INTER_LINEAR),
               "image": lambda: T.warp_image(d["img"]),
               "raw_mask": lambda: cv2.warpPerspective(ones, Hm, T.dst_size, flags=cv2.INTER_NEAREST),
               "mask": T.valid_mask,
               "sw_nyu": f["sw_nyu"], "nyu": f["cr_nyu"], "policy": f["cr_policy"], "sw_kitti": f["sw_kitti"], "kitti": f["cr_kitti"],
               "rotation": lambda: camrot.rotation(d["cam"], **d["angles"])}  # the per-sample fixed cost
        fns.update({k: v for k, v in p.items() if callable(v)})
        versions |= {f"{k.split('_')[0]} {v}" for k, v in p.items() if k.endswith("_version")}
        med = median_rounds(fns, args.rounds, args.inner, clock)
        cases = {"image": ("image", "raw_rgb"), "mask": ("mask", "raw_mask"), "nyu": ("nyu", "sw_nyu"),
                 "policy": ("policy", "sw_nyu"),
                 "kitti": ("kitti", "sw_kitti"), "albu_persp": ("cr_2d", "albu_persp"),
                 "albu_affine": ("cr_2d", "albu_affine"), "kornia": ("cr_float", "kornia")}
        for key, (num, den) in cases.items():
            if num not in med or den not in med:
                continue
            t, base = med[num], med[den]
            goal = GOALS[key]
            extra = " (moonshot 0.80)" if key == "albu_persp" else ""
            print(f"{wh:>9}  {NAMES[key]:<50} {t:9.3f} {base:8.3f} {t / base:6.3f} {'<=' + format(goal, '.2f'):>6} "
                  f"{'ok' if t / base <= goal else 'MISSED'}{extra}")
        print(f"{'':>9}  {'(raw RGB warp ' + format(med['raw_rgb'], '.3f') + ' ms; same-work floors: NYU ' + format(med['sw_nyu'], '.3f') + ', KITTI ' + format(med['sw_kitti'], '.3f') + ' ms; camrot.rotation() alone ' + format(med['rotation'], '.3f') + ' ms)'}")
    if versions:
        print("\npeers: " + ", ".join(sorted(versions)))


if __name__ == "__main__":
    main()
