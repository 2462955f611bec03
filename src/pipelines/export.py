"""The ``export`` task: one checkpoint -> a shippable model file (``format=safetensors|onnx``)."""
from __future__ import annotations

from pathlib import Path
from typing import Any

FORMATS = ("safetensors", "onnx")


def export_onnx(checkpoint: str | Path, out: str | Path, long_side: int = 384, opset: int = 17, weights: str = "float16") -> Path:
    """The network as the ``onnxruntime`` / ``openvino`` backends run it (uint8 BHWC in; heatmap
    probabilities, tags, offsets out; dynamic batch, height and width; the source weights' sha256
    in its metadata) and its model config ``out.yaml`` beside it
    (:func:`windowcount.models.onnx_file.export_onnx`)."""
    from windowcount.models.onnx_file import export_onnx as _export

    return _export(checkpoint, out, long_side=long_side, opset=opset, weights=weights)


def export_from_config(cfg: Any) -> Path:
    from windowcount.models.checkpoint import export

    fmt = str(cfg.format)
    if fmt not in FORMATS:
        raise SystemExit(f"export: format must be one of {FORMATS}, got {fmt!r}")
    if not Path(str(cfg.ckpt)).is_file():
        raise SystemExit(f"export: checkpoint {cfg.ckpt} not found")
    if fmt == "safetensors":
        codec = cfg.get("codec")
        try:
            out = export(str(cfg.ckpt), str(cfg.out), dict(codec) if codec else None)
        except ValueError as e:
            raise SystemExit(f"export: {e}") from None
    else:
        if cfg.get("codec"):
            raise SystemExit("export: codec=... overrides apply to format=safetensors (export that file, then its .onnx)")
        out = export_onnx(str(cfg.ckpt), str(cfg.out), int(cfg.onnx.long_side), int(cfg.onnx.opset), str(cfg.onnx.get("weights", "float16")))
    print(f"wrote {out} ({out.stat().st_size / 1e6:.2f} MB) and {out.with_suffix('.yaml')}")
    return out
