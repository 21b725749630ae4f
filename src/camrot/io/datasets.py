"""One sample view over KITTI, Omni3D JSON and NYU datasets (used by ``camrot demo``, ``check``, ``augment``).

A dataset is a list of ``keys`` plus ``load(key) -> Sample``, everything expressed in the camera's
own frame (origin at the optical centre). KITTI goes through :mod:`camrot.io.kitti`,
Omni3D through :mod:`camrot.io.omni3d` and NYU through :mod:`camrot.io.nyu`.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..geometry.camera import Camera
from ..geometry.cuboids import cuboid_corners
from . import kitti, nyu
from .frames import read_rgb
from .omni3d import Omni3DDataset, cuboid_arrays, image_camera, read_omni3d

FORMATS = ("kitti", "omni3d", "nyu")


@dataclass
class Sample:
    """One frame. Cuboids / points / depth are in the camera frame (OpenCV, metres)."""
    key: str
    image: np.ndarray                       # RGB uint8 (H, W, 3)
    cam: Camera
    cuboids: dict[str, np.ndarray] | None = None   # R (N,3,3), center (N,3), size (N,3) extents x,y,z
    box2d: np.ndarray | None = None         # (N, 4) annotated 2D boxes, if any
    box2d_kind: str = ""                    # "visible" (KITTI, tight on the visible object) or "projected"
    truncated: np.ndarray | None = None     # (N,) KITTI truncation
    corners: np.ndarray | None = None       # (N, 8, 3) stored corners, if the format has them
    points: np.ndarray | None = None        # (M, 3)
    depth: np.ndarray | None = None         # float32 (H, W) metres, 0 = invalid
    raw: Any = None                         # the format's own record (KittiFrame, JSON dicts, ...)

    @property
    def box_corners(self) -> np.ndarray:
        """(N, 8, 3) corners from the cuboid poses (Omni3D order)."""
        if self.cuboids is None or len(self.cuboids["center"]) == 0:
            return np.zeros((0, 8, 3))
        c = self.cuboids
        return cuboid_corners(c["R"], c["center"], c["size"])


# -- KITTI ------------------------------------------------------------------------

def kitti_root(path: str | Path) -> Path:
    """The KITTI split folder holding image_2/ and calib/: ``path`` itself, or its training/ (or testing/)."""
    p = Path(path)
    for cand in (p, p / "training", p / "testing"):
        if (cand / "image_2").is_dir() and (cand / "calib").is_dir():
            return cand
    raise FileNotFoundError(f"{path}: no KITTI layout (image_2/ and calib/) found")


def kitti_keys(root: Path) -> list[str]:
    """Every frame of a KITTI split: the stems of image_2/ images and of calib/ files (a frame missing one of
    them is listed, so that reading it reports what is missing)."""
    stems = {p.stem for p in (root / "calib").glob("*.txt")}
    stems |= {p.stem for ext in kitti.IMAGE_EXTS for p in (root / "image_2").glob(f"*{ext}")}
    return sorted(s for s in stems if not s.startswith("."))


class KittiDataset:
    fmt = "kitti"

    def __init__(self, path: str | Path, with_points: bool = True) -> None:
        self.root = kitti_root(path)
        self.keys = kitti_keys(self.root)
        self.with_points = with_points

    def load(self, key: str) -> Sample:
        f = kitti.load_frame(self.root, key, with_points=self.with_points)
        cub = f.cuboids_cam2()
        objs = f.real_objects()
        pts = f.lidar_in_cam2() if f.points is not None else None
        return Sample(key, f.image, f.camera, cub, box2d=np.array([o.bbox for o in objs]).reshape(-1, 4),
                      box2d_kind="visible", truncated=np.array([o.truncated for o in objs]), points=pts, raw=f)


# -- Omni3D JSON ------------------------------------------------------------------

def read_json(path: Path) -> Any:
    """The parsed JSON file; ValueError naming the file if it is not JSON."""
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"{path}: not a JSON file ({e})") from None


def _is_omni3d(d: Any) -> bool:
    return isinstance(d, dict) and "images" in d and "annotations" in d


def omni3d_json(path: str | Path) -> Path:
    """The Omni3D JSON of ``path``: the file itself, or the folder's *.json with images and annotations."""
    p = Path(path)
    if p.is_file():
        if p.suffix.lower() != ".json" or not _is_omni3d(read_json(p)):
            raise FileNotFoundError(f"{path} is a file, not an Omni3D JSON (with 'images' and 'annotations') "
                                    "or a dataset folder")
        return p
    for j in sorted(p.glob("*.json")):
        try:
            with open(j, encoding="utf-8") as fh:
                head = fh.read(4096)
        except (OSError, UnicodeDecodeError):
            continue
        if ('"images"' in head or '"info"' in head) and _is_omni3d(read_json(j)):
            return j
    raise FileNotFoundError(f"{path}: no Omni3D JSON (with 'images' and 'annotations') found")


class Omni3DSamples:
    """Samples of an Omni3D JSON (:class:`camrot.io.omni3d.Omni3DDataset`), keyed by image id."""
    fmt = "omni3d"

    def __init__(self, path: str | Path, with_points: bool = True) -> None:
        self.json_path = omni3d_json(path)
        self.root = self.json_path.parent
        self.dataset: Omni3DDataset = read_omni3d(self.json_path)
        self.records = {str(r["id"]): r for r in self.dataset.records()}
        self.keys = list(self.records)
        self.with_points = with_points

    def load(self, key: str) -> Sample:
        rec = self.records[key]
        img = read_rgb(self.root / rec["file_path"])
        cam = image_camera(rec)
        anns = rec["annotations"]
        c = cuboid_arrays(anns)
        v = c["valid"]
        anns = [a for a, ok in zip(anns, v) if ok]
        box2d = None
        if anns and all("bbox2D_proj" in a for a in anns):
            box2d = np.array([a["bbox2D_proj"] for a in anns], float)
        has_corners = bool(anns) and all("bbox3D_cam" in a for a in anns)
        pts = None
        if self.with_points and rec.get("points_path") and (self.root / rec["points_path"]).exists():
            pts = np.load(self.root / rec["points_path"])[:, :3].astype(np.float64)
            if "Rtilt" in rec:  # SUN RGB-D point files are in the upright frame, not the camera's
                from .sunrgbd import upright_to_camera
                pts = upright_to_camera(pts, np.asarray(rec["Rtilt"], float))
        return Sample(key, img, cam, dict(R=c["R"][v], center=c["center"][v], size=c["extent"][v]),
                      box2d=box2d, box2d_kind="projected", corners=c["corners"][v] if has_corners else None,
                      points=pts, raw=rec)


# -- NYU --------------------------------------------------------------------------

class NYUDataset:
    fmt = "nyu"

    def __init__(self, path: str | Path, **_: Any) -> None:
        p = Path(path)
        self.index = p if p.is_file() else p / "nyu_annotations.json"
        if not self.index.exists():
            raise FileNotFoundError(f"{path}: no nyu_annotations.json found")
        read_json(self.index)  # a clear error for a file that is not JSON
        self.files = nyu.read_annotations(self.index)
        self.keys = [Path(f["rgb"]).stem for f in self.files]
        self.by_key = {k: i for i, k in enumerate(self.keys)}

    def load(self, key: str) -> Sample:
        i = self.by_key[key]
        f = nyu.load_frame(self.index, i)
        return Sample(key, f.image, f.camera, depth=f.depth, raw=self.files[i])


def detect_format(path: str | Path) -> str:
    """'kitti', 'omni3d' or 'nyu' from the files at ``path``."""
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"{path}: no such file or folder")
    if p.is_dir() and (p / "nyu_annotations.json").exists():
        return "nyu"
    if p.is_dir():
        try:
            kitti_root(p)
            return "kitti"
        except FileNotFoundError:
            pass
    try:
        omni3d_json(p)
        return "omni3d"
    except FileNotFoundError:
        pass
    if p.is_file() and p.suffix.lower() == ".json" and isinstance(d := read_json(p), dict) and "files" in d:
        return "nyu"
    what = "is a file, not a dataset folder" if p.is_file() else "is not a dataset"
    raise FileNotFoundError(f"{path} {what}: expected a KITTI (image_2/, calib/), Omni3D (*.json with images and "
                            "annotations) or NYU (nyu_annotations.json) dataset; pass --format to force one")


def open_dataset(path: str | Path, fmt: str | None = None, with_points: bool = True) -> Any:
    fmt = fmt or detect_format(path)
    cls = {"kitti": KittiDataset, "omni3d": Omni3DSamples, "nyu": NYUDataset}.get(fmt)
    if cls is None:
        raise ValueError(f"unknown format {fmt!r}; choose from {FORMATS}")
    return cls(path, with_points=with_points)
