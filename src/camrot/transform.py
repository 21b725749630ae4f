"""The deterministic camera transform and one ``warp_*`` / ``apply_*`` method per target.

A :class:`CameraTransform` is a linear point transform ``A`` (a rotation, a mirror, their
composition, or any invertible map) between a source and a destination :class:`Camera`
that share the optical centre. Every target is updated from the same ``A``, ``src`` and
``dst``; pixels move by ``H = K_dst A K_src^-1`` whatever the scene depth.
"""
from __future__ import annotations

import math
from functools import cached_property
from typing import TYPE_CHECKING, Any, Literal, overload

import numpy as np

from .backends import opencv as cvb
from .geometry.camera import Camera, _as_matrix
from .geometry.checks import real_array, real_number
from .geometry.canvas import DEFAULT_MAX_CANVAS, CanvasPolicy, Overflow, make_canvas
from .geometry.cuboids import clip_boxes, clipped_projection_boxes, cuboid_corners, cuboid_similarity
from .geometry.dense import (linear_parts, range_factor, resample_range_homography, update_depth,
                             update_disparity, update_normals, update_points)
from .geometry.homography import apply_homography, exact_flip, homography
from .geometry.mirrors import (FREE_AXIS, MirrorAxis, check_chirality, check_free_axis, chirality_fix,
                               corner_permutation, mirror_matrix, mirrored_camera)
from .geometry.models import CameraModel
from .geometry.rotations import camera_rotation, is_rotation, orthonormality_error
from .geometry.sampling import Interpolation, check_interpolation, inside_canvas

if TYPE_CHECKING:
    from .model_transform import ModelTransform

Chirality = Literal["safe", "naive"]


def _points(name: str, X: Any, dim: int, keep_float32: bool = False, finite: bool = True) -> np.ndarray:
    if not isinstance(X, (np.ndarray, list, tuple)):
        raise TypeError(f"{name} must be an array of shape (N, {dim}), got {type(X).__name__}")
    f32 = keep_float32 and isinstance(X, np.ndarray) and X.dtype == np.float32
    if type(X) is np.ndarray and (f32 or X.dtype == np.float64):  # the common case: no conversion to check
        a = X
    else:
        a = _numeric(name, X, np.float32 if f32 else np.float64, f"(N, {dim})")
    if a.ndim != 2 or a.shape[1] != dim:
        raise ValueError(f"{name} must have shape (N, {dim}), got {a.shape}")
    if finite:
        _check_finite(name, a)
    return a


def _numeric(name: str, X: Any, dtype: Any, shape: str) -> np.ndarray:
    """``X`` as a ``dtype`` array; strings, objects, ragged lists and complex values raise a TypeError naming ``name``."""
    try:
        a = np.asarray(X)
    except (TypeError, ValueError) as e:
        raise TypeError(f"{name} must be a numeric array of shape {shape} ({e})") from None
    _check_real(name, a)
    if a.dtype.kind not in "biuf":
        raise TypeError(f"{name} must be a numeric array of shape {shape}, got dtype {a.dtype}")
    return a.astype(dtype, copy=False)


def _check_real(name: str, a: Any) -> None:
    if np.iscomplexobj(a):
        raise TypeError(f"{name} must be real, got a complex array")


def _check_fill(fill: Any, a: np.ndarray) -> None:
    """``fill``: a real number (finite for integer data) or one per channel of ``a``; else an error naming it."""
    t = type(fill)
    if (t is int and -2**63 <= fill < 2**63) or (t is float and (a.dtype.kind == "f" or math.isfinite(fill))):
        return  # the common scalar fills, as the checks below find them
    if fill is None or isinstance(fill, (str, bytes)):
        raise TypeError(f"fill must be a number (or one per channel), got {type(fill).__name__} {fill!r}")
    f = np.asarray(fill)
    if f.dtype.kind not in "biuf":
        raise TypeError(f"fill must be a real number (or one per channel), got {fill!r}")
    channels = a.shape[2] if a.ndim == 3 else 1
    if f.ndim > 1 or (f.ndim == 1 and len(f) != channels):
        raise ValueError(f"fill must be a number or {channels} per-channel values, got {fill!r}")
    if a.dtype.kind in "biu" and not np.isfinite(f).all():
        raise ValueError(f"fill must be finite for {a.dtype} data, got {fill!r}")


def _all_finite(a: np.ndarray) -> bool:
    """True if every value of the numeric array ``a`` is finite."""
    if a.dtype.kind != "f":
        return a.dtype.kind in "biu" or bool(np.isfinite(a).all())
    # the sum of squares is finite only if every value is (NaN and inf spread through it): one BLAS pass
    # without a temporary; an overflow of finite values falls back to the elementwise test
    if a.flags.c_contiguous and np.isfinite(np.vdot(a, a)):
        return True
    return bool(np.isfinite(a).all())


def _check_finite(name: str, a: np.ndarray) -> None:
    if not _all_finite(a):
        raise ValueError(f"{name} must be finite")


def _padding(mask: Any, n: int) -> np.ndarray | None:
    """An optional (N,) padding mask as bool (True = a real entry), checked against N entries."""
    if mask is None:
        return None
    m = np.asarray(mask)
    if m.shape != (n,):
        raise ValueError(f"mask must have shape ({n},), got {m.shape}")
    return m.astype(bool)


def _keep_padding(new: np.ndarray, old: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    """``new`` where ``mask`` (N,) is True, ``old`` (padding) elsewhere."""
    if mask is None:
        return new
    return np.where(mask.reshape((-1,) + (1,) * (new.ndim - 1)), new, old)


def _stack(name: str, X: Any, shape: tuple[int, ...]) -> np.ndarray:
    if type(X) is np.ndarray and X.dtype == np.float64:  # the common case: no conversion to check
        a = X
    else:
        a = _numeric(name, X, np.float64, f"(N, {', '.join(map(str, shape))})")
    if a.ndim != len(shape) + 1 or a.shape[1:] != shape:
        raise ValueError(f"{name} must have shape (N, {', '.join(map(str, shape))}), got {a.shape}")
    _check_finite(name, a)
    return a


def check_samples(samples: Any) -> int:
    """``samples`` (points per box side or cuboid edge) as an int >= 2, or a ValueError naming it."""
    if isinstance(samples, (bool, np.bool_)) or not isinstance(samples, (int, np.integer)) or samples < 2:
        raise ValueError(f"samples must be an int >= 2, got {samples!r}")
    return int(samples)


_EYE3 = np.eye(3)
_EYE3.setflags(write=False)
#: numpy 2's stacked matmul takes one BLAS product per matrix, so one (3, 3N) product gives its values bit for bit;
#: numpy 1.x sums small stacks in its own loop (other roundings), so there the stacked product stays
_ONE_GEMM = np.lib.NumpyVersion(np.__version__) >= "2.0.0"

#: Points per cuboid edge of the curved-edge 2D boxes (camera models; see ModelTransform.boxes2d_from_cuboids).
EDGE_SAMPLES = 64

# public names of the input checks, for the other transforms (camera models: camrot.model_transform)
check_points, check_stack, check_padding = _points, _stack, _padding


class CameraTransform:
    """A camera rotation / mirror / linear map about the optical centre: the pinhole :class:`camrot.Transform`.

    Attributes:
        A: (3, 3) point transform, X_dst = A @ X_src (camera frames): the paper's general linear
            map; orthogonal for rotations and mirrors, and it may hold a shear or scale
            (:func:`linear`). ``R`` is the same matrix under its older name.
        src, dst: source and destination cameras (same optical centre).
        H: (3, 3) src -> dst pixel homography ``K_dst A K_src^-1``.
    """

    def __init__(self, A: Any, src: Camera, dst: Camera) -> None:
        A = _as_matrix("A", A, (3, 3))
        det = np.linalg.det(A)
        if abs(det) < 1e-12:
            raise ValueError(f"the point transform must be invertible, got {A.tolist()}")
        if not isinstance(src, Camera) or not isinstance(dst, Camera):
            raise TypeError("src and dst must be camrot.Camera instances")
        self.__dict__["is_mirror"] = bool(det < 0)  # the cached property, from the det just computed
        self._setup(A, src, dst)

    @classmethod
    def _of_checked(cls, A: np.ndarray, src: Camera, dst: Camera) -> "CameraTransform":
        """A transform of an A (float64 (3, 3), finite, invertible) and cameras the caller has checked."""
        T = cls.__new__(cls)
        T._setup(A, src, dst)
        return T

    def _setup(self, A: np.ndarray, src: Camera, dst: Camera) -> None:
        A.setflags(write=False)
        self.A, self.src, self.dst = A, src, dst  # H and H_inv: built on first use (sparse targets need neither)

    @cached_property
    def H(self) -> np.ndarray:
        """(3, 3) src -> dst pixel homography ``K_dst A K_src^-1``, read-only."""
        H = homography(self.src.K, self.A, self.dst.K, self.src.K_inv)
        H.setflags(write=False)
        return H

    @cached_property
    def H_inv(self) -> np.ndarray:
        """(3, 3) dst -> src pixel homography ``K_src A^-1 K_dst^-1``, read-only."""
        H_inv = homography(self.dst.K, np.linalg.inv(self.A), self.src.K, self.dst.K_inv)
        H_inv.setflags(write=False)
        return H_inv

    # -- algebra ------------------------------------------------------------
    def then(self, other: Any) -> Any:
        """``self`` followed by ``other`` (whose source must be ``self.dst``): point transform other.A @ self.A.

        Two pinhole transforms compose into a :class:`CameraTransform`; followed by a camera-model
        transform (:class:`~camrot.model_transform.ModelTransform`) the result is one, warped in one pass.
        """
        if not isinstance(other, CameraTransform):
            from .model_transform import ModelTransform  # a camera-model transform after this one
            if isinstance(other, ModelTransform):
                return ModelTransform(self.A, self.src, self.dst).then(other)
            raise TypeError(f"then() takes a camrot Transform (CameraTransform or ModelTransform), "
                            f"got {type(other).__name__}")
        if not other.src.isclose(self.dst, atol=1e-6):
            raise ValueError(f"cannot compose: the second transform's source {other.src} is not this "
                             f"transform's destination {self.dst}")
        return CameraTransform(other.A @ self.A, self.src, other.dst)

    def inverse(self) -> "CameraTransform":
        """The transform that maps ``dst`` back to ``src``."""
        return CameraTransform(np.linalg.inv(self.A), self.dst, self.src)

    @property
    def R(self) -> np.ndarray:
        """The point transform :attr:`A` (its name before general linear maps; a rotation for :func:`rotation`)."""
        return self.A

    @cached_property
    def is_identity(self) -> bool:
        """True if A is the identity and dst is src (to 1e-12): a transform that changes nothing."""
        if self.dst is not self.src and not self.dst.isclose(self.src, 1e-12):
            return False
        return float(np.abs(self.A - np.eye(3)).max()) <= 1e-12

    @cached_property
    def is_mirror(self) -> bool:
        """True if the point transform reverses chirality (det < 0)."""
        return bool(np.linalg.det(self.A) < 0)

    @property
    def scale(self) -> float | None:
        """s if R = s Q with Q orthogonal (1 for rotations and mirrors), else None."""
        return self._linear_parts[0]

    @property
    def dst_size(self) -> tuple[int, int]:
        """(width, height) of the destination canvas."""
        return self.dst.width, self.dst.height

    @property
    def K(self) -> np.ndarray:
        """(3, 3) destination intrinsics (the new camera), read-only."""
        return self.dst.K

    def __repr__(self) -> str:
        return (f"CameraTransform(A={np.round(self.A, 6).tolist()}, src={self.src.width}x{self.src.height}, "
                f"dst={self.dst.width}x{self.dst.height})")

    # -- dense targets ------------------------------------------------------
    def _check_dense(self, name: str, a: Any, channels: int | None = None) -> np.ndarray:
        if not isinstance(a, np.ndarray):
            raise TypeError(f"{name} must be a numpy array (H, W[, C]), got {type(a).__name__}")
        if a.ndim not in (2, 3) or a.shape[:2] != (self.src.height, self.src.width):
            raise ValueError(f"{name} of shape {a.shape} does not match the source camera "
                             f"(expected ({self.src.height}, {self.src.width}[, C]))")
        if channels is not None and (a.ndim != 3 or a.shape[2] != channels):
            raise ValueError(f"{name} must have shape ({self.src.height}, {self.src.width}, {channels}), got {a.shape}")
        if a.size == 0:
            raise ValueError(f"{name} is empty")
        _check_real(name, a)
        if a.dtype.kind not in "biuf":
            raise TypeError(f"{name} must be a bool, integer or float array, got dtype {a.dtype}")
        return np.ascontiguousarray(a)

    @cached_property
    def _flip(self) -> tuple[int, ...] | None:
        """Axes to np.flip if this transform is an exact pixel flip on an unchanged canvas."""
        if self.dst_size != (self.src.width, self.src.height):
            return None
        return exact_flip(self.H, self.src.width, self.src.height)

    def _warp(self, a: np.ndarray, interpolation: Interpolation, fill: Any) -> np.ndarray:
        _check_fill(fill, a)
        if self._flip is not None:
            check_interpolation(interpolation)
            return np.ascontiguousarray(np.flip(a, self._flip)) if self._flip else a.copy()
        return cvb.warp(a, self.H, self.H_inv, self.dst_size, interpolation, fill, self._behind)

    @cached_property
    def _behind(self) -> np.ndarray | None:
        """:func:`~camrot.backends.opencv.behind_mask` of the canvas (read-only), once per transform."""
        m = cvb.behind_mask(self.H_inv, *self.dst_size)
        if m is not None:
            m.setflags(write=False)
        return m

    @cached_property
    def _band(self) -> tuple[np.ndarray, np.ndarray] | None:
        return cvb.edge_band(self.H, self.H_inv, (self.src.width, self.src.height), self.dst_size)

    def warp_image(self, img: np.ndarray, interpolation: Interpolation = "bilinear",
                   fill: Any = 0, exact_border: bool = False) -> np.ndarray:
        """Image or feature map (H, W[, C]) -> (H', W'[, C]), same dtype, any channel count.

        Inverse warp. Destination pixels outside the source footprint (or behind the source
        camera) get ``fill`` and are False in :meth:`valid_mask`. As in any constant-border
        warp, bilinear/bicubic windows that straddle the footprint edge mix edge pixels with
        ``fill`` in a band of about one pixel on both sides of the edge; ``exact_border=True``
        resets the outer side of that band to exactly ``fill`` (about +35% time at 640x480).
        """
        a = self._check_dense("image", img)
        out = self._warp(a, interpolation, fill)
        if exact_border and interpolation != "nearest" and self._flip is None:
            cvb.clear_outside(out, self.H, self.H_inv, (self.src.width, self.src.height), self._band, fill)
        return out

    def warp_mask(self, mask: np.ndarray, fill: Any = 0) -> np.ndarray:
        """Binary or label mask (H, W[, C]), nearest, same dtype (bool supported)."""
        return self._warp(self._check_dense("mask", mask), "nearest", fill)

    def warp_segmentation(self, seg: np.ndarray, fill: Any = 0) -> np.ndarray:
        """Semantic / instance ids (H, W), nearest; labels are never blended. Pass an ignore id as ``fill``."""
        return self._warp(self._check_dense("segmentation", seg), "nearest", fill)

    def _single_channel(self, name: str, a: Any) -> np.ndarray:
        a = self._check_dense(name, a)
        if a.ndim != 2:
            raise ValueError(f"{name} must have shape ({self.src.height}, {self.src.width}) (one value per pixel), "
                             f"got {a.shape}" + ("; pass it as a[..., 0]" if a.shape[2] == 1 else ""))
        if a.dtype == bool or not (np.issubdtype(a.dtype, np.integer) or np.issubdtype(a.dtype, np.floating)):
            raise TypeError(f"{name} must be a numeric (integer or float) map, got {a.dtype}")
        return a

    check_dense, check_single_channel = _check_dense, _single_channel  # public names (camera models use them)

    def _valued(self, name: str, a: np.ndarray, update: Any, fill: Any) -> np.ndarray:
        a = self._single_channel(name, a)
        fill = real_number("fill", fill, finite=False)
        if self._flip is not None and not self._flip:
            return a.copy()
        integer = np.issubdtype(a.dtype, np.integer)
        # integer maps are sampled as float32: OpenCV's 1-channel 8U/16U nearest path rounds
        # coordinates less precisely, and the float32 path picks the same pixels as every other target
        plain_fill = fill == 0 or fill != fill  # 0 and NaN survive the value update unchanged
        out = self._warp(a.astype(np.float32) if integer else a, "nearest", fill if plain_fill else 0)
        cvb.update_by_w(out, self.H_inv, update)  # in place, in row blocks
        if not plain_fill:
            out[~self.valid_mask()] = fill
        if integer:
            info = np.iinfo(a.dtype)
            out = np.clip(np.rint(out), info.min, info.max).astype(a.dtype)
        behind = self._behind
        if behind is not None:
            out[behind] = fill
        return out

    def warp_depth(self, depth: np.ndarray, fill: float = 0) -> np.ndarray:
        """z-depth (H, W): nearest sample, then ``z' = z * (R K^-1 p)_z`` at the source location p.

        0 or NaN stays invalid. float32 stays float32; integer depth (e.g. uint16 mm) is
        rounded back to its dtype.
        """
        return self._valued("depth", depth, update_depth, fill)

    def warp_disparity(self, disparity: np.ndarray, fill: float = 0) -> np.ndarray:
        """Disparity / inverse depth (H, W): nearest, then ``d' = d / (R K^-1 p)_z``."""
        return self._valued("disparity", disparity, update_disparity, fill)

    def warp_range(self, rng: np.ndarray, fill: float = 0) -> np.ndarray:
        """Range map (Euclidean distance to the optical centre), unchanged by rotations and mirrors.

        :func:`~camrot.geometry.dense.resample_range`: the inverse range interpolated at the exact source
        location where the surface is smooth, the nearest range elsewhere (edges, border); 0 / NaN
        stay invalid, integer ranges are rounded back (docs/conventions.md: update rules).
        """
        a = self._single_channel("range", rng)
        out = self._warp(a, "nearest", fill)
        if self._flip is None:  # an exact flip moves whole pixels
            out = resample_range_homography(a, self.H_inv, out, self.valid_mask())
        f = range_factor(self.A, self.dst.K, *self.dst_size)
        if np.isscalar(f) and f == 1.0:
            return out
        return (out * np.asarray(f, dtype=out.dtype)).astype(out.dtype)

    def warp_nocs(self, nocs: np.ndarray, fill: Any = 0) -> np.ndarray:
        """NOCS map (H, W, 3): nearest; object coordinates do not change."""
        return self._warp(self._check_dense("nocs", nocs), "nearest", fill)

    def warp_normals(self, normals: np.ndarray, interpolation: Interpolation = "nearest") -> np.ndarray:
        """Camera-frame normals (H, W, 3): sample, then ``n' = R^-T n`` re-normalised (zero = invalid stays 0)."""
        n = self._check_dense("normals", normals, 3)
        out = self._warp(n, interpolation, 0)
        return update_normals(out, self.A).astype(n.dtype, copy=False)

    def warp_pointmap(self, points: np.ndarray, fill: float = 0) -> np.ndarray:
        """Camera-frame XYZ per pixel (H, W, 3): nearest, then ``X' = R X``; filled pixels stay ``fill``."""
        X = self._check_dense("pointmap", points, 3)
        out = self._warp(X, "nearest", fill)
        res = update_points(out, self.A).astype(X.dtype, copy=False)
        res[~self.valid_mask()] = fill
        return res

    def valid_mask(self) -> np.ndarray:
        """Bool (H', W'): destination pixels that see the source image (nearest source pixel exists, ray in front)."""
        if self._flip is not None:
            return np.ones((self.dst.height, self.dst.width), bool)
        return cvb.footprint_mask(self.H, self.H_inv, (self.src.width, self.src.height), self.dst_size,
                                  behind=self._behind)

    # -- sparse targets -----------------------------------------------------
    def apply_points(self, X: Any, mask: Any = None, out: np.ndarray | None = None) -> np.ndarray:
        """Camera-frame points (N, 3) -> (N, 3): ``X' = A X``. Points behind the camera stay valid 3D points.

        float32 input stays float32 (e.g. LiDAR sweeps); anything else is computed in float64.
        Entries where the optional padding ``mask`` (N,) is False stay as they are. ``out``: an
        optional C-contiguous (N, 3) array of the result's dtype to write into (a buffer reused
        across samples; it may be ``X`` itself to update in place).
        """
        if out is None or mask is not None or out is X:
            P = _points("points", X, 3, keep_float32=True)
        else:  # the finite check reads the fresh (cache-hot) result instead of the input: see below
            P = _points("points", X, 3, keep_float32=True, finite=False)
        m = _padding(mask, len(P))
        if out is None:
            return _keep_padding(update_points(P, self.A), P, m)
        if not (isinstance(out, np.ndarray) and out.shape == P.shape and out.dtype == P.dtype
                and out.flags.c_contiguous and out.flags.writeable):
            raise ValueError(f"out must be a writeable C-contiguous {P.dtype} array of shape {P.shape}")
        if m is not None:
            out[m] = update_points(P[m], self.A)
            if out is not P:
                out[~m] = P[~m]
            return out
        cvb.transform_points(P, self.A, out=out)
        # A is invertible and IEEE arithmetic spreads NaN/inf (0 * inf is NaN) to every output of a
        # point, so a finite result means a finite input; a non-finite one is confirmed on the input
        if out is not X and not _all_finite(out):
            _check_finite("points", P)
        return out

    @cached_property
    def _linear_parts(self) -> tuple[float | None, np.ndarray]:
        return linear_parts(self.A)

    def _similarity(self) -> tuple[float, np.ndarray]:
        s, Q = self._linear_parts  # cached; the same similarity_parts test as cuboid_similarity
        if s is None:
            cuboid_similarity(self.A)  # raises the refusal
        assert s is not None  # cuboid_similarity raised otherwise
        return s, Q

    def apply_cuboids(self, R_obj: Any, center: Any, size: Any, free_axis: int = FREE_AXIS,
                      chirality: Chirality = "safe", mask: Any = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cuboids (N,3,3), (N,3), (N,3) -> (R_obj', center', size').

        ``R_obj' = Q R_obj`` (Q = R / s); under a mirror (det < 0) with ``chirality='safe'``
        the free object axis is negated, ``R_obj' = Q R_obj D``, so det stays +1 and corners
        keep their up/front meaning (re-ordered: see :meth:`apply_corners`). ``'naive'``
        keeps det = -1 (the paper's ablation "F"). ``center' = R center``, ``size' = s size``.
        Entries where the optional padding ``mask`` (N,) is False stay as they are.
        """
        check_free_axis(free_axis)
        check_chirality(chirality)
        Ro = _stack("R_obj", R_obj, (3, 3))
        c = _stack("center", center, (3,))
        sz = _stack("size", size, (3,))
        if not (len(Ro) == len(c) == len(sz)):
            raise ValueError(f"R_obj, center and size must have the same length, got {len(Ro)}, {len(c)}, {len(sz)}")
        if len(sz) and sz.min() < 0:
            raise ValueError(f"cuboid sizes must be >= 0 (full side lengths), got {sz[(sz < 0).any(1)][0].tolist()}")
        G = Ro @ np.ascontiguousarray(np.swapaxes(Ro, -1, -2))  # R R^T - I: one reduction for the whole stack
        G -= _EYE3
        if len(Ro) and np.abs(G, out=G).max() > 1e-5:
            err = orthonormality_error(Ro)
            i = int(np.argmax(err))
            raise ValueError(f"R_obj[{i}] is not orthonormal (|R R^T - I| = {err[i]:.2g}): {Ro[i].tolist()}")
        s, Q = self._similarity()
        n = len(Ro)
        if _ONE_GEMM and Ro.flags.c_contiguous:  # Q @ Ro as one (3, 3N) product: numpy 2's values per cuboid
            R_new = np.ascontiguousarray((Q @ Ro.transpose(1, 0, 2).reshape(3, 3 * n)).reshape(3, n, 3).transpose(1, 0, 2))
        else:
            R_new = Q @ Ro
        if self.is_mirror and chirality == "safe":
            F = chirality_fix(free_axis)
            R_new = (R_new.reshape(3 * n, 3) @ F).reshape(n, 3, 3) if _ONE_GEMM else R_new @ F   # likewise
        m = _padding(mask, len(c))
        return (_keep_padding(R_new, Ro, m), _keep_padding(update_points(c, self.A), c, m),
                _keep_padding(sz * s, sz, m))

    def apply_corners(self, corners: Any, free_axis: int = FREE_AXIS, chirality: Chirality = "safe",
                      mask: Any = None) -> np.ndarray:
        """Cuboid corners (N, 8, 3), Omni3D order -> transformed corners (N, 8, 3).

        Under a chirality-safe mirror the corners are re-ordered, so that corner i equals
        corner i rebuilt from the pose returned by :meth:`apply_cuboids`.
        """
        check_free_axis(free_axis)
        check_chirality(chirality)
        c = _stack("corners", corners, (8, 3))
        self._similarity()
        out = update_points(c, self.A)
        if self.is_mirror and chirality == "safe":
            out = out[:, corner_permutation(free_axis)]
        return _keep_padding(out, c, _padding(mask, len(c)))

    def apply_extrinsics(self, R_wc: Any, t_wc: Any) -> tuple[np.ndarray, np.ndarray]:
        """World->camera extrinsics (3,3),(3,) or batched -> (R R_wc, R t_wc).

        ``R_wc`` must be orthonormal (within 1e-3) and both finite: TypeError / ValueError naming them."""
        Rw = real_array("R_wc", R_wc)
        tw = real_array("t_wc", t_wc)
        if Rw.shape[-2:] != (3, 3) or tw.shape[-1:] != (3,) or Rw.shape[:-2] != tw.shape[:-1]:
            raise ValueError(f"extrinsics must be R (..., 3, 3) and t (..., 3), got {Rw.shape} and {tw.shape}")
        if Rw.size:
            err = orthonormality_error(Rw.reshape(-1, 3, 3))
            if err.max() > 1e-3:
                i = int(np.argmax(err))
                raise ValueError(f"R_wc[{i}] is not orthonormal (|R R^T - I| = {err[i]:.2g}): "
                                 f"{Rw.reshape(-1, 3, 3)[i].tolist()}")
        return self.A @ Rw, tw @ self.A.T

    def apply_gravity(self, g: Any) -> np.ndarray:
        """Gravity / up vector(s) (3,) or (N, 3) in the camera frame -> R g. A vertical mirror turns it upside down."""
        g = real_array("gravity", g)
        if g.shape[-1:] != (3,):
            raise ValueError(f"gravity must have shape (3,) or (N, 3), got {g.shape}")
        return g @ self.A.T

    def apply_pixels(self, uv: Any, mask: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """Pixels / 2D keypoints (N, 2) -> (uv' (N, 2), visible (N,)).

        visible: the ray is in front of the new camera, uv' lies inside the canvas, and the
        optional ``mask`` (N,) is True. uv' is NaN where the ray is behind the new camera.
        """
        p = _points("uv", uv, 2)
        out, w = apply_homography(self.H, p)
        front = w > 0
        out[~front] = np.nan
        with np.errstate(invalid="ignore"):
            inside = inside_canvas(out, *self.dst_size)
        m = _padding(mask, len(p))
        return out, front & inside if m is None else front & inside & m

    def apply_boxes2d(self, boxes: Any, clip: bool = True, samples: int = 32) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned 2D boxes [u0, v0, u1, v1] (N, 4) -> (boxes', visible).

        A *loose* bound: the box of the four warped corners contains the warped object, but
        is not its tight box. Prefer :meth:`boxes2d_from_cuboids` when a 3D box exists.
        ``samples`` (points per side, for camera models whose sides curve) is checked and
        unused: a homography keeps sides straight, so the four corners are exact.
        """
        check_samples(samples)
        b = _points("boxes", boxes, 4)
        c = np.stack([b[:, [0, 1]], b[:, [2, 1]], b[:, [2, 3]], b[:, [0, 3]]], 1).reshape(-1, 2)
        uv, w = apply_homography(self.H, c)
        uv, w = uv.reshape(-1, 4, 2), w.reshape(-1, 4)
        front = (w > 0).all(1)
        out = np.concatenate([uv.min(1), uv.max(1)], 1)
        out[~front] = np.nan
        if clip:
            out = clip_boxes(out, *self.dst_size)
        visible = front & (out[:, 2] > out[:, 0]) & (out[:, 3] > out[:, 1])
        return out, visible

    def boxes2d_from_cuboids(self, R_obj: Any, center: Any, size: Any, near: float = 0.05,
                             clip: bool = True, samples: int = EDGE_SAMPLES) -> tuple[np.ndarray, np.ndarray]:
        """2D boxes of cuboids *already in the destination frame* (e.g. from :meth:`apply_cuboids`).

        Tight box of the projected corners, with edges clipped at z = ``near`` metres (> 0); NaN and
        ``in_front=False`` where the whole cuboid is behind that plane. ``samples`` (points per edge,
        for camera models) is checked and unused: pinhole edges stay straight, the corners are exact.
        """
        check_samples(samples)
        near = real_number("near", near, positive=True)
        corners = cuboid_corners(_stack("R_obj", R_obj, (3, 3)), _stack("center", center, (3,)),
                                 _stack("size", size, (3,)))
        boxes, front = clipped_projection_boxes(self.dst.K, corners, near)
        if clip:
            boxes = clip_boxes(boxes, *self.dst_size)  # NaN (all behind) stays NaN
        return boxes, front


# -- factories ----------------------------------------------------------------

def _check_camera(cam: Any) -> None:
    if not isinstance(cam, (Camera, CameraModel)):
        raise TypeError(f"cam must be a camrot.Camera or a camera model (camrot.geometry.models.CameraModel), "
                        f"got {type(cam).__name__}")


@overload
def rotation(cam: Camera, yaw: float = 0.0, pitch: float = 0.0, roll: float = 0.0,
             canvas: CanvasPolicy | Camera = "expand", max_canvas: float = DEFAULT_MAX_CANVAS,
             on_overflow: Overflow = "error", R: Any = None, output_size: Any = None,
             output: None = None, focal: None = None) -> CameraTransform: ...
@overload
def rotation(cam: CameraModel, yaw: float = 0.0, pitch: float = 0.0, roll: float = 0.0,
             canvas: CanvasPolicy | Camera | CameraModel = "expand", max_canvas: float = DEFAULT_MAX_CANVAS,
             on_overflow: Overflow = "error", R: Any = None, output_size: Any = None,
             output: Any = None, focal: float | None = None) -> "ModelTransform": ...
@overload
def rotation(cam: Camera | CameraModel, yaw: float = 0.0, pitch: float = 0.0, roll: float = 0.0,
             canvas: CanvasPolicy | Camera | CameraModel = "expand", max_canvas: float = DEFAULT_MAX_CANVAS,
             on_overflow: Overflow = "error", R: Any = None, output_size: Any = None,
             output: Any = None, focal: float | None = None) -> "CameraTransform | ModelTransform": ...


def rotation(cam: Camera | CameraModel, yaw: float = 0.0, pitch: float = 0.0, roll: float = 0.0,
             canvas: CanvasPolicy | Camera | CameraModel = "expand", max_canvas: float = DEFAULT_MAX_CANVAS,
             on_overflow: Overflow = "error", R: Any = None, output_size: Any = None,
             output: Any = None, focal: float | None = None) -> "CameraTransform | ModelTransform":
    """Rotate the camera about its optical centre (angles in degrees, conventions.md: camera motion signs).

    The one entry point for every camera: a pinhole :class:`Camera` gives a :class:`CameraTransform`
    (one homography); a camera model of :mod:`camrot.geometry.models` (fisheye, distortion, ...), or an
    ``output`` model, gives a :class:`~camrot.model_transform.ModelTransform` (ray maps;
    docs/camera_models.md). Both are a :class:`camrot.Transform`.

    +yaw turns right, +pitch tilts up, +roll rolls clockwise (seen from behind). Pass ``R``
    (a (3,3) point transform in SO(3)) instead of angles to use an explicit rotation.
    ``canvas``: ``'expand'`` (default; the paper's padding + principal-point realignment),
    ``'same'`` (K' = K, a crop), ``'valid'`` (no padding), or an explicit destination Camera
    (or camera model).
    ``output_size``: (W, H) ints, or None (the canvas' own size): the chosen canvas is fitted
    into exactly W x H pixels by a uniform scale and centred padding, folded into K'
    (:func:`camrot.geometry.canvas.fit_camera`), in the same single warp.
    ``output`` (camera models): the destination model: None / ``'same'`` (the source's model),
    ``'pinhole'`` (an undistorted pinhole of ``focal`` px, default the source's focal at the axis:
    rotation and rectification in one warp) or a CameraModel. ``focal`` is refused unless
    ``output='pinhole'``.
    """
    same_model = output is None or (isinstance(output, str) and output == "same")
    if same_model and focal is None and isinstance(cam, Camera) and not isinstance(canvas, CameraModel):
        return _rotation(cam, yaw, pitch, roll, canvas, max_canvas, on_overflow, R, output_size)
    _check_camera(cam)
    from .model_transform import _model_rotation  # the ray-map path (it imports this module)
    return _model_rotation(cam, yaw, pitch, roll, canvas=canvas, output=output, focal=focal,
                           max_canvas=max_canvas, on_overflow=on_overflow, R=R, output_size=output_size)


def _rotation(cam: Camera, yaw: float, pitch: float, roll: float, canvas: CanvasPolicy | Camera,
              max_canvas: float, on_overflow: Overflow, R: Any, output_size: Any) -> CameraTransform:
    """The pinhole rotation: one homography."""
    if R is None:
        for name, v in (("yaw", yaw), ("pitch", pitch), ("roll", roll)):
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)) \
                    or not math.isfinite(v):
                raise ValueError(f"{name} must be a finite angle in degrees, got {v!r}")
        A = camera_rotation(float(yaw), float(pitch), float(roll))
    else:
        A = _as_matrix("R", R, (3, 3))
        if not is_rotation(A):
            raise ValueError("R must be a rotation matrix (orthonormal, det +1); use camrot.linear for other maps")
        if A is R:  # a caller's own float64 array: keep theirs writeable, as CameraTransform does
            A = A.copy()
    # A: a finite float64 rotation (det 1) of our own; the destination: make_canvas's Camera
    return CameraTransform._of_checked(A, cam, make_canvas(cam, A, canvas, max_canvas, on_overflow, output_size))


@overload
def mirror(cam: Camera, axis: MirrorAxis = "horizontal") -> CameraTransform: ...
@overload
def mirror(cam: CameraModel, axis: MirrorAxis = "horizontal") -> "ModelTransform": ...


def mirror(cam: Camera | CameraModel, axis: MirrorAxis = "horizontal") -> "CameraTransform | ModelTransform":
    """Mirror the image (``np.fliplr`` for 'horizontal', ``np.flipud`` for 'vertical').

    Point transform diag(-1,1,1) / diag(1,-1,1); the new camera has cx' = W-1-cx (or
    cy' = H-1-cy) and negated skew. A vertical mirror turns gravity upside down.
    A camera model's mirror is :meth:`~camrot.geometry.models.CameraModel.mirrored` (its odd
    coefficients flipped too), so the warp is the exact pixel flip where the model is symmetric.
    """
    if isinstance(cam, Camera):
        return CameraTransform(mirror_matrix(axis), cam, mirrored_camera(cam, axis))
    _check_camera(cam)
    from .model_transform import ModelTransform
    M = mirror_matrix(axis)
    return ModelTransform(M, cam, cam.mirrored(axis))


def linear(cam: Camera, A: Any, canvas: CanvasPolicy | Camera = "expand",
           max_canvas: float = DEFAULT_MAX_CANVAS, on_overflow: Overflow = "error",
           output_size: Any = None) -> CameraTransform:
    """Any invertible linear point transform A about the optical centre (the paper's general linear map).

    Points, pixels and images follow exactly; cuboids are refused unless A is a scaled rotation or reflection.
    ``canvas``, ``output_size``: as :func:`rotation`.
    """
    if isinstance(cam, CameraModel):
        raise TypeError(f"cam: general linear maps (shears, scales) take a pinhole camrot.Camera, got a "
                        f"{type(cam).__name__} camera model; rotate it with camrot.rotation(model, R=...) "
                        "or mirror it with camrot.mirror")
    A = _as_matrix("A", A, (3, 3))
    if abs(np.linalg.det(A)) < 1e-12:
        raise ValueError(f"A must be invertible, got {A.tolist()}")
    return CameraTransform(A, cam, make_canvas(cam, A, canvas, max_canvas, on_overflow, output_size))


@overload
def identity(cam: Camera) -> CameraTransform: ...
@overload
def identity(cam: CameraModel) -> "ModelTransform": ...


def identity(cam: Camera | CameraModel) -> "CameraTransform | ModelTransform":
    """The identity transform on ``cam`` (same camera, same canvas), a pinhole Camera or a camera model."""
    if isinstance(cam, CameraModel):
        from .model_transform import ModelTransform
        return ModelTransform(np.eye(3), cam, cam)
    return CameraTransform(np.eye(3), cam, cam)
