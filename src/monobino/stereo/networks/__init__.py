"""Guided stereo networks (PyTorch): RAFT-Stereo-like and PSMNet-like, GSM in the cost volume.

Split as RAFT-Stereo's ``core/``: configs, guidance (GSM, hint downsampling), encoder, correlation,
update block, the two models, checkpoints and inference on numpy images. The configs import no
torch; the rest is loaded on first use, so that listing settings stays cheap.
"""

from __future__ import annotations

import importlib

from monobino.stereo.networks.config import PSMNET_PRESETS, RAFT_PRESETS, PSMNetConfig, RAFTStereoConfig

_LAZY = {
    "ARCHITECTURES": "checkpoint", "build_model": "checkpoint", "load_model": "checkpoint", "save_model": "checkpoint",
    "network_disparity": "infer", "PSMNet": "psmnet", "RAFTStereo": "raft",
}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["PSMNET_PRESETS", "RAFT_PRESETS", "PSMNetConfig", "RAFTStereoConfig", *_LAZY]
