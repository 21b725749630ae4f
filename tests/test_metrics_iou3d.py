"""Exact IoU3D against independent oracles: shapely (BEV x height), scipy half-space intersection
+ convex hull, Monte-Carlo; invariances and edge cases (hypothesis)."""
from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from camrot.geometry.cuboids import cuboid_corners
from camrot.metrics.iou3d import box_volume, intersection_volume, iou3d, iou3d_bruteforce

shapely = pytest.importorskip("shapely")
from shapely.geometry import Polygon  # noqa: E402

spatial = pytest.importorskip("scipy.spatial")
from scipy.optimize import linprog  # noqa: E402
from scipy.spatial import ConvexHull, HalfspaceIntersection  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402


def boxes(R, c, e):
    return cuboid_corners(np.asarray(R, float), np.asarray(c, float), np.asarray(e, float))


def rot_y(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def random_boxes(rng, n, spread=1.0, size=(0.3, 2.0)):
    R = Rotation.random(n, random_state=int(rng.integers(1 << 31))).as_matrix()
    return boxes(R, rng.uniform(-spread, spread, (n, 3)), rng.uniform(*size, (n, 3)))


# ---- oracles -----------------------------------------------------------------------------

def halfspaces(corners):
    """scipy-style half-spaces [n, -d] (n.x - d <= 0) from the 6 faces of a box (by its hull)."""
    hull = ConvexHull(corners)
    eq = np.unique(np.round(hull.equations, 12), axis=0)
    return eq


def scipy_iou(ca, cb, thin=1e-9):
    """IoU by scipy; NaN (inconclusive) when the intersection is thinner than ``thin`` but not empty,
    where qhull cannot find a clearly interior point."""
    H = np.vstack([halfspaces(ca), halfspaces(cb)])
    # Chebyshev centre: max r s.t. n.x + r ||n|| <= -offset
    norm = np.linalg.norm(H[:, :3], axis=1)
    res = linprog(c=[0, 0, 0, -1], A_ub=np.c_[H[:, :3], norm], b_ub=-H[:, 3],
                  bounds=[(None, None)] * 3 + [(0, None)])
    va, vb = ConvexHull(ca).volume, ConvexHull(cb).volume
    if not res.success or res.x[3] <= 0:
        return 0.0
    if res.x[3] < thin:
        return float("nan")
    hs = HalfspaceIntersection(H, res.x[:3])
    inter = ConvexHull(hs.intersections).volume
    return inter / (va + vb - inter)


def shapely_iou_yaw(ca, cb):
    """Boxes rotated about camera y only: BEV polygon (x, z) intersection x y-overlap."""
    def poly(c):
        return Polygon(c[[0, 1, 5, 4]][:, [0, 2]])       # y = -H/2 face, in (x, z)
    inter2d = poly(ca).intersection(poly(cb)).area
    h = max(0.0, min(ca[:, 1].max(), cb[:, 1].max()) - max(ca[:, 1].min(), cb[:, 1].min()))
    inter = inter2d * h
    va = poly(ca).area * np.ptp(ca[:, 1])
    vb = poly(cb).area * np.ptp(cb[:, 1])
    return inter / (va + vb - inter)


def monte_carlo_iou(ca, cb, rng, n=2_000_000):
    lo = np.minimum(ca.min(0), cb.min(0))
    hi = np.maximum(ca.max(0), cb.max(0))
    P = rng.uniform(lo, hi, (n, 3))

    def inside(c, P):
        o = c[0]
        E = np.stack([c[1] - o, c[3] - o, c[4] - o], 1)
        u = np.linalg.solve(E, (P - o).T).T
        return ((u >= 0) & (u <= 1)).all(1)
    ia, ib = inside(ca, P), inside(cb, P)
    return (ia & ib).sum() / (ia | ib).sum()


# ---- oracle comparisons ------------------------------------------------------------------

def test_yaw_only_matches_shapely():
    rng = np.random.default_rng(1)
    n = 40
    A = boxes([rot_y(a) for a in rng.uniform(-np.pi, np.pi, n)], rng.uniform(-0.7, 0.7, (n, 3)),
              rng.uniform(0.5, 2.0, (n, 3)))
    B = boxes([rot_y(a) for a in rng.uniform(-np.pi, np.pi, n)], rng.uniform(-0.7, 0.7, (n, 3)),
              rng.uniform(0.5, 2.0, (n, 3)))
    got = iou3d(A, B)
    want = np.array([[shapely_iou_yaw(a, b) for b in B] for a in A])
    assert (want > 0).mean() > 0.5
    np.testing.assert_allclose(got, want, atol=1e-9)


def test_general_rotations_match_scipy_halfspace_hull():
    rng = np.random.default_rng(2)
    A, B = random_boxes(rng, 25), random_boxes(rng, 25)
    got = iou3d(A, B)
    want = np.array([[scipy_iou(a, b) for b in B] for a in A])
    assert (want > 0).mean() > 0.5
    np.testing.assert_allclose(got, want, atol=1e-7)


def test_general_rotations_match_monte_carlo():
    rng = np.random.default_rng(3)
    A, B = random_boxes(rng, 6, spread=0.3), random_boxes(rng, 6, spread=0.3)
    got = iou3d(A, B, aligned=True)
    for i in range(6):
        mc = monte_carlo_iou(A[i], B[i], rng)
        assert got[i] > 0.05
        assert abs(got[i] - mc) <= 0.01 * mc, (i, got[i], mc)


def test_matches_own_bruteforce_reference():
    rng = np.random.default_rng(4)
    A, B = random_boxes(rng, 20), random_boxes(rng, 30)
    np.testing.assert_allclose(iou3d(A, B), iou3d_bruteforce(A, B), atol=1e-9)


def test_real_omni3d_boxes(camrot_data):
    gt = json.loads((camrot_data / "omni3d_sunrgbd" / "omni3d_sunrgbd.json").read_text())
    C = np.array([a["bbox3D_cam"] for a in gt["annotations"]])
    got = iou3d(C, C)
    np.testing.assert_allclose(np.diag(got), 1.0, atol=1e-9)
    shifted = C + np.array([0.1, -0.05, 0.2])
    want = np.array([[scipy_iou(a, b) for b in shifted] for a in C])
    np.testing.assert_allclose(iou3d(C, shifted), want, atol=1e-7)


def test_against_pytorch3d_if_available():
    ops = pytest.importorskip("pytorch3d.ops")
    torch = pytest.importorskip("torch")
    rng = np.random.default_rng(5)
    A, B = random_boxes(rng, 20), random_boxes(rng, 20)
    _, iou_p3d = ops.box3d_overlap(torch.tensor(A, dtype=torch.float32), torch.tensor(B, dtype=torch.float32))
    np.testing.assert_allclose(iou3d(A, B), iou_p3d.numpy(), atol=1e-3)   # pytorch3d works in float32


# ---- analytic cases ----------------------------------------------------------------------

UNIT = boxes(np.eye(3)[None], np.zeros((1, 3)), np.ones((1, 3)))


def test_identical_nested_touching_disjoint():
    big = boxes(np.eye(3)[None], np.zeros((1, 3)), [[2.0, 2.0, 2.0]])
    assert abs(iou3d(UNIT, UNIT)[0, 0] - 1.0) < 1e-12
    assert abs(iou3d(UNIT, big)[0, 0] - 1 / 8) < 1e-12            # nested
    R = Rotation.from_euler("xyz", [10, 20, 30], degrees=True).as_matrix()
    inner = boxes(R[None], [[0.1, 0, 0]], [[0.5, 0.4, 0.3]])
    assert abs(iou3d(inner, big)[0, 0] - 0.06 / 8) < 1e-12         # rotated, nested
    touch = boxes(np.eye(3)[None], [[1.0, 0.3, -0.2]], np.ones((1, 3)))
    assert iou3d(UNIT, touch)[0, 0] == 0.0                          # face contact
    edge = boxes(np.eye(3)[None], [[1.0, 1.0, 0.0]], np.ones((1, 3)))
    assert iou3d(UNIT, edge)[0, 0] == 0.0                           # edge contact
    far = boxes(np.eye(3)[None], [[5.0, 0, 0]], np.ones((1, 3)))
    assert iou3d(UNIT, far)[0, 0] == 0.0


def test_coplanar_faces():
    half = boxes(np.eye(3)[None], [[0.5, 0, 0]], np.ones((1, 3)))   # shares 4 face planes
    assert abs(iou3d(UNIT, half)[0, 0] - 1 / 3) < 1e-12
    quarter = boxes(np.eye(3)[None], [[0.5, 0.5, 0]], np.ones((1, 3)))
    assert abs(iou3d(UNIT, quarter)[0, 0] - 0.25 / 1.75) < 1e-12
    flush = boxes(np.eye(3)[None], [[0.25, 0, 0]], [[0.5, 1.0, 1.0]])  # inside, sharing 5 faces
    assert abs(iou3d(UNIT, flush)[0, 0] - 0.5) < 1e-12
    # rotated 90 degrees about y: the same set of points
    R90 = boxes(rot_y(np.pi / 2)[None], np.zeros((1, 3)), np.ones((1, 3)))
    assert abs(iou3d(UNIT, R90)[0, 0] - 1.0) < 1e-12


def test_rotated_45_about_y():
    # unit cube vs itself turned 45 deg about y: BEV octagon area 2(sqrt2 - 1), height 1
    B = boxes(rot_y(np.pi / 4)[None], np.zeros((1, 3)), np.ones((1, 3)))
    inter = 2 * (np.sqrt(2) - 1)
    assert abs(iou3d(UNIT, B)[0, 0] - inter / (2 - inter)) < 1e-12


def test_mirrored_corner_order_same_set():
    # corners listed for a left-handed frame (det < 0) describe the same box
    rng = np.random.default_rng(6)
    A, B = random_boxes(rng, 10, 0.5), random_boxes(rng, 10, 0.5)
    Bm = B[:, [4, 5, 6, 7, 0, 1, 2, 3]]                              # z-reversed order: same corners
    np.testing.assert_allclose(iou3d(A, Bm), iou3d(A, B), atol=1e-12)


def test_shapes_volumes_and_empty():
    rng = np.random.default_rng(7)
    A, B = random_boxes(rng, 3), random_boxes(rng, 5)
    assert iou3d(A, B).shape == (3, 5)
    assert iou3d(A, B[:3], aligned=True).shape == (3,)
    assert iou3d(A[:0], B).shape == (0, 5)
    assert iou3d(A, B[:0]).shape == (3, 0)
    e = rng.uniform(0.5, 2, (4, 3))
    np.testing.assert_allclose(box_volume(boxes(np.repeat(np.eye(3)[None], 4, 0), np.zeros((4, 3)), e)),
                               e.prod(1), rtol=1e-12)
    np.testing.assert_allclose(intersection_volume(UNIT, UNIT), [[1.0]], rtol=1e-12)


def test_errors():
    with pytest.raises(ValueError, match="shape"):
        iou3d(np.zeros((2, 4, 3)), UNIT)
    flat = boxes(np.eye(3)[None], np.zeros((1, 3)), [[1.0, 0.0, 1.0]])
    with pytest.raises(ValueError, match="degenerate"):
        iou3d(flat, UNIT)
    with pytest.raises(ValueError, match="corner order"):
        iou3d(UNIT[:, [0, 1, 3, 2, 4, 5, 7, 6]], UNIT)                # KITTI-like swap
    bad = UNIT.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        iou3d(bad, UNIT)
    with pytest.raises(ValueError, match="aligned"):
        iou3d(UNIT, np.concatenate([UNIT, UNIT]), aligned=True)


def test_large_offset_and_float32():
    rng = np.random.default_rng(8)
    A, B = random_boxes(rng, 8, 0.5), random_boxes(rng, 8, 0.5)
    ref = iou3d(A, B)
    off = np.array([1e4, -3e3, 5e3])
    np.testing.assert_allclose(iou3d(A + off, B + off), ref, atol=1e-9)
    np.testing.assert_allclose(np.diag(iou3d(A + off, A + off)), 1.0, atol=1e-9)
    np.testing.assert_allclose(np.diag(iou3d(A.astype(np.float32), A.astype(np.float32))), 1.0, atol=1e-9)


# ---- properties --------------------------------------------------------------------------

angles = st.floats(-np.pi, np.pi, allow_nan=False)
sizes = st.floats(0.05, 3.0)
coords = st.floats(-1.5, 1.5)


@st.composite
def box_pairs(draw):
    def one():
        R = Rotation.from_euler("zyx", [draw(angles), draw(angles), draw(angles)]).as_matrix()
        return boxes(R[None], [[draw(coords), draw(coords), draw(coords)]], [[draw(sizes), draw(sizes), draw(sizes)]])
    return one(), one()


@settings(max_examples=150, deadline=None)
@given(box_pairs(), st.floats(-100, 100), st.floats(-100, 100), st.floats(-100, 100), angles, angles, angles,
       st.floats(1e-3, 1e3))
def test_invariances(pair, tx, ty, tz, a1, a2, a3, scale):
    A, B = pair
    base = iou3d(A, B)[0, 0]
    assert 0.0 <= base <= 1.0
    assert abs(iou3d(B, A)[0, 0] - base) < 1e-9
    t = np.array([tx, ty, tz])
    assert abs(iou3d(A + t, B + t)[0, 0] - base) < 1e-9
    R = Rotation.from_euler("zyx", [a1, a2, a3]).as_matrix()
    assert abs(iou3d(A @ R.T, B @ R.T)[0, 0] - base) < 1e-9
    assert abs(iou3d(A * scale, B * scale)[0, 0] - base) < 1e-9
    assert abs(iou3d(A, A)[0, 0] - 1.0) < 1e-9


@settings(max_examples=60, deadline=None)
@given(box_pairs())
def test_property_matches_scipy(pair):
    A, B = pair
    assert abs(iou3d(A, B)[0, 0] - scipy_iou(A[0], B[0])) < 1e-7


# ---- near-degenerate configurations ------------------------------------------------------

GRID_ROTS = [rot_y(np.radians(a)) for a in (0, 45, 90, 180)] + [
    Rotation.from_euler("xyz", [90, 0, 45], degrees=True).as_matrix(),
    Rotation.from_euler("xyz", [45, 45, 0], degrees=True).as_matrix()]


def grid_boxes(rng, n, eps):
    """Boxes with shared orientations, centres and sizes on a 0.25 m grid (many coincident faces,
    edges and vertices), optionally turned by random rotations of about ``eps`` rad."""
    R = np.stack([GRID_ROTS[i] for i in rng.integers(0, len(GRID_ROTS), n)])
    if eps:
        R = R @ Rotation.from_rotvec(rng.normal(0, eps, (n, 3))).as_matrix()
    return boxes(R, rng.integers(-4, 5, (n, 3)) * 0.25, rng.integers(1, 5, (n, 3)) * 0.5)


def test_grid_coincidences_match_bruteforce():
    rng = np.random.default_rng(10)
    A, B = grid_boxes(rng, 40, 0.0), grid_boxes(rng, 40, 0.0)
    got = iou3d(A, B)
    assert (got > 0).mean() > 0.3
    np.testing.assert_allclose(got, iou3d_bruteforce(A, B), atol=1e-9)


@pytest.mark.parametrize("eps", [1e-15, 1e-13, 1e-11, 1e-9])
def test_nearly_coincident_faces_match_scipy(eps):
    # Regression: a face nearly parallel to a clipping plane (offset ~1e-12) once produced an
    # extrapolated intersection point and a wrong volume.
    worst = 0.0
    for seed in (113, 131, 154):                         # seeds where the old code was wrong
        rng = np.random.default_rng(seed)
        A, B = grid_boxes(rng, 20, eps), grid_boxes(rng, 20, eps)
        got = iou3d(A, B)
        want = np.array([[scipy_iou(a, b, thin=1e-6) for b in B] for a in A])
        known = np.isfinite(want)
        assert known.mean() > 0.9
        worst = max(worst, np.abs(got - want)[known].max())
    assert worst < 1e-6


# ---- boxes from public pytorch3d bug reports (inputs quoted from the issues; answers from our oracles)

# facebookresearch/pytorch3d#1082 (comment 2023-11-12): box3d_overlap returned IoU 1.23788 on CUDA.
P3D_1082_A = [[19.7804, -4.8337, -1.2441], [24.3597, -4.8431, -1.2441], [24.3648, -2.3689, -1.2441],
              [19.7855, -2.3595, -1.2441], [19.7804, -4.8337, 0.8192], [24.3597, -4.8431, 0.8192],
              [24.3648, -2.3689, 0.8192], [19.7855, -2.3595, 0.8192]]
P3D_1082_B = [[19.8159, -4.8659, -1.2500], [24.4267, -4.8794, -1.2500], [24.4341, -2.3641, -1.2500],
              [19.8233, -2.3506, -1.2500], [19.8159, -4.8659, 0.8500], [24.4267, -4.8794, 0.8500],
              [24.4341, -2.3641, 0.8500], [19.8233, -2.3506, 0.8500]]
# facebookresearch/pytorch3d#1551: a box in city coordinates gave IoU 0.5 with itself.
P3D_1551_A = [[-24931.9805, 40325.3438, -254.5391], [-24931.1562, 40325.4336, -254.5391],
              [-24931.3105, 40326.8789, -254.5391], [-24932.1348, 40326.7891, -254.5391],
              [-24931.9805, 40325.3438, -253.7584], [-24931.1562, 40325.4336, -253.7584],
              [-24931.3105, 40326.8789, -253.7584], [-24932.1348, 40326.7891, -253.7584]]
# facebookresearch/pytorch3d#1429 case 1: results varied with the boxes' scale (pixel units, z = +-1).
P3D_1429_A = [[844.4573, 545.2485, 1.0], [876.2981, 549.7680, 1.0], [865.3027, 627.2315, 1.0],
              [833.4619, 622.7120, 1.0], [844.4573, 545.2485, -1.0], [876.2981, 549.7680, -1.0],
              [865.3027, 627.2315, -1.0], [833.4619, 622.7120, -1.0]]
P3D_1429_B = [[847.1049, 545.0182, 1.0], [878.9629, 550.2360, 1.0], [866.2220, 628.0273, 1.0],
              [834.3640, 622.8095, 1.0], [847.1049, 545.0182, -1.0], [878.9629, 550.2360, -1.0],
              [866.2220, 628.0273, -1.0], [834.3640, 622.8095, -1.0]]


def test_pytorch3d_issue_1429_scale_and_offset():
    a, b = np.array([P3D_1429_A]), np.array([P3D_1429_B])
    got = iou3d(a, b)[0, 0]
    assert got == pytest.approx(scipy_iou(a[0], b[0]), abs=1e-6)
    off = a.mean(axis=(0, 1))
    for scale in (1e-3, 1e-2, 1.0, 1e2):
        assert iou3d((a - off) * scale, (b - off) * scale)[0, 0] == pytest.approx(got, abs=1e-9)


def test_pytorch3d_issue_boxes():
    a = np.array([P3D_1082_A], dtype=np.float32)
    b = np.array([P3D_1082_B], dtype=np.float32)
    got = iou3d(a, b)[0, 0]
    assert 0.0 < got <= 1.0
    assert got == pytest.approx(scipy_iou(a[0].astype(float), b[0].astype(float)), abs=1e-6)
    assert got == pytest.approx(iou3d(a - a.mean(axis=(0, 1)), b - a.mean(axis=(0, 1)))[0, 0], abs=1e-6)
    c = np.array([P3D_1551_A], dtype=np.float32)
    assert iou3d(c, c)[0, 0] == pytest.approx(1.0, abs=1e-9)
    c64 = c.astype(np.float64)                               # (a float32 shift at 4e4 m would round by 4 mm)
    local = c64 - c64.mean(axis=(0, 1))
    d = np.array([0.2, 0.05, 0.0])
    assert iou3d(c64, c64 + d)[0, 0] == pytest.approx(iou3d(local, local + d)[0, 0], abs=1e-9)
    assert iou3d(c64, c64 + d)[0, 0] == pytest.approx(scipy_iou(local[0], local[0] + d), abs=1e-7)


def test_thin_and_elongated_boxes_yaw_only():
    # thickness 1e-4 m next to 10 m lengths (aspect 1e5): still exact against shapely
    rng = np.random.default_rng(11)
    n = 12
    ext = np.c_[rng.uniform(5, 10, n), rng.uniform(1e-4, 1e-3, n), rng.uniform(0.01, 0.1, n)]
    A = boxes([rot_y(a) for a in rng.uniform(-0.3, 0.3, n)], np.c_[rng.uniform(-0.5, 0.5, n), rng.uniform(-2e-4, 2e-4, n),
              rng.uniform(-0.05, 0.05, n)], ext)
    B = boxes([rot_y(a) for a in rng.uniform(-0.3, 0.3, n)], np.c_[rng.uniform(-0.5, 0.5, n), rng.uniform(-2e-4, 2e-4, n),
              rng.uniform(-0.05, 0.05, n)], ext[::-1])
    got = iou3d(A, B)
    want = np.array([[shapely_iou_yaw(a, b) for b in B] for a in A])
    assert (want > 0).mean() > 0.5
    np.testing.assert_allclose(got, want, atol=1e-9)


def test_blocked_evaluation_matches():
    from camrot.metrics.iou3d import _pairwise
    rng = np.random.default_rng(12)
    A, B = random_boxes(rng, 13), random_boxes(rng, 9)
    full = _pairwise(A, B, aligned=False)[0]
    for block in (1, 7, 50):
        np.testing.assert_allclose(_pairwise(A, B, aligned=False, block=block)[0], full, atol=1e-14)
        np.testing.assert_allclose(_pairwise(A, B[:9].repeat(2, 0)[:13], aligned=True, block=block)[0],
                                   _pairwise(A, B[:9].repeat(2, 0)[:13], aligned=True)[0], atol=1e-14)


# ---- fast paths: exact rejection, one fit per box, chunks ordered by the planes crossed -----

def clip_only(A, B):
    """Intersection volumes of aligned pairs by the clipper alone, one pair per call: no bounding
    sphere, separating-axis or containment shortcut, and no plane skipped for a chunk."""
    from camrot.metrics.iou3d import _clip_volume, fit_boxes
    ca, EA = fit_boxes(A)
    cb, EB = fit_boxes(B)
    out = np.zeros(len(A))
    for i in range(len(A)):
        inv = np.linalg.inv(EA[i])
        v, ok = _clip_volume((inv @ (cb[i] - ca[i]))[None], (inv @ EB[i])[None])
        assert ok.all()
        out[i] = v[0] * abs(np.linalg.det(EA[i]))
    return out


@st.composite
def touching_pairs(draw, n=12):
    """Pairs of boxes at distances around contact: centres (r_A + r_B) * f apart, f in [0.2, 1.1]
    of the circumradii's sum, so that spheres overlap and the boxes may or may not meet."""
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    flat = draw(st.booleans())                            # yaw-only pairs share the y axis (coplanar faces)
    def rots():
        return np.stack([rot_y(a) for a in rng.uniform(-np.pi, np.pi, n)]) if flat else \
            Rotation.random(n, random_state=int(rng.integers(1 << 31))).as_matrix()
    ea, eb = rng.uniform(0.2, 3.0, (n, 3)), rng.uniform(0.2, 3.0, (n, 3))
    ra, rb = np.linalg.norm(ea, axis=1) / 2, np.linalg.norm(eb, axis=1) / 2
    d = rng.normal(size=(n, 3))
    if flat:
        d[:, 1] *= 0.1
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    ca = rng.uniform(-20, 20, (n, 3))
    cb = ca + d * ((ra + rb) * rng.uniform(0.2, 1.1, n))[:, None]
    return boxes(rots(), ca, ea), boxes(rots(), cb, eb)


@settings(max_examples=60, deadline=None)
@given(touching_pairs())
def test_rejection_never_drops_an_overlapping_pair(pair):
    # the shortcuts (spheres, separating axes, containment) must give exactly what the clipper gives
    A, B = pair
    fast = intersection_volume(A, B, aligned=True)
    slow = clip_only(A, B)
    vol = np.minimum(box_volume(A), box_volume(B))
    assert ((slow > 1e-12 * vol) <= (fast > 0)).all()      # no pair with a positive volume is rejected
    np.testing.assert_allclose(fast, slow, rtol=1e-9, atol=1e-12 * vol.max())


def test_rejection_and_clipper_match_bruteforce_near_contact():
    rng = np.random.default_rng(21)
    for flat in (False, True):
        n = 40
        R = np.stack([rot_y(a) for a in rng.uniform(-3, 3, 2 * n)]) if flat else \
            Rotation.random(2 * n, random_state=5).as_matrix()
        e = rng.uniform(0.3, 2.5, (2 * n, 3))
        ca = rng.uniform(-5, 5, (n, 3))
        cb = ca + rng.normal(size=(n, 3)) * 1.2
        A, B = boxes(R[:n], ca, e[:n]), boxes(R[n:], cb, e[n:])
        got = iou3d(A, B, aligned=True)
        want = np.array([iou3d_bruteforce(A[i:i + 1], B[i:i + 1])[0, 0] for i in range(n)])
        assert ((got > 0) == (want > 1e-12)).all()
        np.testing.assert_allclose(got, want, atol=1e-9)


def test_fitted_pairs_equal_iou3d():
    # pair_intersections on boxes fitted once gives iou3d's aligned result (up to the common offset)
    from camrot.metrics.iou3d import fitted, iou_from_volumes, pair_intersections
    rng = np.random.default_rng(22)
    A, B = random_boxes(rng, 30), random_boxes(rng, 20)
    fa, fb = fitted(A), fitted(B)
    ia, ib = rng.integers(0, 30, 200), rng.integers(0, 20, 200)
    got = iou_from_volumes(pair_intersections(fa, fb, ia, ib), fa.volume[ia], fb.volume[ib])
    np.testing.assert_allclose(got, iou3d(A, B)[ia, ib], atol=1e-13)
    assert (got > 0).mean() > 0.3
    np.testing.assert_array_equal(fa.volume, box_volume(A))
    # the circumradius is the farthest corner from the centre
    np.testing.assert_allclose(fa.radius, np.linalg.norm(A - A.mean(1, keepdims=True), axis=2).max(1), rtol=1e-12)


def test_plane_ordered_chunks_equal_one_pair_per_chunk():
    # the clipper skips the planes that no pair of a chunk crosses; chunking must not change results
    from camrot.metrics.iou3d import _pair_volumes, fit_boxes
    rng = np.random.default_rng(23)
    A, B = random_boxes(rng, 300, spread=0.8), random_boxes(rng, 300, spread=0.8)
    ca, EA = fit_boxes(A)
    cb, EB = fit_boxes(B)
    ref = _pair_volumes(ca, EA, cb, EB, chunk=1)
    assert (ref > 0).mean() > 0.5
    for chunk in (7, 64, 512):
        np.testing.assert_allclose(_pair_volumes(ca, EA, cb, EB, chunk=chunk), ref, rtol=1e-12, atol=1e-15)


def test_fitted_pose_equals_fitting_its_corners():
    # a box given as (R, center, size) is fitted straight from the pose: the same box as fitting its corners
    from camrot.metrics.iou3d import fitted, fitted_pose, iou_from_volumes, pair_intersections
    rng = np.random.default_rng(24)
    n = 200
    R = Rotation.random(n, random_state=1).as_matrix()
    R[::3] *= rng.uniform(0.5, 2.0, (len(R[::3]), 1, 3))        # not orthonormal: any linear map is a box
    R[1::5, :, 0] *= -1                                           # mirrored
    c, size = rng.uniform(-1, 1, (n, 3)) + [0, 0, 30], rng.uniform(0.05, 2.0, (n, 3))
    size[::7, 1] *= -1
    fp, fc = fitted_pose(R, c, size), fitted(boxes(R, c, size))
    for a, b in zip(fp, fc):
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-13)
    ia, ib = rng.integers(0, n, 3000), rng.integers(0, n, 3000)
    got = iou_from_volumes(pair_intersections(fp, fp, ia, ib), fp.volume[ia], fp.volume[ib])
    want = iou_from_volumes(pair_intersections(fc, fc, ia, ib), fc.volume[ia], fc.volume[ib])
    assert (want > 0).mean() > 0.1
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-13)
    assert ((got > 0) == (want > 0)).all()
    with pytest.raises(ValueError, match=r"degenerate"):
        fitted_pose(R[:3], c[:3], np.array([[1.0, 1.0, 1.0], [1.0, 0.0, 1.0], [1.0, 1.0, 1.0]]), ids=np.array([5, 6, 7]))
    with pytest.raises(ValueError, match=r"boxes \[6\] have a non-finite"):
        fitted_pose(R[:3], np.array([[0.0, 0, 0], [np.nan, 0, 0], [0, 0, 0]]), size[:3], ids=np.array([5, 6, 7]))


def test_blocked_fit_equals_numpy_reductions():
    # _fit works block by block with the sums written out; bit for bit numpy's mean, det, norm and cross
    from camrot.geometry.mirrors import CORNER_SIGNS
    from camrot.metrics.iou3d import _face_areas, _fit
    rng = np.random.default_rng(25)
    n = 1000
    k = boxes(Rotation.random(n, random_state=2).as_matrix(), rng.normal(0, 30, (n, 3)), rng.uniform(0.01, 5, (n, 3)))
    k += rng.normal(0, 1e-6, k.shape)
    center, E, vol, radius = _fit(k, "k")
    for block in (1, 7, 256):
        for a, b in zip(_fit(k, "k", block=block), (center, E, vol, radius)):
            np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(center, k.mean(axis=1))
    np.testing.assert_array_equal(E, (np.swapaxes(k, 1, 2).reshape(-1, 8) @ CORNER_SIGNS).reshape(n, 3, 3) / 4.0)
    np.testing.assert_array_equal(vol, np.abs(np.linalg.det(E)))
    half = 0.5 * np.einsum("nij,kj->nki", E, CORNER_SIGNS)
    np.testing.assert_allclose(radius, np.linalg.norm(half, axis=2).max(axis=1), rtol=1e-15)
    want = np.stack([np.linalg.norm(np.cross(E[:, :, (j + 1) % 3], E[:, :, (j + 2) % 3]), axis=-1) for j in range(3)], -1)
    np.testing.assert_array_equal(_face_areas(E), want)
