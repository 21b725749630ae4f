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
originals). DIR must be new, empty or an earlier run's, must neither lie inside the dataset nor
contain it, and every write stays inside it; one run holds it at a time (a lock). Units run
through :mod:`camrot.cli.engine` (resumable, in-process / process pool / Ray); each done marker
lists its files' sizes and checksums, and a rerun redoes a unit whose files are gone or changed.
A failed unit makes the run exit 1, Ctrl-C exits 130 and a rerun resumes. ``--shard I/N`` runs a
share of the units (then ``--merge``); DATASET and DIR may be ``s3://`` / ``gs://`` URLs
(:mod:`camrot.io.storage`); ``--output-format webdataset`` writes tar shards (:mod:`camrot.io.wds`).
"""
from __future__ import annotations

import argparse
import hashlib
import json
import logging
import os
import shutil
import sys
import tempfile
import time
from dataclasses import MISSING, dataclass, fields, replace
from functools import partial
from pathlib import Path, PurePosixPath
from typing import Any, Iterator

import cv2
import numpy as np

from .. import policy as policies
from ..adapters.kitti import transform_frame
from ..geometry.canvas import DEFAULT_MAX_CANVAS
from ..io import kitti
from ..io.datasets import detect_format, kitti_root, omni3d_json, open_dataset
from ..io.frames import read_rgb
from ..io.storage import Store, cache_dir, contained_relpath, file_digest, is_url, local_input
from ..policy import RandomCameraRotation
from ..transform import CameraTransform
from ._args import finite_float, nonnegative_int, positive_float, positive_int, probability
from .engine import ENGINES, Progress, parse_runtime_env, run_units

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


def shard_of(index: int, copy: int, n: int) -> int:
    """The shard (0..n-1) of unit (index, copy) under ``--shard i/n``: a hash of its unit_key, so that every
    shard gets about 1/n of the units whatever the copy count (a plain ``key % n`` would split by copy)."""
    h = hashlib.sha256(str(unit_key(index, copy)).encode()).digest()
    return int.from_bytes(h[:8], "big") % n


def parse_shard(text: str) -> tuple[int, int]:
    """``"i/N"`` -> (i, N) with 0 <= i < N (argparse type of ``--shard``)."""
    try:
        i, n = (int(x) for x in text.split("/"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--shard must be i/N (e.g. 0/4), got {text!r}") from None
    if n < 1 or not 0 <= i < n:
        raise argparse.ArgumentTypeError(f"--shard i/N needs N >= 1 and 0 <= i < N, got {text!r}")
    return i, n


# -- config and context ---------------------------------------------------------------

@dataclass(frozen=True)
class Config:
    """Everything that decides a run's outputs (a rerun into the same --out must match it; ``out`` aside)."""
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
    limit: int | None = None
    #: "native" (the dataset's own layout) or "webdataset" (tar shards)
    output: str = "native"
    #: the dataset entry (KITTI split folder or Omni3D JSON) inside ``dataset`` when that is a URL
    entry: str = ""

    def to_json(self) -> str:
        return json.dumps(self.__dict__, sort_keys=True, indent=1)

    def make_policy(self) -> RandomCameraRotation:
        return RandomCameraRotation(**self.policy, seed=self.seed)

    def source(self) -> str:
        """The local path of the dataset entry (a URL's objects are copied to a local cache once)."""
        root = local_input(self.dataset)
        return os.path.join(root, self.entry) if self.entry else root


CONFIG_DEFAULTS = {f.name: f.default for f in fields(Config) if f.default is not MISSING}


class Context:
    """Per-process state: the opened dataset, the policy and the output store."""

    def __init__(self, cfg: Config) -> None:
        self.cfg = cfg
        self.ds = open_dataset(cfg.source(), cfg.fmt, with_points=False)
        self.aug = cfg.make_policy()
        self.store = Store(cfg.out)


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


class UnitFiles:
    """The files of one unit: written through the store (native) or kept for its WebDataset sample, and
    recorded (size, sha256) for its done marker."""

    def __init__(self, ctx: Context, stem: str) -> None:
        self.ctx, self.stem = ctx, stem
        self.files: dict[str, list] = {}
        self.sample: dict[str, bytes] = {}

    def put(self, rel: str, data: bytes | str, entry: str | None = None) -> None:
        """Write ``rel`` (native output), or, for --format webdataset, keep it as the sample's ``entry``."""
        b = data.encode() if isinstance(data, str) else data
        if self.ctx.cfg.output == "webdataset" and entry is not None:
            self.sample[entry] = b
            return
        self.ctx.store.write(rel, b)
        self.files[rel] = file_digest(b)

    def finish(self, result: dict) -> dict:
        """Write the WebDataset sample (one file per entry under the run's state) and add ``files``."""
        for entry, b in sorted(self.sample.items()):
            rel = f"{STATE}/wds/{self.stem}.{entry}"
            self.ctx.store.write(rel, b)
            self.files[rel] = file_digest(b)
        result["files"] = self.files
        return result


# -- KITTI ------------------------------------------------------------------------------

def kitti_unit(ctx: Context, index: int, key: str, copy: int) -> dict:
    cfg, aug = ctx.cfg, ctx.aug
    root = ctx.ds.root
    f = kitti.load_frame(root, key, with_points=cfg.lidar == "rig")
    params = aug.sample_params(aug.rng_for(unit_key(index, copy)))
    T = aug.build(f.camera, params)
    res = transform_frame(f, T, cfg.lidar)
    velo_src = root / "velodyne" / f"{key}.bin"
    if res.points is not None:
        velo_bytes: bytes | None = res.points.tobytes()
    elif velo_src.exists():
        kitti.read_velodyne(velo_src)  # refuse a truncated or garbage file instead of copying it
        velo_bytes = velo_src.read_bytes()
    else:
        velo_bytes = None
    stem = stem_of("kitti", key, copy)
    out = UnitFiles(ctx, stem)
    out.put(f"training/image_2/{stem}.png", encode_image(T.warp_image(f.image), ".png"), "png")
    out.put(f"training/calib/{stem}.txt", kitti.format_calib(res.calib), "calib.txt")
    out.put(f"training/label_2/{stem}.txt", kitti.format_labels(res.objects), "label_2.txt")
    if velo_bytes is not None:
        out.put(f"training/velodyne/{stem}.bin", velo_bytes, "velodyne.bin")
    side = dict(source=key, copy=copy, transform=_params(params, T), lidar=cfg.lidar,
                rect_to_new_rect=res.rect_motion.tolist(), objects=res.cuboids_rect)
    if cfg.output == "webdataset":
        out.put("", json.dumps(dict(calib=kitti.format_calib(res.calib), label_2=kitti.format_labels(res.objects),
                                    label_3d=side)), "json")
    elif cfg.sidecar:
        out.put(f"training/label_3d/{stem}.json", json.dumps(side, indent=1))
    err = res.yaw_refit_error
    return out.finish(dict(stem=stem, objects=len(res.cuboids_rect),
                           yaw_refit_err_max=float(err.max()) if len(err) else 0.0,
                           canvas=[T.dst.width, T.dst.height], fired=params.fired, mirrored=params.mirrored))


def _params(p: RandomCameraRotation.Params, T: CameraTransform) -> dict:
    return dict(fired=p.fired, yaw=p.yaw, pitch=p.pitch, roll=p.roll, mirrored=p.mirrored, R=T.R.tolist(),
                K=T.dst.K.tolist(), width=T.dst.width, height=T.dst.height)


# -- Omni3D -----------------------------------------------------------------------------------

def image_ext(file_path: str) -> str:
    return (PurePosixPath(str(file_path)).suffix or ".png").lower()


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
    assert res.image is not None   # an image went in
    new = res.record
    p = PurePosixPath(str(rec["file_path"]).replace("\\", "/"))
    stem = stem_of("omni3d", key, copy)
    # inside --out whatever the source path (../x.jpg -> _up/x_c00.jpg, /abs/x.jpg -> _abs/abs/x_c00.jpg)
    new_path = contained_relpath((p.parent / f"{p.stem}_c{copy:02d}{p.suffix}").as_posix())
    new["file_path"] = new_path
    new["id"] = int(rec["id"]) * 1000 + copy
    new.pop("points_path", None)  # the point file is not transformed
    anns = new.pop("annotations", [])
    for a in anns:
        if "id" in a:
            a["id"] = int(a["id"]) * 1000 + copy
        a["image_id"] = new["id"]
    new["camrot"] = _params(params, T)
    out = UnitFiles(ctx, stem)
    out.put(new_path, encode_image(res.image, p.suffix or ".png"), image_ext(new_path).lstrip("."))
    part = json.dumps(dict(image=new, annotations=anns))
    out.put(f"{STATE}/parts/{stem}.json", part, "json" if ctx.cfg.output == "webdataset" else None)
    return out.finish(dict(stem=stem, objects=len(anns), canvas=[T.dst.width, T.dst.height], fired=params.fired,
                           mirrored=params.mirrored, left=int(sum(1 for a in anns if a.get("in_canvas") is False))))


def omni3d_finish(cfg: Config, units: list[tuple[int, str, int]]) -> str:
    """Write the Omni3D JSON of every unit's part, in unit order, in the source file's layout.

    Streamed: the source's other top-level entries are written as they are, and the images and the
    annotations one part at a time, so the driver never holds all the records (one pass over the
    part files; the annotations' text waits in a temp file). Byte-identical to ``write_omni3d`` of the
    assembled dict (benchmarks/bench_omni3d_json.py measures both).
    """
    from ..io.omni3d import read_omni3d

    src = read_omni3d(omni3d_json(cfg.source()))
    store = Store(cfg.out)
    data = dict(src.data)
    info = data.get("info")
    if isinstance(info, dict):
        data["info"] = dict(info, camrot_augment=dict(copies=cfg.copies, seed=cfg.seed, policy=cfg.policy))
    parts = [f"{STATE}/parts/{stem_of('omni3d', key, copy)}.json" for _, key, copy in units]
    name = Path(str(src.path)).name
    chunks = omni3d_json_chunks(data, src.layout, lambda: (json.loads(store.read(p)) for p in parts))
    if store.remote:
        with store.open_remote(name) as f:
            for c in chunks:
                f.write(c.encode("utf-8"))
    else:
        path = store.path(name)
        tmp = Path(path).with_name(f".{name}.{os.getpid()}.tmp")
        try:
            with open(tmp, "w", encoding="utf-8") as f:
                for c in chunks:
                    f.write(c)
            os.replace(tmp, path)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
    return store.path(name)


def omni3d_json_chunks(data: dict, layout: Any, parts: Any) -> Iterator[str]:
    """The text of ``layout.dumps(data)`` with ``data['images']`` and ``data['annotations']`` replaced by the
    parts' images and annotations, yielded piece by piece (``parts()`` gives a fresh iterator of part dicts).

    Follows ``json.dumps``'s own layout rules (indent, separators, trailing newline) so the text equals
    the one-shot dump; the check in tests/test_augment_shards.py compares the two.
    """
    from ..io.omni3d import _check_finite

    indent, (item_sep, key_sep) = layout.indent, layout.separators
    asc = layout.ensure_ascii
    if isinstance(indent, int):
        indent = " " * indent

    def dumps(obj: Any, level: int, where: str) -> str:
        try:  # NaN / inf refused as write_omni3d does (json's own check, then camrot's message naming the key)
            s = json.dumps(obj, indent=layout.indent, separators=layout.separators, ensure_ascii=asc,
                           allow_nan=False)
        except ValueError:
            _check_finite(obj, at=where)
            raise
        if indent is not None and level:
            s = s.replace("\n", "\n" + indent * level)
        return s

    nl1 = "" if indent is None else "\n" + indent
    nl2 = "" if indent is None else "\n" + indent * 2
    nl0 = "" if indent is None else "\n"
    if not data:
        yield layout.dumps({})
        return
    keys = list(data)
    # one pass over the parts when the images come first: the annotations' text is spooled to a temp file
    spool = tempfile.TemporaryFile("w+", encoding="utf-8") if (
        "images" in keys and "annotations" in keys and keys.index("images") < keys.index("annotations")) else None
    n_spooled = 0
    try:
        yield "{"
        for i, k in enumerate(keys):
            yield (item_sep if i else "") + nl1 + json.dumps(k, ensure_ascii=asc) + key_sep
            if k not in ("images", "annotations"):
                yield dumps(data[k], 1, f".{k}")
                continue
            n = 0
            if k == "annotations" and spool is not None:
                spool.seek(0)
                for block in iter(lambda: spool.read(1 << 20), ""):
                    yield block
                n = n_spooled
            else:
                for part in parts():
                    items = [part["image"]] if k == "images" else part["annotations"]
                    for x in items:
                        yield ("[" if n == 0 else item_sep) + nl2 + dumps(x, 2, f".{k}[{n}]")
                        n += 1
                    if k == "images" and spool is not None:
                        for a in part["annotations"]:
                            spool.write(("[" if n_spooled == 0 else item_sep) + nl2
                                        + dumps(a, 2, f".annotations[{n_spooled}]"))
                            n_spooled += 1
            yield "[]" if n == 0 else nl1 + "]"
        yield nl0 + "}" + ("\n" if layout.trailing_newline else "")
    finally:
        if spool is not None:
            spool.close()


# -- originals (--with-originals) ------------------------------------------------------------------

def kitti_original(ctx: Context, key: str) -> dict:
    """Copy a source frame's files unchanged, under its own stem."""
    root = ctx.ds.root
    img = kitti.image_file(root, key)
    out = UnitFiles(ctx, key)
    out.put(f"training/image_2/{img.name}", img.read_bytes(), img.suffix.lstrip(".").lower())
    out.put(f"training/calib/{key}.txt", (root / "calib" / f"{key}.txt").read_bytes(), "calib.txt")
    if (root / "label_2" / f"{key}.txt").exists():
        out.put(f"training/label_2/{key}.txt", (root / "label_2" / f"{key}.txt").read_bytes(), "label_2.txt")
    if (root / "velodyne" / f"{key}.bin").exists():
        kitti.read_velodyne(root / "velodyne" / f"{key}.bin")
        out.put(f"training/velodyne/{key}.bin", (root / "velodyne" / f"{key}.bin").read_bytes(), "velodyne.bin")
    if ctx.cfg.output == "webdataset":
        lab = root / "label_2" / f"{key}.txt"
        out.put("", json.dumps(dict(calib=(root / "calib" / f"{key}.txt").read_text(),
                                    label_2=lab.read_text() if lab.exists() else "")), "json")
    return out.finish(dict(stem=key, original=True))


def omni3d_original(ctx: Context, key: str) -> dict:
    rec = dict(ctx.ds.records[key])
    anns = rec.pop("annotations", [])
    rec.pop("points_path", None)  # the point file is not copied
    src = ctx.ds.root / rec["file_path"]
    read_rgb(src)  # a truncated or foreign image is a failed unit, not a copied one
    rec["file_path"] = contained_relpath(str(rec["file_path"]))
    stem = stem_of("omni3d", key, ORIGINAL)
    out = UnitFiles(ctx, stem)
    out.put(rec["file_path"], src.read_bytes(), image_ext(rec["file_path"]).lstrip("."))
    out.put(f"{STATE}/parts/{stem}.json", json.dumps(dict(image=rec, annotations=anns)),
            "json" if ctx.cfg.output == "webdataset" else None)
    return out.finish(dict(stem=stem, objects=len(anns), original=True))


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
    """One (sample, copy): its transform, its files (atomic or whole objects); then its done marker.

    The result lists every file written with its size and sha256 (``files``); the engine writes it as
    the done marker after the files. On object storage the engine's marker folder is local, so the
    unit puts its marker object itself, last.
    """
    ctx = _context(cfg)
    if copy == ORIGINAL:
        res = (kitti_original if cfg.fmt == "kitti" else omni3d_original)(ctx, key)
    else:
        res = (kitti_unit if cfg.fmt == "kitti" else omni3d_unit)(ctx, index, key, copy)
    if ctx.store.remote:
        name = stem_of(cfg.fmt, key, copy)
        ctx.store.write(f"{STATE}/done/{name}", json.dumps(dict(res, name=name)))
    return res


# -- output folder checks --------------------------------------------------------------------------

def _inside(a: Path, b: Path) -> bool:
    """a is b or lies inside b (both resolved)."""
    return a == b or b in a.parents


def _url_inside(a: str, b: str) -> bool:
    a, b = a.rstrip("/"), b.rstrip("/")
    return a == b or a.startswith(b + "/")


def check_out_dir(dataset: str | Path, source: str | Path, out: str | Path) -> None:
    """Refuse an output that could overwrite data camrot does not own.

    ``out`` must not be the dataset (``dataset`` as given, or its ``source`` folder: the KITTI split or the
    Omni3D JSON's folder), lie inside it, or contain it; and it must be new, empty, or hold a camrot
    augment run (its ``.camrot-augment/`` folder).
    """
    if is_url(out) or is_url(dataset):
        if is_url(out) and is_url(dataset) and (_url_inside(str(out), str(dataset))
                                                or _url_inside(str(dataset), str(out))):
            raise ValueError(f"--out {out} is the dataset {dataset}, inside it or contains it; write the "
                             "augmented copy to a new prefix")
        if is_url(out):
            st = Store(out)
            if not st.is_empty() and not st.exists(f"{STATE}/config.json"):
                raise ValueError(f"--out {out} holds objects but no camrot augment run ({STATE}/config.json): "
                                 "--out must be a new (or empty) prefix or an earlier run's")
            return
    o = Path(out).resolve()
    if o.exists() and not o.is_dir():
        raise ValueError(f"--out {out} is a file, not a folder")
    if not is_url(dataset):
        src = Path(source).resolve()
        folders = sorted({Path(dataset).resolve(), src if src.is_dir() else src.parent})
        for d in folders:
            if _inside(o, d):
                raise ValueError(f"--out {out} is the dataset folder {d} or inside it; write the augmented copy "
                                 "to a new folder outside the dataset (see docs/cli.md for merging it)")
        for d in folders:
            if _inside(d, o):
                raise ValueError(f"--out {out} contains the dataset folder {d}; write the augmented copy to a "
                                 "new folder outside the dataset (see docs/cli.md for merging it)")
    if o.is_dir() and any(o.iterdir()) and not (o / STATE).is_dir():
        raise ValueError(f"--out {out} is an existing folder that does not hold a camrot augment run (no {STATE}/); "
                         "--out must be a new (or empty) folder, or the folder of an earlier run to resume it")


def _omni3d_shape_error(path: Path) -> str | None:
    """What is wrong with the top-level shape of an Omni3D JSON (None if nothing is)."""
    from ..io.omni3d import read_omni3d

    data = read_omni3d(path, verify_layout=False).data
    for k in ("images", "annotations"):
        v = data.get(k)
        if not isinstance(v, list):
            return f"{path}: '{k}' must be a list of records, got {type(v).__name__}"
        bad = next((i for i, x in enumerate(v) if not isinstance(x, dict)), None)
        if bad is not None:
            return f"{path}: '{k}'[{bad}] must be a record (a JSON object), got {type(v[bad]).__name__}"
        missing = next((i for i, x in enumerate(v) if "id" not in x), None) if k == "images" else None
        if missing is not None:
            return f"{path}: '{k}'[{missing}] has no 'id'"
    return None


def _open_source(path: str, fmt: str | None) -> Any:
    """open_dataset, with an Omni3D JSON of the wrong shape (e.g. ``images`` a dict) reported in one line."""
    try:
        return open_dataset(path, fmt, with_points=False)
    except (TypeError, KeyError, AttributeError, IndexError):
        if (fmt or detect_format(path)) == "omni3d":
            msg = _omni3d_shape_error(omni3d_json(path))
            if msg:
                raise ValueError(msg) from None
        raise


def make_config(args: argparse.Namespace) -> Config:
    """Validate everything (dataset, output folder, policy) and build the run's config; no file is written."""
    output = getattr(args, "output_format", None) or "native"
    fmt = args.format
    if fmt == "webdataset":  # `--format webdataset` (the input format is then detected)
        if output == "native" and getattr(args, "output_format", None) == "native":
            raise ValueError("--format webdataset contradicts --output-format native")
        output, fmt = "webdataset", None
    local = local_input(args.dataset)  # a URL's objects are copied to a local cache once
    ds = _open_source(local, fmt)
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
    src = str(kitti_root(local) if ds.fmt == "kitti" else omni3d_json(local))
    check_out_dir(args.dataset, src, args.out)
    if args.infos and ds.fmt != "kitti":
        raise ValueError("--infos writes an mmdet3d KITTI info pkl; this dataset is Omni3D (its JSON is the index)")
    if args.infos and (is_url(args.out) or output != "native"):
        raise ValueError("--infos needs a local --out in the KITTI layout (not an object-storage URL or "
                         "--format webdataset)")
    if args.with_originals and ds.fmt == "omni3d":
        _check_omni3d_ids(ds, args.copies)
    if is_url(args.dataset):
        dataset, entry = str(args.dataset).rstrip("/"), os.path.relpath(src, local).replace(os.sep, "/")
        entry = "" if entry == "." else entry
    else:
        dataset, entry = os.path.abspath(src), ""
    out = str(args.out).rstrip("/") if is_url(args.out) else os.path.abspath(args.out)
    cfg = Config(dataset, ds.fmt, out, args.copies, args.seed, d, args.lidar, not args.no_sidecar,
                 args.with_originals, args.infos, args.limit, output, entry)
    cfg.make_policy()  # a bad policy is refused here, before the output folder is touched
    return cfg


# -- run state: config, lock, verified markers ---------------------------------------------------

def _clean_temps(out: Path) -> int:
    n = 0
    for p in out.rglob(".*.tmp"):
        p.unlink(missing_ok=True)
        n += 1
    return n


def _comparable(d: dict) -> dict:
    full = {**CONFIG_DEFAULTS, **d}
    full.pop("out", None)
    return full


def _start_run(cfg: Config, store: Store | None = None) -> bool:
    """Write the run's config, or check it against the one in the folder; True if this resumes a run.

    Every option that changes an output is in the config (``--limit`` and ``--format`` included), so a
    different run into the same --out is refused, never taken for a resume.
    """
    store = store or Store(cfg.out)
    rel = f"{STATE}/config.json"
    if store.exists(rel):
        old = json.loads(store.read(rel))
        if _comparable(old) != _comparable(json.loads(cfg.to_json())):
            diff = sorted(k for k in {**_comparable(old), **_comparable(json.loads(cfg.to_json()))}
                          if _comparable(old).get(k) != _comparable(json.loads(cfg.to_json())).get(k))
            raise ValueError(f"{cfg.out} holds a run with other options ({', '.join(diff)} differ; "
                             f"{store.path(rel)}); use a new --out or delete it")
        return True
    store.write(rel, cfg.to_json())
    return False


class RunLock:
    """Refuse a second concurrent run into one --out (a ``filelock`` in ``.camrot-augment/``).

    A whole run holds ``run.lock``; shard i of N holds ``shard-i-of-N.lock`` (shards run side by side)
    and checks that no whole run holds ``run.lock``, and a whole run checks every shard lock, so a
    whole run and a shard never overlap. The second run refuses at once (it does not wait). For an
    object-storage --out the lock lives in the local cache folder: it guards this machine only.
    """

    def __init__(self, cfg: Config, shard: tuple[int, int] | None) -> None:
        from filelock import FileLock

        if is_url(cfg.out):
            d = cache_dir().parent / "locks" / hashlib.sha256(cfg.out.encode()).hexdigest()[:16]
        else:
            d = Path(cfg.out) / STATE
        d.mkdir(parents=True, exist_ok=True)
        self.dir, self.shard, self.out = d, shard, cfg.out
        name = "run.lock" if shard is None else f"shard-{shard[0]}-of-{shard[1]}.lock"
        self.lock = FileLock(str(d / name), timeout=0)
        self._FileLock = FileLock

    def _busy(self, path: Path) -> bool:
        from filelock import Timeout

        other = self._FileLock(str(path), timeout=0)
        try:
            other.acquire()
        except Timeout:
            return True
        other.release()
        return False

    def __enter__(self) -> "RunLock":
        from filelock import Timeout

        what = "a camrot augment run" if self.shard is None else f"shard {self.shard[0]}/{self.shard[1]}"
        try:
            self.lock.acquire()
        except Timeout:
            raise ValueError(f"--out {self.out}: another camrot augment process is writing {what} into it "
                             f"(it holds {self.lock.lock_file}); wait for it to finish") from None
        others = [self.dir / "run.lock"] if self.shard is not None else sorted(self.dir.glob("shard-*.lock"))
        for p in others:
            if self._busy(p):
                self.lock.release()
                raise ValueError(f"--out {self.out}: another camrot augment process is writing into it "
                                 f"(it holds {p}); wait for it to finish")
        return self

    def __exit__(self, *exc: Any) -> None:
        self.lock.release()


def verify_done(store: Store, names: set[str]) -> tuple[set[str], list[str]]:
    """The done units whose files are all intact, and the names of those that are not (their markers removed).

    A marker lists each file with its size and sha256 (local --out: both are checked; object storage,
    where objects are written whole: the size). A marker without that list (an older run) or with a
    missing or changed file is removed, so that the unit is redone.
    """
    ok, redo = set(), []
    sizes = store.sizes() if store.remote else None  # one listing instead of a request per object
    for name in store.listdir(f"{STATE}/done"):
        if name not in names:
            continue
        rel = f"{STATE}/done/{name}"
        try:
            files = json.loads(store.read(rel)).get("files")
        except (ValueError, OSError):
            files = None
        if isinstance(files, dict) and all(_intact(store, f, d, sizes) for f, d in files.items()):
            ok.add(name)
        else:
            store.remove(rel)
            redo.append(name)
    return ok, redo


def _intact(store: Store, rel: str, digest: list, sizes: dict[str, int] | None) -> bool:
    size, sha = digest
    try:
        if sizes is not None:
            return sizes.get(rel) == size
        p = store.path(rel)
        if os.path.getsize(p) != size:
            return False
        h = hashlib.sha256()
        with open(p, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
        return h.hexdigest() == sha
    except (FileNotFoundError, ValueError):
        return False


def plan_units(cfg: Config, keys: list[str]) -> list[tuple[str, tuple[int, str, int]]]:
    """Every (name, (index, key, copy)) of the run, in output order."""
    copies = ([ORIGINAL] if cfg.with_originals else []) + list(range(cfg.copies))
    return [(stem_of(cfg.fmt, k, c), (i, k, c)) for i, k in enumerate(keys) for c in copies]


# -- the run ----------------------------------------------------------------------------------------

def augment(cfg: Config, engine: str = "local", workers: int | None = None, limit: int | None = None,
            progress: bool = True, ray_address: str | None = None, ray_cpus: int | None = None,
            chunk: int = 4, shard: tuple[int, int] | None = None, merge: bool = False,
            ray_runtime_env: dict | None = None) -> dict:
    """Run (or resume) an augmentation; returns the summary dict.

    ``shard=(i, n)`` runs only the units of shard i (see :func:`shard_of`) and writes no dataset-level
    file; ``merge=True`` runs nothing and writes the dataset-level files (``ImageSets/train.txt``, the
    Omni3D JSON, the WebDataset shards) once every unit is done, refusing if one is not.
    Ctrl-C stops handing out work, lets the units in flight finish, writes the summary and
    re-raises KeyboardInterrupt; a rerun of the same command resumes.
    """
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    for name, v, lo in (("chunk", chunk, 1), ("workers", workers, 1), ("limit", limit, 1), ("ray_cpus", ray_cpus, 1)):
        if v is not None and v < lo:
            raise ValueError(f"{name} must be >= {lo}, got {v}")
    if shard is not None and merge:
        raise ValueError("--merge writes the whole run's files: give it without --shard")
    if limit is not None and limit != cfg.limit:
        cfg = replace(cfg, limit=limit)
    cfg.make_policy()
    store = Store(cfg.out)
    with RunLock(cfg, shard):
        return _augment_locked(cfg, store, engine, workers, progress, chunk, shard, merge,
                               dict(ray_address=ray_address, ray_cpus=ray_cpus, ray_runtime_env=ray_runtime_env))


def _augment_locked(cfg: Config, store: Store, engine: str, workers: int | None, progress: bool, chunk: int,
                    shard: tuple[int, int] | None, merge: bool, ray: dict) -> dict:
    ds = open_dataset(cfg.source(), cfg.fmt, with_points=False)
    keys = ds.keys[:cfg.limit] if cfg.limit else ds.keys
    if merge and not store.exists(f"{STATE}/config.json"):
        raise ValueError(f"--merge: {cfg.out} holds no camrot augment run to merge")
    resumed = _start_run(cfg, store)
    if not store.remote:
        stale = _clean_temps(Path(cfg.out))
        if stale:
            log.info("removed %d temp files of an interrupted run", stale)
    units = plan_units(cfg, keys)
    mine = units if shard is None else [u for u in units if shard_of(u[1][0], u[1][2], shard[1]) == shard[0]]
    done, redo = verify_done(store, {name for name, _ in mine})
    if redo:
        log.warning("%d done units have missing or changed files; redoing them (%s%s)", len(redo),
                    ", ".join(sorted(redo)[:5]), " ..." if len(redo) > 5 else "")
    if merge:
        missing = [name for name, _ in units if name not in done]
        if missing:
            raise ValueError(f"--merge: {len(missing)} of {len(units)} units are not done (e.g. {missing[0]}); run "
                             "the missing shards (or the run without --shard) first")
    todo = [] if merge else [u for u in mine if u[0] not in done]
    scratch = tempfile.mkdtemp(prefix="camrot-done-") if store.remote else None
    done_dir = scratch or store.path(f"{STATE}/done")
    t0 = time.perf_counter()
    bar = Progress(len(mine), len(mine) - len(todo), progress, "augment", "img")
    results: list[dict] = []
    interrupted = False
    try:
        for r in run_units(partial(augment_unit, cfg), todo, done_dir, engine=engine, workers=workers,
                           chunk=chunk, progress=bar, **ray):
            results.append(r)
            if "error" in r:
                log.error("%s failed: %s", r["name"], r["error"])
                log.debug("%s", r.get("trace", ""))
            elif not r.get("skipped"):
                done.add(r["name"])
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.close()
        if scratch:
            shutil.rmtree(scratch, ignore_errors=True)
    wall = time.perf_counter() - t0
    failed = [r for r in results if "error" in r]
    done_now = [r for r in results if "error" not in r and not r.get("skipped") and not r.get("original")]
    summary: dict[str, Any] = dict(units=len(mine), done=sum(name in done for name, _ in mine),
                                   written_now=len(done_now), resumed=resumed, interrupted=interrupted,
                                   failed=[dict(stem=r["name"], error=r["error"]) for r in failed],
                                   seconds=wall, images_per_s=len(done_now) / wall if wall > 0 and done_now else 0.0)
    if shard is not None:
        summary["shard"] = list(shard)
    errs = [r["yaw_refit_err_max"] for r in done_now if "yaw_refit_err_max" in r]
    if errs:
        summary["yaw_refit_corner_error_m"] = dict(max=max(errs), mean=float(np.mean(errs)))
    if shard is None:
        _finish(cfg, store, units, done, interrupted, summary)
    summary_rel = f"{STATE}/summary.json" if shard is None else f"{STATE}/summary-shard-{shard[0]}-of-{shard[1]}.json"
    store.write(summary_rel, json.dumps(summary, indent=1))
    if interrupted:
        raise KeyboardInterrupt(summary)
    return summary


def _finish(cfg: Config, store: Store, units: list, done: set[str], interrupted: bool, summary: dict) -> None:
    """The dataset-level files of a whole run (or a merge): train.txt, the Omni3D JSON, the infos, the shards."""
    complete = all(name in done for name, _ in units)
    if cfg.output == "webdataset":
        if complete:
            summary["shards"] = write_webdataset(cfg, store, [name for name, _ in units])
        elif not interrupted:
            log.warning("WebDataset shards not written: %d of %d units are missing; rerun to resume",
                        len(units) - len(done), len(units))
        return
    if cfg.fmt == "kitti":
        stems = sorted(name for name, _ in units if name in done)
        store.write("ImageSets/train.txt", "".join(s + "\n" for s in stems))
        if cfg.infos and complete and not interrupted:
            from ..io.kitti_mmdet3d import convert
            out = Path(cfg.out)
            convert(out / "training", out / "kitti_infos_train.pkl", indices=stems)
            summary["infos"] = str(out / "kitti_infos_train.pkl")
    elif complete:
        summary["json"] = omni3d_finish(cfg, [u for _, u in units])
    elif not interrupted:
        log.warning("Omni3D JSON not written: %d of %d units are missing; rerun to resume",
                    len(units) - len(done), len(units))


def write_webdataset(cfg: Config, store: Store, names: list[str], maxcount: int = 1000) -> list[str]:
    """Pack every unit's sample (in unit order) into ``DIR/webdataset/<fmt>-%06d.tar`` with webdataset's
    ShardWriter (``maxcount`` samples a shard, mtime 0: the same run gives the same bytes)."""
    try:
        import webdataset as wds
    except ImportError as e:
        raise ValueError("--format webdataset needs webdataset: pip install webdataset") from e
    by_stem: dict[str, list[str]] = {}
    for f in store.listdir(f"{STATE}/wds"):
        stem, _, entry = f.partition(".")
        by_stem.setdefault(stem, []).append(entry)
    pattern = f"webdataset/{cfg.fmt}-%06d.tar"
    written: list[str] = []
    handles: dict[str, Any] = {}

    def opener(fname: str) -> Any:  # remote: one object, uploaded on close; local: a temp file, renamed
        written.append(fname)
        if store.remote:
            handles[fname] = store.open_remote(fname)
        else:
            path = Path(store.path(fname))
            path.parent.mkdir(parents=True, exist_ok=True)
            handles[fname] = open(path.with_name(f".{path.name}.{os.getpid()}.tmp"), "wb")
        return handles[fname]

    def post(fname: str) -> None:  # webdataset does not close a file it did not open
        f = handles.pop(fname)
        f.close()
        if not store.remote:
            os.replace(f.name, store.path(fname))

    for old in store.listdir("webdataset"):
        store.remove(f"webdataset/{old}")
    with wds.ShardWriter(pattern, maxcount=maxcount, opener=opener, post=post, verbose=0, mtime=0.0) as sink:
        for name in names:
            sample: dict[str, Any] = {"__key__": name}
            for entry in sorted(by_stem.get(name, [])):
                sample[entry] = store.read(f"{STATE}/wds/{name}.{entry}")
            sink.write(sample)
    return [store.path(f) for f in written]


def run(args: argparse.Namespace) -> int:
    try:
        cfg = make_config(args)
        s = augment(cfg, args.engine, args.workers, args.limit, not args.no_progress, args.ray_address,
                    args.ray_cpus, args.chunk, shard=args.shard, merge=args.merge,
                    ray_runtime_env=getattr(args, "ray_runtime_env", None))
    except (FileNotFoundError, NotADirectoryError, ValueError) as e:
        print(f"camrot augment: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as e:
        part = e.args[0] if e.args and isinstance(e.args[0], dict) else None
        done = f"{part['done']}/{part['units']} images done; " if part else ""
        print(f"\ncamrot augment: interrupted ({done}finished files are kept); rerun the same command to resume",
              file=sys.stderr)
        return 130
    where = f" (shard {args.shard[0]}/{args.shard[1]})" if args.shard else ""
    print(f"camrot augment: {s['done']}/{s['units']} images done{where} ({s['written_now']} now, "
          f"{s['images_per_s']:.1f} img/s{', resumed' if s['resumed'] else ''}) -> {cfg.out}")
    if args.shard and not s["failed"]:
        print("  shard runs write no dataset-level file: once every shard is done, run the same command with "
              "--merge instead of --shard")
    if "yaw_refit_corner_error_m" in s:
        err = s["yaw_refit_corner_error_m"]
        print(f"  KITTI labels are yaw-only: re-fit corner error max {err['max']:.3f} m, mean of per-image max "
              f"{err['mean']:.3f} m (full rotations in label_3d/)")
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
    p.add_argument("--format", choices=("kitti", "omni3d", "webdataset"),
                   help="force the input format (kitti, omni3d); 'webdataset' is short for --output-format webdataset")
    p.add_argument("--output-format", choices=("native", "webdataset"), default=None,
                   help="native (default): the dataset's own layout; webdataset: tar shards of image bytes and a "
                   "label JSON per sample in DIR/webdataset/ (pip install webdataset)")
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
    p.add_argument("--chunk", type=positive_int, help="images per task (default: sized from the measured "
                   "image time, about 0.2 s of work a task)")
    p.add_argument("--ray-address", help="Ray cluster address, HOST:PORT or ray://HOST:PORT (default: start a "
                   "local Ray); refused within 10 s if nothing answers there")
    p.add_argument("--ray-runtime-env", type=parse_runtime_env, metavar="JSON|FILE",
                   help="Ray runtime_env for the tasks (inline JSON or a .json/.yaml file), e.g. "
                   "'{\"pip\": [\"camrot\"]}' for nodes without camrot (docs/cli.md)")
    p.add_argument("--ray-cpus", type=positive_int, help="CPUs of the local Ray started by --engine ray")
    p.add_argument("--limit", type=positive_int, help="only the first N samples (part of the run's config)")
    p.add_argument("--shard", type=parse_shard, metavar="I/N",
                   help="run only shard I of N (0-based; units split by a hash of their key), e.g. one SLURM "
                   "array task each; shards write no dataset-level file: run --merge once all are done")
    p.add_argument("--merge", action="store_true",
                   help="write the dataset-level files (ImageSets/train.txt, the Omni3D JSON, the WebDataset "
                   "shards) of a sharded run whose units are all done; same options as the shards")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
