"""``camrot augment DATASET --out DIR --copies N``: an augmented copy of a KITTI or Omni3D dataset.

Every (sample, copy) is one unit with its own deterministic transform,
``policy.rng_for(key)`` with ``key = sample_index * 2**20 + copy``, so the output does not depend
on the engine, the number of workers or the order they run in. The rotation fires in every copy
unless ``--p`` is given (offline, an unrotated copy only duplicates its source).

- KITTI (``training/`` layout): ``image_2`` (warped PNG), ``calib``, ``label_2``, ``velodyne``
  (rewritten by :func:`camrot.adapters.kitti.transform_frame`; ``--lidar camera|rig``),
  ``ImageSets/train.txt`` and a ``label_3d/<stem>.json`` sidecar with the full rotations, the
  transform and the corner error of each yaw-only re-fit. Stems: ``<copy:02d><index>``.
- Omni3D (JSON + images): images next to the source ones (``<name>_c<copy:02d><ext>``), records
  through :func:`camrot.adapters.omni3d.transform_record`; ids become ``id * 1000 + copy``;
  the JSON is written once every unit is done, in the source file's own layout.

The output holds only the augmented copies (docs/cli.md says how to merge them with the
originals); DIR must lie outside the dataset. Units run through :mod:`camrot.cli.engine`
(resumable, in-process / process pool / Ray); a failed unit makes the run exit 1, Ctrl-C exits 130
and a rerun resumes.
"""
from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import time
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from .. import policy as policies
from ..adapters.kitti import transform_frame
from ..geometry.canvas import DEFAULT_MAX_CANVAS
from ..io import kitti
from ..io.datasets import kitti_root, omni3d_json, open_dataset
from ..io.files import atomic_write
from ..io.frames import read_rgb
from ..policy import RandomCameraRotation
from ..transform import CameraTransform
from ._args import finite_float, nonnegative_int, positive_float, positive_int, probability
from .engine import ENGINES, Progress, is_done, run_units

log = logging.getLogger("camrot.cli.augment")

STATE = ".camrot-augment"
COPY_BITS = 20
DEFAULT_PRESET = {"kitti": "kitti_mvxnet", "omni3d": "omni3d_sunrgbd"}
#: rotation probability of an offline copy when --p is not given (the presets' p is for online use)
OFFLINE_P = 1.0
#: the copy index of a source frame copied unchanged (--with-originals)
ORIGINAL = -1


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
    with_originals: bool = False
    infos: bool = False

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
    """Output stem of copy ``copy`` of sample ``key`` (``copy = ORIGINAL``: the source frame itself)."""
    if copy == ORIGINAL:
        return key if fmt == "kitti" else f"{key}_orig"
    if fmt == "kitti":
        return f"{copy:02d}{key}" if key.isdigit() else f"{key}_{copy:02d}"
    return f"{key}_c{copy:02d}"


# -- KITTI ------------------------------------------------------------------------------

def kitti_unit(ctx: Context, index: int, key: str, copy: int) -> dict:
    cfg, aug = ctx.cfg, ctx.aug
    root = ctx.ds.root
    f = kitti.load_frame(root, key, with_points=cfg.lidar == "rig")
    params = aug.sample_params(aug.rng_for(unit_key(index, copy)))
    T = aug.build(f.camera, params)
    res = transform_frame(f, T, cfg.lidar)
    velo_src = root / "velodyne" / f"{key}.bin"
    velo_bytes = res.points.tobytes() if res.points is not None else (
        velo_src.read_bytes() if velo_src.exists() else None)
    stem = stem_of("kitti", key, copy)
    out = ctx.out / "training"
    atomic_write(out / "image_2" / f"{stem}.png", encode_image(T.warp_image(f.image), ".png"))
    atomic_write(out / "calib" / f"{stem}.txt", kitti.format_calib(res.calib))
    atomic_write(out / "label_2" / f"{stem}.txt", kitti.format_labels(res.objects))
    if velo_bytes is not None:
        atomic_write(out / "velodyne" / f"{stem}.bin", velo_bytes)
    if cfg.sidecar:
        side = dict(source=key, copy=copy, transform=_params(params, T), lidar=cfg.lidar,
                    rect_to_new_rect=res.rect_motion.tolist(), objects=res.cuboids_rect)
        atomic_write(out / "label_3d" / f"{stem}.json", json.dumps(side, indent=1))
    err = res.yaw_refit_error
    return dict(stem=stem, objects=len(res.cuboids_rect), yaw_refit_err_max=float(err.max()) if len(err) else 0.0,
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


# -- originals (--with-originals) ------------------------------------------------------------------

def kitti_original(ctx: Context, key: str) -> dict:
    """Copy a source frame's files unchanged, under its own stem."""
    root, out = ctx.ds.root, ctx.out / "training"
    img = kitti.image_file(root, key)
    files = [(img, out / "image_2" / img.name), (root / "calib" / f"{key}.txt", out / "calib" / f"{key}.txt")]
    for sub, ext in (("label_2", ".txt"), ("velodyne", ".bin")):
        if (root / sub / f"{key}{ext}").exists():
            files.append((root / sub / f"{key}{ext}", out / sub / f"{key}{ext}"))
    for src, dst in files:
        atomic_write(dst, src.read_bytes())
    return dict(stem=key, original=True)


def omni3d_original(ctx: Context, key: str) -> dict:
    rec = dict(ctx.ds.records[key])
    anns = rec.pop("annotations", [])
    rec.pop("points_path", None)  # the point file is not copied
    atomic_write(ctx.out / rec["file_path"], (ctx.ds.root / rec["file_path"]).read_bytes())
    stem = stem_of("omni3d", key, ORIGINAL)
    atomic_write(ctx.out / STATE / "parts" / f"{stem}.json", json.dumps(dict(image=rec, annotations=anns)))
    return dict(stem=stem, objects=len(anns), original=True)


def _check_omni3d_ids(ds: Any, copies: int) -> None:
    """With the originals in the same JSON, augmented ids (id * 1000 + copy) must not take an original's id."""
    for what, items in (("image", ds.dataset.images), ("annotation", ds.dataset.annotations)):
        ids = {int(x["id"]) for x in items if "id" in x}
        clash = ids & {i * 1000 + c for i in ids for c in range(copies)}
        if clash:
            raise ValueError(f"--with-originals: the augmented {what} ids (id * 1000 + copy) would repeat source "
                             f"ids (e.g. {min(clash)}); merge the JSONs yourself with new ids (docs/cli.md)")


# -- units ----------------------------------------------------------------------------------------

def augment_unit(cfg: Config, index: int, key: str, copy: int) -> dict:
    """One (sample, copy): its transform, its files (atomic); the engine writes its done-marker."""
    ctx = _context(cfg)
    if copy == ORIGINAL:
        return (kitti_original if cfg.fmt == "kitti" else omni3d_original)(ctx, key)
    return (kitti_unit if cfg.fmt == "kitti" else omni3d_unit)(ctx, index, key, copy)


# -- command ----------------------------------------------------------------------------------------

def _inside(a: Path, b: Path) -> bool:
    """a is b or lies inside b (both resolved)."""
    return a == b or b in a.parents


def check_out_dir(dataset: str | Path, source: str | Path, out: str | Path) -> None:
    """Refuse an output folder that is the dataset or lies inside it (it would overwrite or pollute it)."""
    o = Path(out).resolve()
    if o.exists() and not o.is_dir():
        raise ValueError(f"--out {out} is a file, not a folder")
    src = Path(source).resolve()
    for d in {Path(dataset).resolve(), src if src.is_dir() else src.parent}:
        if _inside(o, d):
            raise ValueError(f"--out {out} is the dataset folder {d} or inside it; write the augmented copy "
                             "to a new folder outside the dataset (see docs/cli.md for merging it)")


def make_config(args: argparse.Namespace) -> Config:
    """Validate everything (dataset, output folder, policy) and build the run's config; no file is written."""
    ds = open_dataset(args.dataset, args.format, with_points=False)
    if ds.fmt not in ("kitti", "omni3d"):
        raise ValueError(f"camrot augment writes KITTI or Omni3D datasets; {args.dataset} is {ds.fmt}")
    if not ds.keys:
        raise ValueError(f"{args.dataset}: the {ds.fmt} dataset holds no samples")
    preset = args.preset or DEFAULT_PRESET[ds.fmt]
    pol = policies.preset(preset)
    d = dict(yaw=list(pol.yaw), pitch=list(pol.pitch), roll=list(pol.roll), p=OFFLINE_P, mirror=pol.mirror)
    for k in ("yaw", "pitch", "roll", "p", "mirror"):
        v = getattr(args, k)
        if v is not None:
            d[k] = [-abs(v), abs(v)] if k in ("yaw", "pitch", "roll") else v
    d.update(canvas=args.canvas, max_canvas=args.max_canvas, on_overflow="clamp", free_axis=2)
    src = str(kitti_root(args.dataset) if ds.fmt == "kitti" else omni3d_json(args.dataset))
    check_out_dir(args.dataset, src, args.out)
    if args.infos and ds.fmt != "kitti":
        raise ValueError("--infos writes an mmdet3d KITTI info pkl; this dataset is Omni3D (its JSON is the index)")
    if args.with_originals and ds.fmt == "omni3d":
        _check_omni3d_ids(ds, args.copies)
    cfg = Config(os.path.abspath(src), ds.fmt, os.path.abspath(args.out), args.copies, args.seed, d, args.lidar,
                 not args.no_sidecar, args.with_originals, args.infos)
    cfg.make_policy()  # a bad policy is refused here, before the output folder is touched
    return cfg


def _clean_temps(out: Path) -> int:
    n = 0
    for p in out.rglob(".*.tmp"):
        p.unlink(missing_ok=True)
        n += 1
    return n


def _start_run(cfg: Config) -> bool:
    """Write the run's config, or check it against the one in the folder; True if this resumes a run."""
    cfg_path = Path(cfg.out) / STATE / "config.json"
    if cfg_path.exists():
        old = json.loads(cfg_path.read_text())
        old.pop("out", None)
        if old != {k: v for k, v in json.loads(cfg.to_json()).items() if k != "out"}:
            raise ValueError(f"{cfg.out} holds a run with other options ({cfg_path}); use a new --out or delete it")
        return True
    atomic_write(cfg_path, cfg.to_json())
    return False


def augment(cfg: Config, engine: str = "local", workers: int | None = None, limit: int | None = None,
            progress: bool = True, ray_address: str | None = None, ray_cpus: int | None = None,
            chunk: int = 4) -> dict:
    """Run (or resume) an augmentation; returns the summary dict.

    Ctrl-C stops handing out work, lets the units in flight finish, writes the summary and
    re-raises KeyboardInterrupt; a rerun of the same command resumes.
    """
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    for name, v, lo in (("chunk", chunk, 1), ("workers", workers, 1), ("limit", limit, 1), ("ray_cpus", ray_cpus, 1)):
        if v is not None and v < lo:
            raise ValueError(f"{name} must be >= {lo}, got {v}")
    cfg.make_policy()
    out = Path(cfg.out)
    state = out / STATE
    ds = open_dataset(cfg.dataset, cfg.fmt, with_points=False)
    keys = ds.keys[:limit] if limit else ds.keys
    resumed = _start_run(cfg)
    stale = _clean_temps(out)
    if stale:
        log.info("removed %d temp files of an interrupted run", stale)
    copies = ([ORIGINAL] if cfg.with_originals else []) + list(range(cfg.copies))
    units = [(stem_of(cfg.fmt, k, c), (i, k, c)) for i, k in enumerate(keys) for c in copies]
    done_dir = state / "done"
    n_done0 = sum(is_done(done_dir, name) for name, _ in units)
    t0 = time.perf_counter()
    bar = Progress(len(units), n_done0, progress, "augment", "img")
    results: list[dict] = []
    interrupted = False
    try:
        for r in run_units(partial(augment_unit, cfg), units, done_dir, engine=engine, workers=workers,
                           chunk=chunk, progress=bar, ray_address=ray_address, ray_cpus=ray_cpus):
            results.append(r)
            if "error" in r:
                log.error("%s failed: %s", r["name"], r["error"])
                log.debug("%s", r.get("trace", ""))
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.close()
    wall = time.perf_counter() - t0
    failed = [r for r in results if "error" in r]
    done_now = [r for r in results if "error" not in r and not r.get("skipped") and not r.get("original")]
    all_done = [(name, u) for name, u in units if is_done(done_dir, name)]
    summary: dict[str, Any] = dict(units=len(units), done=len(all_done), written_now=len(done_now),
                                   resumed=resumed, interrupted=interrupted,
                                   failed=[dict(stem=r["name"], error=r["error"]) for r in failed],
                                   seconds=wall, images_per_s=len(done_now) / wall if wall > 0 and done_now else 0.0)
    if cfg.fmt == "kitti":
        stems = sorted(name for name, _ in all_done)
        atomic_write(out / "ImageSets" / "train.txt", "".join(s + "\n" for s in stems))
        errs = [r["yaw_refit_err_max"] for r in done_now if "yaw_refit_err_max" in r]
        if errs:
            summary["yaw_refit_corner_error_m"] = dict(max=max(errs), mean=float(np.mean(errs)))
        if cfg.infos and len(all_done) == len(units) and not interrupted:
            from ..io.kitti_mmdet3d import convert
            convert(out / "training", out / "kitti_infos_train.pkl", indices=stems)
            summary["infos"] = str(out / "kitti_infos_train.pkl")
    elif len(all_done) == len(units):
        summary["json"] = str(omni3d_finish(cfg, [u for _, u in units]))
    elif not interrupted:
        log.warning("Omni3D JSON not written: %d of %d units are missing; rerun to resume",
                    len(units) - len(all_done), len(units))
    atomic_write(state / "summary.json", json.dumps(summary, indent=1))
    if interrupted:
        raise KeyboardInterrupt(summary)
    return summary


def run(args: argparse.Namespace) -> int:
    try:
        cfg = make_config(args)
        s = augment(cfg, args.engine, args.workers, args.limit, not args.no_progress, args.ray_address,
                    args.ray_cpus, args.chunk)
    except (FileNotFoundError, NotADirectoryError, ValueError) as e:
        print(f"camrot augment: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as e:
        s = e.args[0] if e.args and isinstance(e.args[0], dict) else None
        done = f"{s['done']}/{s['units']} images done; " if s else ""
        print(f"\ncamrot augment: interrupted ({done}finished files are kept); rerun the same command to resume",
              file=sys.stderr)
        return 130
    print(f"camrot augment: {s['done']}/{s['units']} images done ({s['written_now']} now, "
          f"{s['images_per_s']:.1f} img/s{', resumed' if s['resumed'] else ''}) -> {cfg.out}")
    if "yaw_refit_corner_error_m" in s:
        e = s["yaw_refit_corner_error_m"]
        print(f"  KITTI labels are yaw-only: re-fit corner error max {e['max']:.3f} m, mean of per-image max "
              f"{e['mean']:.3f} m (full rotations in label_3d/)")
    for f in s["failed"]:
        print(f"  failed {f['stem']}: {f['error']}", file=sys.stderr)
    if s["failed"]:
        names = ", ".join(f["stem"] for f in s["failed"][:10]) + (" ..." if len(s["failed"]) > 10 else "")
        print(f"camrot augment: FAILED: {len(s['failed'])} of {s['units']} images failed ({names}); "
              "fix them and rerun the same command to retry them", file=sys.stderr)
        return 1
    return 0


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("augment", help="write an augmented copy of a KITTI or Omni3D dataset",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("dataset", help="KITTI root (or its training/) or an Omni3D folder / .json")
    p.add_argument("--out", required=True, help="output folder, outside the dataset (a rerun with the same "
                   "options resumes)")
    p.add_argument("--copies", type=positive_int, default=1, help="augmented copies per sample (default 1)")
    p.add_argument("--format", choices=("kitti", "omni3d"))
    p.add_argument("--seed", type=nonnegative_int, default=0)
    p.add_argument("--preset", choices=sorted(policies.PRESETS),
                   help="paper preset for the angle ranges and the mirror probability (default: kitti_mvxnet for "
                   "KITTI, omni3d_sunrgbd for Omni3D)")
    p.add_argument("--yaw", type=finite_float, help="max |yaw| in degrees (overrides the preset)")
    p.add_argument("--pitch", type=finite_float)
    p.add_argument("--roll", type=finite_float)
    p.add_argument("--p", type=probability, help=f"probability that the rotation fires (default {OFFLINE_P:g}: "
                   "offline, an unrotated copy only duplicates the original)")
    p.add_argument("--mirror", type=probability, help="probability of a chirality-safe horizontal mirror")
    p.add_argument("--canvas", choices=("expand", "same", "valid"), default="expand")
    p.add_argument("--max-canvas", type=positive_float, default=DEFAULT_MAX_CANVAS,
                   help=f"canvas bound: each side <= this x the source's longer side; clamped "
                   f"(default {DEFAULT_MAX_CANVAS:g})")
    p.add_argument("--lidar", choices=("camera", "rig"), default="camera",
                   help="KITTI LiDAR: 'camera' keeps the points and updates Tr_velo_to_cam; 'rig' rotates them")
    p.add_argument("--no-sidecar", action="store_true", help="KITTI: no label_3d/*.json with full rotations")
    p.add_argument("--with-originals", action="store_true",
                   help="also copy every source frame unchanged into the output (KITTI: its own stem; Omni3D: its "
                   "record and image in the same JSON), so the output is a complete training set")
    p.add_argument("--infos", action="store_true",
                   help="KITTI: also write DIR/kitti_infos_train.pkl (mmdet3d 1.x infos of every frame written)")
    p.add_argument("--engine", choices=ENGINES, default="local")
    p.add_argument("--workers", type=positive_int, help="local processes (default min(CPUs, 8); 1 = in this process)")
    p.add_argument("--chunk", type=positive_int, default=4, help="images per task (default 4)")
    p.add_argument("--ray-address", help="Ray cluster address (default: start a local Ray)")
    p.add_argument("--ray-cpus", type=positive_int, help="CPUs of the local Ray started by --engine ray")
    p.add_argument("--limit", type=positive_int, help="only the first N samples")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
