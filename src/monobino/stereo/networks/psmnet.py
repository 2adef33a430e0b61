"""PSMNet-like guided network: concatenation volume, GSM on the volume, stacked 3-D hourglasses,
soft-argmin regression."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


from monobino.stereo.networks.config import PSMNetConfig
from monobino.stereo.networks.encoder import Encoder
from monobino.stereo.networks.guidance import downsample_hints, gsm_factor


def _conv3d(cin: int, cout: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv3d(cin, cout, 3, stride, 1, bias=False), nn.GroupNorm(max(1, cout // 8), cout))


class Hourglass(nn.Module):
    """Encoder–decoder over (disparity, y, x) with skips; the input size must be a multiple of 4."""

    def __init__(self, c: int):
        super().__init__()
        self.down1 = nn.Sequential(_conv3d(c, 2 * c, 2), nn.ReLU(inplace=True), _conv3d(2 * c, 2 * c), nn.ReLU(inplace=True))
        self.down2 = nn.Sequential(_conv3d(2 * c, 2 * c, 2), nn.ReLU(inplace=True), _conv3d(2 * c, 2 * c), nn.ReLU(inplace=True))
        self.up2 = nn.Sequential(nn.ConvTranspose3d(2 * c, 2 * c, 4, 2, 1, bias=False), nn.GroupNorm(max(1, c // 4), 2 * c))
        self.up1 = nn.Sequential(nn.ConvTranspose3d(2 * c, c, 4, 2, 1, bias=False), nn.GroupNorm(max(1, c // 8), c))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        d1 = self.down1(x)
        d2 = self.down2(d1)
        u2 = F.relu(self.up2(d2) + d1)
        return self.up1(u2) + x


class PSMNet(nn.Module):
    """Guided PSMNet.

    Same interface as :class:`~monobino.stereo.networks.raft.RAFTStereo`: (B, 3, H, W) images in
    [0, 1], optional hints (B, 1, H, W) in pixels with NaN = none; returns a list of disparities
    (B, 1, H, W) in pixels, one per hourglass in training and the final one at inference.
    """

    def __init__(self, config: PSMNetConfig = PSMNetConfig()):
        super().__init__()
        if config.max_disparity % 4:
            raise ValueError(f"max_disparity: must be a multiple of 4, got {config.max_disparity}")
        self.config = config
        c = config.volume_channels
        self.features = Encoder(config.encoder_channels, config.feature_dim, "group", 2)
        self.stem = nn.Sequential(_conv3d(2 * config.feature_dim, c), nn.ReLU(inplace=True), _conv3d(c, c), nn.ReLU(inplace=True))
        self.hourglasses = nn.ModuleList(Hourglass(c) for _ in range(config.hourglasses))
        self.heads = nn.ModuleList(nn.Sequential(_conv3d(c, c), nn.ReLU(inplace=True), nn.Conv3d(c, 1, 3, 1, 1))
                                   for _ in range(config.hourglasses))

    def forward(self, left: torch.Tensor, right: torch.Tensor, hints: torch.Tensor | None = None,
                sequence: bool | None = None) -> list[torch.Tensor]:
        cfg = self.config
        sequence = self.training if sequence is None else sequence
        b, _, h, w = left.shape
        f = self.features(torch.cat([2 * left - 1, 2 * right - 1], dim=0))
        fl, fr = f[:b], f[b:]
        d4 = cfg.max_disparity // 4
        volume = fl.new_zeros(b, 2 * cfg.feature_dim, d4, fl.shape[2], fl.shape[3])
        for d in range(min(d4, fl.shape[-1])):
            volume[:, : cfg.feature_dim, d, :, d:] = fl[..., d:]
            volume[:, cfg.feature_dim :, d, :, d:] = fr[..., : fr.shape[-1] - d]
        if hints is not None:
            gain = gsm_factor(downsample_hints(hints, 4), torch.arange(d4, dtype=fl.dtype, device=fl.device),
                              cfg.gsm.lam, cfg.gsm.sigma)
            volume = volume * gain.unsqueeze(1)
        x = self.stem(volume)
        costs, cost = [], 0
        for hourglass, head in zip(self.hourglasses, self.heads):
            x = hourglass(x)
            cost = head(x) + cost
            costs.append(cost)
        if not sequence:
            costs = costs[-1:]
        disparities = torch.arange(cfg.max_disparity, dtype=fl.dtype, device=fl.device).view(1, -1, 1, 1)
        out = []
        for cost in costs:
            up = F.interpolate(cost, size=(cfg.max_disparity, h, w), mode="trilinear", align_corners=False)[:, 0]
            out.append((torch.softmax(up, dim=1) * disparities).sum(dim=1, keepdim=True))
        return out
