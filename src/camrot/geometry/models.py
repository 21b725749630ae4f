"""Central camera models beyond the pinhole (docs/camera_models.md): project, unproject, field of view.

Every model is an affine pixel part ``K = [[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` (conventions.md:
frames and pixels; integer pixels are pixel centres) applied to *model coordinates* ``m`` (2,):
``[u, v, 1] = K [m, 1]``. The models differ only in how a camera-frame ray maps to ``m``:

- :class:`Pinhole`: ``m = (x, y) / z``.
- :class:`RadTan`: OpenCV's radial-tangential (Brown-Conrady) model with the rational and
  thin-prism terms, ``cv2.projectPoints``' k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4.
- :class:`KannalaBrandt`: ``cv2.fisheye``, ``m = theta_d (x, y) / r`` with
  ``theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)``.
- :class:`RadialPoly`: WoodScape's ``radial_poly``, ``rho = k1 theta + k2 theta^2 + k3 theta^3 + k4 theta^4``
  in pixels (K = [[1, 0, cx], [0, aspect, cy]]).
- :class:`Unified`: the unified / MEI model (``cv2.omnidir``, KITTI-360's fisheyes): the ray on the unit
  sphere, ``(x_s, y_s) / (z_s + xi)``, then RadTan's k1, k2, p1, p2.
- :class:`DoubleSphere`: Usenko et al. 2018, (xi, alpha), closed form both ways.

``project(X)`` returns ``(uv, valid)``; ``unproject(uv)`` returns unit rays and ``valid``. Where no
closed form exists (RadTan's and Unified's distortion, the theta polynomials) the inverse is a
safeguarded Newton iteration run to a residual below 1e-13 in model coordinates (a ray error
of the same order; measured < 1e-12 by the round-trip tests). ``valid`` marks rays inside the model's
field of view (:attr:`CameraModel.max_angle`, the largest angle from +z it accepts) and pixels whose
inverse converged; elsewhere the arrays hold NaN.

All functions take numpy arrays (..., 3) / (..., 2), computed in float64.
"""
from __future__ import annotations

import math
from functools import cached_property
from typing import Any, ClassVar

import numpy as np

from .._xp import namespace
from .camera import Camera
from .mirrors import MirrorAxis, mirrored_intrinsics

_NEWTON_TOL = 1e-13
_NEWTON_ITERS = 60
_R_SEARCH = math.tan(math.radians(89.9))  # normalised radius searched for folds of a perspective distortion


def _coeff(name: str, v: Any) -> float:
    if isinstance(v, (str, bytes, bool, np.str_, np.bool_)):
        raise TypeError(f"{name} must be a real number, got {type(v).__name__} {v!r}")
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a real number, got {v!r}") from None
    if not math.isfinite(f):
        raise ValueError(f"distortion coefficient {name} must be finite, got {v!r}")
    return f


# -- radial-tangential distortion (shared by RadTan and Unified) ---------------------------------

def radtan_distort(m: np.ndarray, c: np.ndarray) -> np.ndarray:
    """OpenCV distortion of normalised coordinates m (..., 2); c = (k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4)."""
    xd, yd = radtan_distort_xy(m[..., 0], m[..., 1], c)
    return np.stack([xd, yd], -1)


def radtan_distort_xy(x: np.ndarray, y: np.ndarray, c: Any) -> tuple[np.ndarray, np.ndarray]:
    """:func:`radtan_distort` of coordinates given apart (same shapes), in their float dtype.

    Terms whose coefficients are zero are skipped (the same values, less work).
    """
    k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4 = (float(v) for v in c)
    r2 = x * x + y * y
    a = r2 * k3 if k3 else None
    for k in (k2, k1):
        if a is not None:
            a += k
            a *= r2
        elif k:
            a = r2 * k
    if k4 or k5 or k6:
        den = r2 * (k4 + r2 * (k5 + r2 * k6))
        den += 1
        a = (1 + a if a is not None else 1) / den
    elif a is not None:
        a += 1
    xd = x * a if a is not None else x * 1.0  # a fresh array (numpy or torch)
    yd = y * a if a is not None else y * 1.0
    if p1 or p2:
        xy2 = x * y
        xy2 *= 2
        xd += p1 * xy2 + p2 * (r2 + 2 * x * x)
        yd += p1 * (r2 + 2 * y * y) + p2 * xy2
    if s1 or s2:
        xd += r2 * (s1 + s2 * r2)
    if s3 or s4:
        yd += r2 * (s3 + s4 * r2)
    return xd, yd


def _radtan_jacobian(m: np.ndarray, c: np.ndarray) -> np.ndarray:
    """d distort / d m (..., 2, 2)."""
    j00, j01, j10, j11 = radtan_jacobian_xy(m[..., 0], m[..., 1], c)
    return np.stack([np.stack([j00, j01], -1), np.stack([j10, j11], -1)], -2)


def radtan_jacobian_xy(x: np.ndarray, y: np.ndarray, c: Any) -> tuple[np.ndarray, ...]:
    """The entries (j00, j01, j10, j11) of d distort / d m at coordinates given apart (zero terms skipped)."""
    k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4 = (float(v) for v in c)
    r2 = x * x + y * y
    num = 1 + r2 * (k1 + r2 * (k2 + r2 * k3)) if (k2 or k3) else 1 + k1 * r2
    dnum = k1 + r2 * (2 * k2 + 3 * k3 * r2) if (k2 or k3) else np.full_like(r2, k1)
    if k4 or k5 or k6:
        den = 1 + r2 * (k4 + r2 * (k5 + r2 * k6))
        dden = k4 + r2 * (2 * k5 + 3 * k6 * r2)
        a = num / den
        da = (dnum * den - num * dden) / (den * den)  # d a / d r2
    else:
        a, da = num, dnum
    xy2 = 2 * x * y
    j01 = xy2 * da
    j10 = j01.copy()
    j00 = 2 * x * x * da
    j00 += a
    j11 = 2 * y * y * da
    j11 += a
    if p1 or p2:
        t = 2 * p1 * x + 2 * p2 * y
        j00 += 2 * p1 * y + 6 * p2 * x
        j01 += t
        j10 += t
        j11 += 6 * p1 * y + 2 * p2 * x
    if s1 or s2:
        t = s1 + 2 * s2 * r2
        j00 += 2 * x * t
        j01 += 2 * y * t
    if s3 or s4:
        t = s3 + 2 * s4 * r2
        j10 += 2 * x * t
        j11 += 2 * y * t
    return j00, j01, j10, j11


def _radial_inverse_guess(rd: np.ndarray, c: np.ndarray, r_lim: float) -> np.ndarray:
    """Undistorted radius of each distorted radius ``rd`` for the radial part alone, by interpolation in a
    table of ``r a(r^2)`` on [0, r_lim] (increasing there); NaN beyond its last value. A start for Newton."""
    k1, k2, _, _, k3, k4, k5, k6 = c[:8]
    r = np.r_[0.0, np.geomspace(1e-6 * r_lim, r_lim, 4096)]
    r2 = r * r
    with np.errstate(all="ignore"):
        g = r * (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
    n = len(g) if np.all(np.diff(g) > 0) else int(np.argmax(~(np.diff(g) > 0))) + 1
    return np.interp(rd, g[:n], r[:n], right=np.nan)


def radtan_undistort(md: np.ndarray, c: np.ndarray, r_max: float = math.inf) -> tuple[np.ndarray, np.ndarray]:
    """Invert :func:`radtan_distort` by Newton: (m (..., 2), converged (...)).

    Converged means the residual ``|distort(m) - md|`` is below 1e-13 (checked: < 1e-11) and
    ``|m| < r_max``. Newton starts from the inverse of the radial part (a table, so two or three
    iterations suffice) and each iteration works only on the points not yet converged. Points beyond
    the image of the circle ``|m| = r_max`` (which bounds the disc's image where the map is injective)
    have no inverse in the disc and are not iterated.
    """
    shape = md.shape
    flat = md.reshape(-1, 2)
    tx, ty = flat[:, 0].copy(), flat[:, 1].copy()
    r_lim = r_max if math.isfinite(r_max) else _R_SEARCH
    rd = np.hypot(tx, ty)
    idx = np.arange(len(flat))
    phi = np.linspace(-math.pi, math.pi, 8192, endpoint=False)
    with np.errstate(all="ignore"):
        rx_, ry_ = radtan_distort_xy(r_lim * (1 - 1e-12) * np.cos(phi), r_lim * (1 - 1e-12) * np.sin(phi), c)
        ang, rad = np.arctan2(ry_, rx_), np.hypot(rx_, ry_)
    if np.all(np.isfinite(rad)) and np.all(np.abs(np.diff(np.unwrap(ang))) < 0.01):  # a simple closed rim
        o = np.argsort(ang)
        near = np.nonzero(rd > rad.min())[0]  # only these can lie beyond the rim
        lim = np.interp(np.arctan2(ty[near], tx[near]), ang[o], rad[o], period=2 * math.pi)
        beyond = np.zeros(len(flat), bool)
        beyond[near] = rd[near] > lim * (1 + 1e-6)
        idx = idx[~beyond]
    outx, outy = tx.copy(), ty.copy()
    conv = np.zeros(len(flat), bool)
    TX, TY = tx[idx], ty[idx]
    with np.errstate(all="ignore"):
        r0 = rd[idx]
        scale = np.where(r0 > 0, _radial_inverse_guess(r0, c, r_lim) / np.where(r0 > 0, r0, 1.0), 1.0)
    scale[~np.isfinite(scale)] = 1.0
    X, Y = TX * scale, TY * scale
    damp = math.isfinite(r_max)
    with np.errstate(all="ignore"):
        for _ in range(_NEWTON_ITERS):
            if len(idx) == 0:
                break
            xd, yd = radtan_distort_xy(X, Y, c)
            xd -= TX
            yd -= TY
            done = ((np.abs(xd) <= _NEWTON_TOL) & (np.abs(yd) <= _NEWTON_TOL)) | ~np.isfinite(xd) | ~np.isfinite(yd)
            if done.any():
                outx[idx[done]], outy[idx[done]] = X[done], Y[done]
                conv[idx[done]] = np.isfinite(xd[done]) & np.isfinite(yd[done])
                keep = ~done
                idx, X, Y, TX, TY, xd, yd = idx[keep], X[keep], Y[keep], TX[keep], TY[keep], xd[keep], yd[keep]
                if len(idx) == 0:
                    break
            j00, j01, j10, j11 = radtan_jacobian_xy(X, Y, c)
            det = j00 * j11 - j01 * j10
            sx = (j11 * xd - j01 * yd) / det
            sy = (j00 * yd - j10 * xd) / det
            bad = ~(np.isfinite(sx) & np.isfinite(sy))
            sx[bad] = 0.0
            sy[bad] = 0.0
            nx, ny = X - sx, Y - sy
            if damp:  # damp steps that would leave the monotonic disc (stay on the first branch)
                out = nx * nx + ny * ny > (0.999 * r_max) ** 2
                nx[out] = X[out] - 0.5 * sx[out]
                ny[out] = Y[out] - 0.5 * sy[out]
            X, Y = nx, ny
        outx[idx], outy[idx] = X, Y
        if len(idx):  # not converged to 1e-13 in the iterations: accept a residual below 1e-11
            xd, yd = radtan_distort_xy(X, Y, c)
            conv[idx] = np.maximum(np.abs(xd - TX), np.abs(yd - TY)) <= 1e-11
        ok = conv & (outx * outx + outy * outy < r_max * r_max)
    return np.stack([outx, outy], -1).reshape(shape), ok.reshape(shape[:-1])


def radial_fold(dg: Any, hi: float, lo: float = 0.0, n: int = 20001) -> float | None:
    """The first ``x`` in (lo, hi] where ``dg(x) <= 0`` (g, the radial map, stops increasing), or None.

    Dense sampling followed by bisection (to 1e-12 relative).
    """
    xs = np.linspace(lo, hi, n)[1:]
    d = dg(xs)
    bad = np.nonzero(~(d > 0))[0]
    if len(bad) == 0:
        return None
    i = bad[0]
    a, b = (xs[i - 1] if i > 0 else lo), xs[i]
    for _ in range(80):
        mid = 0.5 * (a + b)
        if dg(np.array([mid]))[0] > 0:
            a = mid
        else:
            b = mid
    return float(a)


def jacobian_fold(c: Any, hi: float, n_phi: int = 720) -> float | None:
    """The first radius in (0, hi] where the 2D distortion map (:func:`radtan_distort`) stops being a local
    diffeomorphism (``det J <= 0`` at some azimuth), or None.

    Only tangential (p1, p2) and thin-prism (s1..s4) terms make this differ from the radial fold; without
    them None. A coarse scan (radii fine up to 4 and geometric beyond, 180 azimuths) finds where the
    smallest determinant drops below 0.05 (it is 1 on the axis); from there ``n_phi`` azimuths and
    bisection find the zero.
    """
    c = np.asarray(c, np.float64)
    if not np.any(c[[2, 3, 8, 9, 10, 11]]) or not hi > 0:
        return None

    def min_det(r: np.ndarray, n: int) -> np.ndarray:
        phi = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
        x, y = r[:, None] * np.cos(phi), r[:, None] * np.sin(phi)
        with np.errstate(all="ignore"):
            j00, j01, j10, j11 = radtan_jacobian_xy(x, y, c)
            d = j00 * j11 - j01 * j10
        return np.where(np.isfinite(d), d, -1.0).min(1)

    lo_hi = min(hi, 4.0)
    rs = np.linspace(0.0, lo_hi, 401)[1:]
    if hi > lo_hi:
        rs = np.r_[rs, np.geomspace(lo_hi, hi, 200)[1:]]
    low = np.nonzero(~(min_det(rs, 180) > 0.05))[0]
    if len(low) == 0:
        return None
    start = max(low[0] - 1, 0)
    bad = np.nonzero(~(min_det(rs[start:], n_phi) > 0))[0]
    if len(bad) == 0:
        return None
    i = start + bad[0]
    a, b = (rs[i - 1] if i > 0 else 0.0), rs[i]
    for _ in range(60):
        mid = 0.5 * (a + b)
        if min_det(np.array([mid]), n_phi)[0] > 0:
            a = mid
        else:
            b = mid
    return float(a)


def rational_pole(k4: float, k5: float, k6: float) -> float | None:
    """The smallest r > 0 where the rational denominator ``1 + k4 r^2 + k5 r^4 + k6 r^6`` is zero, or None."""
    if not (k4 or k5 or k6):
        return None
    roots = np.roots([k6, k5, k4, 1.0]) if k6 else (np.roots([k5, k4, 1.0]) if k5 else np.array([-1.0 / k4]))
    r2 = [float(z.real) for z in np.atleast_1d(roots) if abs(z.imag) <= 1e-12 * max(1.0, abs(z)) and z.real > 0]
    return math.sqrt(min(r2)) if r2 else None


# -- the models -------------------------------------------------------------------------------------

class CameraModel:
    """Base class: the affine pixel part (K, width, height) and the model-coordinate map.

    Subclasses define ``_m_of(x, y, z) -> (mx, my, valid)`` (or ``_to_m(X) -> (m, valid)``) and
    ``_from_m(m) -> (unit rays, valid)``
    and their parameters (:attr:`params`).
    """

    K: np.ndarray
    width: int
    height: int

    kind: ClassVar[str] = "model"
    param_names: ClassVar[tuple[str, ...]] = ()
    #: Coefficients that change sign when the image is mirrored, per mirror axis (:meth:`mirrored`).
    mirror_signs: ClassVar[dict[str, tuple[str, ...]]] = {}
    _cam: Camera  # set by _init_affine

    def _init_affine(self, K: Any, width: Any, height: Any) -> None:
        cam = Camera(K, width, height)  # validates K and the size
        object.__setattr__(self, "K", cam.K)
        object.__setattr__(self, "width", cam.width)
        object.__setattr__(self, "height", cam.height)
        object.__setattr__(self, "_cam", cam)

    # -- common API ------------------------------------------------------------
    @property
    def camera(self) -> Camera:
        """The pinhole :class:`Camera` of the affine part (K, width, height)."""
        return self._cam

    @property
    def params(self) -> dict[str, float]:
        """The model's coefficients by name."""
        return {n: getattr(self, n) for n in self.param_names}

    @property
    def size(self) -> tuple[int, int]:
        return self.width, self.height

    @property
    def is_pinhole(self) -> bool:
        """True if the model is an undistorted pinhole (every coefficient zero for RadTan)."""
        return False

    @property
    def key(self) -> tuple:
        """Hashable identity: kind, K, size and coefficients (a ray-map cache key)."""
        return (self.kind, self.K.tobytes(), self.width, self.height, tuple(self.params.values()))

    def with_camera(self, K: Any, width: int, height: int) -> "CameraModel":
        """The same model (same coefficients) with another affine part and size (e.g. a canvas).

        The coefficients were checked when this model was built; a canvas may extend past
        the field of view (those pixels are simply invalid), so no image check is repeated.
        """
        new = object.__new__(type(self))
        new.__dict__.update(self.__dict__)
        new._init_affine(K, width, height)
        return new

    def mirrored(self, axis: MirrorAxis = "horizontal") -> "CameraModel":
        """The camera that sees the mirrored image (``np.fliplr`` for 'horizontal', ``np.flipud`` for 'vertical').

        Its point transform is ``geometry.mirrors.mirror_matrix(axis)`` (x -> -x or y -> -y): the
        affine part is mirrored as a pinhole's (cx' = W-1-cx or cy' = H-1-cy, skew' = -skew) and the
        coefficients odd in that coordinate change sign (:attr:`mirror_signs`: RadTan's p2, s1, s2
        horizontally and p1, s3, s4 vertically; Unified's p2 or p1; the radially symmetric models
        keep theirs). So ``project`` of the mirrored point is the flipped pixel, and a mirror
        :class:`~camrot.model_transform.ModelTransform` into this model is a pure pixel flip.
        """
        K = mirrored_intrinsics(self.K, self.width, self.height, axis)
        params = {n: (-v if n in self.mirror_signs.get(axis, ()) else v) for n, v in self.params.items()}
        extra = {"check_image": self._check} if hasattr(self, "_check") else {}
        cls: Any = type(self)  # a subclass: its constructor takes the parameters
        # The coefficients are checked on a 1x1 image at the principal point, then the mirrored affine part and
        # size are put on as with_camera does: this image may be a canvas past a fisheye's fold (an expand
        # canvas), which the constructor's image check would refuse although the mirror of a valid model is valid.
        K0 = np.array(K, np.float64)
        K0[:2, 2] = 0.0
        return cls(K0, 1, 1, **params, **extra).with_camera(K, self.width, self.height)

    def project(self, X: Any) -> tuple[np.ndarray, np.ndarray]:
        """Camera-frame points or rays (..., 3) -> (uv (..., 2), valid (...)); NaN where not valid."""
        X = np.asarray(X, dtype=np.float64)
        if X.shape[-1:] != (3,):
            raise ValueError(f"points must have shape (..., 3), got {X.shape}")
        u, v, ok = self.project_xyz(X[..., 0], X[..., 1], X[..., 2])
        uv = np.stack([u, v], -1)
        uv[~ok] = np.nan
        return uv, ok

    def project_xyz(self, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`project` of coordinates given apart, computed in their own float dtype (float32 for ray maps).

        x, y, z: (...) float32 or float64 (not checked), numpy or, for the models of this module, torch
        (:mod:`camrot.torch.remap` builds maps on the device with it). Returns u (...), v (...), valid (...); u, v are
        unspecified where not valid. In float32 the pixel error is below 1e-6 relative to the
        distance from the principal point (measured <= 4e-4 px on 1400x1400 fisheyes; ray maps are
        stored in float32 and sampled at 1/32 px).
        """
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            mx, my, ok = self._m_of(x, y, z)
            fx, s, cx, fy, cy = (float(self.K[i, j]) for i, j in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2)))
            u = mx * fx
            u += cx
            if s:
                u += s * my
            v = my * fy
            v += cy
            xp = namespace(u)
            ok &= xp.isfinite(u) & xp.isfinite(v)
        return u, v, ok

    def _m_of(self, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Model coordinates (mx, my) and valid of camera-frame coordinates given apart (dtype kept)."""
        m, ok = self._to_m(np.stack([x, y, z], -1))
        return m[..., 0], m[..., 1], ok

    def _to_m(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        mx, my, ok = self._m_of(X[..., 0], X[..., 1], X[..., 2])
        return np.stack([mx, my], -1), ok

    def _from_m(self, m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def _max_angle(self) -> float:
        raise NotImplementedError

    def unproject(self, uv: Any) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (..., 2) -> (unit rays (..., 3), valid (...)); NaN where not valid."""
        uv = np.asarray(uv, dtype=np.float64)
        if uv.shape[-1:] != (2,):
            raise ValueError(f"pixels must have shape (..., 2), got {uv.shape}")
        Ki = self._cam.K_inv
        m = np.stack([Ki[0, 0] * uv[..., 0] + Ki[0, 1] * uv[..., 1] + Ki[0, 2], Ki[1, 1] * uv[..., 1] + Ki[1, 2]], -1)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            d, ok = self._from_m(m)
        ok = ok & np.all(np.isfinite(d), -1)
        d[~ok] = np.nan
        return d, ok

    def grid_rays(self) -> tuple[np.ndarray, np.ndarray]:
        """Unit rays (H, W, 3) and valid (H, W) of every pixel centre."""
        u, v = np.meshgrid(np.arange(self.width, dtype=np.float64), np.arange(self.height, dtype=np.float64))
        return self.unproject(np.stack([u, v], -1))

    @cached_property
    def max_angle(self) -> float:
        """Half field of view (radians): the largest angle from +z of a ray that :meth:`project` accepts."""
        return self._max_angle()

    def _check_image_monotonic(self, fold_radius: float | None, what: str, m_radius: Any) -> None:
        """Refuse coefficients whose projection folds back inside the image.

        ``fold_radius``: where the model's radial map stops increasing (None: never);
        ``m_radius(fold_radius)`` is the model-coordinate radius it reaches there. A model built
        with ``check_image=False`` skips this: its pixels beyond the fold are then invalid.
        """
        if fold_radius is None or not getattr(self, "_check", True):
            return
        m = self._cam.K_inv @ np.c_[self._cam.corners(), np.ones(4)].T
        corner = float(np.hypot(m[0], m[1]).max())
        fold_m = float(m_radius(fold_radius))
        if fold_m < corner:
            px = fold_m * min(self.K[0, 0], self.K[1, 1])
            raise ValueError(
                f"{type(self).__name__} coefficients {self.params} make project non-monotonic inside the image: "
                f"the {what} stops increasing at radius {fold_radius:.6g} (image radius {fold_m:.6g} in model "
                f"coordinates, about {px:.1f} px from the principal point), while the image reaches {corner:.6g}")

    def __repr__(self) -> str:
        ps = ", ".join(f"{k}={v:.6g}" for k, v in self.params.items())
        return (f"{type(self).__name__}(fx={self.K[0, 0]:.6g}, fy={self.K[1, 1]:.6g}, cx={self.K[0, 2]:.6g}, "
                f"cy={self.K[1, 2]:.6g}, {ps}{', ' if ps else ''}width={self.width}, height={self.height})")

    def __eq__(self, other: object) -> bool:
        return isinstance(other, CameraModel) and self.key == other.key

    def __hash__(self) -> int:
        return hash(self.key)


class Pinhole(CameraModel):
    """The undistorted pinhole, ``m = (x, y) / z`` (valid for z > 0)."""

    kind = "pinhole"

    def __init__(self, K: Any, width: int, height: int) -> None:
        self._init_affine(K, width, height)

    @classmethod
    def from_camera(cls, cam: Camera) -> "Pinhole":
        return cls(cam.K, cam.width, cam.height)

    @property
    def is_pinhole(self) -> bool:
        return True

    def _m_of(self, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        inv = 1 / z
        return x * inv, y * inv, z > 0

    def _from_m(self, m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        d = np.concatenate([m, np.ones_like(m[..., :1])], -1)
        return d / np.linalg.norm(d, axis=-1, keepdims=True), np.ones(m.shape[:-1], bool)

    def _max_angle(self) -> float:
        return math.pi / 2


class RadTan(CameraModel):
    """OpenCV radial-tangential + rational + thin prism (``cv2.projectPoints`` distCoeffs order).

    ``m = distort((x, y) / z)`` with the radial factor ``(1 + k1 r^2 + k2 r^4 + k3 r^6) /
    (1 + k4 r^2 + k5 r^4 + k6 r^6)``, tangential p1, p2 and thin prism s1..s4. Valid: z > 0
    and the undistorted radius below the first fold of the radial map ``r a(r^2)``. Coefficients
    whose fold lies inside the image are refused at construction unless ``check_image=False``
    (real calibrations sometimes fold just inside the corners: those pixels are then invalid).
    """

    kind = "radtan"
    param_names = ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6", "s1", "s2", "s3", "s4")
    mirror_signs = {"horizontal": ("p2", "s1", "s2"), "vertical": ("p1", "s3", "s4")}
    k1: float
    k2: float
    p1: float
    p2: float
    k3: float
    k4: float
    k5: float
    k6: float
    s1: float
    s2: float
    s3: float
    s4: float
    _c: np.ndarray  # the coefficients in param_names order

    def __init__(self, K: Any, width: int, height: int, k1: float = 0.0, k2: float = 0.0, p1: float = 0.0,
                 p2: float = 0.0, k3: float = 0.0, k4: float = 0.0, k5: float = 0.0, k6: float = 0.0,
                 s1: float = 0.0, s2: float = 0.0, s3: float = 0.0, s4: float = 0.0, *,
                 check_image: bool = True) -> None:
        self._init_affine(K, width, height)
        object.__setattr__(self, "_check", bool(check_image))
        vals = dict(k1=k1, k2=k2, p1=p1, p2=p2, k3=k3, k4=k4, k5=k5, k6=k6, s1=s1, s2=s2, s3=s3, s4=s4)
        for n, v in vals.items():
            object.__setattr__(self, n, _coeff(n, v))
        object.__setattr__(self, "_c", np.array([getattr(self, n) for n in self.param_names]))
        self._check_image_monotonic(self.r_max if math.isfinite(self.r_max) else None, "distorted radius r a(r^2)",
                                    lambda r: self._radial(np.array([r]))[0])

    @classmethod
    def from_opencv(cls, K: Any, dist: Any, width: int, height: int, check_image: bool = True) -> "RadTan":
        """From ``cv2``'s camera matrix and distCoeffs (4, 5, 8, 12 or 14 numbers; tilt terms must be 0)."""
        d = np.asarray(dist, dtype=np.float64).ravel()
        if d.size not in (4, 5, 8, 12, 14):
            raise ValueError(f"distCoeffs must have 4, 5, 8, 12 or 14 entries, got {d.size}")
        if d.size == 14 and np.any(d[12:] != 0):
            raise ValueError(f"tilted-sensor terms tau_x, tau_y are not supported, got {d[12:].tolist()}")
        return cls(K, width, height, **dict(zip(cls.param_names, d[:12].tolist())), check_image=check_image)

    @property
    def dist_coeffs(self) -> np.ndarray:
        """The 12 coefficients in OpenCV order (k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4)."""
        return self._c.copy()

    @property
    def is_pinhole(self) -> bool:
        return not np.any(self._c)

    def _radial(self, r: np.ndarray) -> np.ndarray:
        k1, k2, _, _, k3, k4, k5, k6 = self._c[:8]
        r2 = r * r
        return r * (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))

    @cached_property
    def r_max(self) -> float:
        """Normalised undistorted radius where the field of view ends: the first place where the map stops
        being injective (inf if never, searched up to 89.9 deg).

        The smallest of the radial map's fold (``r a(r^2)`` stops increasing), the rational denominator's
        zero (:func:`rational_pole`) and, with tangential or thin-prism terms, the first radius where the
        2D map's Jacobian determinant reaches zero at some azimuth (:func:`jacobian_fold`).
        """
        k1, k2, _, _, k3, k4, k5, k6 = (float(v) for v in self._c[:8])
        r = math.inf
        pole = rational_pole(k4, k5, k6)
        if pole is not None:
            r = pole * (1 - 1e-9)
        if np.any(self._c[[0, 1, 4, 5, 6, 7]]):
            f = self._radial_fold(k1, k2, k3, k4, k5, k6, min(r, _R_SEARCH))
            r = min(r, f if f is not None else math.inf)
        j = jacobian_fold(self._c, min(r, _R_SEARCH))
        return min(r, j) if j is not None else r

    @staticmethod
    def _radial_fold(k1: float, k2: float, k3: float, k4: float, k5: float, k6: float, hi: float) -> float | None:

        def dg(r: np.ndarray) -> np.ndarray:
            r2 = r * r
            num = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
            den = 1 + r2 * (k4 + r2 * (k5 + r2 * k6))
            dnum = 2 * r * (k1 + r2 * (2 * k2 + 3 * k3 * r2))
            dden = 2 * r * (k4 + r2 * (2 * k5 + 3 * k6 * r2))
            with np.errstate(all="ignore"):
                return (num / den) + r * (dnum * den - num * dden) / (den * den)

        return radial_fold(dg, hi)

    def _m_of(self, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        inv = 1 / z
        mx, my = x * inv, y * inv
        ok = z > 0
        if math.isfinite(self.r_max):
            ok &= mx * mx + my * my < self.r_max ** 2
        return (*radtan_distort_xy(mx, my, self._c), ok)

    def _from_m(self, md: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if not np.any(self._c):
            m, ok = md, np.ones(md.shape[:-1], bool)
        else:
            m, ok = radtan_undistort(md, self._c, self.r_max)
        d = np.concatenate([m, np.ones_like(m[..., :1])], -1)
        return d / np.linalg.norm(d, axis=-1, keepdims=True), ok

    def _max_angle(self) -> float:
        return math.atan(self.r_max) if math.isfinite(self.r_max) else math.pi / 2


class _ThetaModel(CameraModel):
    """Radially symmetric models ``m = f(theta) (x, y) / |(x, y)|``, theta the angle from +z.

    Valid for theta in [0, theta_max], theta_max the first fold of f (or pi). The inverse of f is a
    bracketed Newton iteration on [0, theta_max].
    """

    k1: float
    k2: float
    k3: float
    k4: float
    _theta_max: float

    def _f(self, t: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _df(self, t: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _init_theta(self, K: Any, width: int, height: int, k: tuple, check_image: bool) -> None:
        self._init_affine(K, width, height)
        object.__setattr__(self, "_check", bool(check_image))
        for n, v in zip(self.param_names, k):
            object.__setattr__(self, n, _coeff(n, v))
        fold = radial_fold(self._df, math.pi)
        if fold is not None and fold <= 1e-9:
            raise ValueError(f"{type(self).__name__} coefficients {self.params} give a radius that does not "
                             "increase with the angle at the optical axis")
        object.__setattr__(self, "_theta_max", math.pi if fold is None else fold)
        self._check_image_monotonic(fold, "radius f(theta) (theta in radians)", lambda t: self._f(np.array([t]))[0])

    def _max_angle(self) -> float:
        return self._theta_max

    def _m_of(self, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        xp = namespace(x)
        r = xp.hypot(x, y)
        t = xp.arctan2(r, z)
        pos = r > 0
        scale = self._f(t)
        scale /= xp.where(pos, r, 1.0)
        scale[~pos] = 0.0
        ok = (t <= self._theta_max) & (pos | (z > 0))
        return x * scale, y * scale, ok

    def _from_m(self, m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rho = np.hypot(m[..., 0], m[..., 1])
        tmax = self._theta_max
        ok = rho <= self._f(np.array([tmax]))[0]
        r = rho[ok]
        lo, hi = np.zeros_like(r), np.full_like(r, tmax)
        t = np.clip(r / max(float(self._df(np.array([0.0]))[0]), 1e-12), 0, tmax)
        act = np.arange(len(r))
        for _ in range(_NEWTON_ITERS):  # bracketed Newton on the points not yet converged
            res = self._f(t[act]) - r[act]
            done = np.abs(res) <= _NEWTON_TOL * np.maximum(1.0, r[act])
            act, res = act[~done], res[~done]
            if len(act) == 0:
                break
            hi[act] = np.where(res > 0, t[act], hi[act])
            lo[act] = np.where(res <= 0, t[act], lo[act])
            with np.errstate(divide="ignore", invalid="ignore"):
                tn = t[act] - res / self._df(t[act])
            bad = ~np.isfinite(tn) | (tn <= lo[act]) | (tn >= hi[act])
            t[act] = np.where(bad, 0.5 * (lo[act] + hi[act]), tn)
        theta = np.full_like(rho, np.nan)
        theta[ok] = t
        ok[ok] = np.abs(self._f(t) - r) <= 1e-11 * np.maximum(1.0, r)
        s = np.sin(theta)
        with np.errstate(divide="ignore", invalid="ignore"):
            xy = np.where((rho > 0)[..., None], m * (s / np.where(rho > 0, rho, 1.0))[..., None], 0.0)
        return np.concatenate([xy, np.cos(theta)[..., None]], -1), ok


class KannalaBrandt(_ThetaModel):
    """``cv2.fisheye`` (Kannala-Brandt): ``theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)``.

    cv2.fisheye's skew ``alpha`` is ``K[0, 1] / K[0, 0]``.
    """

    kind = "kannala_brandt"
    param_names = ("k1", "k2", "k3", "k4")

    def __init__(self, K: Any, width: int, height: int, k1: float = 0.0, k2: float = 0.0, k3: float = 0.0,
                 k4: float = 0.0, *, check_image: bool = True) -> None:
        self._init_theta(K, width, height, (k1, k2, k3, k4), check_image)

    def _f(self, t: np.ndarray) -> np.ndarray:
        t2 = t * t
        return t * (1 + t2 * (self.k1 + t2 * (self.k2 + t2 * (self.k3 + t2 * self.k4))))

    def _df(self, t: np.ndarray) -> np.ndarray:
        t2 = t * t
        return 1 + t2 * (3 * self.k1 + t2 * (5 * self.k2 + t2 * (7 * self.k3 + t2 * 9 * self.k4)))


class RadialPoly(_ThetaModel):
    """WoodScape's ``radial_poly``: ``rho = k1 theta + k2 theta^2 + k3 theta^3 + k4 theta^4`` (pixels).

    K = [[1, 0, cx], [0, aspect_ratio, cy]] with (cx, cy) the principal point in pixels; use
    :func:`camrot.io.woodscape.read_calibration` to build one from a calibration json.
    """

    kind = "radial_poly"
    param_names = ("k1", "k2", "k3", "k4")

    def __init__(self, K: Any, width: int, height: int, k1: float = 1.0, k2: float = 0.0, k3: float = 0.0,
                 k4: float = 0.0, *, check_image: bool = True) -> None:
        if _coeff("k1", k1) <= 0:
            raise ValueError(f"RadialPoly needs k1 > 0 (pixels per radian at the axis), got k1={k1}")
        self._init_theta(K, width, height, (k1, k2, k3, k4), check_image)

    def _f(self, t: np.ndarray) -> np.ndarray:
        return t * (self.k1 + t * (self.k2 + t * (self.k3 + t * self.k4)))

    def _df(self, t: np.ndarray) -> np.ndarray:
        return self.k1 + t * (2 * self.k2 + t * (3 * self.k3 + t * 4 * self.k4))


class Unified(CameraModel):
    """The unified / MEI omnidirectional model (``cv2.omnidir``, camodocal's MEI, KITTI-360 fisheyes).

    ``X_s = X / |X|``, ``m_u = (x_s, y_s) / (z_s + xi)``, ``m = distort(m_u)`` with RadTan's
    (k1, k2, p1, p2). Valid: ``z_s > -min(xi, 1/xi)`` (where the sphere-to-plane map is injective)
    and ``|m_u|`` below the distortion's fold. Unprojection lifts ``m_u`` in closed form.
    """

    kind = "unified"
    param_names = ("xi", "k1", "k2", "p1", "p2")
    mirror_signs = {"horizontal": ("p2",), "vertical": ("p1",)}
    xi: float
    k1: float
    k2: float
    p1: float
    p2: float
    _c: np.ndarray
    _cap: float
    _r_max: float

    def __init__(self, K: Any, width: int, height: int, xi: float = 1.0, k1: float = 0.0, k2: float = 0.0,
                 p1: float = 0.0, p2: float = 0.0, *, check_image: bool = True) -> None:
        self._init_affine(K, width, height)
        object.__setattr__(self, "_check", bool(check_image))
        for n, v in dict(xi=xi, k1=k1, k2=k2, p1=p1, p2=p2).items():
            object.__setattr__(self, n, _coeff(n, v))
        if self.xi < 0:
            raise ValueError(f"Unified needs xi >= 0, got xi={self.xi}")
        object.__setattr__(self, "_c", np.array([self.k1, self.k2, self.p1, self.p2] + [0.0] * 8))
        # the largest |m_u| the sphere reaches in the valid region (inf for xi <= 1)
        cap = 1.0 / math.sqrt(self.xi ** 2 - 1) if self.xi > 1 else math.inf
        k1_, k2_ = self.k1, self.k2
        fold = None
        if k1_ or k2_:
            fold = radial_fold(lambda r: 1 + 3 * k1_ * r * r + 5 * k2_ * r ** 4,
                               min(cap, _R_SEARCH) * (1 - 1e-12))
        jf = jacobian_fold(self._c, min(cap, _R_SEARCH, fold or math.inf) * (1 - 1e-12))  # p1, p2 folds
        fold = jf if jf is not None else fold
        object.__setattr__(self, "_r_max", math.inf if fold is None else fold)
        object.__setattr__(self, "_cap", cap)
        self._check_image_monotonic(fold, "distorted radius r (1 + k1 r^2 + k2 r^4) of the mirror plane",
                                    lambda r: r * (1 + k1_ * r * r + k2_ * r ** 4))

    @property
    def _zmin(self) -> float:
        return -min(self.xi, 1.0 / self.xi) if self.xi > 0 else 0.0

    def _m_of(self, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = namespace(x).sqrt(x * x + y * y + z * z)
        den = n * self.xi
        den += z  # |X| (z_s + xi): mu = (x, y) / den
        inv = 1 / den
        mx, my = x * inv, y * inv
        ok = (z > n * self._zmin) & (den > 0)
        if math.isfinite(self._r_max):
            ok &= mx * mx + my * my < self._r_max ** 2
        if np.any(self._c):
            mx, my = radtan_distort_xy(mx, my, self._c)
        return mx, my, ok

    def _from_m(self, md: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if np.any(self._c):
            mu, ok = radtan_undistort(md, self._c, min(self._r_max, self._cap))
        else:
            mu, ok = md, np.ones(md.shape[:-1], bool)
        d, good = self._lift(mu)
        return d, ok & good

    def _lift(self, mu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Undistorted mirror-plane coordinates (..., 2) -> unit rays on the sphere, valid."""
        r2 = (mu * mu).sum(-1)
        disc = 1 + (1 - self.xi ** 2) * r2
        f = (self.xi + np.sqrt(np.maximum(disc, 0))) / (r2 + 1)
        d = np.concatenate([mu * f[..., None], (f - self.xi)[..., None]], -1)
        d = d / np.linalg.norm(d, axis=-1, keepdims=True)
        return d, (disc >= 0) & (d[..., 2] > self._zmin)

    def _max_angle(self) -> float:
        if not math.isfinite(self._r_max):
            return math.acos(max(-1.0, self._zmin))
        d, _ = self._lift(np.array([[self._r_max, 0.0]]))
        return float(np.arctan2(d[0, 0], d[0, 2]))


class DoubleSphere(CameraModel):
    """Double sphere (Usenko, Demmel, Cremers 2018): (xi, alpha), closed form both ways.

    ``d1 = |X|``, ``d2 = |(x, y, xi d1 + z)|``, ``m = (x, y) / (alpha d2 + (1 - alpha)(xi d1 + z))``.
    Valid: ``z > -w2 d1`` (projection) and ``r^2 <= 1 / (2 alpha - 1)`` for alpha > 0.5 (unprojection).
    """

    kind = "double_sphere"
    param_names = ("xi", "alpha")
    xi: float
    alpha: float

    def __init__(self, K: Any, width: int, height: int, xi: float = 0.0, alpha: float = 0.5) -> None:
        self._init_affine(K, width, height)
        object.__setattr__(self, "xi", _coeff("xi", xi))
        object.__setattr__(self, "alpha", _coeff("alpha", alpha))
        if not (-1 < self.xi <= 1):
            raise ValueError(f"DoubleSphere needs -1 < xi <= 1, got xi={self.xi}")
        if not (0 <= self.alpha < 1):
            raise ValueError(f"DoubleSphere needs 0 <= alpha < 1, got alpha={self.alpha}")

    @property
    def _w2(self) -> float:
        a, xi = self.alpha, self.xi
        w1 = a / (1 - a) if a <= 0.5 else (1 - a) / a
        return (w1 + xi) / math.sqrt(2 * w1 * xi + xi * xi + 1)

    def _m_of(self, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        sqrt = namespace(x).sqrt
        r2 = x * x + y * y
        d1 = sqrt(r2 + z * z)
        zz = self.xi * d1 + z
        d2 = sqrt(r2 + zz * zz)
        den = self.alpha * d2 + (1 - self.alpha) * zz
        inv = 1 / den
        return x * inv, y * inv, (z > -self._w2 * d1) & (den > 0)

    def _from_m(self, m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a, xi = self.alpha, self.xi
        r2 = (m * m).sum(-1)
        ok = np.ones(r2.shape, bool) if a <= 0.5 else r2 <= 1 / (2 * a - 1)
        mz = (1 - a * a * r2) / (a * np.sqrt(np.maximum(1 - (2 * a - 1) * r2, 0)) + 1 - a)
        f = (mz * xi + np.sqrt(np.maximum(mz * mz + (1 - xi * xi) * r2, 0))) / (mz * mz + r2)
        d = np.concatenate([m * f[..., None], (f * mz - xi)[..., None]], -1)
        d = d / np.linalg.norm(d, axis=-1, keepdims=True)
        ok &= d[..., 2] > -self._w2 + 1e-12
        return d, ok

    def _max_angle(self) -> float:
        return math.acos(max(-1.0, min(1.0, -self._w2)))


MODELS: dict[str, type[CameraModel]] = {c.kind: c for c in (Pinhole, RadTan, KannalaBrandt, RadialPoly, Unified,
                                                             DoubleSphere)}


def as_model(cam: Any) -> CameraModel:
    """A :class:`CameraModel` for a model (returned as is) or a pinhole :class:`Camera`."""
    if isinstance(cam, CameraModel):
        return cam
    if isinstance(cam, Camera):
        return Pinhole.from_camera(cam)
    raise TypeError(f"expected a camrot CameraModel or Camera, got {type(cam).__name__}")


def fov_boundary_rays(model: CameraModel, n: int = 4096) -> np.ndarray:
    """Unit rays (n, 3) on the cone just inside ``model``'s field-of-view limit (angle
    ``max_angle (1 - 1e-9)`` from +z, azimuths evenly spaced); (0, 3) when the model sees the whole sphere.

    Every model's limit is such a cone (RadTan's fold radius, Unified's and double sphere's z bound,
    the theta models' fold), so these rays trace the boundary of its valid region.
    """
    t = model.max_angle * (1 - 1e-9)
    if t >= math.pi * (1 - 1e-9):
        return np.zeros((0, 3))
    phi = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    return np.stack([math.sin(t) * np.cos(phi), math.sin(t) * np.sin(phi), np.full(n, math.cos(t))], -1)


def _inside_image(model: CameraModel, uv: np.ndarray) -> np.ndarray:
    W, H = model.size
    with np.errstate(invalid="ignore"):
        return (uv[..., 0] >= -0.5) & (uv[..., 0] <= W - 0.5) & (uv[..., 1] >= -0.5) & (uv[..., 1] <= H - 0.5)


_EXTENT_RAYS: dict = {}


def image_outline_rays(src: CameraModel, step: int | None = None) -> np.ndarray:
    """Unit rays (N, 3) that outline the part of the sphere ``src`` images (cached per model and step).

    Every border pixel of the image inside the field of view, the image's outer corners, the
    field-of-view limit where it crosses the image (:func:`fov_boundary_rays`, e.g. a fisheye's
    image circle) and an interior grid of ``step`` px (default about 1/256 of the shorter side).
    """
    W, H = src.width, src.height
    step = step or max(1, min(W, H) // 256)
    key = (src.key, step)
    hit = _EXTENT_RAYS.get(key)
    if hit is not None:
        return hit
    bu = np.arange(W, dtype=np.float64)
    bv = np.arange(H, dtype=np.float64)
    border = np.concatenate([np.c_[bu, np.zeros(W)], np.c_[bu, np.full(W, H - 1.0)],
                             np.c_[np.zeros(H), bv], np.c_[np.full(H, W - 1.0), bv],
                             [[-0.5, -0.5], [W - 0.5, -0.5], [-0.5, H - 0.5], [W - 0.5, H - 0.5]]])
    gu, gv = np.meshgrid(np.arange(0, W, step, dtype=np.float64), np.arange(0, H, step, dtype=np.float64))
    rays, ok = src.unproject(np.concatenate([border, np.c_[gu.ravel(), gv.ravel()]]))
    b = fov_boundary_rays(src)
    uv, okb = src.project(b)
    out = np.concatenate([rays[ok], b[okb & _inside_image(src, uv)]])
    out.setflags(write=False)
    if len(_EXTENT_RAYS) >= 8:
        _EXTENT_RAYS.pop(next(iter(_EXTENT_RAYS)))
    _EXTENT_RAYS[key] = out
    return out


def rotated_extent(src: CameraModel, dst: CameraModel, R: np.ndarray, step: int | None = None) -> np.ndarray:
    """Rotated source field of view in the destination model, as (N, 2) pixel offsets from dst's principal point.

    Only the rays that ``dst`` can represent count: the outline of the source's image
    (:func:`image_outline_rays`), rotated by the point transform R, where it lies inside dst's field of
    view, and dst's own field-of-view limit (:func:`fov_boundary_rays`) where the source sees it. Rays
    beyond dst's field of view are simply not imaged (invalid pixels of the warp). Raises ValueError
    only if no source ray lands inside dst's field of view.
    """
    A = np.asarray(R, np.float64)
    rays = image_outline_rays(src, step)
    if len(rays) == 0:
        raise ValueError("no pixel of the source image lies inside its camera model's field of view")
    p, good = dst.project(rays @ A.T)
    b = fov_boundary_rays(dst)
    uv, seen = src.project(b @ A)  # R^T b: the limit's rays in the source frame
    seen &= _inside_image(src, uv)
    q, okq = dst.project(b[seen])
    p = np.concatenate([p[good], q[okq]])
    if len(p) == 0:
        raise ValueError(f"no ray of the rotated source image lies inside the output {type(dst).__name__} model's "
                         f"field of view ({math.degrees(dst.max_angle):.1f} deg from its axis)")
    return p - dst.K[:2, 2]


def _ray_box_hits(rays: np.ndarray, R_obj: np.ndarray, center: np.ndarray, size: np.ndarray,
                  t_min: np.ndarray | float) -> np.ndarray:
    """(N, M) bool: ray (N, M, 3) or (M, 3) from the optical centre meets cuboid n at a distance >= ``t_min``
    (slab test). R_obj (N, 3, 3), center (N, 3), size (N, 3) (corners R local + center, local = +-size/2)."""
    o = -np.einsum("nji,nj->ni", R_obj, center)  # the optical centre in each box's frame
    d = np.einsum("nji,mj->nmi", R_obj, rays) if rays.ndim == 2 else np.einsum("nji,nmj->nmi", R_obj, rays)
    h = size[:, None, :] / 2
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        t1, t2 = (-h - o[:, None]) * inv, (h - o[:, None]) * inv
        tn = np.nanmax(np.minimum(t1, t2), -1)
        tf = np.nanmin(np.maximum(t1, t2), -1)
    return tf >= np.maximum(tn, t_min)


_DIRS = np.array([[-1.0, 0.0], [0.0, -1.0], [1.0, 0.0], [0.0, 1.0]])  # u0, v0, u1, v1 as maxima of d . uv


def _zoom(param: np.ndarray, curve: Any, rounds: int = 3, n: int = 17) -> tuple[np.ndarray, np.ndarray]:
    """Refine the extremes of curves sampled at sorted ``param`` (C, S): for each curve and each of the four
    box directions, resample ``n`` points between the neighbours of the best valid sample, ``rounds`` times.

    ``curve(p (C, K)) -> (uv (C, K, 2), ok (C, K))``. Returns the best (uv (C, 4, 2), ok (C, 4)) per direction.
    """
    uv, ok = curve(param)
    C = len(param)
    best_uv, best_ok = np.full((C, 4, 2), np.nan), np.zeros((C, 4), bool)
    for di, dvec in enumerate(_DIRS):
        p, u, k_ok = param, uv, ok
        for _ in range(rounds + 1):
            score = np.where(k_ok, np.nan_to_num(u @ dvec, nan=-np.inf), -np.inf)
            k = np.argmax(score, 1)
            rows = np.arange(C)
            best_uv[:, di] = u[rows, k]
            best_ok[:, di] = k_ok[rows, k]
            lo = p[rows, np.maximum(k - 1, 0)]
            hi = p[rows, np.minimum(k + 1, p.shape[1] - 1)]
            p = lo[:, None] + (hi - lo)[:, None] * np.linspace(0.0, 1.0, n)[None]
            u, k_ok = curve(p)
        score = np.where(k_ok, np.nan_to_num(u @ dvec, nan=-np.inf), -np.inf)
        k = np.argmax(score, 1)
        rows = np.arange(C)
        better = k_ok[rows, k] & (~best_ok[:, di] | (score[rows, k] > np.nan_to_num(best_uv[:, di] @ dvec,
                                                                                     nan=-np.inf)))
        best_uv[better, di] = u[rows, k][better]
        best_ok[:, di] |= k_ok[rows, k]
    return best_uv, best_ok


def cuboid_boxes(model: CameraModel, R_obj: np.ndarray, center: np.ndarray, size: np.ndarray, near: float = 0.05,
                 samples: int = 64, boundary_samples: int = 1024) -> tuple[np.ndarray, np.ndarray]:
    """Unclipped 2D boxes (N, 4) [u0, v0, u1, v1] of camera-frame cuboids seen by ``model``, and in_front (N,).

    The projection of the part of each cuboid inside the field of view is bounded by (a) its edges
    inside the field of view and (b) the image of the field-of-view limit where the cuboid crosses it.
    (a): each of the 12 edges is sampled at ``samples`` points (clipped at z = ``near`` first when the
    field of view is at most 180 deg); where consecutive samples change validity the crossing is found
    by bisection (to 1e-12 of the edge). (b): rays on the limit cone (:func:`fov_boundary_rays`,
    ``boundary_samples`` azimuths) that meet the cuboid (slab test; beyond z = ``near`` for the narrow
    models). On each edge and each arc, the sample extreme in each box direction is then refined by
    zooming in between its neighbours (3 rounds of 17 samples), so the result does not depend on the
    curve's curvature (steep near a fold). Measured <= 0.05 px against 20 000 samples per edge plus the
    limit (tests/test_camera_models_boxes.py). NaN boxes where nothing is in front.
    """
    from .cuboids import EDGES, clip_segments_near, cuboid_corners  # noqa: PLC0415
    Robj = np.asarray(R_obj, np.float64)
    ctr = np.asarray(center, np.float64)
    sz = np.asarray(size, np.float64)
    corners = cuboid_corners(Robj, ctr, sz)
    n = len(corners)
    a = corners[:, EDGES[:, 0]].reshape(-1, 3)
    b = corners[:, EDGES[:, 1]].reshape(-1, 3)
    keep = np.ones(len(a), bool)
    narrow = model.max_angle <= math.pi / 2 + 1e-12
    if narrow:
        a, b, keep = clip_segments_near(a, b, near)
    D = b - a

    def edge_curve(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        uv, ok = model.project(a[:, None] + D[:, None] * p[..., None])
        return uv, ok & keep[:, None]

    t = np.broadcast_to(np.linspace(0.0, 1.0, samples), (len(a), samples))
    _, ok = edge_curve(t)
    # (a) validity changes along an edge: the crossing by bisection, added to that edge's samples
    e, j = np.nonzero(ok[:, 1:] != ok[:, :-1])
    extra = np.repeat(t[:, :1], 4, 1)  # up to 4 crossings per edge (2 expected); unused slots repeat t = 0
    if len(e):
        good_first = ok[e, j]
        lo = np.where(good_first, t[e, j], t[e, j + 1])  # valid side
        hi = np.where(good_first, t[e, j + 1], t[e, j])
        A, De = a[e], D[e]
        for _ in range(42):
            mid = 0.5 * (lo + hi)
            _, okm = model.project(A + De * mid[:, None])
            lo, hi = np.where(okm, mid, lo), np.where(okm, hi, mid)
        slot = np.zeros(len(e), int)
        for i in range(1, len(e)):
            slot[i] = slot[i - 1] + 1 if e[i] == e[i - 1] else 0
        sel = slot < 4
        extra[e[sel], slot[sel]] = lo[sel]
    params = np.sort(np.concatenate([t, extra], 1), 1)
    uv_e, ok_e = _zoom(params, edge_curve)
    ids = [np.repeat(np.arange(n), 12 * 4)[ok_e.ravel()]]
    pix = [uv_e[ok_e]]
    # (b) the field-of-view limit where the cuboid crosses it
    th = model.max_angle * (1 - 1e-9)
    if th < math.pi * (1 - 1e-9) and n:
        st, ct = math.sin(th), math.cos(th)
        t_min = near / ct if narrow else 0.0

        def arc(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            rays = np.stack([st * np.cos(p), st * np.sin(p), np.full_like(p, ct)], -1)
            uv, ok = model.project(rays)
            return uv, ok & _ray_box_hits(rays, Robj, ctr, sz, t_min)

        phi = np.broadcast_to(np.linspace(-math.pi, math.pi, boundary_samples + 1), (n, boundary_samples + 1))
        uv_b, ok_b = _zoom(phi, arc)
        ids.append(np.repeat(np.arange(n), 4)[ok_b.ravel()])
        pix.append(uv_b[ok_b])
    ids_all, p = np.concatenate(ids), np.concatenate(pix)
    lo_b, hi_b = np.full((n, 2), np.inf), np.full((n, 2), -np.inf)
    np.minimum.at(lo_b, ids_all, p)
    np.maximum.at(hi_b, ids_all, p)
    out = np.concatenate([lo_b, hi_b], 1)
    front = np.isfinite(out).all(1)
    out[~front] = np.nan
    return out, front


#: Smallest z component (cosine of the angle from +z) of a source ray whose range is carried through its
#: z-depth (:func:`range_ratio`); beyond it (80 deg and up, past 90 deg in a fisheye) range is sampled as is.
RANGE_Z_MIN = math.cos(math.radians(80.0))


def range_ratio(z_near: np.ndarray, z_exact: np.ndarray, z_min: float = RANGE_Z_MIN) -> np.ndarray:
    """Factor (...) taking a range sampled at the nearest source pixel to the exact source ray.

    ``z_near``, ``z_exact``: z components of the unit rays of the nearest source pixel and of the
    destination pixel's exact ray, both in the source frame. Range is carried through z-depth
    (``z = r z_near``, warped as z-depth, back to range with the destination ray's z), which
    collapses to ``r' = r z_near / z_exact``: the z-depth rule's value (``r' = z' / z_dst``,
    exact on surfaces facing the source's optical axis), and defined beyond 90 deg in the
    destination. Where either z is below ``z_min`` the factor is 1 (the range sampled as is,
    which rotations leave unchanged): towards 90 deg the z ratio's error grows as
    ``tan(theta)`` times the half-pixel angle, and it has no meaning at or beyond 90 deg.
    NaN inputs give 1.
    """
    zn = np.asarray(z_near, np.float64)
    ze = np.asarray(z_exact, np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        ok = (zn >= z_min) & (ze >= z_min)
        return np.where(ok, zn / np.where(ok, ze, 1.0), 1.0)


def largest_centred_rect(valid: np.ndarray, cx: float, cy: float) -> tuple[float, float]:
    """Half sizes (a, b) of the largest-area rectangle centred at (cx, cy) with no invalid pixel centre strictly inside.

    ``valid`` (H, W) bool; pixels outside the array count as invalid.
    """
    Hh, W = valid.shape
    pad = np.zeros((Hh + 2, W + 2), bool)
    pad[1:-1, 1:-1] = valid
    vv, uu = np.nonzero(~pad)
    du, dv = np.abs(uu - 1 - cx), np.abs(vv - 1 - cy)
    order = np.argsort(du, kind="stable")
    du, dv = du[order], dv[order]
    # for a just below du[k]: b is bounded by every invalid pixel with |du| < du[k]
    first = np.r_[True, du[1:] != du[:-1]]
    prefix = np.minimum.accumulate(dv)
    starts = np.nonzero(first)[0]
    b = np.where(starts > 0, prefix[np.maximum(starts - 1, 0)], np.inf)
    a = du[starts]
    with np.errstate(invalid="ignore"):
        area = np.where(np.isfinite(b), a * b, -1.0)
    k = int(np.argmax(area))
    return float(a[k]), float(b[k])
