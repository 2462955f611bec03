"""The ``export`` task: one checkpoint -> a shippable model file (``format=safetensors|onnx``)."""
from __future__ import annotations

from pathlib import Path
from typing import Any

FORMATS = ("safetensors", "onnx")


def export_from_config(cfg: Any) -> Path:
    from windowcount.models.checkpoint import export
    from windowcount.models.onnx_file import export_onnx

    fmt = str(cfg.format)
    if fmt not in FORMATS:
        raise SystemExit(f"export: format must be one of {FORMATS}, got {fmt!r}")
    from windowcount.models.checkpoint import resolve_checkpoint

    try:  # a path, or the name of a shipped model file (export ckpt=window_detector.safetensors)
        ckpt = resolve_checkpoint(str(cfg.ckpt), cfg.paths.get("checkpoint_dir") if cfg.get("paths") else None)
    except FileNotFoundError as e:
        raise SystemExit(f"export: {e}") from None
    if fmt == "safetensors":
        codec = cfg.get("codec")
        try:
            out = export(str(ckpt), str(cfg.out), dict(codec) if codec else None)
        except ValueError as e:
            raise SystemExit(f"export: {e}") from None
    else:
        if cfg.get("codec"):
            raise SystemExit("export: codec=... overrides apply to format=safetensors (export that file, then its .onnx)")
        out = export_onnx(str(ckpt), str(cfg.out), long_side=int(cfg.onnx.long_side), opset=int(cfg.onnx.opset),
                          weights=str(cfg.onnx.get("weights", "float16")))
    print(f"wrote {out} ({out.stat().st_size / 1e6:.2f} MB) and {out.with_suffix('.yaml')}")
    return out
