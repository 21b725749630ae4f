"""Procedural indoor rooms and a pure-numpy ray caster (physically exact renders, z-depth and cuboids).

World frame: OpenCV axes (x right, y down, z forward), origin at the camera's optical centre, so
every render of a scene from any orientation shares the optical centre. A camera with point
transform ``R`` (``X_cam = R X_world``, e.g. ``camrot.geometry.camera_rotation(yaw, pitch, roll)``)
and intrinsics ``K`` sees pixel (u, v) along the world ray ``R^T K^-1 [u, v, 1]``.

A room is an axis-aligned box around the camera: a textured floor at ``y = height`` (the camera
height), a ceiling, four striped walls with a dark baseboard, and upright textured boxes standing
on the floor. Shading is Lambertian from one point light under the ceiling plus ambient light.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from camrot import Camera
from camrot.geometry import rot_y

#: NYU Depth v2's Kinect intrinsics (640 x 480), scaled to the experiment's 64 x 48 images.
NYU_CAMERA = Camera.from_fxfycxcy(518.8579, 519.46961, 325.58245, 253.73617, 640, 480).resized(64, 48)

BASEBOARD_M = 0.12   # baseboard height above the floor


@dataclass
class Box:
    """An upright box: ``R`` (3, 3) object -> world (a rotation about the world y axis), ``center`` (3,),
    ``size`` (3,) full side lengths along the object x (length), y (height), z (width), ``tint`` (3,)."""
    R: np.ndarray
    center: np.ndarray
    size: np.ndarray
    tint: np.ndarray


@dataclass
class Room:
    """Walls at x = lo[0], hi[0]; ceiling y = lo[1]; floor y = hi[1] (= camera height); z = lo[2], hi[2]."""
    lo: np.ndarray
    hi: np.ndarray
    floor_tint: np.ndarray
    wall_tints: np.ndarray          # (4, 3): x = lo, x = hi, z = lo, z = hi
    ceiling_tint: np.ndarray
    stripe_period: float
    tile: float
    light: np.ndarray               # (3,) point light position
    boxes: list[Box] = field(default_factory=list)


def random_room(rng: np.random.Generator, n_boxes: int | None = None, target_yaw: float | None = None) -> Room:
    """A random room around the camera. ``n_boxes`` None: 0-3 boxes anywhere on the floor.
    ``target_yaw`` (degrees): place exactly one box in front of a camera with that yaw (the box task)."""
    height = rng.uniform(1.0, 1.6)
    ceiling = height - rng.uniform(2.4, 3.0)
    lo = np.array([-rng.uniform(1.2, 3.0), ceiling, -rng.uniform(1.0, 3.0)])
    hi = np.array([rng.uniform(1.2, 3.0), height, rng.uniform(3.0, 6.0)])
    room = Room(lo=lo, hi=hi,
                floor_tint=rng.uniform(0.25, 0.65, 3), wall_tints=rng.uniform(0.35, 0.85, (4, 3)),
                ceiling_tint=np.full(3, rng.uniform(0.7, 0.9)), stripe_period=rng.uniform(0.25, 0.7),
                tile=rng.uniform(0.3, 0.8),
                light=np.array([rng.uniform(lo[0] + 0.5, hi[0] - 0.5), ceiling + 0.2,
                                rng.uniform(lo[2] + 0.5, hi[2] - 0.5)]))
    if target_yaw is not None:
        room.boxes.append(_box_in_view(rng, room, target_yaw))
        return room
    for _ in range(int(rng.integers(0, 4)) if n_boxes is None else n_boxes):
        b = _random_box(rng, room)
        if b is not None:
            room.boxes.append(b)
    return room


def _box(rng: np.random.Generator, room: Room, x: float, z: float) -> Box:
    size = np.array([rng.uniform(0.4, 1.2), rng.uniform(0.3, 1.1), rng.uniform(0.3, 0.9)])
    center = np.array([x, room.hi[1] - size[1] / 2, z])
    return Box(R=rot_y(np.array(rng.uniform(-np.pi, np.pi))), center=center, size=size,
               tint=rng.uniform(0.2, 0.9, 3))


def _random_box(rng: np.random.Generator, room: Room) -> Box | None:
    for _ in range(10):
        x = rng.uniform(room.lo[0] + 0.6, room.hi[0] - 0.6)
        z = rng.uniform(room.lo[2] + 0.6, room.hi[2] - 0.6)
        if np.hypot(x, z) > 1.4:            # keep the camera outside every box
            return _box(rng, room, x, z)
    return None


def _box_in_view(rng: np.random.Generator, room: Room, yaw: float) -> Box:
    # +yaw turns the camera right: its forward axis in the world is (sin yaw, 0, cos yaw)
    az = np.radians(yaw + rng.uniform(-15, 15))
    dist = rng.uniform(2.5, 5.0)
    x, z = dist * np.sin(az), dist * np.cos(az)
    room.lo[0], room.hi[0] = min(room.lo[0], x - 1.0), max(room.hi[0], x + 1.0)
    room.lo[2], room.hi[2] = min(room.lo[2], z - 1.0), max(room.hi[2], z + 1.0)
    return _box(rng, room, x, z)


def boxes_in_view(rng: np.random.Generator, room: Room, yaw: float, n: int, spread: float = 24.0,
                  max_down: float = 18.0) -> None:
    """Add ``n`` non-overlapping boxes to ``room`` in front of a camera with that yaw (degrees): azimuth
    U(yaw +- spread), 2-6 m away, centres at most ``max_down`` degrees below the horizon (in view of a level
    NYU camera), footprints (circles of the half-diagonal) disjoint (the detection task)."""
    placed: list[Box] = []
    while len(placed) < n:
        az, dist = np.radians(yaw + rng.uniform(-spread, spread)), rng.uniform(2.0, 6.0)
        b = _box(rng, room, dist * np.sin(az), dist * np.cos(az))
        r = np.hypot(b.size[0], b.size[2]) / 2
        if np.degrees(np.arctan2(b.center[1], dist)) <= max_down and all(np.hypot(*(b.center - o.center)[[0, 2]]) > r + np.hypot(o.size[0], o.size[2]) / 2 + 0.1 for o in placed):
            placed.append(b)
    for b in placed:
        r = np.hypot(b.size[0], b.size[2]) / 2 + 0.3
        room.lo[0], room.hi[0] = min(room.lo[0], b.center[0] - r), max(room.hi[0], b.center[0] + r)
        room.lo[2], room.hi[2] = min(room.lo[2], b.center[2] - r), max(room.hi[2], b.center[2] + r)
    room.boxes.extend(placed)


def _stripes(s: np.ndarray, period: float) -> np.ndarray:
    return 0.75 + 0.25 * np.sign(np.sin(2 * np.pi * s / period))


def _albedo(room: Room, surf: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Per-hit albedo (N, 3) from the surface id (0-3 walls, 4 ceiling, 5 floor, 6+ boxes)."""
    a = np.zeros((len(X), 3))
    wall = surf < 4
    if wall.any():
        along = np.where(surf[wall] < 2, X[wall, 2], X[wall, 0])
        a[wall] = room.wall_tints[surf[wall]] * _stripes(along, room.stripe_period)[:, None]
        base = wall.copy()
        base[wall] = X[wall, 1] > room.hi[1] - BASEBOARD_M
        a[base] = 0.15
    a[surf == 4] = room.ceiling_tint
    fl = surf == 5
    if fl.any():
        ix = np.floor(X[fl, 0] / room.tile) + np.floor(X[fl, 2] / room.tile)
        check = 0.8 + 0.2 * (ix % 2 == 0)
        grain = 0.9 + 0.1 * np.sin(2 * np.pi * X[fl, 0] / (room.tile / 3))
        a[fl] = room.floor_tint * (check * grain)[:, None]
    for i, b in enumerate(room.boxes):
        m = surf == 6 + i
        if m.any():
            local = (X[m] - b.center) @ b.R
            pat = 0.8 + 0.2 * np.sin(2 * np.pi * local.sum(1) / 0.25)
            a[m] = b.tint * pat[:, None]
    return a


def cast(room: Room, d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World rays d (N, 3) from the origin -> (t (N,), surface id (N,), world normal (N, 3)).

    The hit point is ``t * d``. The camera is inside the closed room, so every ray hits.
    """
    n = len(d)
    with np.errstate(divide="ignore", invalid="ignore"):
        tb = np.where(d > 0, room.hi / d, np.where(d < 0, room.lo / d, np.inf))   # (N, 3) exit per axis
    axis = np.argmin(tb, axis=1)
    t = tb[np.arange(n), axis]
    positive = d[np.arange(n), axis] > 0
    # surface ids: x lo/hi -> 0/1, z lo/hi -> 2/3, y lo (ceiling) -> 4, y hi (floor) -> 5
    surf = np.select([axis == 0, axis == 2], [positive.astype(int), 2 + positive], 4 + positive)
    normal = np.zeros((n, 3))
    normal[np.arange(n), axis] = np.where(positive, -1.0, 1.0)      # pointing into the room
    for i, b in enumerate(room.boxes):
        h = b.size / 2
        o = (-b.center) @ b.R                                        # origin in the box frame
        db = d @ b.R
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = (-h - o) / db, (h - o) / db
        tn = np.minimum(t1, t2)
        tmin = np.max(tn, axis=1)
        tmax = np.min(np.maximum(t1, t2), axis=1)
        hit = (tmax >= tmin) & (tmin > 0) & (tmin < t)
        if hit.any():
            face = np.argmax(tn[hit], axis=1)
            nl = np.zeros((int(hit.sum()), 3))
            nl[np.arange(len(face)), face] = -np.sign(db[hit][np.arange(len(face)), face])
            t[hit], surf[hit], normal[hit] = tmin[hit], 6 + i, nl @ b.R.T
    return t, surf, normal


def render(room: Room, R: np.ndarray, cam: Camera = NYU_CAMERA) -> tuple[np.ndarray, np.ndarray]:
    """Render the room from the camera with point transform ``R`` (3, 3) (X_cam = R X_world).

    Returns (image float32 (H, W, 3) in [0, 1], z-depth float32 (H, W) in metres, > 0 everywhere).
    """
    u, v = np.meshgrid(np.arange(cam.width, dtype=np.float64), np.arange(cam.height, dtype=np.float64))
    rays = np.stack([u, v, np.ones_like(u)], -1).reshape(-1, 3) @ cam.K_inv.T      # camera frame, z = 1
    d = rays @ R                                                                    # R^T per row: world
    t, surf, normal = cast(room, d)
    X = d * t[:, None]
    to_light = room.light - X
    r = np.linalg.norm(to_light, axis=1, keepdims=True)
    lambert = np.clip(np.einsum("ij,ij->i", normal, to_light / r), 0, None)
    shade = 0.35 + 0.65 * lambert * np.minimum(1.0, 4.0 / r[:, 0] ** 2)
    img = np.clip(_albedo(room, surf, X) * shade[:, None], 0, 1)
    z = t                                                                           # rays have z = 1
    return (img.reshape(cam.height, cam.width, 3).astype(np.float32),
            z.reshape(cam.height, cam.width).astype(np.float32))


def box_in_camera(box: Box, R: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The box as a camera-frame cuboid (Omni3D axes: x length, y height, z width):
    (R_obj (3, 3) object -> camera, centre (3,), size (3,))."""
    return R @ box.R, R @ box.center, box.size.copy()
