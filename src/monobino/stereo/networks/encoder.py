"""Residual convolutional encoders shared by the networks: images to features at 1/2^n resolution."""

from __future__ import annotations

import torch
from torch import nn


def norm_layer(kind: str, channels: int) -> nn.Module:
    """``"instance"``, ``"group"`` (batch-size independent, so DDP and batch 1 behave alike) or ``"none"``."""
    if kind == "instance":
        return nn.InstanceNorm2d(channels)
    if kind == "group":
        return nn.GroupNorm(max(1, channels // 8), channels)
    if kind == "none":
        return nn.Identity()
    raise ValueError(f"norm: 'instance', 'group' or 'none', got {kind!r}")


class ResidualBlock(nn.Module):
    """Two 3×3 convolutions with a (projected when needed) skip connection."""

    def __init__(self, cin: int, cout: int, norm: str, stride: int = 1):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1)
        self.norm1, self.norm2 = norm_layer(norm, cout), norm_layer(norm, cout)
        self.relu = nn.ReLU(inplace=True)
        self.skip = (nn.Sequential(nn.Conv2d(cin, cout, 1, stride), norm_layer(norm, cout))
                     if stride != 1 or cin != cout else nn.Identity())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.relu(self.norm1(self.conv1(x)))
        y = self.relu(self.norm2(self.conv2(y)))
        return self.relu(self.skip(x) + y)


class Encoder(nn.Module):
    """7×7 stem at 1/2, then three stages of ``blocks`` residual blocks each; stage 2 (and 3)
    halve again until the output is at ``1 / 2**n_downsample``.

    Args:
        channels: widths of the three stages.
        out_dim: output channels (a 1×1 projection).
        norm: see :func:`norm_layer`.
        n_downsample: 1, 2 or 3.
        in_channels: image channels.
        blocks: residual blocks per stage.
    """

    def __init__(self, channels: tuple[int, int, int], out_dim: int, norm: str, n_downsample: int = 2,
                 in_channels: int = 3, blocks: tuple[int, int, int] = (2, 2, 2)):
        super().__init__()
        if n_downsample not in (1, 2, 3):
            raise ValueError(f"n_downsample: 1, 2 or 3, got {n_downsample}")
        c1, c2, c3 = channels
        self.stem = nn.Sequential(nn.Conv2d(in_channels, c1, 7, 2, 3), norm_layer(norm, c1), nn.ReLU(inplace=True))
        s2, s3 = (2 if n_downsample >= 2 else 1), (2 if n_downsample >= 3 else 1)
        layers, cin = [], c1
        for cout, stride, n in zip(channels, (1, s2, s3), blocks):
            layers += [ResidualBlock(cin, cout, norm, stride)] + [ResidualBlock(cout, cout, norm) for _ in range(n - 1)]
            cin = cout
        self.layers = nn.Sequential(*layers)
        self.out = nn.Conv2d(c3, out_dim, 1)

    def trunk(self, x: torch.Tensor) -> torch.Tensor:
        """(B, in_channels, H, W) → (B, channels[2], H / 2**n, W / 2**n), before the projection."""
        return self.layers(self.stem(x))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, in_channels, H, W) → (B, out_dim, H / 2**n, W / 2**n)."""
        return self.out(self.trunk(x))
