"""Checkpoint I/O: Lightning ``.ckpt`` (``weights_only``) and shippable ``NAME.safetensors`` +
``NAME.yaml`` pairs; the default-model rule of count, evaluate and the demo."""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

import torch
import yaml

_CONFIG_KEYS = ("name", "backbone", "head", "codec", "channels_last")


def _net_config(hparams: dict) -> dict:
    cfg = {k: hparams[k] for k in _CONFIG_KEYS if k in hparams}
    cfg["backbone"] = {**cfg["backbone"], "weights": None}  # the state dict carries the weights
    return cfg


def _read_ckpt(path: Path) -> tuple[dict, dict[str, torch.Tensor]]:
    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(ckpt, dict) or "state_dict" not in ckpt or "hyper_parameters" not in ckpt:
        raise ValueError(f"{path}: not a Lightning checkpoint of train.py (needs 'state_dict' and 'hyper_parameters')")
    sd = {k[len("net."):]: v for k, v in ckpt["state_dict"].items() if k.startswith("net.")}
    return _net_config(dict(ckpt["hyper_parameters"])), sd


def _read_safetensors(path: Path) -> tuple[dict, dict[str, torch.Tensor]]:
    from safetensors.torch import load_file

    cfg_path = path.with_suffix(".yaml")
    if not cfg_path.is_file():
        raise FileNotFoundError(f"{path}: its model config {cfg_path.name} must lie beside it")
    with open(cfg_path) as f:
        cfg = yaml.safe_load(f)
    if not isinstance(cfg, dict) or "backbone" not in cfg or "head" not in cfg:
        raise ValueError(f"{cfg_path}: expected a mapping with 'backbone', 'head' and 'codec'")
    return cfg, {k: v.float() for k, v in load_file(str(path)).items()}


def export(checkpoint: str | Path, out: str | Path) -> Path:
    """Write ``out`` (.safetensors, float16) and its config ``out.yaml`` from any checkpoint form."""
    from safetensors.torch import save_file

    cfg, sd = (_read_safetensors if Path(checkpoint).suffix == ".safetensors" else _read_ckpt)(Path(checkpoint))
    out = Path(out).with_suffix(".safetensors")
    out.parent.mkdir(parents=True, exist_ok=True)
    half = {k: (v.half() if v.is_floating_point() else v).contiguous() for k, v in sd.items()}
    for target, write in ((out, lambda p: save_file(half, p)), (out.with_suffix(".yaml"), lambda p: Path(p).write_text(yaml.safe_dump(cfg, sort_keys=False)))):
        fd, tmp = tempfile.mkstemp(dir=out.parent, suffix=target.suffix)
        os.close(fd)
        write(tmp)
        os.replace(tmp, target)
    return out


SHIPPED_PATTERNS = ("*.safetensors", "*.ckpt", "*.pt", "*.pth")
def find_shipped_checkpoint(directory: str | Path) -> Path | None:
    """The default model of count.py, evaluate.py and the demo: the first file (sorted) of the
    first pattern that matches, so a shipped ``NAME.safetensors`` wins over training checkpoints."""
    d = Path(directory)
    if not d.is_dir():
        return None
    for pattern in SHIPPED_PATTERNS:
        found = sorted(d.glob(pattern))
        if found:
            return found[0]
    return None
