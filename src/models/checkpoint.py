"""Checkpoint I/O: Lightning ``.ckpt`` (``weights_only``) and shippable ``NAME.safetensors`` +
``NAME.yaml`` pairs; the default-model rule of count, evaluate and the demo."""
from __future__ import annotations

import pickle
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping

import yaml

from windowcount.atomic_io import atomic_write_text, atomic_write_with
from windowcount.text_io import read_text

if TYPE_CHECKING:  # torch is imported where weights are read: reading a model's config needs none
    import torch

    from windowcount.models.network import WindowNet

_CONFIG_KEYS = ("name", "backbone", "head", "codec", "channels_last")


def _net_config(hparams: dict) -> dict:
    cfg = {k: hparams[k] for k in _CONFIG_KEYS if k in hparams}
    cfg["backbone"] = {**cfg["backbone"], "weights": None}  # the state dict carries the weights
    return cfg


_CKPT_FORM = "a Lightning checkpoint of train.py (needs 'state_dict' and 'hyper_parameters')"


def _first_line(e: BaseException) -> str:
    return (str(e).strip().splitlines() or [""])[0][:200]


def _read_ckpt(path: Path) -> tuple[dict, dict[str, "torch.Tensor"]]:
    import torch

    if path.stat().st_size == 0:  # an interrupted write; torch says only EOFError
        raise ValueError(f"{path}: empty file (0 bytes); expected {_CKPT_FORM}")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:  # weights_only refused a global: loading it would run code
        raise ValueError(f"{path}: refused: not a weights-only checkpoint (unpickling it could run code; "
                         f"{_first_line(e)}); expected {_CKPT_FORM}") from None
    except Exception as e:  # a cut-off zip (RuntimeError), text (KeyError), ...: torch's types vary with the damage
        raise ValueError(f"{path}: not a Lightning checkpoint: torch.load failed ({type(e).__name__}: "
                         f"{_first_line(e)}); expected {_CKPT_FORM}") from None
    if (not isinstance(ckpt, dict) or not isinstance(ckpt.get("state_dict"), dict)
            or not isinstance(ckpt.get("hyper_parameters"), dict)):
        raise ValueError(f"{path}: not {_CKPT_FORM}")
    sd = {k[len("net."):]: v for k, v in ckpt["state_dict"].items() if isinstance(k, str) and k.startswith("net.")}
    hp = dict(ckpt["hyper_parameters"])
    if not isinstance(hp.get("backbone"), dict):
        raise ValueError(f"{path}: hyper_parameters lack the model's 'backbone' mapping; expected {_CKPT_FORM}")
    return _net_config(hp), sd


def _read_yaml_config(path: Path) -> dict:
    """The model config ``NAME.yaml`` beside ``NAME.safetensors``."""
    cfg_path = path.with_suffix(".yaml")
    if not cfg_path.is_file():
        raise FileNotFoundError(f"{path}: its model config {cfg_path.name} must lie beside it")
    form = "a mapping with 'backbone', 'head' and 'codec'"
    try:
        cfg = yaml.safe_load(read_text(cfg_path, expected=form, error=ValueError))
    except yaml.YAMLError as e:  # syntax errors and tags safe_load refuses (ConstructorError)
        raise ValueError(f"{cfg_path}: invalid YAML ({_first_line(e)}); expected {form}") from None
    if not isinstance(cfg, dict) or "backbone" not in cfg or "head" not in cfg:
        raise ValueError(f"{cfg_path}: expected {form}")
    return cfg


def _read_safetensors(path: Path) -> tuple[dict, dict[str, "torch.Tensor"]]:
    from safetensors.torch import load_file

    cfg = _read_yaml_config(path)
    try:
        tensors = load_file(str(path))
    except Exception as e:  # SafetensorError (not a ValueError): cut-off header or data
        raise ValueError(f"{path}: not a readable safetensors file ({_first_line(e)}; {path.stat().st_size} bytes); "
                         f"re-export it with export.py or copy it again") from None
    # integer buffers (batch norm's num_batches_tracked) stay integers: a re-export must not round them
    return cfg, {k: v.float() if v.is_floating_point() else v for k, v in tensors.items()}


def read_model_config(path: str | Path) -> dict:
    """The model config of a model file without its weights: ``NAME.yaml`` of a
    ``NAME.safetensors`` (no torch import), the hyper-parameters of a ``.ckpt`` (read with torch)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path}: file not found")
    return _read_yaml_config(path) if path.suffix == ".safetensors" else _read_ckpt(path)[0]


def read_model_file(path: str | Path) -> tuple[dict, dict[str, "torch.Tensor"]]:
    """The model config and the network's state dict (floating tensors float32, integer buffers
    as stored) of a model file: ``NAME.safetensors``
    (with ``NAME.yaml`` beside it) or a Lightning ``.ckpt`` of train.py. FileNotFoundError /
    ValueError name the file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path}: file not found")
    return (_read_safetensors if path.suffix == ".safetensors" else _read_ckpt)(path)


def load_network(path: str | Path) -> tuple[dict, "WindowNet"]:
    """A model file (``.safetensors`` + yaml, or a ``.ckpt``) as its config and its network with
    the file's weights (strict), in eval mode."""
    from windowcount.models.network import WindowNet

    cfg, sd = read_model_file(path)
    net = WindowNet(cfg["backbone"], cfg["head"])
    net.load_state_dict(sd)
    return cfg, net.eval()


def export(checkpoint: str | Path, out: str | Path, codec: Mapping[str, Any] | None = None) -> Path:
    """Write ``out`` (.safetensors, float16) and its config ``out.yaml`` from any checkpoint form.
    ``codec``: decoding keys to write into the config over the checkpoint's (choices made on a
    val split after training, e.g. ``center_threshold``); checked as a whole codec config."""
    from safetensors.torch import save_file

    from windowcount.codec.window_codec import CodecConfig

    cfg, sd = read_model_file(checkpoint)
    if codec:
        cfg = {**cfg, "codec": {**(cfg.get("codec") or {}), **dict(codec)}}
        try:
            CodecConfig.from_dict(cfg["codec"])
        except (TypeError, ValueError) as e:
            raise ValueError(f"export codec overrides {dict(codec)}: {e}") from None
    out = Path(out).with_suffix(".safetensors")
    half = {k: (v.half() if v.is_floating_point() else v).contiguous() for k, v in sd.items()}
    atomic_write_with(out, lambda tmp: save_file(half, str(tmp)))
    atomic_write_text(out.with_suffix(".yaml"), yaml.safe_dump(cfg, sort_keys=False))
    return out


SHIPPED_PATTERNS = ("*.safetensors", "*.ckpt", "*.pt", "*.pth")
# The default model's file name (``paths.default_model``): named, so that shipping a second model
# file beside it (another network, a pre-trained parent) cannot change what the tasks use.
DEFAULT_MODEL_NAME = "window_detector.safetensors"


def resolve_checkpoint(ckpt: str | Path | None, checkpoint_dir: str | Path | None, hint: str = "pass ckpt=PATH",
                       default_model: str | None = DEFAULT_MODEL_NAME) -> Path:
    """The model file a task uses: ``ckpt`` when given (a path, else the name of a shipped model
    file in ``checkpoint_dir`` or its ``pretrained/``: ``ckpt=paper_shufflenet.safetensors`` works
    from any folder), else the default model of ``checkpoint_dir`` (:func:`find_shipped_checkpoint`
    with ``default_model``); FileNotFoundError naming every place looked in otherwise (``hint``:
    what the user can do instead, ending the folder's message)."""
    if ckpt:
        p = Path(str(ckpt)).expanduser()
        looked = [p]
        if not p.is_file() and checkpoint_dir is not None and not p.is_absolute():
            for folder in (Path(str(checkpoint_dir)), Path(str(checkpoint_dir)) / "pretrained"):
                looked.append(folder / p)
                if (folder / p).is_file():
                    return folder / p
        if not p.is_file():
            raise FileNotFoundError(f"checkpoint {p} not found (looked for {', '.join(str(q) for q in looked)}); "
                                    "give ckpt=PATH, or the name of a shipped model file")
        return p
    found = find_shipped_checkpoint(checkpoint_dir, default_model)
    if found is None:  # (the shipped model is NAME.safetensors + NAME.yaml; it wins over training checkpoints)
        raise FileNotFoundError(f"no detector model in {checkpoint_dir}; {hint}")
    return found


def find_shipped_checkpoint(directory: str | Path | None, name: str | Path | None = DEFAULT_MODEL_NAME) -> Path | None:
    """The default model of count, predict, evaluate, calibrate and the demo: ``name``
    (``paths.default_model``; relative to ``directory``, or a path) when that file exists; else
    (no name, or a folder without it, e.g. a training run's checkpoints/) the first file (sorted)
    of the first pattern that matches, so a ``NAME.safetensors`` wins over training checkpoints.
    None when ``directory`` is None, not a folder or holds no model file."""
    if directory is None:
        return None
    d = Path(str(directory))
    if name:
        named = Path(str(name)).expanduser()
        named = named if named.is_absolute() else d / named
        if named.is_file():
            return named
    if not d.is_dir():
        return None
    for pattern in SHIPPED_PATTERNS:
        found = sorted(d.glob(pattern))
        if found:
            return found[0]
    return None
