"""The ``export`` task: one checkpoint -> a shippable model file (``format=safetensors|onnx``)."""
from __future__ import annotations

from pathlib import Path
from typing import Any

FORMATS = ("safetensors", "onnx")


def resolve_checkpoint(name: str, checkpoint_dir: str | Path | None) -> Path:
    """``name`` as a path, else a shipped model file of that name (``paths.checkpoint_dir``, or its
    ``pretrained/``): ``export ckpt=window_detector.safetensors`` works from any folder. Not
    found: ``SystemExit`` naming every place looked in."""
    given = Path(name).expanduser()
    looked = [given]
    if given.is_file():
        return given
    if checkpoint_dir is not None and not given.is_absolute():
        for folder in (Path(str(checkpoint_dir)), Path(str(checkpoint_dir)) / "pretrained"):
            looked.append(folder / given)
            if (folder / given).is_file():
                return folder / given
    raise SystemExit(f"export: checkpoint {name} not found (looked for {', '.join(str(p) for p in looked)}); give "
                     "ckpt=PATH a train.py .ckpt or a .safetensors, or the name of a shipped model file")


def export_from_config(cfg: Any) -> Path:
    from windowcount.models.checkpoint import export
    from windowcount.models.onnx_file import export_onnx

    fmt = str(cfg.format)
    if fmt not in FORMATS:
        raise SystemExit(f"export: format must be one of {FORMATS}, got {fmt!r}")
    ckpt = resolve_checkpoint(str(cfg.ckpt), cfg.paths.get("checkpoint_dir") if cfg.get("paths") else None)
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
