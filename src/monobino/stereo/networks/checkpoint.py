"""Building a network from its config and saving / loading checkpoints that carry that config."""

from __future__ import annotations

import dataclasses
import io
import json
import pickle
import typing
from pathlib import Path

import torch
from torch import nn

from monobino.atomic import atomic_write_bytes
from monobino.errors import MonobinoError
from monobino.stereo.networks.config import PSMNetConfig, RAFTStereoConfig
from monobino.stereo.networks.psmnet import PSMNet
from monobino.stereo.networks.raft import RAFTStereo

ARCHITECTURES: dict[str, tuple[type[nn.Module], type]] = {
    "raft": (RAFTStereo, RAFTStereoConfig),
    "psmnet": (PSMNet, PSMNetConfig),
}
"""Architecture name → (model class, config class)."""
FORMAT = "monobino-network-2"
"""Checkpoint format: tensors and plain data, the network config as JSON text."""


def build_model(config: RAFTStereoConfig | PSMNetConfig) -> nn.Module:
    """The network a config describes."""
    for cls, cfg_cls in ARCHITECTURES.values():
        if isinstance(config, cfg_cls):
            return cls(config)
    raise TypeError(f"not a network config: {type(config).__name__}")


def _config_to_json(config) -> str:
    return json.dumps({"architecture": type(config).__name__, "fields": dataclasses.asdict(config)})


def _dataclass_from_dict(cls: type, d: dict, where: str):
    """Rebuild a (nested) config dataclass from plain data; unknown fields are an error."""
    if not isinstance(d, dict):
        raise MonobinoError(f"{where}: expected a mapping for {cls.__name__}")
    known = {f.name: f for f in dataclasses.fields(cls)}
    hints = typing.get_type_hints(cls)
    kw = {}
    for key, value in d.items():
        if key not in known:
            raise MonobinoError(f"{where}: unknown field {key!r} of {cls.__name__}")
        if dataclasses.is_dataclass(hints[key]):
            value = _dataclass_from_dict(hints[key], value, where)
        elif isinstance(value, list):
            value = tuple(value)
        kw[key] = value
    return cls(**kw)


def _config_from_json(text, where: str):
    try:
        d = json.loads(text) if isinstance(text, str) else text
        name, fields = d["architecture"], d["fields"]
    except (ValueError, TypeError, KeyError):
        raise MonobinoError(f"{where}: malformed network config") from None
    for _, cfg_cls in ARCHITECTURES.values():
        if cfg_cls.__name__ == name:
            try:
                return _dataclass_from_dict(cfg_cls, fields, where)
            except TypeError as e:
                raise MonobinoError(f"{where}: invalid network config ({e})") from None
    raise MonobinoError(f"{where}: unknown architecture {name!r} in checkpoint")


def save_model(path: str | Path, model: nn.Module, extra: dict | None = None, half: bool = False) -> None:
    """Write ``model``'s weights and config (plus ``extra``, e.g. optimiser state) atomically.

    The file holds tensors and plain data only (the config as JSON text), so that
    :func:`read_checkpoint` can load it with ``torch.load(weights_only=True)``: a model file is data
    that users pass around, and loading one must never run code. ``half`` stores float weights as
    float16 (a model to ship: half the size, same results to well below a pixel); they are loaded
    back as float32.
    """
    state = model.state_dict()
    if half:
        state = {k: v.half() if v.is_floating_point() else v for k, v in state.items()}
    buf = io.BytesIO()
    torch.save({"format": FORMAT, "config": _config_to_json(model.config), "state_dict": state,
                **(extra or {})}, buf)
    atomic_write_bytes(Path(path), buf.getvalue())


def read_checkpoint(path: str | Path) -> dict:
    """The raw checkpoint dictionary (``config``, ``state_dict`` and whatever ``extra`` was saved).

    Loaded with ``weights_only=True``: a file whose pickle would build anything but tensors and
    plain data is refused, and nothing in it runs.

    Raises:
        MonobinoError: the file is missing, corrupt, holds objects other than tensors and plain
            data, or is not a monobino checkpoint.
    """
    path = Path(path)
    if not path.is_file():
        raise MonobinoError(f"{path}: model checkpoint does not exist")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # torch raises many types for a corrupt file
        if isinstance(e, pickle.UnpicklingError) and "not an allowed global" in str(e):
            raise MonobinoError(f"{path}: refused: the file holds objects other than tensors and plain data") from None
        raise MonobinoError(f"{path}: not a readable checkpoint ({type(e).__name__})") from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        raise MonobinoError(f"{path}: not a monobino network checkpoint")
    ckpt["config"] = _config_from_json(ckpt.get("config"), str(path))
    return ckpt


def load_model(path: str | Path) -> nn.Module:
    """Rebuild a network from a checkpoint file alone (config + weights), in eval mode, float32."""
    return model_from_checkpoint(read_checkpoint(path))


def model_from_checkpoint(ckpt: dict) -> nn.Module:
    """The network of a checkpoint dictionary (:func:`read_checkpoint`), in eval mode, float32."""
    model = build_model(ckpt["config"])
    model.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in ckpt["state_dict"].items()})
    return model.eval()
