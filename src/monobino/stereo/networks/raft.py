"""RAFT-Stereo-like guided network: shared feature encoder, context encoder, normalised all-pairs
row correlation modulated by GSM, ConvGRU refinement and convex upsampling."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


from monobino.stereo.networks.corr import CorrPyramid
from monobino.stereo.networks.config import RAFTStereoConfig
from monobino.stereo.networks.encoder import Encoder, ResidualBlock
from monobino.stereo.networks.guidance import downsample_hints
from monobino.stereo.networks.update import UpdateBlock

GATE_SCALE = 10.0
"""The start gate's logits are its convolution times this (Adam moves every weight by about the
learning rate per step; the scale lets the gate open or close within one training run)."""
GATE_START_LOGIT = 2.0
"""The start gate's initial logit (sigmoid 0.88: a network fine-tuned from one without the gate
starts close to it)."""


def convex_upsample(disparity: torch.Tensor, mask: torch.Tensor, factor: int) -> torch.Tensor:
    """Each fine pixel is a softmax-weighted mix of its coarse 3×3 neighbourhood (RAFT).

    Args:
        disparity: (B, 1, h, w), coarse-grid pixels.
        mask: (B, 9 factor², h, w) logits.

    Returns:
        (B, 1, h factor, w factor), fine-grid pixels (values multiplied by ``factor``).
    """
    b, _, h, w = disparity.shape
    mask = torch.softmax(mask.view(b, 1, 9, factor, factor, h, w), dim=2)
    # Replicated borders: zero padding would pull the border pixels towards disparity 0 (infinitely far).
    patches = F.unfold(F.pad(factor * disparity, (1, 1, 1, 1), mode="replicate"), 3).view(b, 1, 9, 1, 1, h, w)
    up = (mask * patches).sum(dim=2).permute(0, 1, 4, 2, 5, 3)
    return up.reshape(b, 1, h * factor, w * factor)


class RAFTStereo(nn.Module):
    """Guided RAFT-Stereo.

    Inputs are the rectified left (RGB) and right (IR, replicated to 3 channels) images, (B, 3, H, W)
    in [0, 1], with ``H`` and ``W`` multiples of ``config.divisor``; ``hints`` (B, 1, H, W) disparity
    in pixels with NaN = none (or None: passive). Output: the list of per-iteration disparities,
    each (B, 1, H, W) in pixels, ``d = x_left - x_right``; the last is the estimate.
    """

    def __init__(self, config: RAFTStereoConfig = RAFTStereoConfig()):
        super().__init__()
        self.config = config
        c = config
        self.factor = 2**c.n_downsample
        if c.shared_backbone:
            self.fnet = Encoder(c.encoder_channels, c.feature_dim, "instance", c.n_downsample, blocks=c.encoder_blocks)
            self.cnet = nn.Sequential(ResidualBlock(c.encoder_channels[2], c.encoder_channels[2], "group"),
                                      nn.Conv2d(c.encoder_channels[2], 2 * c.hidden_dim, 3, padding=1))
        else:
            self.fnet = Encoder(c.encoder_channels, c.feature_dim, "instance", c.n_downsample, blocks=c.encoder_blocks)
            self.cnet = Encoder(c.encoder_channels, 2 * c.hidden_dim, "group", c.n_downsample, blocks=c.encoder_blocks)
        self.cnet_down = nn.ModuleList(
            nn.Sequential(nn.Conv2d(2 * c.hidden_dim, 2 * c.hidden_dim, 3, 2, 1), nn.ReLU(inplace=True),
                          nn.Conv2d(2 * c.hidden_dim, 2 * c.hidden_dim, 3, 1, 1))
            for _ in range(c.gru_levels - 1))
        self.ctx_gates = nn.ModuleList(nn.Conv2d(c.hidden_dim, 3 * c.hidden_dim, 3, padding=1)
                                       for _ in range(c.gru_levels))
        self.update = UpdateBlock(c.hidden_dim, c.corr_levels * (2 * c.corr_radius + 1), c.gru_levels, self.factor)
        if c.start == "classical":
            # Where the classical start was measured (not filled) enters the finest GRU's gates: the
            # network can learn to trust it there. Zero-initialised, so it starts as a plain start.
            self.start_gates = nn.Conv2d(2, 3 * c.hidden_dim, 3, padding=1)
            nn.init.zeros_(self.start_gates.weight)
            nn.init.zeros_(self.start_gates.bias)
            if c.start_gate:
                # Gate logits for (measured, filled) start pixels from the finest hidden state, scaled
                # so that a few thousand Adam steps can close a gate; they start mostly open (0.88).
                self.start_gate_head = nn.Conv2d(c.hidden_dim, 2, 3, padding=1)
                nn.init.zeros_(self.start_gate_head.weight)
                nn.init.constant_(self.start_gate_head.bias, GATE_START_LOGIT / GATE_SCALE)

    def forward(self, left: torch.Tensor, right: torch.Tensor, hints: torch.Tensor | None = None,
                iters: int | None = None, sequence: bool | None = None, start: torch.Tensor | None = None,
                start_valid: torch.Tensor | None = None) -> list[torch.Tensor]:
        """``sequence`` (default: in training) upsamples every iteration for the sequence loss;
        otherwise the list holds only the final estimate. ``start``: (B, 1, H, W) disparity in
        pixels to start the updates from (a ``classical``-start network; None: zero);
        ``start_valid``: (B, 1, H, W), 1 where the start was measured, 0 where it was filled."""
        c = self.config
        iters = iters or (c.train_iters if self.training else c.test_iters)
        sequence = self.training if sequence is None else sequence
        b = left.shape[0]
        images = torch.cat([2 * left - 1, 2 * right - 1], dim=0)
        if c.shared_backbone:
            trunk = self.fnet.trunk(images)
            fmaps, ctx = self.fnet.out(trunk), self.cnet(trunk[:b])
        else:
            fmaps, ctx = self.fnet(images), self.cnet(images[:b])
        coarse_hints = None if hints is None else downsample_hints(hints, self.factor)
        corr = CorrPyramid(fmaps[:b], fmaps[b:], c.corr_levels, c.corr_radius, coarse_hints,
                           c.gsm.lam, c.gsm.sigma)
        levels = [ctx]
        for down in self.cnet_down:
            levels.append(down(levels[-1]))
        nets, ctxs = [], []
        for lvl, gates in zip(levels, self.ctx_gates):
            net, inp = lvl.split(c.hidden_dim, dim=1)
            nets.append(torch.tanh(net))
            ctxs.append(gates(torch.relu(inp)).split(c.hidden_dim, dim=1))
        if start is not None and hasattr(self, "start_gates"):
            v = torch.ones_like(start) if start_valid is None else start_valid.to(start.dtype)
            v = F.avg_pool2d(v, self.factor)
            extra = self.start_gates(torch.cat([v, 1 - v], dim=1)).split(c.hidden_dim, dim=1)
            ctxs[0] = tuple(a + e for a, e in zip(ctxs[0], extra))
        disparity = torch.zeros_like(fmaps[:b, :1])
        if start is not None:
            # The updates refine the coarse start; what is upsampled and added to the full-resolution
            # start is their correction only, so a start the network leaves alone keeps its detail.
            start = torch.nan_to_num(start)
            start_coarse = disparity = F.avg_pool2d(start, self.factor) / self.factor
        predictions = []
        for i in range(iters):
            disparity = disparity.detach()
            nets, delta = self.update(nets, ctxs, corr(disparity), disparity)
            disparity = disparity + delta
            if sequence or i == iters - 1:
                mask = self.update.upsample_mask(nets[0])
                if start is None:
                    predictions.append(convex_upsample(disparity, mask, self.factor))
                else:
                    correction = convex_upsample(disparity - start_coarse, mask, self.factor)
                    if hasattr(self, "start_gate_head"):
                        correction = correction * self._gate(nets[0], start_valid, start)
                    predictions.append(start + correction)
        return predictions

    def _gate(self, net: torch.Tensor, start_valid: torch.Tensor | None, start: torch.Tensor) -> torch.Tensor:
        """(B, 1, H, W) weight in [0, 1] of the correction at each full-resolution pixel: the measured
        gate where the start was measured, the filled one elsewhere (both bilinear from the coarse grid)."""
        logits = F.interpolate(GATE_SCALE * self.start_gate_head(net), scale_factor=self.factor, mode="bilinear",
                               align_corners=False)
        g = torch.sigmoid(logits)
        v = torch.ones_like(start) if start_valid is None else start_valid.to(start.dtype)
        return v * g[:, :1] + (1 - v) * g[:, 1:]


__all__ = ["RAFTStereo", "convex_upsample"]
