"""The two tiny networks: a U-Net for log depth and a CNN regressor for one 3D box."""
from __future__ import annotations

import torch
from torch import nn


def _conv(a: int, b: int) -> list[nn.Module]:
    return [nn.Conv2d(a, b, 3, padding=1), nn.BatchNorm2d(b), nn.ReLU(inplace=True)]


def _block(a: int, b: int, n: int = 2) -> nn.Sequential:
    return nn.Sequential(*_conv(a, b), *[m for _ in range(n - 1) for m in _conv(b, b)])


class TinyUNet(nn.Module):
    """(B, 3, 48, 64) image in [0, 1] -> (B, 1, 48, 64) log z-depth. Four levels, about 180k parameters;
    one convolution per full-resolution level, two elsewhere (most of the CPU time is at full resolution)."""

    def __init__(self, ch: tuple[int, ...] = (8, 16, 32, 96)) -> None:
        super().__init__()
        self.enc = nn.ModuleList([_block(a, b, 1 if i == 0 else 2) for i, (a, b) in enumerate(zip((3,) + ch[:-1], ch))])
        self.up = nn.ModuleList([nn.ConvTranspose2d(b, a, 2, stride=2) for a, b in zip(ch[:-1], ch[1:])])
        self.dec = nn.ModuleList([_block(2 * a, a, 1 if i == 0 else 2) for i, a in enumerate(ch[:-1])])
        self.head = nn.Conv2d(ch[0], 1, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        skips = []
        x = x - 0.5
        for i, enc in enumerate(self.enc):
            x = enc(x if i == 0 else nn.functional.max_pool2d(x, 2))
            skips.append(x)
        for up, dec, s in zip(reversed(self.up), reversed(self.dec), reversed(skips[:-1])):
            x = dec(torch.cat([up(x), s], 1))
        return self.head(x) + 1.0      # log(2.7 m): a sensible start


class BoxNet(nn.Module):
    """(B, 3, 48, 64) -> (B, 9): the box centre's (u / W, v / H, log z) and a 6D rotation
    (the object's gravity and length axes in the camera frame, unnormalised)."""

    def __init__(self, ch: tuple[int, ...] = (8, 16, 32, 64)) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        for i, (a, b) in enumerate(zip((3,) + ch[:-1], ch)):
            layers += [_block(a, b, 1 if i == 0 else 2), nn.MaxPool2d(2)]
        self.features = nn.Sequential(*layers)                       # -> (B, 64, 3, 4)
        self.head = nn.Sequential(nn.Flatten(), nn.Linear(ch[-1] * 12, 128), nn.ReLU(inplace=True),
                                  nn.Linear(128, 9))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.features(x - 0.5))


def rotation_from_6d(r: torch.Tensor) -> torch.Tensor:
    """(B, 6) = (gravity axis, length axis) -> (B, 3, 3) object -> camera rotation, columns (x, y, z).

    Gram-Schmidt starting from the gravity (y) column, so an ambiguous heading cannot tilt gravity.
    """
    y = nn.functional.normalize(r[:, :3], dim=1)
    x = r[:, 3:]
    x = nn.functional.normalize(x - (x * y).sum(1, keepdim=True) * y, dim=1)
    z = torch.cross(x, y, dim=1)
    return torch.stack([x, y, z], dim=2)


def n_params(m: nn.Module) -> int:
    return sum(p.numel() for p in m.parameters())
