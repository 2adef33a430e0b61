"""Building a network from its config and saving / loading checkpoints that carry that config."""

from __future__ import annotations

import dataclasses
import io
import json
import math
import pickle
import typing
import warnings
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


MAX_CONFIG_INT = 1024
"""Largest whole number a network config may hold (widths, levels, iterations, disparities): the
published models' largest is 256; a crafted config of millions would allocate gigabytes."""


def _field_value(hint, value, where: str):
    """``value`` checked against a config field's type hint (int, float, bool, Literal, tuple of
    ints), as plain data; raises a one-line error naming the field."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is bool:
        if not isinstance(value, bool):
            raise MonobinoError(f"{where}: expected true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= MAX_CONFIG_INT:
            raise MonobinoError(f"{where}: expected a whole number from 0 to {MAX_CONFIG_INT}, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise MonobinoError(f"{where}: expected a finite number, got {value!r}")
        return float(value)
    if origin is typing.Literal:
        if value not in args:
            raise MonobinoError(f"{where}: expected one of {list(args)}, got {value!r}")
        return value
    if origin is tuple:
        n = len(args) if Ellipsis not in args else None
        if not isinstance(value, (list, tuple)) or (n is not None and len(value) != n):
            raise MonobinoError(f"{where}: expected {n or 'a list of'} values, got {value!r}")
        return tuple(_field_value(args[0] if n is None else args[i], v, f"{where}[{i}]") for i, v in enumerate(value))
    raise MonobinoError(f"{where}: a field of type {hint} cannot be read from a checkpoint")


def _dataclass_from_dict(cls: type, d: dict, where: str):
    """Rebuild a (nested) config dataclass from plain data; unknown fields and values of the wrong
    type or size are an error."""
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
        else:
            value = _field_value(hints[key], value, f"{where}: config field {key}")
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
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # torch's remarks on pickle protocols are not the user's concern
            ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # torch raises many types for a corrupt file
        text = str(e)
        if isinstance(e, pickle.UnpicklingError) and ("GLOBAL" in text or "not an allowed global" in text):
            raise MonobinoError(f"{path}: refused: the file holds objects other than tensors and plain data") from None
        raise MonobinoError(f"{path}: not a readable checkpoint ({type(e).__name__})") from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        raise MonobinoError(f"{path}: not a monobino network checkpoint")
    ckpt["config"] = _config_from_json(ckpt.get("config"), str(path))
    state = ckpt.get("state_dict")
    if not isinstance(state, dict) or not state:
        raise MonobinoError(f"{path}: the checkpoint has no state_dict of weights")
    bad = next((k for k, v in state.items() if not isinstance(k, str) or not isinstance(v, torch.Tensor)), None)
    if bad is not None:
        raise MonobinoError(f"{path}: state_dict entry {bad!r} is not a tensor")
    ckpt["path"] = str(path)
    return ckpt


def load_model(path: str | Path) -> nn.Module:
    """Rebuild a network from a checkpoint file alone (config + weights), in eval mode, float32."""
    return model_from_checkpoint(read_checkpoint(path))


def model_from_checkpoint(ckpt: dict) -> nn.Module:
    """The network of a checkpoint dictionary (:func:`read_checkpoint`), in eval mode, float32.

    Raises:
        MonobinoError: the config builds no network, or the weights do not fit it (missing,
            unexpected or misshapen tensors), naming the file and the first tensor at fault.
    """
    where = ckpt.get("path", "checkpoint")
    try:
        model = build_model(ckpt["config"])
    except (RuntimeError, ValueError, TypeError, ZeroDivisionError) as e:
        raise MonobinoError(f"{where}: its network config builds no network ({type(e).__name__})") from None
    state = {k: v.float() if v.is_floating_point() else v for k, v in ckpt["state_dict"].items()}
    own = model.state_dict()
    missing = [k for k in own if k not in state]
    unexpected = [k for k in state if k not in own]
    if missing or unexpected:
        what = f"missing {missing[0]!r}" if missing else f"unexpected {unexpected[0]!r}"
        raise MonobinoError(f"{where}: the weights do not fit its network config ({what}, "
                            f"{len(missing)} missing, {len(unexpected)} unexpected)")
    for k, v in own.items():
        if state[k].shape != v.shape:
            raise MonobinoError(f"{where}: weight {k!r} has shape {tuple(state[k].shape)}, its network config "
                                f"needs {tuple(v.shape)}")
    model.load_state_dict(state)
    return model.eval()
