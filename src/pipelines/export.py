"""The ``export`` task: one checkpoint -> a shippable model file (``format=safetensors|onnx``)."""
from __future__ import annotations

from pathlib import Path
from typing import Any

FORMATS = ("safetensors", "onnx")


def export_onnx(checkpoint: str | Path, out: str | Path, long_side: int = 384, opset: int = 17) -> Path:
    """The network (heatmaps, tags, offsets; float32) as ONNX with dynamic batch, height and width,
    and its model config ``out.yaml`` beside it (the codec decodes what the graph outputs)."""
    import torch
    import yaml

    from windowcount.atomic_io import atomic_write_text, atomic_write_with
    from windowcount.models.checkpoint import read_model_file
    from windowcount.models.network import WindowNet

    try:
        import onnx  # noqa: F401  (torch's exporter needs it)
    except ImportError as e:
        raise SystemExit("export: format=onnx needs the onnx package (pip install onnx)") from e
    cfg, sd = read_model_file(checkpoint)
    net = WindowNet(backbone=cfg["backbone"], head=cfg["head"]).eval()
    net.load_state_dict(sd)
    out = Path(out).with_suffix(".onnx")
    x = torch.zeros(1, 3, long_side, long_side)
    names = ["heatmaps", "tags"] + (["offsets"] if cfg["head"].get("offsets") else [])
    axes = {n: {0: "batch", 2: "h", 3: "w"} for n in ["image", *names]}
    atomic_write_with(out, lambda path: torch.onnx.export(net, (x,), str(path), input_names=["image"], output_names=names,
                                                          dynamic_axes=axes, opset_version=opset, dynamo=False))
    atomic_write_text(out.with_suffix(".yaml"), yaml.safe_dump(cfg, sort_keys=False))
    return out


def export_from_config(cfg: Any) -> Path:
    from windowcount.models.checkpoint import export

    fmt = str(cfg.format)
    if fmt not in FORMATS:
        raise SystemExit(f"export: format must be one of {FORMATS}, got {fmt!r}")
    if not Path(str(cfg.ckpt)).is_file():
        raise SystemExit(f"export: checkpoint {cfg.ckpt} not found")
    if fmt == "safetensors":
        out = export(str(cfg.ckpt), str(cfg.out))
    else:
        out = export_onnx(str(cfg.ckpt), str(cfg.out), int(cfg.onnx.long_side), int(cfg.onnx.opset))
    print(f"wrote {out} ({out.stat().st_size / 1e6:.2f} MB) and {out.with_suffix('.yaml')}")
    return out
