"""The detection task: several boxes a room, a CenterNet-style network, AP3D from ``camrot.metrics``.

Each room has ``data.DET_BOXES`` upright boxes in front of the camera. The network predicts, on a
stride-4 grid (12 x 16 cells at 64 x 48), a centre heatmap and, per cell, the centre's sub-cell
offset, log z, log size (3) and the 6D rotation of the box task. A detection is a 3 x 3 local
maximum of the heatmap (the ``TOP_K`` highest); its cuboid is the unprojected centre with the
predicted size and rotation.

Evaluation (:func:`evaluate_det`), one category, every test image:
- AP3D: Omni3D's protocol, ``camrot.metrics.match_image`` / ``accumulate`` / ``average_precision``
  over the 3D IoU thresholds 0.05, ..., 0.50 (``camrot.metrics.iou3d`` of the cuboids' corners);
  ``AP3D@25`` is its value at IoU 0.25;
- TRANS (cm) and HEAD (deg, yaw about gravity folded to [0, 90]: a box looks the same turned by 180
  deg) over the pairs matched at IoU 0.25.
"""
from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn

import camrot
from camrot.geometry import cuboid_corners
from camrot.metrics import IOU_THRESHOLDS_3D, accumulate, average_precision, heading_error, iou3d, match_image

from .models import _block, rotation_from_6d

STRIDE = 4
TOP_K = 10
CHANNELS = 13          # heatmap, offset (2), log z, log size (3), 6D rotation (6)
SIGMA = 1.0            # heatmap Gaussian, in cells
MATCH_IOU = 0.25       # the threshold whose matches give TRANS and HEAD


class DetNet(nn.Module):
    """(B, 3, 48, 64) image in [0, 1] -> (B, 13, 12, 16): the heatmap logit, then the box regressions."""

    def __init__(self, ch: tuple[int, ...] = (16, 32, 64)) -> None:
        super().__init__()
        self.features = nn.Sequential(_block(3, ch[0], 1), nn.MaxPool2d(2), _block(ch[0], ch[1]), nn.MaxPool2d(2),
                                      _block(ch[1], ch[2]),
                                      nn.Conv2d(ch[2], ch[2], 3, padding=2, dilation=2), nn.ReLU(inplace=True))
        self.head = nn.Conv2d(ch[2], CHANNELS, 1)
        with torch.no_grad():
            self.head.bias.zero_()
            self.head.bias[0] = -2.19          # prior 0.1 on the heatmap (CenterNet)
            self.head.bias[3] = 1.2            # log(3.3 m)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.features(x - 0.5))


def rot_target(R: np.ndarray) -> np.ndarray:
    """(M, 3, 3) -> (M, 6): gravity (y) column, then the length (x) column made sign-canonical (a box is
    symmetric under 180 deg about its y axis). The box task's target too."""
    x = np.where((R[:, 0, 0] >= 0)[:, None], R[:, :, 0], -R[:, :, 0])
    return np.concatenate([R[:, :, 1], x], axis=1)


def targets(uvz: np.ndarray, R: np.ndarray, size: np.ndarray, grid: tuple[int, int]
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One sample's (heatmap (gh, gw), regression targets (12, gh, gw), mask (gh, gw) of the centre cells).

    Boxes whose centre is outside the image or behind the camera get no target.
    """
    gh, gw = grid
    heat = np.zeros(grid, np.float32)
    reg = np.zeros((CHANNELS - 1, gh, gw), np.float32)
    mask = np.zeros(grid, bool)
    yy, xx = np.mgrid[0:gh, 0:gw] + 0.5
    rot = rot_target(R)
    for j in range(len(uvz)):
        u, v, z = uvz[j] / np.array([STRIDE, STRIDE, 1.0])
        if not (z > 0 and 0 <= u < gw and 0 <= v < gh):
            continue
        gx, gy = int(u), int(v)
        heat = np.maximum(heat, np.exp(-((xx - u) ** 2 + (yy - v) ** 2) / (2 * SIGMA ** 2)))
        heat[gy, gx] = 1.0
        reg[:, gy, gx] = np.r_[u - gx, v - gy, math.log(z), np.log(size[j]), rot[j]]
        mask[gy, gx] = True
    return heat, reg, mask


def loss(out: torch.Tensor, heat: torch.Tensor, reg: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """CenterNet's focal loss on the heatmap (alpha 2, beta 4) plus L1 on the regressions at the centre cells,
    both per object."""
    p = torch.sigmoid(out[:, 0]).clamp(1e-4, 1 - 1e-4)
    pos = heat == 1
    n = pos.sum().clamp(min=1)
    focal = -(torch.where(pos, (1 - p) ** 2 * torch.log(p), (1 - heat) ** 4 * p ** 2 * torch.log(1 - p))).sum() / n
    m = mask[:, None].expand_as(reg)
    l1 = (out[:, 1:] - reg).abs()[m].sum() / n
    return focal + l1


def decode(out: np.ndarray, cam: camrot.Camera, k: int = TOP_K) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One image's (13, gh, gw) output -> (scores (D,), cuboid corners (D, 8, 3), rotations (D, 3, 3)), D <= k."""
    logits = torch.from_numpy(out[0][None, None])
    peak = (nn.functional.max_pool2d(logits, 3, stride=1, padding=1) == logits)[0, 0].numpy()
    score = 1 / (1 + np.exp(-out[0]))
    cand = np.flatnonzero(peak.ravel())
    cand = cand[np.argsort(-score.ravel()[cand], kind="stable")[:k]]
    gy, gx = np.unravel_index(cand, peak.shape)
    r = out[1:, gy, gx].T                                      # (D, 12)
    uv = np.c_[gx + r[:, 0], gy + r[:, 1]] * STRIDE
    center = cam.unproject(uv, np.exp(r[:, 2]))
    R = rotation_from_6d(torch.from_numpy(r[:, 6:])).numpy()
    return score.ravel()[cand], cuboid_corners(R, center, np.exp(r[:, 3:6])), R


def evaluate_det(outs: np.ndarray, box_R: np.ndarray, box_center: np.ndarray, box_size: np.ndarray,
                 cam: camrot.Camera) -> dict[str, float]:
    """AP3D, AP3D@25, TRANS (cm) and HEAD (deg) of the outputs (N, 13, gh, gw) against N frames' boxes."""
    t25 = int(np.argmin(np.abs(IOU_THRESHOLDS_3D - MATCH_IOU)))
    evals, trans, head = [], [], []
    for i in range(len(outs)):
        scores, corners, R = decode(outs[i], cam)
        gt = cuboid_corners(box_R[i], box_center[i], box_size[i])
        e = match_image(iou3d(corners, gt), scores)
        evals.append(e)
        order = np.argsort(-scores, kind="mergesort")           # match_image's detection order
        d = np.flatnonzero(e.dt_match_index[t25] >= 0)
        g = e.dt_match_index[t25][d]
        if len(d):
            trans.append(100 * np.linalg.norm(corners[order[d]].mean(1) - box_center[i][g], axis=1))
            head.append(heading_error(R[order[d]], box_R[i][g], heading_symmetric=True))
    ap = average_precision(accumulate(evals)[0])
    tr, hd = np.concatenate(trans) if trans else np.array([np.nan]), np.concatenate(head) if head else np.array([np.nan])
    return {"AP3D": float(100 * np.nanmean(ap)), "AP3D@25": float(100 * ap[t25]),
            "TRANS": float(tr.mean()), "HEAD": float(np.nanmean(hd))}
