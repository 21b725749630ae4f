"""The numbers behind ``camrot verify``: one sample state against the raw one, per camera.

A *state* is what a pipeline holds at one moment, reduced to geometry (:class:`State`): per camera
the image and the projection that maps **reference-frame** points (the raw LiDAR / label frame,
after undoing the recorded 3D augmentation) to its pixels; the points, each tagged with the index
it had when loaded; and the labels. :func:`compare` measures a state against the raw state:

- **colour**: each point's colour in the final image at its final projection against its colour in
  the raw image at its raw projection (median absolute difference, in the image's units);
- **floor**: with a coordinate-ramp run (each pixel of the raw image holding its own (u, v)), the
  final image says exactly which raw pixel each final pixel came from; the colour difference
  between the final image and the raw image *at that pixel* is what resampling alone costs, i.e.
  what a perfectly aligned calibration would give;
- **displacement**: the ramp's source pixel at each point's final projection, against the point's
  raw projection (px). Colour cannot see a sub-pixel or 1 px shift within the resampling floor;
  this can;
- **labels**: 3D boxes through the final calibration against the stored 2D boxes, ``centers_2d``
  and ``depths`` (growth of their raw disagreement);
- **objects**: objects whose points survive (by tag) but which lost their box.

Pixel convention: integer (u, v) are pixel centres (OpenCV's, ``np.fliplr``'s u -> W-1-u).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import cv2
import numpy as np

from ..geometry.regions import points_in_cuboids

__all__ = ["View", "Labels", "State", "Tolerances", "CameraResult", "compare", "ramp_image", "sample_bilinear",
           "project", "point_errors", "lost_objects"]

MIN_DEPTH = 0.1       # m: points nearer than this to a camera plane are not projected
RAMP_VALID = 0.999    # the ramp's third channel (1 inside the source image, 0 in padding)


@dataclass
class Labels:
    """Per-camera labels of a state. Boxes are cuboids in the reference frame; 2D labels in pixels.

    ``R`` (M,3,3), ``centre`` (M,3) gravity centres, ``size`` (M,3); ``class_ids`` (M,) ints (-1 if
    none); ``boxes2d`` (M,4) or None, ``centers_2d`` (M,2) or None, ``depths`` (M,) or None.
    """

    R: np.ndarray
    centre: np.ndarray
    size: np.ndarray
    class_ids: np.ndarray
    boxes2d: np.ndarray | None = None
    centers_2d: np.ndarray | None = None
    depths: np.ndarray | None = None


@dataclass
class View:
    """One camera: ``image`` (H, W[, C]) and ``P`` (3,4): reference-frame point -> pixel (and depth in
    the camera's units as the third row's scale: row 3 is metric for K [R | t] projections)."""

    name: str
    image: np.ndarray
    P: np.ndarray
    labels: Labels | None = None
    depth: np.ndarray | None = None   # (H, W) metres along the optical axis (0 / NaN: no value)


@dataclass
class State:
    """A sample state: its cameras, and its LiDAR points in the reference frame with their tags."""

    views: list[View]
    points: np.ndarray | None = None     # (N, 3) reference frame
    point_ids: np.ndarray | None = None  # (N,) int: each point's index when loaded
    boxes: Labels | None = None          # scene boxes (reference frame), for the objects check


@dataclass(frozen=True)
class Tolerances:
    """When a camera fails. ``colour``: median colour error above ``colour_factor * floor + colour``
    (image units; 0-255 images); ``px``: median displacement (ramp), box-centre displacement or
    ``centers_2d`` error growth in px; ``box2d``: growth of the largest 2D box edge error, as a
    fraction of the box diagonal (untruncated boxes; yaw-only boxes under pitch differ from the tight box
    of the tilted object by their recorded corner error); ``depth``: ``depths`` error growth in m; ``min_points``: objects with at least this many points
    that lose their box."""

    colour: float = 3.0
    colour_factor: float = 2.0
    px: float = 0.5
    box2d: float = 0.05
    depth: float = 0.05
    min_points: int = 5


@dataclass
class CameraResult:
    """What :func:`compare` measured for one camera (NaN where a measure had nothing to measure)."""

    name: str
    points: int = 0
    colour: float = float("nan")
    floor: float = float("nan")
    displacement: float = float("nan")
    displacement_p95: float = float("nan")
    box2d_rel: float = float("nan")
    center2d_px: float = float("nan")
    depth_m: float = float("nan")
    box_displacement: float = float("nan")
    failures: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.failures

    def as_dict(self) -> dict:
        d = asdict(self)
        return {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in d.items()}


# -- small pure helpers -----------------------------------------------------------------------------

def project(P: np.ndarray, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N,3) reference points through a (3,4) projection -> (uv (N,2), depth (N,)); depth is row 3's value."""
    p = X @ P[:3, :3].T + P[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        return p[:, :2] / p[:, 2:3], p[:, 2]


def sample_bilinear(img: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear samples of (H, W[, C]) at float pixel centres ``uv`` (N, 2) -> (N, C) float32 (0 outside)."""
    if len(uv) == 0:
        return np.zeros((0, 1 if img.ndim == 2 else img.shape[2]), np.float32)
    n, cols = len(uv), 1024   # OpenCV maps must stay under 32767 on each side
    m = np.full((-(-n // cols) * cols, 2), -1e6, np.float32)
    m[:n] = np.nan_to_num(np.asarray(uv, dtype=np.float32), nan=-1e6)
    grid = m.reshape(-1, cols, 2)
    src = np.ascontiguousarray(img, dtype=np.float32)
    chans = [src] if src.ndim == 2 else [src[..., c] for c in range(src.shape[2])]
    out = [cv2.remap(np.ascontiguousarray(c), np.ascontiguousarray(grid[..., 0]), np.ascontiguousarray(grid[..., 1]),
                     cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0).reshape(-1)[:n] for c in chans]
    return np.stack(out, 1)


def ramp_image(width: int, height: int) -> np.ndarray:
    """The coordinate ramp (H, W, 3) float32: channel 0 = u, 1 = v of each pixel, 2 = 1 (0 in padding later)."""
    u, v = np.meshgrid(np.arange(width, dtype=np.float32), np.arange(height, dtype=np.float32))
    return np.stack([u, v, np.ones_like(u)], -1)


def _inside(uv: np.ndarray, z: np.ndarray, shape: tuple[int, ...], margin: float = 1.0) -> np.ndarray:
    h, w = shape[:2]
    with np.errstate(invalid="ignore"):
        return ((z > MIN_DEPTH) & np.isfinite(uv).all(1) & (uv[:, 0] >= margin) & (uv[:, 1] >= margin)
                & (uv[:, 0] <= w - 1 - margin) & (uv[:, 1] <= h - 1 - margin))


def _grey(img: np.ndarray) -> np.ndarray:
    return img if img.ndim == 2 else img[..., :3]


def _median(a: np.ndarray) -> float:
    return float(np.median(a)) if len(a) else float("nan")


def _pair(ids_r: np.ndarray, ids_o: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows (ir, io) with ids_r[ir] == ids_o[io] (ids unique in each)."""
    common, ir, io = np.intersect1d(ids_r, ids_o, assume_unique=False, return_indices=True)
    return ir, io


def camera_centre(P: np.ndarray) -> np.ndarray:
    """Optical centre (3,) of a (3,4) projection in its reference frame: ``-M^-1 p4``."""
    return -np.linalg.solve(P[:3, :3], P[:3, 3])


def box_pairs(raw: Labels, out: Labels, P_r: np.ndarray, P_o: np.ndarray, tol: float = 0.05
              ) -> list[tuple[int, int]]:
    """Pair raw and final boxes of one camera: same class, same size (any order of axes), and the same
    distance from the optical centre (a camera rotation, mirror or resize keeps all three), greedily by
    the distance difference; pairs further apart than ``tol`` m are not made."""
    if len(raw.centre) == 0 or len(out.centre) == 0:
        return []
    dr = np.linalg.norm(raw.centre - camera_centre(P_r), axis=1)
    do = np.linalg.norm(out.centre - camera_centre(P_o), axis=1)
    sr, so = np.sort(raw.size, 1), np.sort(out.size, 1)
    cost = np.abs(dr[:, None] - do[None]) + np.abs(sr[:, None] - so[None]).sum(-1)
    cost[raw.class_ids[:, None] != out.class_ids[None]] = np.inf
    pairs, used_r, used_o = [], set(), set()
    for flat in np.argsort(cost, axis=None):
        i, j = np.unravel_index(flat, cost.shape)
        if cost[i, j] > tol:
            break
        if i in used_r or j in used_o:
            continue
        pairs.append((int(i), int(j)))
        used_r.add(i)
        used_o.add(j)
    return pairs


def _scale_of(P: np.ndarray) -> float:
    """Pixels per unit of normalised image coordinates of a K [R | t] projection: sqrt(fx fy)."""
    m1, m2, m3 = P[0, :3], P[1, :3], P[2, :3]
    n3 = float(np.dot(m3, m3))
    return float(np.sqrt(np.linalg.norm(np.cross(m1, m3)) * np.linalg.norm(np.cross(m2, m3))) / max(n3, 1e-12))


def _label_errors(lab: Labels, P: np.ndarray, shape: tuple[int, ...], ramp: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per box: (2D box error px, centres_2d error px, depth error m) of the stored labels vs the boxes
    through ``P`` (NaN where a label is absent). The 2D box is the projected cuboid's bounds clipped to
    the image (a tight box; raw hand-annotated boxes differ from it, hence growth is what is checked)."""
    from ..geometry.cuboids import cuboid_corners

    n = len(lab.centre)
    e2, ec, ed = np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan)
    if n == 0:
        return e2, ec, ed
    uvc, zc = project(P, lab.centre)
    if lab.centers_2d is not None:
        ec = np.linalg.norm(uvc - lab.centers_2d, axis=1)
    if lab.depths is not None:
        ed = np.abs(zc - lab.depths)
    if lab.boxes2d is not None:
        corners = cuboid_corners(lab.R, lab.centre, lab.size)
        h, w = shape[:2]
        for i in range(n):
            uv, z = project(P, corners[i])
            if not np.all(z > MIN_DEPTH):
                continue
            b = np.concatenate([uv.min(0), uv.max(0)])
            if b[0] < 1 or b[1] < 1 or b[2] > w - 1 or b[3] > h - 1:
                continue   # truncated: clipping rules differ (image, footprint, W or W-1); not compared
            if ramp is not None and not (sample_bilinear(ramp[..., 2], uv)[:, 0] > RAMP_VALID).all():
                continue   # truncated by the image content (padding of an expanded canvas)
            e2[i] = float(np.abs(b - lab.boxes2d[i]).max()) / max(float(np.hypot(b[2] - b[0], b[3] - b[1])), 1.0)
    return e2, ec, ed


# -- the comparison -------------------------------------------------------------------------------

def compare(raw: State, out: State, ramp: State | None = None, tol: Tolerances = Tolerances()
            ) -> list[CameraResult]:
    """Per camera of ``out`` (matched to ``raw`` by position), the measures of the module docstring.

    ``ramp``: the same final state from a run whose raw images were :func:`ramp_image` (its views'
    images are then the ramp's final images; nothing else of it is read).
    """
    if len(raw.views) != len(out.views):
        raise ValueError(f"the raw state has {len(raw.views)} cameras, the final one {len(out.views)}")
    if ramp is not None and len(ramp.views) != len(out.views):
        raise ValueError(f"the ramp run has {len(ramp.views)} cameras, the final state {len(out.views)}")
    results = []
    for k, (vr, vo) in enumerate(zip(raw.views, out.views)):
        res = CameraResult(vo.name)
        rimg = ramp.views[k].image if ramp is not None else None
        if rimg is not None and rimg.shape[:2] != vo.image.shape[:2]:
            raise ValueError(f"camera {vo.name!r}: the ramp run's image is {rimg.shape[:2]}, the colour run's "
                             f"{vo.image.shape[:2]}; the pipeline must not depend on the image content")
        if raw.points is not None and out.points is not None and len(raw.points) and len(out.points):
            _points(res, vr, vo, raw, out, rimg)
        if vr.labels is not None and vo.labels is not None:
            _labels(res, vr, vo, rimg)
        if vr.depth is not None and vo.depth is not None and rimg is not None:
            _depth(res, vr, vo, rimg)
        _judge(res, tol)
        results.append(res)
    return results


def point_errors(vr: View, vo: View, raw: State, out: State, rimg: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Per point seen by camera ``vo`` in both states: ``uv`` (final pixel), ``uv_raw``, ``colour`` (abs colour
    difference, channel mean), and with a ramp image ``displacement`` (px), ``source`` (the ramp's raw pixel)
    and ``floor`` (colour difference at the true source). Points pair by tag (``point_ids``) or by row."""
    X_r, X_o = raw.points, out.points
    if X_r is None or X_o is None:
        raise ValueError(f"point_errors needs points in both states (raw: {X_r is not None}, out: {X_o is not None})")
    ids_r = raw.point_ids if raw.point_ids is not None else np.arange(len(X_r))
    ids_o = out.point_ids if out.point_ids is not None else np.arange(len(X_o))
    ir, io = _pair(ids_r, ids_o)
    uv_r, z_r = project(vr.P, X_r[ir])
    uv_o, z_o = project(vo.P, X_o[io])
    ok = _inside(uv_r, z_r, vr.image.shape) & _inside(uv_o, z_o, vo.image.shape)
    src = None
    if rimg is not None:
        s = sample_bilinear(rimg, uv_o)
        ok &= s[:, 2] > RAMP_VALID if s.shape[1] > 2 else np.ones(len(s), bool)
        src = s[:, :2].astype(np.float64)
    c_r = sample_bilinear(_grey(vr.image), uv_r[ok])
    c_o = sample_bilinear(_grey(vo.image), uv_o[ok])
    res = dict(uv=uv_o[ok], uv_raw=uv_r[ok], colour=np.abs(c_o - c_r).mean(1), ids=ids_o[io][ok])
    if src is not None:
        res["source"] = src[ok]
        res["displacement"] = np.linalg.norm(src[ok] - uv_r[ok], axis=1)
        res["floor"] = np.abs(c_o - sample_bilinear(_grey(vr.image), src[ok])).mean(1)
    return res


def _points(res: CameraResult, vr: View, vo: View, raw: State, out: State, rimg: np.ndarray | None) -> None:
    e = point_errors(vr, vo, raw, out, rimg)
    res.points = int(len(e["uv"]))
    if not res.points:
        return
    res.colour = _median(e["colour"])
    if "displacement" in e:
        res.displacement = _median(e["displacement"])
        res.displacement_p95 = float(np.percentile(e["displacement"], 95))
        res.floor = _median(e["floor"])


def _labels(res: CameraResult, vr: View, vo: View, rimg: np.ndarray | None) -> None:
    lr, lo = vr.labels, vo.labels
    if lr is None or lo is None:
        return
    pairs = box_pairs(lr, lo, vr.P, vo.P)
    if not pairs:
        return
    ir, io = (np.array(a) for a in zip(*pairs))
    e2r, ecr, edr = _label_errors(lr, vr.P, vr.image.shape)
    e2o, eco, edo = _label_errors(lo, vo.P, vo.image.shape, rimg)
    s = _scale_of(vo.P) / max(_scale_of(vr.P), 1e-12)
    with np.errstate(invalid="ignore"):
        g2 = e2o[io] - np.nan_to_num(e2r[ir], nan=0.0)          # relative to the box diagonal
        gc = eco[io] - s * np.nan_to_num(ecr[ir], nan=0.0)
        gd = edo[io] - np.nan_to_num(edr[ir], nan=0.0)
    res.box2d_rel = float(np.nanmax(g2)) if np.isfinite(g2).any() else float("nan")
    res.center2d_px = float(np.nanmax(gc)) if np.isfinite(gc).any() else float("nan")
    res.depth_m = float(np.nanmax(gd)) if np.isfinite(gd).any() else float("nan")
    if rimg is not None:  # each final box centre through the ramp vs the raw box centre's projection
        uv_o, z_o = project(vo.P, lo.centre[io])
        uv_r, z_r = project(vr.P, lr.centre[ir])
        ok = _inside(uv_o, z_o, vo.image.shape) & _inside(uv_r, z_r, vr.image.shape)
        if ok.any():
            src = sample_bilinear(rimg, uv_o[ok])
            good = src[:, 2] > RAMP_VALID
            if good.any():
                res.box_displacement = float(np.linalg.norm(src[good, :2] - uv_r[ok][good], axis=1).max())


def _depth(res: CameraResult, vr: View, vo: View, rimg: np.ndarray, stride: int = 2) -> None:
    """Each final depth pixel's distance from the camera against the raw depth at its source pixel."""
    d_o = np.asarray(vo.depth, np.float64)
    v, u = np.mgrid[0:d_o.shape[0]:stride, 0:d_o.shape[1]:stride]
    u, v = u.ravel(), v.ravel()
    z_o = d_o[v, u]
    src = rimg[v, u].astype(np.float64)
    ok = np.isfinite(z_o) & (z_o > 0) & (src[:, 2] > RAMP_VALID)
    if not ok.any():
        return
    d_r = np.asarray(vr.depth, np.float64)
    us, vs = np.rint(src[ok, 0]).astype(int), np.rint(src[ok, 1]).astype(int)
    inside = (us >= 0) & (vs >= 0) & (us < d_r.shape[1]) & (vs < d_r.shape[0])
    z_r = np.full(len(us), np.nan)
    z_r[inside] = d_r[vs[inside], us[inside]]
    Ko, Kr = vo.P[:3, :3], vr.P[:3, :3]
    ray_o = np.linalg.solve(Ko, np.stack([u[ok], v[ok], np.ones(ok.sum())]))
    ray_r = np.linalg.solve(Kr, np.stack([src[ok, 0], src[ok, 1], np.ones(ok.sum())]))
    rng_o = z_o[ok] * np.linalg.norm(ray_o / ray_o[2], axis=0)
    rng_r = z_r * np.linalg.norm(ray_r / ray_r[2], axis=0)
    good = np.isfinite(rng_r) & (rng_r > 0)
    if good.any():
        res.depth_m = _median(np.abs(rng_o[good] - rng_r[good]))
        res.points = max(res.points, int(good.sum()))


def _judge(res: CameraResult, tol: Tolerances) -> None:
    f = res.failures
    if np.isfinite(res.colour):
        limit = tol.colour_factor * (res.floor if np.isfinite(res.floor) else 0.0) + tol.colour
        if res.colour > limit:
            f.append(f"colour error {res.colour:.3g} vs floor {res.floor:.3g} (limit {limit:.3g})")
    if np.isfinite(res.displacement) and res.displacement > tol.px:
        f.append(f"displacement {res.displacement:.3g} px (limit {tol.px:g})")
    if np.isfinite(res.box_displacement) and res.box_displacement > tol.px:
        f.append(f"box centre displacement {res.box_displacement:.3g} px (limit {tol.px:g})")
    for name, v, lim, unit in (("2D boxes", res.box2d_rel, tol.box2d, "of the box diagonal"),
                               ("centers_2d", res.center2d_px, tol.px, "px"), ("depths", res.depth_m, tol.depth, "m")):
        if np.isfinite(v) and v > lim:
            f.append(f"{name} off the 3D boxes by {v:.3g} {unit} more than in the raw sample (limit {lim:g})")


def lost_objects(raw: State, out: State, min_points: int = 5) -> list[dict]:
    """Raw scene boxes whose tagged points (at least ``min_points`` of them) survive to ``out`` but lie in
    no box of ``out`` (each: raw box index, class id, points surviving)."""
    if raw.boxes is None or raw.points is None or out.points is None or len(raw.boxes.centre) == 0:
        return []
    ids_r = raw.point_ids if raw.point_ids is not None else np.arange(len(raw.points))
    ids_o = out.point_ids if out.point_ids is not None else np.arange(len(out.points))
    inside_r = points_in_cuboids(raw.points, raw.boxes.R, raw.boxes.centre, raw.boxes.size)
    boxed_o: np.ndarray
    if out.boxes is not None and len(out.boxes.centre):
        boxed_o = np.asarray(points_in_cuboids(out.points, out.boxes.R, out.boxes.centre, out.boxes.size,
                                               margin=0.05).any(1))
    else:
        boxed_o = np.zeros(len(out.points), bool)
    pos = {int(t): i for i, t in enumerate(ids_o)}
    lost = []
    for b in range(inside_r.shape[1]):
        rows = [pos[int(t)] for t in ids_r[inside_r[:, b]] if int(t) in pos]
        if len(rows) >= min_points and not boxed_o[rows].any():
            lost.append(dict(box=b, class_id=int(raw.boxes.class_ids[b]), points=len(rows)))
    return lost
