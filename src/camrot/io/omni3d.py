"""Omni3D JSON format (Cube R-CNN): read, write (round-trip exact), typed views.

File layout (``DATA.md`` of facebookresearch/omni3d)::

    {"info": {...}, "images": [image], "categories": [category], "annotations": [object]}
    image:  id, dataset_id, width, height, file_path, K (3x3), src_90_rotate, src_flagged, ...
    object: id, image_id, category_id, category_name, valid3D, bbox2D_tight, bbox2D_proj,
            bbox2D_trunc ([x1, y1, x2, y2]), bbox3D_cam (8x3, Omni3D corner order), center_cam (3),
            dimensions [W, H, L], R_cam (3x3), behind_camera, visibility, truncation,
            segmentation_pts, lidar_pts, depth_error.

Unknown values are ``-1`` (a box of unknown extent is ``[-1, -1, -1, -1]``). The reader keeps
every key, its order and its JSON type (``730`` stays an int, ``730.0`` a float), and records
the file's layout (indent, separators, trailing newline), so ``write_omni3d(read_omni3d(p))``
reproduces ``p`` byte for byte when it was written by Python's ``json`` module.

Object axes: x = length (heading), y = height (gravity, down when upright), z = width, so
``extent = omni3d_extent(dimensions) = [L, H, W]`` and the mirror's free axis is 2.
"""
from __future__ import annotations

import copy
import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from ..geometry.camera import Camera
from ..geometry.cuboids import omni3d_extent
from .files import atomic_write

PathLike = str | os.PathLike

#: Value Omni3D uses for "unavailable".
UNKNOWN = -1
#: Annotation fields that are 4-vectors of -1 when unknown.
BOX_FIELDS = ("bbox2D_tight", "bbox2D_proj", "bbox2D_trunc")


def is_unknown(value: Any) -> bool:
    """True for Omni3D's "unavailable": ``-1``, a list of all ``-1``, or None."""
    if value is None:
        return True
    if isinstance(value, (list, tuple)):
        return len(value) > 0 and all(is_unknown(v) for v in value)
    return not isinstance(value, bool) and isinstance(value, (int, float)) and value == UNKNOWN


@dataclass
class JsonLayout:
    """How a JSON file was laid out, so that it can be written back identically."""
    indent: int | str | None = None
    separators: tuple[str, str] = (", ", ": ")
    trailing_newline: bool = False
    ensure_ascii: bool = True

    @classmethod
    def detect(cls, text: str) -> "JsonLayout":
        m = re.match(r"\s*[\[{]\n([ \t]*)\S", text)
        indent: int | str | None
        if m:
            ws = m.group(1)
            indent = len(ws) if set(ws) <= {" "} else ws
            item_sep = ","  # json.dumps with indent uses "," + newline
        else:
            indent = None
            item_sep = ", " if re.search(r",\s", text[:4096]) or "," not in text[:4096] else ","
        key_sep = ": " if re.search(r'":\s', text[:4096]) or '":' not in text[:4096] else ":"
        non_ascii = any(ord(ch) > 127 for ch in text)
        return cls(indent, (item_sep, key_sep), text.endswith("\n"), ensure_ascii=not non_ascii)

    @classmethod
    def detect_exact(cls, text: str, data: Any) -> tuple["JsonLayout", bool]:
        """The layout that reproduces ``text`` from ``data`` exactly, if one of json's usual ones does.

        Returns (layout, exact). Tries the heuristic guess first, then the common variants.
        """
        guess = cls.detect(text)
        if guess.dumps(data) == text:
            return guess, True
        for indent in (None, 1, 2, 4, "\t"):
            seps = [(",", ": ")] if indent is not None else [(", ", ": "), (",", ":")]
            for sep in seps:
                for nl in (False, True):
                    for asc in (True, False):
                        lay = cls(indent, sep, nl, asc)
                        if lay.dumps(data) == text:
                            return lay, True
        return guess, False

    def dumps(self, obj: Any) -> str:
        s = json.dumps(obj, indent=self.indent, separators=self.separators, ensure_ascii=self.ensure_ascii)
        return s + "\n" if self.trailing_newline else s


@dataclass
class Omni3DDataset:
    """An Omni3D JSON file held as its plain dict (``data``), plus typed helpers.

    ``data`` is exactly what ``json.load`` returned (key order and types kept); edit it or
    the lists it holds. ``layout`` is the detected file layout used by :func:`write_omni3d`.
    """
    data: dict
    layout: JsonLayout = field(default_factory=JsonLayout)
    path: Path | None = None
    #: True if ``write_omni3d`` with ``layout`` reproduces the file read byte for byte.
    exact_layout: bool = False

    @property
    def info(self) -> dict:
        return self.data.get("info", {})

    @property
    def images(self) -> list[dict]:
        return self.data.get("images", [])

    @property
    def annotations(self) -> list[dict]:
        return self.data.get("annotations", [])

    @property
    def categories(self) -> list[dict]:
        return self.data.get("categories", [])

    def image(self, image_id: int) -> dict:
        for im in self.images:
            if im["id"] == image_id:
                return im
        raise KeyError(f"no image with id {image_id}")

    def annotations_of(self, image_id: int) -> list[dict]:
        return [a for a in self.annotations if a.get("image_id") == image_id]

    def records(self) -> Iterator[dict]:
        """Per-image records: a deep copy of the image dict plus ``"annotations"`` (its objects).

        This is the shape Cube R-CNN's dataset mapper consumes (``K``, ``width``, ``height``,
        ``annotations``) and what :func:`camrot.adapters.omni3d.transform_record` takes.
        """
        by_image: dict[Any, list[dict]] = {}
        for a in self.annotations:
            by_image.setdefault(a.get("image_id"), []).append(a)
        for im in self.images:
            rec = copy.deepcopy(im)
            rec["annotations"] = copy.deepcopy(by_image.get(im["id"], []))
            yield rec

    def image_path(self, image: dict, root: PathLike | None = None) -> Path:
        """The image file of ``image``, relative to ``root`` (default: the JSON's folder)."""
        base = Path(root) if root is not None else (self.path.parent if self.path else Path("."))
        return base / image["file_path"]

    def copy(self) -> "Omni3DDataset":
        return Omni3DDataset(copy.deepcopy(self.data), copy.deepcopy(self.layout), self.path, self.exact_layout)


def dataset_from_records(records: list[dict], template: Omni3DDataset | None = None) -> Omni3DDataset:
    """Build a dataset from per-image records (inverse of :meth:`Omni3DDataset.records`).

    Each record's ``annotations`` go to the top-level list (in record order), the rest becomes the
    image dict. ``info``, ``categories`` and any other top-level keys, and the layout, come from
    ``template`` when given (e.g. to write an offline-augmented copy of a dataset).
    """
    data: dict[str, Any] = {}
    if template is not None:
        data = {k: copy.deepcopy(v) for k, v in template.data.items() if k not in ("images", "annotations")}
    images, annotations = [], []
    for rec in records:
        images.append({k: copy.deepcopy(v) for k, v in rec.items() if k != "annotations"})
        annotations.extend(copy.deepcopy(rec.get("annotations", [])))
    ordered: dict[str, Any] = {}
    keys = list(template.data) if template is not None else ["info", "images", "categories", "annotations"]
    for k in keys:
        if k == "images":
            ordered[k] = images
        elif k == "annotations":
            ordered[k] = annotations
        elif k in data:
            ordered[k] = data[k]
    ordered.setdefault("images", images)
    ordered.setdefault("annotations", annotations)
    layout = copy.deepcopy(template.layout) if template is not None else JsonLayout()
    return Omni3DDataset(ordered, layout)


def read_omni3d(path: PathLike, verify_layout: bool = True) -> Omni3DDataset:
    """Read an Omni3D JSON file, keeping every field, its order, JSON type and the file layout.

    ``verify_layout`` re-serialises to confirm (and if needed find) the layout that reproduces the
    file byte for byte (``ds.exact_layout``); pass False to skip that for very large files. A file
    not written by Python's json (e.g. other float formatting) still round-trips semantically.
    """
    path = Path(path)
    text = path.read_text(encoding="utf-8")
    data = json.loads(text)
    if not isinstance(data, dict) or "images" not in data or "annotations" not in data:
        raise ValueError(f"{path}: not an Omni3D file (expected a dict with 'images' and 'annotations')")
    if verify_layout:
        layout, exact = JsonLayout.detect_exact(text, data)
    else:
        layout, exact = JsonLayout.detect(text), False
    return Omni3DDataset(data, layout, path, exact)


def dumps_omni3d(dataset: Omni3DDataset | dict, layout: JsonLayout | None = None) -> str:
    """Serialise a dataset (or a plain Omni3D dict) with ``layout`` (default: the one it was read with).

    NaN / inf are refused: Omni3D writes unknown values as -1.
    """
    data = dataset.data if isinstance(dataset, Omni3DDataset) else dataset
    lay = layout or (dataset.layout if isinstance(dataset, Omni3DDataset) else JsonLayout())
    _check_finite(data)
    return lay.dumps(data)


def write_omni3d(dataset: Omni3DDataset | dict, path: PathLike, layout: JsonLayout | None = None) -> None:
    """Write atomically; ``read_omni3d`` then ``write_omni3d`` reproduces a json-written file exactly."""
    atomic_write(path, dumps_omni3d(dataset, layout).encode("utf-8"))


def _check_finite(obj: Any, where: str = "") -> None:
    if isinstance(obj, float):
        if not np.isfinite(obj):
            raise ValueError(f"non-finite value {obj} at {where or '<root>'}; Omni3D uses -1 for unknown")
    elif isinstance(obj, dict):
        for k, v in obj.items():
            _check_finite(v, f"{where}.{k}")
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            _check_finite(v, f"{where}[{i}]")


# -- typed views ------------------------------------------------------------------

def image_camera(image: dict) -> Camera:
    """The validated camera of an Omni3D image dict (``K``, ``width``, ``height``)."""
    return Camera(image["K"], image["width"], image["height"])


def cuboid_arrays(annotations: list[dict]) -> dict[str, np.ndarray]:
    """Stack the 3D fields of annotations: ``R`` (N,3,3), ``center`` (N,3), ``dimensions`` (N,3) [W,H,L],
    ``extent`` (N,3) [L,H,W] (object x,y,z), ``corners`` (N,8,3) and ``valid`` (N,) bool.

    ``valid`` is False where ``valid3D`` is false or a 3D field is unknown (-1); those rows
    hold placeholders (identity pose, zero size) and must not be used.
    """
    n = len(annotations)
    R = np.tile(np.eye(3), (n, 1, 1))
    center = np.zeros((n, 3))
    dims = np.zeros((n, 3))
    corners = np.zeros((n, 8, 3))
    valid = np.zeros(n, bool)
    for i, a in enumerate(annotations):
        ok = bool(a.get("valid3D", True)) and all(
            k in a and not is_unknown(a[k]) for k in ("R_cam", "center_cam", "dimensions"))
        if not ok:
            continue
        R[i] = np.asarray(a["R_cam"], dtype=np.float64)
        center[i] = np.asarray(a["center_cam"], dtype=np.float64)
        dims[i] = np.asarray(a["dimensions"], dtype=np.float64)
        if "bbox3D_cam" in a and not is_unknown(a["bbox3D_cam"]):
            corners[i] = np.asarray(a["bbox3D_cam"], dtype=np.float64)
        valid[i] = True
    return dict(R=R, center=center, dimensions=dims, extent=omni3d_extent(dims), corners=corners, valid=valid)
