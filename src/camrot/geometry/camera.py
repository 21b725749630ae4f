"""Validated pinhole camera (conventions.md: frames and pixels): K with skew, image size, pixel-centre convention."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._xp import homogeneous, like, matvec, namespace
from .checks import real_number


def _points3(name: str, X: Any) -> np.ndarray:
    """``X`` as a real numeric numpy array (..., 3), its dtype kept; TypeError / ValueError naming it (points)."""
    if X is None or isinstance(X, (str, bytes, bool, np.bool_)):
        raise TypeError(f"{name} (points) must be a numeric array (..., 3), got {type(X).__name__}")
    a = np.asarray(X)
    if a.dtype.kind not in "iuf":
        raise TypeError(f"{name} (points) must be a real numeric array (..., 3), got dtype {a.dtype}")
    if a.ndim < 1 or a.shape[-1] != 3:
        raise ValueError(f"{name} (points) must have shape (..., 3), got {a.shape}")
    return a


def _as_matrix(name: str, a: Any, shape: tuple[int, ...]) -> np.ndarray:
    if isinstance(a, (str, bytes)) or a is None:
        raise TypeError(f"{name} must be a numeric array of shape {shape}, got {type(a).__name__}")
    if np.iscomplexobj(a):
        raise TypeError(f"{name} must be real, got a complex array")
    try:
        m = np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise TypeError(f"{name} must be a numeric array of shape {shape}: {e}") from None
    if m.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {m.shape}")
    if not np.all(np.isfinite(m)):
        raise ValueError(f"{name} must be finite, got {m.tolist()}")
    return m


as_matrix = _as_matrix  # public name: a checked real finite float64 array of one shape


def fliplr_matrix(width: int) -> np.ndarray:
    """(3, 3) pixel map of ``np.fliplr`` on an image ``width`` pixels wide: u' = W-1-u."""
    return np.array([[-1.0, 0.0, width - 1.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])


def check_intrinsics(K: Any) -> Any:
    """Check intrinsic matrices K (..., 3, 3) and return them normalised by ``K[..., 2, 2]``.

    The one K check of every backend (conventions.md: frames and pixels): finite, K22 != 0,
    upper-triangular (``|K10| <= 1e-9 |K11|``, ``|K20|, |K21| <= 1e-12`` after normalising),
    fx, fy > 0, non-singular. numpy or torch (one host sync for a torch batch); a batch names
    the first bad matrix. The lower entries are returned exactly 0.
    """
    xp = namespace(K)
    if xp is np and K.ndim == 2:  # one matrix: the same conditions on Python floats (no array overhead)
        k = np.asarray(K, dtype=np.float64)
        flat = k.ravel().tolist()
        (k00, k01, k02, k10, k11, k12, k20, k21, k22) = flat
        # a NaN or inf entry makes the sum non-finite; a non-finite sum of finite entries (overflow) is rechecked
        finite = math.isfinite(sum(flat)) or bool(np.isfinite(k).all())
        big = max(1.0, *map(abs, flat)) if finite else 1.0
        ok = finite and big < 1e100 and k22 != 0 and abs(k00 * k11 * k22) >= 1e-12 * big ** 3  # (float ** overflows)
        ok = ok and abs(k10 / k22) <= 1e-9 * abs(k11 / k22) and abs(k20 / k22) <= 1e-12 and abs(k21 / k22) <= 1e-12
        if ok and k00 / k22 > 0 and k11 / k22 > 0:
            return np.array([[k00 / k22, k01 / k22, k02 / k22], [0.0, k11 / k22, k12 / k22], [0.0, 0.0, 1.0]])
    finite = xp.isfinite(K).all(-1).all(-1)
    k22 = K[..., 2:3, 2:3]
    Kn = K / xp.where(k22 == 0, xp.ones_like(k22), k22)
    fx, fy = Kn[..., 0, 0], Kn[..., 1, 1]
    scale = xp.amax(xp.abs(K).reshape(K.shape[:-2] + (9,)), -1)
    det = xp.abs(K[..., 0, 0] * K[..., 1, 1] * K[..., 2, 2])
    one = xp.ones_like(scale)
    checks = [("must be finite", finite),
              ("is singular", (K[..., 2, 2] != 0) & (det >= 1e-12 * xp.maximum(one, scale) ** 3)),
              ("must be upper-triangular", (xp.abs(Kn[..., 1, 0]) <= 1e-9 * xp.abs(fy))
               & (xp.abs(Kn[..., 2, 0]) <= 1e-12) & (xp.abs(Kn[..., 2, 1]) <= 1e-12)),
              ("must have fx > 0 and fy > 0", (fx > 0) & (fy > 0))]
    for what, ok in checks:
        if not bool(ok.all()):
            if K.ndim == 2:
                where, m = "K", K
            else:
                b = int(np.flatnonzero(~np.asarray(ok.cpu() if xp is not np else ok).reshape(-1))[0])
                where, m = f"K[{b}]", K.reshape(-1, 3, 3)[b]
            raise ValueError(f"{where} {what}: {m.tolist()}; expected [[fx, s, cx], [0, fy, cy], [0, 0, 1]] "
                             "with finite entries and fx, fy > 0")
    Kn = Kn.clone() if xp is not np else Kn.copy()
    Kn[..., 1, 0] = 0.0
    Kn[..., 2, 0] = 0.0
    Kn[..., 2, 1] = 0.0
    return Kn


def validate_K(K: Any) -> np.ndarray:
    """Check an intrinsic matrix and return it as float64 (3,3) (see :func:`check_intrinsics`).

    Expects ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` with finite entries and fx, fy > 0.
    A K with ``K[2,2] != 1`` is accepted if it is a scaled version of that form.
    """
    return check_intrinsics(_as_matrix("K", K, (3, 3)))


def resize_matrix(sx: float, sy: float) -> np.ndarray:
    """(3, 3) pixel map of an image resize by (sx, sy), pixel-centre convention: u' = (u + 0.5) sx - 0.5."""
    return np.array([[sx, 0.0, 0.5 * sx - 0.5], [0.0, sy, 0.5 * sy - 0.5], [0.0, 0.0, 1.0]])


def resize_pixels(uv: Any, sx: float, sy: float) -> Any:
    """Pixel locations (..., 2) after a resize by (sx, sy): ``(u + 0.5) sx - 0.5`` (as :func:`resize_matrix`).

    numpy or torch; boxes [u0, v0, u1, v1] resize as their two corners ``boxes.reshape(..., 2, 2)``.
    """
    s = np.array([sx, sy])
    return (uv + 0.5) * (s if not hasattr(uv, "device") else like(s, uv)) - 0.5


def _check_size(width: Any, height: Any) -> tuple[int, int]:
    out = []
    for name, v in (("width", width), ("height", height)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
            if isinstance(v, (float, np.floating)) and float(v).is_integer():
                v = int(v)
            else:
                raise TypeError(f"{name} must be an int, got {v!r}")
        if v <= 0:
            raise ValueError(f"{name} must be > 0, got {v}")
        out.append(int(v))
    return out[0], out[1]


def rq_decompose(M: Any) -> tuple[np.ndarray, np.ndarray]:
    """RQ decomposition ``M = K @ R`` of a (3,3) matrix.

    K is upper-triangular with a positive diagonal, R is orthonormal. If ``det(M) > 0``,
    R is a proper rotation (det +1). Scale is kept (K[2,2] is not normalised).
    """
    M = np.asarray(M, dtype=np.float64)
    flip = np.eye(3)[::-1]
    q, r = np.linalg.qr((flip @ M).T)
    K = flip @ r.T @ flip
    R = flip @ q.T
    s = np.sign(np.diag(K))
    s[s == 0] = 1.0
    sign = np.diag(s)
    return K @ sign, sign @ R


def decompose_projection(P: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split a (3,4) projection ``P = K [R | t]`` into K (K[2,2]=1), R in SO(3) and t (3,).

    The optical centre in P's frame is ``C = -R.T @ t``.
    """
    P = _as_matrix("P", P, (3, 4))
    M = P[:, :3]
    if abs(np.linalg.det(M)) < 1e-12 * max(1.0, np.abs(M).max()) ** 3:
        raise ValueError(f"P[:, :3] is singular, so P is not a finite camera: {P.tolist()}")
    if np.linalg.det(M) < 0:
        P = -P
        M = P[:, :3]
    K, R = rq_decompose(M)
    t = np.linalg.solve(K, P[:, 3])
    s = K[2, 2]
    return K / s, R, t


@dataclass(frozen=True, eq=False)
class Camera:
    """A validated pinhole camera.

    Args:
        K: (3,3) intrinsics ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` in pixels; integer
            pixel coordinates are pixel centres, so the image spans u in [-0.5, W-0.5].
        width, height: image size in pixels (> 0).
    """

    K: np.ndarray
    width: int
    height: int
    _K_inv: np.ndarray = field(init=False, repr=False)

    def __init__(self, K: Any, width: Any, height: Any) -> None:
        K = validate_K(K)
        w, h = _check_size(width, height)
        (fx, s, cx), (_, fy, cy) = K[:2].tolist()  # Python floats: the same IEEE arithmetic, no scalar overhead
        self._set(K, fx, s, cx, fy, cy, w, h)

    def _set(self, K: np.ndarray, fx: float, s: float, cx: float, fy: float, cy: float, w: int, h: int) -> None:
        K.setflags(write=False)
        Ki = np.array([[1 / fx, -s / (fx * fy), (s * cy - cx * fy) / (fx * fy)],
                       [0.0, 1 / fy, -cy / fy], [0.0, 0.0, 1.0]])  # closed form, upper-triangular K
        Ki.setflags(write=False)
        object.__setattr__(self, "_K_inv", Ki)
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "width", w)
        object.__setattr__(self, "height", h)

    @classmethod
    def _of_entries(cls, fx: float, s: float, cx: float, fy: float, cy: float, width: int, height: int) -> "Camera":
        """The camera of K = [[fx, s, cx], [0, fy, cy], [0, 0, 1]] (Python floats) and int sizes > 0 that the
        caller computed from a validated camera (a canvas of it): equal to ``Camera(K, width, height)``, bit for
        bit, without the array checks. Entries that :func:`check_intrinsics` would refuse (non-finite, fx or
        fy <= 0, under its singularity bound, which depends on cx and cy) go through the full check, so the
        refusal and its message are the same."""
        big = max(1.0, abs(fx), abs(s), abs(cx), abs(fy), abs(cy))
        if not (math.isfinite(fx + s + cx + fy + cy) and big < 1e100 and fx > 0 and fy > 0
                and abs(fx * fy) >= 1e-12 * big ** 3):
            return cls([[fx, s, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]], width, height)
        cam = cls.__new__(cls)
        cam._set(np.array([[fx, s, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]]), fx, s, cx, fy, cy, width, height)
        return cam

    # -- constructors -------------------------------------------------------
    @classmethod
    def from_fxfycxcy(cls, fx: float, fy: float, cx: float, cy: float, width: int, height: int,
                      skew: float = 0.0) -> "Camera":
        """Camera from focal lengths, principal point and optional skew (pixels)."""
        fx, fy, cx, cy, skew = (real_number(n, v) for n, v in
                                (("fx", fx), ("fy", fy), ("cx", cx), ("cy", cy), ("skew", skew)))
        return cls([[fx, skew, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]], width, height)

    @classmethod
    def from_projection(cls, P: Any, width: int, height: int) -> tuple["Camera", np.ndarray, np.ndarray]:
        """Decompose a (3,4) or (4,4) projection ``P = K [R | t]`` (e.g. KITTI P2).

        Returns ``(camera, R, t)``: a point X in P's frame is ``R @ X + t`` in this
        camera's own frame, whose origin is the true optical centre. Rotate there.
        """
        P = np.asarray(P, dtype=np.float64)
        if P.shape == (4, 4):
            P = P[:3]
        K, R, t = decompose_projection(P)
        return cls(K, width, height), R, t

    # -- properties ---------------------------------------------------------
    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        return float(self.K[1, 2])

    @property
    def skew(self) -> float:
        return float(self.K[0, 1])

    @property
    def size(self) -> tuple[int, int]:
        """(width, height)."""
        return self.width, self.height

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width), as numpy image shapes."""
        return self.height, self.width

    @property
    def K_inv(self) -> np.ndarray:
        """K^-1 (3, 3), read-only."""
        return self._K_inv

    # -- helpers ------------------------------------------------------------
    def resized(self, width: int, height: int) -> "Camera":
        """The camera after resizing the image to (width, height), pixel-centre convention.

        u' = (u + 0.5) * sx - 0.5 with sx = width / W (likewise v).
        """
        w, h = _check_size(width, height)
        return Camera(resize_matrix(w / self.width, h / self.height) @ self.K, w, h)

    def cropped(self, x0: float, y0: float, width: int, height: int) -> "Camera":
        """The camera after cropping ``img[y0:y0+height, x0:x0+width]`` (x0, y0 may be negative: padding)."""
        x0, y0 = real_number("x0", x0), real_number("y0", y0)
        K = self.K.copy()
        K[0, 2] -= x0
        K[1, 2] -= y0
        return Camera(K, width, height)

    def project(self, X: Any) -> tuple[Any, Any]:
        """Project camera-frame points (..., 3) -> (uv (..., 2), z (...)). Points with z <= 0 get NaN uv."""
        xp = namespace(X)
        if xp is np:
            X = _points3("X", X)
        K = self.K if xp is np else xp.as_tensor(self.K, dtype=X.dtype, device=X.device)
        p = matvec(K, X)
        z = X[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = p[..., :2] / p[..., 2:3]
        uv = xp.where((z > 0)[..., None], uv, xp.full_like(uv, float("nan")))
        return uv, z

    def rays(self, uv: Any) -> Any:
        """Back-project pixels (..., 2) to rays ``K^-1 [u, v, 1]`` (..., 3) with z = 1."""
        xp = namespace(uv)
        Ki = self.K_inv if xp is np else xp.as_tensor(self.K_inv, dtype=uv.dtype, device=uv.device)
        return matvec(Ki, homogeneous(uv))

    def unproject(self, uv: Any, z: Any) -> Any:
        """Pixels (..., 2) with z-depth (...) -> camera-frame points (..., 3)."""
        return self.rays(uv) * z[..., None]

    def corners(self) -> np.ndarray:
        """The image's outer corners (4,2): (-0.5,-0.5), (W-0.5,-0.5), (W-0.5,H-0.5), (-0.5,H-0.5)."""
        w, h = self.width - 0.5, self.height - 0.5
        return np.array([[-0.5, -0.5], [w, -0.5], [w, h], [-0.5, h]])

    def isclose(self, other: "Camera", atol: float = 1e-6) -> bool:
        return (self.width, self.height) == (other.width, other.height) and bool(
            np.allclose(self.K, other.K, rtol=0, atol=atol))

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Camera) and self.isclose(other, 0.0)

    def __hash__(self) -> int:
        return hash((self.width, self.height, self.K.tobytes()))

    def __repr__(self) -> str:
        return (f"Camera(fx={self.fx:.6g}, fy={self.fy:.6g}, cx={self.cx:.6g}, cy={self.cy:.6g}, "
                f"skew={self.skew:.3g}, width={self.width}, height={self.height})")
