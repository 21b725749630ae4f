"""``camrot augment DATASET --out DIR --copies N``: an augmented copy of a KITTI or Omni3D dataset.

Every (sample, copy) is one unit with its own deterministic transform,
``policy.rng_for(key)`` with ``key = sample_index * 2**20 + copy``, so the output does not depend
on the engine, the number of workers or the order they run in.

- KITTI (``training/`` layout): ``image_2`` (warped PNG), ``calib`` (``P2 = K' [R | t]`` with the
  decomposed R, t of the source P2), ``label_2`` (yaw-only, re-fitted; 2D boxes from the new
  cuboid projection; DontCare boxes by the loose warped bound), ``velodyne``, ``ImageSets/train.txt``
  and a ``label_3d/<stem>.json`` sidecar with the full rotations, the transform and the corner
  error of each yaw-only re-fit. Stems: ``<copy:02d><index>`` (e.g. ``03000001``).
  The labels live in a new rectified frame that turned with camera 2 about its optical centre.
  ``--lidar camera`` (default): the LiDAR points are copied unchanged and ``Tr_velo_to_cam``
  (and P0, P1, P3) absorb the rotation; ``--lidar rig`` (the paper's KITTI setting): the whole
  rig turns, the points are rotated and only P2 changes.
- Omni3D (JSON + images): images next to the source ones (``<name>_c<copy:02d><ext>``), records
  through :func:`camrot.adapters.omni3d.transform_record`; ids become ``id * 1000 + copy``;
  the JSON is written once every unit is done, in the source file's own layout.

Resumable: each unit writes its files atomically (temp file, then rename) and a done-marker last;
a rerun skips finished units (and refuses to mix runs made with different options). A unit that
fails is reported and skipped. Engines: a local process pool (default) or Ray tasks
(``--engine ray``, extra ``camrot[ray]``; every worker must see DATASET and DIR on a shared
file system).
"""
from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import time
import traceback
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator

import cv2
import numpy as np

from .. import policy as policies
from ..geometry.cuboids import clip_boxes, clipped_projection_boxes, cuboid_corners
from ..geometry.rigid import motion_in_frame, rigid
from ..io import kitti
from ..io.files import atomic_write
from ..io.frames import read_rgb
from ..policy import RandomCameraRotation
from ..transform import CameraTransform
from ..io.datasets import kitti_root, omni3d_json, open_dataset

log = logging.getLogger("camrot.cli.augment")

STATE = ".camrot-augment"
COPY_BITS = 20
DEFAULT_PRESET = {"kitti": "kitti_mvxnet", "omni3d": "omni3d_sunrgbd"}


# -- files --------------------------------------------------------------------------

def encode_image(rgb: np.ndarray, ext: str) -> bytes:
    bgr = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
    params = [cv2.IMWRITE_JPEG_QUALITY, 95] if ext.lower() in (".jpg", ".jpeg") else [cv2.IMWRITE_PNG_COMPRESSION, 1]
    ok, buf = cv2.imencode(ext, bgr, params)
    if not ok:
        raise RuntimeError(f"cannot encode {ext}")
    return buf.tobytes()


def unit_key(index: int, copy: int) -> int:
    """The policy key of (sample index, copy)."""
    return (index << COPY_BITS) + copy


# -- config and context ---------------------------------------------------------------

@dataclass(frozen=True)
class Config:
    dataset: str
    fmt: str
    out: str
    copies: int
    seed: int
    policy: dict
    lidar: str = "camera"
    sidecar: bool = True

    def to_json(self) -> str:
        return json.dumps(self.__dict__, sort_keys=True, indent=1)

    def make_policy(self) -> RandomCameraRotation:
        return RandomCameraRotation(**self.policy, seed=self.seed)


class Context:
    """Per-process state: the opened dataset and the policy."""

    def __init__(self, cfg: Config) -> None:
        self.cfg = cfg
        self.ds = open_dataset(cfg.dataset, cfg.fmt, with_points=False)
        self.aug = cfg.make_policy()
        self.out = Path(cfg.out)


_CTX: dict[str, Context] = {}


def _context(cfg: Config) -> Context:
    k = cfg.to_json()
    if k not in _CTX:
        _CTX.clear()
        _CTX[k] = Context(cfg)
    return _CTX[k]


def stem_of(fmt: str, key: str, copy: int) -> str:
    if fmt == "kitti":
        return f"{copy:02d}{key}" if key.isdigit() else f"{key}_{copy:02d}"
    return f"{key}_c{copy:02d}"


# -- KITTI ------------------------------------------------------------------------------


def kitti_unit(ctx: Context, index: int, key: str, copy: int) -> dict:
    cfg, aug = ctx.cfg, ctx.aug
    root = ctx.ds.root
    f = kitti.load_frame(root, key, with_points=False)
    cam = f.camera
    params = aug.sample_params(aug.rng_for(unit_key(index, copy)))
    T = aug.build(cam, params)
    A = T.R
    R_p, t_p = f.rect_to_cam2()               # X_c2 = R_p X_rect + t_p
    # the new rectified frame turns with camera 2: X_c2' = R_p X_rect' + t_p
    M = motion_in_frame(A, rigid(R_p, t_p))   # rect -> rect'
    cal = {k: v.copy() for k, v in f.calib.items()}
    cal["P2"] = T.dst.K @ np.hstack([R_p, t_p[:, None]])
    velo_src = root / "velodyne" / f"{key}.bin"
    velo_bytes = None
    if cfg.lidar == "camera":
        Minv = np.linalg.inv(M)
        for k in ("P0", "P1", "P3"):
            if k in cal:
                cal[k] = f.calib[k] @ Minv
        L = kitti.lidar_to_rect(f.calib)
        R0 = np.eye(4)
        R0[:3, :3] = f.calib["R0_rect"]
        cal["Tr_velo_to_cam"] = (np.linalg.inv(R0) @ M @ L)[:3]
        if velo_src.exists():
            velo_bytes = velo_src.read_bytes()
    elif cfg.lidar == "rig":
        if velo_src.exists():
            pts = kitti.read_velodyne(velo_src)
            L = kitti.lidar_to_rect(f.calib)
            G = np.linalg.inv(L) @ M @ L      # the rig's rotation (M, in rect), in the LiDAR frame
            out = pts.copy()
            out[:, :3] = (pts[:, :3].astype(np.float64) @ G[:3, :3].T + G[:3, 3]).astype(np.float32)
            velo_bytes = out.tobytes()
    else:
        raise ValueError(f"lidar must be 'camera' or 'rig', got {cfg.lidar!r}")
    # labels
    real = [i for i, o in enumerate(f.objects) if o.type != "DontCare"]
    c = f.cuboids_cam2()
    objs: list[kitti.KittiObject | None] = [None] * len(f.objects)
    full = []
    err = np.zeros(0)
    if real:
        R1, c1, s1 = T.apply_cuboids(c["R"][real], c["center"][real], c["size"][real], free_axis=2)
        corners = cuboid_corners(R1, c1, s1)
        proj, front = clipped_projection_boxes(T.dst.K, corners)
        boxes = np.where(front[:, None], clip_boxes(np.nan_to_num(proj), T.dst.width, T.dst.height), 0.0)
        R_rect = np.einsum("ji,njk->nik", R_p, R1)          # R_p^T R1
        c_rect = (c1 - t_p) @ R_p                            # R_p^T (c1 - t_p)
        new, err = kitti.cuboids_to_objects([f.objects[i] for i in real], R_rect, c_rect, s1, boxes)
        for j, i in enumerate(real):
            o = new[j]
            area = lambda b: max(b[2] - b[0], 0.0) * max(b[3] - b[1], 0.0)  # noqa: E731
            full_area = area(proj[j]) if front[j] else 0.0
            trunc = 1.0 if full_area <= 0 else 1.0 - area(boxes[j]) / full_area
            o.truncated = float(min(1.0, max(f.objects[i].truncated, round(trunc, 2))))
            objs[i] = o
            full.append(dict(type=o.type, R=R_rect[j].tolist(), center=c_rect[j].tolist(),
                             size_lhw=s1[j].tolist(), yaw_refit_corner_error_m=float(err[j]),
                             in_canvas=bool(area(boxes[j]) > 0)))
    for i, o in enumerate(f.objects):
        if objs[i] is None:  # DontCare: only a 2D box; its loose warped bound
            b, vis = T.apply_boxes2d(o.bbox[None])
            objs[i] = kitti.KittiObject(o.type, o.truncated, o.occluded, o.alpha,
                                        np.nan_to_num(b[0]) if vis[0] else np.zeros(4), o.dimensions,
                                        o.location, o.rotation_y, o.score)
    stem = stem_of("kitti", key, copy)
    out = ctx.out / "training"
    atomic_write(out / "image_2" / f"{stem}.png", encode_image(T.warp_image(f.image), ".png"))
    atomic_write(out / "calib" / f"{stem}.txt", kitti.format_calib(cal))
    atomic_write(out / "label_2" / f"{stem}.txt", kitti.format_labels(objs))
    if velo_bytes is not None:
        atomic_write(out / "velodyne" / f"{stem}.bin", velo_bytes)
    if cfg.sidecar:
        side = dict(source=key, copy=copy, transform=_params(params, T), lidar=cfg.lidar,
                    rect_to_new_rect=M.tolist(), objects=full)
        atomic_write(out / "label_3d" / f"{stem}.json", json.dumps(side, indent=1))
    return dict(stem=stem, objects=len(real), yaw_refit_err_max=float(err.max()) if len(err) else 0.0,
                canvas=[T.dst.width, T.dst.height], fired=params.fired, mirrored=params.mirrored)


def _params(p: RandomCameraRotation.Params, T: CameraTransform) -> dict:
    return dict(fired=p.fired, yaw=p.yaw, pitch=p.pitch, roll=p.roll, mirrored=p.mirrored, R=T.R.tolist(),
                K=T.dst.K.tolist(), width=T.dst.width, height=T.dst.height)


# -- Omni3D -----------------------------------------------------------------------------------

def omni3d_unit(ctx: Context, index: int, key: str, copy: int) -> dict:
    from ..adapters.omni3d import transform_record
    from ..io.omni3d import image_camera

    ds = ctx.ds
    rec = ds.records[key]
    src_img = ds.root / rec["file_path"]
    img = read_rgb(src_img)
    aug = ctx.aug
    params = aug.sample_params(aug.rng_for(unit_key(index, copy)))
    T = aug.build(image_camera(rec), params)
    res = transform_record(rec, img, T, chirality=aug.chirality)
    new = res.record
    p = Path(rec["file_path"])
    stem = stem_of("omni3d", key, copy)
    new_path = (p.parent / f"{p.stem}_c{copy:02d}{p.suffix}").as_posix()
    new["file_path"] = new_path
    new["id"] = int(rec["id"]) * 1000 + copy
    new.pop("points_path", None)  # the point file is not transformed
    anns = new.pop("annotations", [])
    for a in anns:
        if "id" in a:
            a["id"] = int(a["id"]) * 1000 + copy
        a["image_id"] = new["id"]
    new["camrot"] = _params(params, T)
    atomic_write(ctx.out / new_path, encode_image(res.image, p.suffix or ".png"))
    part = dict(image=new, annotations=anns)
    atomic_write(ctx.out / STATE / "parts" / f"{stem}.json", json.dumps(part))
    return dict(stem=stem, objects=len(anns), canvas=[T.dst.width, T.dst.height], fired=params.fired,
                mirrored=params.mirrored,
                left=int(sum(1 for a in anns if a.get("in_canvas") is False)))


def omni3d_finish(cfg: Config, units: list[tuple[int, str, int]]) -> Path:
    from ..io.omni3d import read_omni3d, write_omni3d

    src = read_omni3d(omni3d_json(cfg.dataset))
    out = src.copy()
    images, anns = [], []
    for _, key, copy in units:
        part = json.loads((Path(cfg.out) / STATE / "parts" / f"{stem_of('omni3d', key, copy)}.json").read_text())
        images.append(part["image"])
        anns.extend(part["annotations"])
    out.data["images"] = images
    out.data["annotations"] = anns
    info = out.data.get("info")
    if isinstance(info, dict):
        info["camrot_augment"] = dict(copies=cfg.copies, seed=cfg.seed, policy=cfg.policy)
    path = Path(cfg.out) / Path(src.path).name
    write_omni3d(out, path)
    return path


# -- units and engines ------------------------------------------------------------------------

def run_unit(cfg: Config, index: int, key: str, copy: int) -> dict:
    """Do one unit unless its done-marker exists; never raises (errors come back in the dict)."""
    ctx = _context(cfg)
    stem = stem_of(cfg.fmt, key, copy)
    marker = ctx.out / STATE / "done" / stem
    if marker.exists():
        return dict(stem=stem, skipped=True)
    t0 = time.perf_counter()
    try:
        fn = kitti_unit if cfg.fmt == "kitti" else omni3d_unit
        res = fn(ctx, index, key, copy)
        atomic_write(marker, json.dumps(res))
        res["seconds"] = time.perf_counter() - t0
        return res
    except Exception as e:  # reported and skipped, never fatal
        return dict(stem=stem, error=f"{type(e).__name__}: {e}", trace=traceback.format_exc(limit=4))


def run_chunk(cfg: Config, units: list[tuple[int, str, int]]) -> list[dict]:
    return [run_unit(cfg, *u) for u in units]


def _chunks(units: list, size: int) -> Iterator[list]:
    for i in range(0, len(units), size):
        yield units[i:i + size]


def engine_serial(cfg: Config, units: list, progress: Any) -> Iterator[dict]:
    for u in units:
        r = run_unit(cfg, *u)
        progress(1)
        yield r


def engine_local(cfg: Config, units: list, progress: Any, workers: int, chunk: int) -> Iterator[dict]:
    import multiprocessing as mp

    # spawn/forkserver: a clean interpreter per worker (fork after threads is unsafe)
    method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context(method)) as ex:
        pending = {ex.submit(run_chunk, cfg, c): len(c) for c in _chunks(units, chunk)}
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                n = pending.pop(fut)
                progress(n)
                yield from fut.result()


def engine_ray(cfg: Config, units: list, progress: Any, address: str | None, num_cpus: int | None,
               chunk: int) -> Iterator[dict]:
    try:
        import ray
    except ImportError as e:
        raise SystemExit("camrot augment --engine ray needs Ray: pip install 'camrot[ray]'") from e
    started = False
    if not ray.is_initialized():
        kw: dict[str, Any] = dict(include_dashboard=False, log_to_driver=False, logging_level=logging.WARNING)
        if address:
            kw["address"] = address
        elif num_cpus:
            kw["num_cpus"] = num_cpus
        ray.init(**kw)
        started = True
    try:
        task = ray.remote(num_cpus=1)(run_chunk)
        refs = {task.remote(cfg, c): len(c) for c in _chunks(units, chunk)}
        while refs:
            done, _ = ray.wait(list(refs), num_returns=1)
            for ref in done:
                progress(refs.pop(ref))
                yield from ray.get(ref)
    finally:
        if started:
            ray.shutdown()


class _Progress:
    def __init__(self, total: int, initial: int, enabled: bool) -> None:
        self.bar = None
        if enabled:
            try:
                from tqdm import tqdm
                self.bar = tqdm(total=total, initial=initial, unit="img", desc="augment", file=sys.stderr)
            except ImportError:
                log.info("install tqdm for a progress bar")
        self.n, self.total = initial, total

    def __call__(self, k: int) -> None:
        self.n += k
        if self.bar is not None:
            self.bar.update(k)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


# -- command ----------------------------------------------------------------------------------------

def make_config(args: argparse.Namespace) -> Config:
    ds = open_dataset(args.dataset, args.format, with_points=False)
    if ds.fmt not in ("kitti", "omni3d"):
        raise ValueError(f"camrot augment writes KITTI or Omni3D datasets; {args.dataset} is {ds.fmt}")
    preset = args.preset or DEFAULT_PRESET[ds.fmt]
    pol = policies.preset(preset)
    d = dict(yaw=list(pol.yaw), pitch=list(pol.pitch), roll=list(pol.roll), p=pol.p, mirror=pol.mirror)
    for k in ("yaw", "pitch", "roll", "p", "mirror"):
        v = getattr(args, k)
        if v is not None:
            d[k] = [-abs(v), abs(v)] if k in ("yaw", "pitch", "roll") else v
    d.update(canvas=args.canvas, max_canvas=args.max_canvas, on_overflow="clamp", free_axis=2)
    src = str(kitti_root(args.dataset) if ds.fmt == "kitti" else omni3d_json(args.dataset))
    return Config(os.path.abspath(src), ds.fmt, os.path.abspath(args.out), args.copies, args.seed, d, args.lidar,
                  not args.no_sidecar)


def _clean_temps(out: Path) -> int:
    n = 0
    for p in out.rglob(".*.tmp"):
        p.unlink(missing_ok=True)
        n += 1
    return n


def augment(cfg: Config, engine: str = "local", workers: int | None = None, limit: int | None = None,
            progress: bool = True, ray_address: str | None = None, ray_cpus: int | None = None,
            chunk: int = 4) -> dict:
    """Run (or resume) an augmentation; returns the summary dict."""
    out = Path(cfg.out)
    state = out / STATE
    cfg_path = state / "config.json"
    if cfg_path.exists():
        old = json.loads(cfg_path.read_text())
        old.pop("out", None)
        if old != {k: v for k, v in json.loads(cfg.to_json()).items() if k != "out"}:
            raise ValueError(f"{out} holds a run with other options ({cfg_path}); use a new --out or delete it")
        resumed = True
    else:
        resumed = False
        atomic_write(cfg_path, cfg.to_json())
    stale = _clean_temps(out)
    if stale:
        log.info("removed %d temp files of an interrupted run", stale)
    ds = open_dataset(cfg.dataset, cfg.fmt, with_points=False)
    keys = ds.keys[:limit] if limit else ds.keys
    units = [(i, k, c) for i, k in enumerate(keys) for c in range(cfg.copies)]
    done_dir = state / "done"
    todo = [u for u in units if not (done_dir / stem_of(cfg.fmt, u[1], u[2])).exists()]
    t0 = time.perf_counter()
    bar = _Progress(len(units), len(units) - len(todo), progress)
    results: list[dict] = []
    try:
        if not todo:
            gen: Iterable[dict] = []
        elif engine == "ray":
            gen = engine_ray(cfg, todo, bar, ray_address, ray_cpus, chunk)
        elif workers is not None and workers <= 1:
            gen = engine_serial(cfg, todo, bar)
        elif engine == "local":
            gen = engine_local(cfg, todo, bar, workers or min(os.cpu_count() or 1, 8), chunk)
        else:
            raise ValueError(f"engine must be 'local' or 'ray', got {engine!r}")
        for r in gen:
            results.append(r)
            if "error" in r:
                log.error("%s failed: %s", r["stem"], r["error"])
                log.debug("%s", r.get("trace", ""))
    finally:
        bar.close()
    wall = time.perf_counter() - t0
    failed = [r for r in results if "error" in r]
    done_now = [r for r in results if "error" not in r and not r.get("skipped")]
    all_done = [u for u in units if (done_dir / stem_of(cfg.fmt, u[1], u[2])).exists()]
    summary: dict[str, Any] = dict(units=len(units), done=len(all_done), written_now=len(done_now),
                                   resumed=resumed, failed=[dict(stem=r["stem"], error=r["error"]) for r in failed],
                                   seconds=wall, images_per_s=len(done_now) / wall if wall > 0 and done_now else 0.0)
    if cfg.fmt == "kitti":
        stems = sorted(stem_of("kitti", k, c) for _, k, c in all_done)
        atomic_write(out / "ImageSets" / "train.txt", "".join(s + "\n" for s in stems))
        errs = [r["yaw_refit_err_max"] for r in done_now if "yaw_refit_err_max" in r]
        if errs:
            summary["yaw_refit_corner_error_m"] = dict(max=max(errs), mean=float(np.mean(errs)))
    elif len(all_done) == len(units):
        summary["json"] = str(omni3d_finish(cfg, units))
    else:
        log.warning("Omni3D JSON not written: %d of %d units are missing; rerun to resume",
                    len(units) - len(all_done), len(units))
    atomic_write(state / "summary.json", json.dumps(summary, indent=1))
    return summary


def run(args: argparse.Namespace) -> int:
    try:
        cfg = make_config(args)
        s = augment(cfg, args.engine, args.workers, args.limit, not args.no_progress, args.ray_address,
                    args.ray_cpus, args.chunk)
    except (FileNotFoundError, ValueError) as e:
        print(f"camrot augment: {e}", file=sys.stderr)
        return 2
    print(f"camrot augment: {s['done']}/{s['units']} images done ({s['written_now']} now, "
          f"{s['images_per_s']:.1f} img/s{', resumed' if s['resumed'] else ''}) -> {cfg.out}")
    if "yaw_refit_corner_error_m" in s:
        e = s["yaw_refit_corner_error_m"]
        print(f"  KITTI labels are yaw-only: re-fit corner error max {e['max']:.3f} m, mean of per-image max "
              f"{e['mean']:.3f} m (full rotations in label_3d/)")
    for f in s["failed"]:
        print(f"  failed {f['stem']}: {f['error']}", file=sys.stderr)
    if s["failed"]:
        print(f"camrot augment: {len(s['failed'])} images failed and were skipped; rerun to retry them",
              file=sys.stderr)
    return 1 if s["failed"] and not s["written_now"] and s["done"] < s["units"] else 0


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("augment", help="write an augmented copy of a KITTI or Omni3D dataset",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("dataset", help="KITTI root (or its training/) or an Omni3D folder / .json")
    p.add_argument("--out", required=True, help="output folder (a rerun with the same options resumes)")
    p.add_argument("--copies", type=int, default=1, help="augmented copies per sample (default 1)")
    p.add_argument("--format", choices=("kitti", "omni3d"))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--preset", choices=sorted(policies.PRESETS),
                   help="paper preset (default: kitti_mvxnet for KITTI, omni3d_sunrgbd for Omni3D)")
    p.add_argument("--yaw", type=float, help="max |yaw| in degrees (overrides the preset)")
    p.add_argument("--pitch", type=float)
    p.add_argument("--roll", type=float)
    p.add_argument("--p", type=float, help="probability that the rotation fires")
    p.add_argument("--mirror", type=float, help="probability of a chirality-safe horizontal mirror")
    p.add_argument("--canvas", choices=("expand", "same", "valid"), default="expand")
    p.add_argument("--max-canvas", type=float, default=3.0, help="canvas bound, x source size; clamped (default 3)")
    p.add_argument("--lidar", choices=("camera", "rig"), default="camera",
                   help="KITTI LiDAR: 'camera' keeps the points and updates Tr_velo_to_cam; 'rig' rotates them")
    p.add_argument("--no-sidecar", action="store_true", help="KITTI: no label_3d/*.json with full rotations")
    p.add_argument("--engine", choices=("local", "ray"), default="local")
    p.add_argument("--workers", type=int, help="local processes (default min(CPUs, 8); 1 = in this process)")
    p.add_argument("--chunk", type=int, default=4, help="images per task (default 4)")
    p.add_argument("--ray-address", help="Ray cluster address (default: start a local Ray)")
    p.add_argument("--ray-cpus", type=int, help="CPUs of the local Ray started by --engine ray")
    p.add_argument("--limit", type=int, help="only the first N samples")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
