"""Exact volumetric IoU of oriented cuboids (numpy only, float64).

Algorithm (per pair A, B), see docs/metrics.md:

1. Fit each box as a parallelepiped ``center + E @ (s / 2)``, s in {-1, 1}^3, from its 8 corners
   in Omni3D / pytorch3d order; corners that are not a parallelepiped in that order, or a box with
   no volume, raise ``ValueError``.
2. Map B affinely into A's frame, where A is the unit cube [-1/2, 1/2]^3 (volumes scale by
   vol(A); convexity and intersections are preserved). This also removes any common offset.
3. Exact-preserving rejection: bounding spheres, then the 15-axis separating-axis test
   (IoU = 0); containment of one box in the other (intersection = the smaller box).
4. Otherwise clip B by the planes of the unit cube that it crosses. B, a convex polyhedron, is
   stored as its directed edges, each once, indexed by its two faces (Sutherland-Hodgman per
   face: every face that crosses the plane gets a closing edge exit -> entry, which it shares
   with the new cap face, so no vertex ordering is ever needed). New vertices are computed with
   a formula symmetric in the two edge ends, so shared vertices stay bitwise equal.
5. Volume by the divergence theorem: V = 1/6 sum_f q_f . sum_(e in f) (a_e x b_e), q_f a point
   on face f's plane.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from ..geometry.checks import flag, real_array
from ..geometry.mirrors import CORNER_SIGNS

__all__ = ["iou3d", "intersection_volume", "box_volume", "fit_boxes", "iou3d_bruteforce", "Fitted", "fitted",
           "fitted_pose", "pair_intersections", "iou_from_volumes"]

#: Tolerance on the parallelepiped fit of the 8 corners: residual / largest edge (or 16 ulps of the
#: input dtype at its largest coordinate, whichever is larger, for float32 input far from the origin).
CORNER_RTOL = 1e-3
#: A box whose smallest thickness is below this fraction of its largest edge is degenerate.
THICKNESS_RTOL = 1e-9
#: Classification band in A's unit-cube frame (a vertex this close to a plane counts as on it).
_TOL = 1e-12


def _face_loops() -> list[np.ndarray]:
    """Corner signs (4, 3) of each face (+x, -x, +y, -y, +z, -z), counter-clockwise about the
    outward normal when det(E) > 0."""
    loops = []
    for j in range(3):
        p, q = (j + 1) % 3, (j + 2) % 3
        for sj in (1.0, -1.0):
            loop = []
            for sp, sq in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                v = np.zeros(3)
                v[j], v[p], v[q] = sj, sp, sq
                loop.append(v)
            loops.append(np.array(loop if sj > 0 else loop[::-1]))
    return loops


_FACE_LOOPS = _face_loops()
#: The cube's clipping planes (axis, sign): sign * u[axis] <= 1/2.
_PLANES = [(0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0), (2, 1.0), (2, -1.0)]
_FACE_NORMAL_SIGNS = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)


def _edge_tables() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Edges indexed by their two faces (f < g) at ``g (g - 1) / 2 + f``, so the edges among faces
    0..n-1 are a prefix. Returns first (66,), second (66,) face of each index, and the box's 12
    edges as (index, start signs (3,), end signs (3,)) oriented counter-clockwise for the first face."""
    first = np.array([f for g in range(12) for f in range(g)])
    second = np.array([g for g in range(12) for f in range(g)])
    rows = []
    for f, loop in enumerate(_FACE_LOOPS):
        axis_f = int(np.flatnonzero(_FACE_NORMAL_SIGNS[f])[0])
        for v in range(4):
            s0, s1 = loop[v], loop[(v + 1) % 4]
            c = [j for j in range(3) if j != axis_f and s0[j] == s1[j]][0]   # fixed coordinate -> neighbour
            g = 2 * c + (0 if s0[c] > 0 else 1)
            if f < g:
                rows.append((g * (g - 1) // 2 + f, s0, s1))
    rows.sort(key=lambda r: r[0])
    idx = np.array([r[0] for r in rows])
    signs = np.stack([np.stack([r[1], r[2]]) for r in rows])             # (12, 2, 3)
    return first, second, np.concatenate([idx[:, None, None].repeat(3, 2), signs], axis=1)


_EDGE_FIRST, _EDGE_SECOND, _BOX_EDGES = _edge_tables()
_BOX_EDGE_IDX = _BOX_EDGES[:, 0, 0].astype(int)          # (12,) slots of the box's edges
_BOX_EDGE_SIGNS = _BOX_EDGES[:, 1:, :]                     # (12, 2 ends, 3 signs)


#: The corner (index into CORNER_SIGNS) at each end of each box edge, (12, 2).
_BOX_EDGE_CORNERS = np.array([[int(np.flatnonzero((CORNER_SIGNS == sg).all(1))[0]) for sg in e] for e in _BOX_EDGE_SIGNS])
_CORNER_SIGNS_T = np.ascontiguousarray(CORNER_SIGNS.T)


def _corner_offsets(E: np.ndarray) -> np.ndarray:
    """``E @ CORNER_SIGNS[k]`` (N, 8, 3) for edge matrices E (N, 3, 3): one flat matrix product."""
    return np.swapaxes((E.reshape(-1, 3) @ _CORNER_SIGNS_T).reshape(len(E), 3, 8), 1, 2)


def _fit(corners: Any, name: str, ids: np.ndarray | None = None, block: int = 8192
         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`fit_boxes` -> (center, E, volume (N,), circumradius (N,)); errors name box ``ids[k]``
    (default k). Computed ``block`` boxes at a time, so that the intermediates stay in cache."""
    c = real_array(name, corners, finite=False)
    if c.ndim != 3 or c.shape[1:] != (8, 3):
        raise ValueError(f"{name} must have shape (N, 8, 3), got {c.shape}")
    if not np.isfinite(c).all():
        bad = np.flatnonzero(~np.isfinite(c).all(axis=(1, 2)))
        raise ValueError(f"{name}: boxes {_named(bad, ids)} have non-finite corners")
    N = len(c)
    if N == 0:
        return np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros(0), np.zeros(0)
    parts = [_fit_block(c[s:s + block]) for s in range(0, N, block)]
    center, E, resid, scale, absmax, vol, areas, radius = (np.concatenate(x) for x in zip(*parts))
    # allow the input's own rounding (e.g. float32 corners far from the origin)
    eps = np.finfo(np.asarray(corners).dtype).eps if np.issubdtype(np.asarray(corners).dtype, np.floating) else 0.0
    tol = np.maximum(CORNER_RTOL * scale, 16 * eps * absmax) if eps else CORNER_RTOL * scale
    bad = np.flatnonzero(~(resid <= tol))
    if len(bad):
        raise ValueError(
            f"{name}: boxes {_named(bad, ids)} do not form a cuboid in Omni3D/pytorch3d corner order "
            f"(fit residual {resid[bad[0]]:.3g} vs largest edge {scale[bad[0]]:.3g}); "
            "expected v0(-,-,-) v1(+,-,-) v2(+,+,-) v3(-,+,-) v4(-,-,+) v5(+,-,+) v6(+,+,+) v7(-,+,+)")
    _refuse_degenerate(vol, areas, scale, name, ids)
    return center, E, vol, radius


def _fit_block(c: np.ndarray) -> tuple[np.ndarray, ...]:
    """For corners c (n, 8, 3) float64: centre (n, 3), E (n, 3, 3), fit residual (largest corner distance),
    largest edge, largest |coordinate|, volume (n,), face areas (n, 3) and circumradius (n,). Sums are
    written out in numpy's own order for these reductions (the mean over the corners, the norms), so the
    results are those of ``c.mean(axis=1)``, ``np.linalg.norm`` and ``np.cross``, bit for bit."""
    n = len(c)
    cT = np.swapaxes(c, 1, 2).reshape(-1, 8)             # (3n, 8): one row per box and coordinate
    s = cT[:, 0] + cT[:, 1]                              # the mean over the 8 corners, left to right
    for k in range(2, 8):
        s += cT[:, k]
    s /= 8.0
    # E[:, :, j] = (sum of the corners with sign + on axis j - those with sign -) / 4: one flat product
    E = (cT @ CORNER_SIGNS).reshape(n, 3, 3) / 4.0
    half = 0.5 * (E.reshape(-1, 3) @ _CORNER_SIGNS_T)    # (3n, 8) fitted corners about the centre
    d = s[:, None] + half
    d -= cT
    d *= d
    resid = np.sqrt(_sum3(d.reshape(n, 3, 8)).max(axis=1))      # largest corner distance
    scale = np.sqrt(_sum3(E * E).max(axis=1))            # largest edge length
    absmax = np.abs(c.reshape(n, 24)).max(axis=1)
    vol = np.abs(np.linalg.det(E))
    areas = _face_areas(E)
    radius = np.sqrt(_sum3((half * half).reshape(n, 3, 8)).max(axis=1))
    return s.reshape(n, 3), E, resid, scale, absmax, vol, areas, radius


def _sum3(x: np.ndarray) -> np.ndarray:
    """x[:, 0] + x[:, 1] + x[:, 2] for x (n, 3, m): the sum over axis 1, as numpy's reduction orders it."""
    out = x[:, 0] + x[:, 1]
    out += x[:, 2]
    return out


def _face_normals(E: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
    """The x, y, z components of the face normals e1 x e2, e2 x e0, e0 x e1 of E (n, 3, 3) with columns e_j
    (explicit: np.cross is several times slower; the same products and differences, so the same bits)."""
    (x0, x1, x2), (y0, y1, y2), (z0, z1, z2) = E[:, 0].T, E[:, 1].T, E[:, 2].T     # columns e_j = (x_j, y_j, z_j)
    cx = [y1 * z2 - z1 * y2, y2 * z0 - z2 * y0, y0 * z1 - z0 * y1]
    cy = [z1 * x2 - x1 * z2, z2 * x0 - x2 * z0, z0 * x1 - x0 * z1]
    cz = [x1 * y2 - y1 * x2, x2 * y0 - y2 * x0, x0 * y1 - y0 * x1]
    return cx, cy, cz


def _face_areas(E: np.ndarray, normals: tuple[list[np.ndarray], ...] | None = None) -> np.ndarray:
    """(n, 3) areas of the faces spanned by the other two edges of E (n, 3, 3) (the norms of its face normals)."""
    cx, cy, cz = _face_normals(E) if normals is None else normals
    return np.sqrt(np.stack([cx[j] * cx[j] + cy[j] * cy[j] + cz[j] * cz[j] for j in range(3)], axis=1))


def _named(bad: np.ndarray, ids: np.ndarray | None) -> list[int]:
    """The first 10 of the boxes ``bad`` (positions), as ``ids`` numbers them."""
    return (bad[:10] if ids is None else np.asarray(ids)[bad[:10]]).tolist()


def _refuse_degenerate(vol: np.ndarray, areas: np.ndarray, scale: np.ndarray, name: str,
                       ids: np.ndarray | None) -> None:
    """Raise for boxes thinner than ``THICKNESS_RTOL`` of their largest edge ``scale`` (N,); the thickness along
    axis j is the volume (N,) over the area (N, 3) of the face spanned by the other two edges."""
    with np.errstate(divide="ignore", invalid="ignore"):
        thick = np.where(areas > 0, vol[:, None] / np.where(areas > 0, areas, 1.0), 0.0).min(axis=1)
    bad = np.flatnonzero(~(thick > THICKNESS_RTOL * scale))
    if len(bad):
        raise ValueError(f"{name}: boxes {_named(bad, ids)} are degenerate (zero volume: smallest thickness "
                         f"{thick[bad[0]]:.3g} for largest edge {scale[bad[0]]:.3g})")


def fit_boxes(corners: Any, name: str = "corners") -> tuple[np.ndarray, np.ndarray]:
    """Fit parallelepipeds to (N, 8, 3) corners in Omni3D order.

    Returns ``center`` (N, 3) and ``E`` (N, 3, 3) whose columns are the full edge vectors along
    the object's x, y, z axes (corner i = center + E @ CORNER_SIGNS[i] / 2). Raises ``ValueError``
    for non-finite input, corners that do not form a parallelepiped in that order, or boxes with
    (near) zero volume.
    """
    return _fit(corners, name)[:2]


def box_volume(corners: Any) -> np.ndarray:
    """Volumes (N,) of (N, 8, 3) boxes (Omni3D corner order)."""
    _, E = fit_boxes(corners)
    return np.abs(np.linalg.det(E))


def _clip_volume(cb: np.ndarray, EB: np.ndarray, band: float = _TOL) -> tuple[np.ndarray, np.ndarray]:
    """Volume of (unit cube [-1/2,1/2]^3) ∩ B for parallelepipeds B = (cb (P,3), EB (P,3,3)).

    B is kept as its edges, each stored once at the index of its two faces (f < g) and oriented
    counter-clockwise for f (for g it is the reverse). Clipping by a plane clips every edge; each
    face that crosses the plane gets a closing edge exit -> entry, shared with the new cap face.
    A vertex within ``band`` of a plane counts as inside and, if it ends a crossing edge, as lying on
    the plane, so every new vertex is a convex combination of its edge's ends (no extrapolation for
    edges nearly parallel to the plane), computed symmetrically in the two ends. Volume by the
    divergence theorem: V = 1/6 sum_e (q_f - q_g) . (a_e x b_e), q a point on each face's plane.
    Returns (volume (P,), ok (P,)): ``ok`` is False where some face crossed a plane more than once
    (rounding in a near-degenerate configuration); the caller recomputes those with another band.
    """
    P = len(cb)
    if P == 0:
        return np.zeros(0), np.ones(0, dtype=bool)
    # which cube planes B crosses: plane (axis i, sign s) cuts B iff max over B of s*u_i > 1/2
    half_ext = 0.5 * np.abs(EB).sum(axis=2)              # (P, 3) half extent of B along cube axes
    need = np.stack([(cb[:, i] * sg + half_ext[:, i]) > 0.5 + band for i, sg in _PLANES], axis=1)  # (P, 6)
    ok = np.ones(P, dtype=bool)

    # edges, coordinate-major: Ea/Eb (3, P, 66) start/end points; unused edges sit at the origin
    corners = cb[:, None, :] + 0.5 * _corner_offsets(EB)   # (P, 8, 3); each vertex once, so shared ends are equal
    cT = np.moveaxis(corners, -1, 0)                     # (3, P, 8) view
    Ea = np.zeros((3, P, 66))
    Eb = np.zeros((3, P, 66))
    Ea[:, :, _BOX_EDGE_IDX] = cT[:, :, _BOX_EDGE_CORNERS[:, 0]]
    Eb[:, :, _BOX_EDGE_IDX] = cT[:, :, _BOX_EDGE_CORNERS[:, 1]]
    e0, e1, e2 = EB[:, :, 0], EB[:, :, 1], EB[:, :, 2]
    triple = (e0[:, 0] * (e1[:, 1] * e2[:, 2] - e1[:, 2] * e2[:, 1]) + e0[:, 1] * (e1[:, 2] * e2[:, 0] - e1[:, 0] * e2[:, 2])
              + e0[:, 2] * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]))
    flip = np.flatnonzero(triple < 0)                    # mirrored corner order: reverse orientation
    if len(flip):
        Ea[:, flip], Eb[:, flip] = Eb[:, flip], Ea[:, flip]
    Ea2, Eb2 = Ea.reshape(3, -1), Eb.reshape(3, -1)      # flat (pair, slot) views for the gathers
    Q = np.zeros((3, P, 12))                             # a point on each face's plane
    normals = np.swapaxes((EB.reshape(-1, 3) @ _FACE_NORMAL_SIGNS.T).reshape(P, 3, 6), 1, 2)  # E @ n_f (P, 6, 3)
    Q[:, :, :6] = np.moveaxis(cb[:, None, :] + 0.5 * normals, -1, 0)

    n = 6                                                # faces so far
    for k, (i, sg) in enumerate(_PLANES):                # the same plane for every pair: no gathers
        if not need[:, k].any():
            continue
        m = n * (n - 1) // 2                             # edges among faces 0..n-1
        da = Ea[i, :, :m] * sg
        da -= 0.5                                        # signed distance, > 0 outside
        db = Eb[i, :, :m] * sg
        db -= 0.5
        ina = da <= band
        inb = db <= band
        pp, ee = np.nonzero(ina > inb)                   # exits: a in, b out: the first face exits, the second enters
        qq, ff = np.nonzero(inb > ina)                   # entries: a out, b in: the first face enters, the second exits
        # per face: at most one exit, and as many entries as exits
        fx1, fx2 = pp * n + _EDGE_FIRST[ee], pp * n + _EDGE_SECOND[ee]
        fn1, fn2 = qq * n + _EDGE_FIRST[ff], qq * n + _EDGE_SECOND[ff]
        n_exit = np.bincount(np.concatenate([fx1, fn2]), minlength=P * n)
        n_entry = np.bincount(np.concatenate([fn1, fx2]), minlength=P * n)
        ok &= ~((n_exit > 1) | (n_exit != n_entry)).reshape(P, n).any(axis=1)
        # new edges (f, cap n), still zero, at slots m + f: exit -> entry for f
        at = pp * 66 + ee
        d0 = np.minimum(da[pp, ee], 0.0)
        d1 = db[pp, ee]
        X = (d1 * Ea2[:, at] - d0 * Eb2[:, at]) / (d1 - d0)
        Eb2[:, at] = X
        Ea2[:, fx1 + pp * (66 - n) + m] = X
        Eb2[:, fx2 + pp * (66 - n) + m] = X
        at = qq * 66 + ff
        d0 = da[qq, ff]
        d1 = np.minimum(db[qq, ff], 0.0)
        X = (d1 * Ea2[:, at] - d0 * Eb2[:, at]) / (d1 - d0)
        Ea2[:, at] = X
        Eb2[:, fn1 + qq * (66 - n) + m] = X
        Ea2[:, fn2 + qq * (66 - n) + m] = X
        ro, eo = np.nonzero(~(ina | inb))                # edges wholly outside collapse to the origin
        at = ro * 66 + eo
        Ea2[:, at] = 0.0
        Eb2[:, at] = 0.0
        Q[i, :, n] = 0.5 * sg
        n += 1

    m = n * (n - 1) // 2
    Qd = Q[:, :, _EDGE_FIRST[:m]] - Q[:, :, _EDGE_SECOND[:m]]     # (3, P, m)
    a, b = Ea[:, :, :m], Eb[:, :, :m]
    cx = a[1] * b[2] - a[2] * b[1]
    cy = a[2] * b[0] - a[0] * b[2]
    cz = a[0] * b[1] - a[1] * b[0]
    vol = (Qd[0] * cx + Qd[1] * cy + Qd[2] * cz).sum(axis=1) / 6.0
    return np.maximum(vol, 0.0), ok


def _frame_tests(ca: np.ndarray, EA: np.ndarray, cb: np.ndarray, EB: np.ndarray) -> tuple[np.ndarray, ...]:
    """B in A's unit-cube frame and the exact rejection tests, per pair: (cbu (P, 3), EBu (P, 3, 3),
    vol(B) / vol(A), B's half extent along the cube axes (P, 3), separated, B in A, A in B)."""
    P = len(ca)
    EAinv = np.linalg.inv(EA)
    cbu = np.einsum("pij,pj->pi", EAinv, cb - ca)        # B's centre in A's unit-cube frame
    EBu = EAinv @ EB                                     # B's edges in that frame
    volB = np.abs(np.linalg.det(EBu))                    # vol(B) / vol(A)

    # separating-axis test (exact for convex polyhedra), in the unit-cube frame
    hb = 0.5 * np.abs(EBu).sum(axis=2)
    sep = (np.abs(cbu) >= 0.5 + hb).any(axis=1)          # A's face normals
    nB = np.stack([np.cross(EBu[:, :, (j + 1) % 3], EBu[:, :, (j + 2) % 3]) for j in range(3)], axis=1)
    eyeA = np.eye(3)
    cross_axes = np.cross(eyeA[None, :, None, :], np.swapaxes(EBu, 1, 2)[:, None, :, :]).reshape(P, 9, 3)
    axes = np.concatenate([nB, cross_axes], axis=1)      # (P, 12, 3)
    ra = 0.5 * np.abs(axes).sum(axis=2)                  # unit cube projection radius
    rb = 0.5 * np.abs(axes @ EBu).sum(axis=2)
    dist = np.abs(np.einsum("pkc,pc->pk", axes, cbu))
    norm = np.linalg.norm(axes, axis=2)
    valid = norm > 1e-9 * (1.0 + np.linalg.norm(EBu, axis=(1, 2)))[:, None]
    sep |= (valid & (dist >= ra + rb)).any(axis=1)

    # containment: B inside the cube, or the cube inside B
    b_in_a = (np.abs(cbu) + hb <= 0.5 + _TOL).all(axis=1)
    EBinv = np.linalg.inv(EBu)
    ha = 0.5 * np.abs(EBinv).sum(axis=2)                 # cube's half extent in B's unit frame
    cau = np.einsum("pij,pj->pi", EBinv, -cbu)
    a_in_b = (np.abs(cau) + ha <= 0.5 + _TOL).all(axis=1)
    return cbu, EBu, volB, hb, sep, b_in_a, a_in_b


def _pair_volumes(ca: np.ndarray, EA: np.ndarray, cb: np.ndarray, EB: np.ndarray,
                  chunk: int = 512, block: int = 8192) -> np.ndarray:
    """Intersection volume / vol(A) for aligned pairs (P,) after the affine map to A's frame
    (the frame and rejection tests ``block`` pairs at a time, so that their arrays stay in cache)."""
    P = len(ca)
    res = np.zeros(P)
    if P == 0:
        return res
    parts = [_frame_tests(ca[s:s + block], EA[s:s + block], cb[s:s + block], EB[s:s + block])
             for s in range(0, P, block)]
    cbu, EBu, volB, hb, sep, b_in_a, a_in_b = (np.concatenate(x) for x in zip(*parts))
    res[b_in_a] = volB[b_in_a]
    res[a_in_b & ~b_in_a] = 1.0
    todo = np.flatnonzero(~sep & ~b_in_a & ~a_in_b)
    # order the pairs by the set of cube planes that they cross, so that a chunk mostly shares it and
    # the clipper skips the planes that none of its pairs cross (the same test as in _clip_volume)
    crosses = np.stack([cbu[todo, i] * sg + hb[todo, i] > 0.5 + _TOL for i, sg in _PLANES], axis=1)
    todo = todo[np.argsort(crosses @ (1 << np.arange(6)), kind="stable")]
    for s in range(0, len(todo), chunk):
        ii = todo[s:s + chunk]
        res[ii], ok = _clip_volume(cbu[ii], EBu[ii])
        band = _TOL
        while not ok.all():                              # near-degenerate: retry with a wider band
            band *= 1e3
            if band > 1e-5:
                raise FloatingPointError(f"iou3d: inconsistent clipping for {int((~ok).sum())} pair(s)")
            bad = ii[~ok]
            res[bad], ok_bad = _clip_volume(cbu[bad], EBu[bad], band)
            ii, ok = bad, ok_bad
    res[sep] = 0.0
    return np.minimum(res, np.minimum(volB, 1.0))


class Fitted(NamedTuple):
    """Boxes fitted once (see :func:`fitted`): centre (N, 3), edges E (N, 3, 3), volume (N,) and
    circumradius (N,)."""
    center: np.ndarray
    E: np.ndarray
    volume: np.ndarray
    radius: np.ndarray


def fitted(corners: Any, name: str = "corners", ids: np.ndarray | None = None) -> Fitted:
    """Fit (N, 8, 3) corners once (:func:`fit_boxes`, same checks and errors) for
    :func:`pair_intersections`, with each box's volume and circumradius. Errors name box
    ``ids[k]`` (default k)."""
    return Fitted(*_fit(corners, name, ids))


def fitted_pose(R: np.ndarray, center: np.ndarray, size: np.ndarray, name: str = "boxes",
                ids: np.ndarray | None = None) -> Fitted:
    """:func:`fitted` for boxes given as poses, without building corners: the box with corners
    ``center + R @ (CORNER_SIGNS[i] * size / 2)`` has E = R diag(size). R (N, 3, 3), center (N, 3)
    and size (N, 3) are float64 (R need not be orthonormal); non-finite or degenerate boxes raise."""
    N = len(R)
    fin = np.isfinite(R).all(axis=(1, 2)) & np.isfinite(center).all(axis=1) & np.isfinite(size).all(axis=1)
    if not fin.all():
        raise ValueError(f"{name}: boxes {_named(np.flatnonzero(~fin), ids)} have a non-finite pose, center or size")
    E = R * size[:, None, :]
    if N == 0:
        return Fitted(center, E, np.zeros(0), np.zeros(0))
    (x0, x1, x2), (y0, y1, y2), (z0, z1, z2) = E[:, 0].T, E[:, 1].T, E[:, 2].T     # columns e_j = (x_j, y_j, z_j)
    cx, cy, cz = normals = _face_normals(E)
    vol = np.abs(x0 * cx[0] + y0 * cy[0] + z0 * cz[0])
    areas = _face_areas(E, normals)
    scale = np.sqrt(np.max([x * x + y * y + z * z for x, y, z in ((x0, y0, z0), (x1, y1, z1), (x2, y2, z2))], axis=0))
    _refuse_degenerate(vol, areas, scale, name, ids)
    # circumradius: half the longest diagonal e0 +- e1 +- e2
    diag2 = [(x0 + s1 * x1 + s2 * x2) ** 2 + (y0 + s1 * y1 + s2 * y2) ** 2 + (z0 + s1 * z1 + s2 * z2) ** 2
             for s1, s2 in ((1, 1), (1, -1), (-1, 1), (-1, -1))]
    return Fitted(center, E, vol, 0.5 * np.sqrt(np.max(diag2, axis=0)))


def pair_intersections(a: Fitted, b: Fitted, ia: np.ndarray, ib: np.ndarray) -> np.ndarray:
    """Exact intersection volumes (P,) of the pairs (a[ia[p]], b[ib[p]]) of fitted boxes.

    Pairs whose bounding spheres are apart are 0 without further work; the others go through the
    separating-axis test, the containment tests and the clipper (:func:`_pair_volumes`).
    """
    ia, ib = np.asarray(ia, dtype=np.intp), np.asarray(ib, dtype=np.intp)
    d2 = ((a.center[ia] - b.center[ib]) ** 2).sum(-1)
    ci = np.flatnonzero(d2 < (a.radius[ia] + b.radius[ib]) ** 2)  # bounding spheres overlap
    inter = np.zeros(len(ia))
    if len(ci):
        ja, jb = ia[ci], ib[ci]
        inter[ci] = _pair_volumes(a.center[ja], a.E[ja], b.center[jb], b.E[jb]) * a.volume[ja]
    return inter


def iou_from_volumes(inter: np.ndarray, va: np.ndarray, vb: np.ndarray) -> np.ndarray:
    """IoU = inter / (va + vb - inter), 0 where the union is 0, clipped to [0, 1]."""
    union = va + vb - inter
    with np.errstate(divide="ignore", invalid="ignore"):
        iou = np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)
    return np.clip(iou, 0.0, 1.0)


def _pairwise(corners_a: Any, corners_b: Any, aligned: bool, block: int = 1 << 20
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(intersection, vol_a, vol_b), each (N, M) (or (N,) if aligned); ``block`` bounds the pairs
    handled at once so that memory stays bounded for large N x M."""
    aligned = flag("aligned", aligned)
    a = fitted(corners_a, "corners_a")
    b = fitted(corners_b, "corners_b")
    if aligned and len(a.center) != len(b.center):
        raise ValueError(f"aligned=True needs as many boxes in a and b, got {len(a.center)} and {len(b.center)}")
    # common offset: work near the origin (float64)
    if len(a.center) + len(b.center):
        off = np.concatenate([a.center, b.center]).mean(axis=0)
        a, b = a._replace(center=a.center - off), b._replace(center=b.center - off)
    va, vb = a.volume, b.volume
    if aligned:
        idx = np.arange(len(va))
        inter = np.concatenate([pair_intersections(a, b, idx[s:s + block], idx[s:s + block])
                                for s in range(0, len(va), block)]) if len(va) else np.zeros(0)
        return inter, va, vb
    N, M = len(va), len(vb)
    inter = np.zeros((N, M))
    if N == 0 or M == 0:
        return inter, np.zeros((N, M)), np.zeros((N, M))
    rows = max(1, block // max(M, 1))
    jb = np.arange(M)
    for s in range(0, N, rows):
        ia = np.repeat(np.arange(s, min(N, s + rows)), M)
        inter[s:s + rows] = pair_intersections(a, b, ia, np.tile(jb, len(ia) // M)).reshape(-1, M)
    return inter, np.broadcast_to(va[:, None], (N, M)), np.broadcast_to(vb[None, :], (N, M))


def intersection_volume(corners_a: Any, corners_b: Any, aligned: bool = False) -> np.ndarray:
    """Exact intersection volumes of oriented boxes: (N,8,3),(M,8,3) -> (N,M) (or (N,) if aligned)."""
    return _pairwise(corners_a, corners_b, aligned)[0]


def iou3d(corners_a: Any, corners_b: Any, aligned: bool = False) -> np.ndarray:
    """Exact 3D IoU of oriented cuboids, pairwise.

    Args:
        corners_a: (N, 8, 3) corners in Omni3D / pytorch3d order
            (v0(-,-,-) v1(+,-,-) v2(+,+,-) v3(-,+,-) v4(-,-,+) v5(+,-,+) v6(+,+,+) v7(-,+,+)
            in the box's local x, y, z). Any float dtype; computed in float64.
        corners_b: (M, 8, 3), same convention.
        aligned: if True, N == M and the IoU of pair (i, i) is returned, shape (N,).

    Returns:
        (N, M) float64 IoU in [0, 1]: exact up to float64 rounding (identical boxes give 1 to
        about 1e-15). Independent of translation, common rotation and uniform scale.

    Raises:
        ValueError: wrong shape, non-finite corners, corners that are not a cuboid in that order,
            or a degenerate (zero-volume) box.
        FloatingPointError: if clipping stays inconsistent even with a 1e-6 band (a safety net that
            no test configuration reaches; near-degenerate pairs are retried with wider bands first).
    """
    return iou_from_volumes(*_pairwise(corners_a, corners_b, aligned))


# ----------------------------------------------------------------------------------------------
# Brute-force reference (slow, per pair): enumerate the vertices of the 12 half-spaces.

def _halfspaces(c: np.ndarray, E: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Outward unit normals (6,3) and offsets (6,) of a parallelepiped: n . x <= d."""
    ns, ds = [], []
    for j in range(3):
        n = np.cross(E[:, (j + 1) % 3], E[:, (j + 2) % 3])
        n = n / np.linalg.norm(n)
        if n @ E[:, j] < 0:
            n = -n
        for s in (1.0, -1.0):
            ns.append(s * n)
            ds.append(s * n @ (c + s * 0.5 * E[:, j]))
    return np.array(ns), np.array(ds)


def _polytope_volume(N: np.ndarray, D: np.ndarray, tol: float) -> float:
    """Volume of {x : N x <= D} (bounded) by vertex enumeration and per-face polygons."""
    m = len(N)
    tri = np.array([(i, j, k) for i in range(m) for j in range(i + 1, m) for k in range(j + 1, m)])
    A = N[tri]                                           # (T, 3, 3)
    det = np.linalg.det(A)
    ok = np.abs(det) > 1e-12
    if not ok.any():
        return 0.0
    X = np.linalg.solve(A[ok], D[tri[ok]][..., None])[..., 0]
    feas = (X @ N.T <= D + tol).all(axis=1)
    X = X[feas]
    if len(X) < 4:
        return 0.0
    centroid = X.mean(axis=0)
    vol = 0.0
    for f in range(m):
        if any(np.abs(N[f] - N[g]).max() <= tol and abs(D[f] - D[g]) <= tol for g in range(f)):
            continue                                     # coincident planes bound one face, count it once
        on = np.abs(X @ N[f] - D[f]) <= tol
        P = X[on]
        if len(P) < 3:
            continue
        n = N[f]
        u = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
        u /= np.linalg.norm(u)
        v = np.cross(n, u)
        pc = P.mean(axis=0)
        ang = np.arctan2((P - pc) @ v, (P - pc) @ u)
        P = P[np.argsort(ang)]
        x, y = (P - pc) @ u, (P - pc) @ v
        area = 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
        vol += (D[f] - n @ centroid) * area / 3.0
    return float(vol)


def iou3d_bruteforce(corners_a: Any, corners_b: Any) -> np.ndarray:
    """Slow reference IoU (N, M): per pair, vertex enumeration of the 12 half-spaces.

    Independent of the clipping code path (shares only the corner fit); used as the benchmark
    baseline and as a test oracle.
    """
    ca, EA = fit_boxes(corners_a, "corners_a")
    cb, EB = fit_boxes(corners_b, "corners_b")
    out = np.zeros((len(ca), len(cb)))
    for i in range(len(ca)):
        va = abs(np.linalg.det(EA[i]))
        for j in range(len(cb)):
            vb = abs(np.linalg.det(EB[j]))
            off = ca[i]
            scale = max(np.linalg.norm(EA[i], axis=0).max(), np.linalg.norm(EB[j], axis=0).max())
            na, da = _halfspaces((ca[i] - off) / scale, EA[i] / scale)
            nb, db = _halfspaces((cb[j] - off) / scale, EB[j] / scale)
            inter = _polytope_volume(np.vstack([na, nb]), np.concatenate([da, db]), 1e-9) * scale ** 3
            inter = min(max(inter, 0.0), va, vb)
            out[i, j] = inter / (va + vb - inter)
    return out
