"""The ONNX model file of the non-torch backends (``onnxruntime``, ``openvino``).

``NAME.onnx`` lies beside ``NAME.safetensors`` (or a ``.ckpt``). Its graph takes the letterboxed
batch as it is, uint8 (B, H, W, 3) RGB with dynamic B, H and W, and outputs what the codec
decodes: heatmap probabilities (the sigmoid is in the graph), tags and offsets, float32. The
sha256 of the weights file it was exported from is recorded in its metadata
(:data:`SOURCE_SHA_KEY`): a model file and an ``.onnx`` that do not belong together are refused
rather than silently giving another network's windows.

Exporting needs torch and onnx; finding and checking an existing file needs neither.
"""
from __future__ import annotations

import logging
import os
from pathlib import Path

from windowcount.atomic_io import atomic_write_text, atomic_write_with
from windowcount.provenance import file_sha256

log = logging.getLogger(__name__)

SOURCE_SHA_KEY = "windowcount.source_sha256"  # sha256 of the .safetensors / .ckpt the graph was exported from
FORMAT_KEY = "windowcount.io"
FORMAT = "image uint8 BHWC RGB -> heatmaps (sigmoid), tags, offsets float32 (BCHW, stride 4)"
WEIGHT_DTYPES = ("float16", "float32")
EXPORT_HINT = "windowcount export ckpt={src} out={onnx} format=onnx"


def cache_dir() -> Path:
    """Where ``.onnx`` files of read-only checkpoints go: ``$XDG_CACHE_HOME/windowcount/onnx``
    (``~/.cache/windowcount/onnx``)."""
    base = os.environ.get("XDG_CACHE_HOME")
    return (Path(base) if base else Path.home() / ".cache") / "windowcount" / "onnx"


def _writable_dir(d: Path) -> bool:
    return d.is_dir() and os.access(d, os.W_OK | os.X_OK)


def check_source(onnx_path: Path, checkpoint: Path, recorded: str | None) -> None:
    """ValueError naming both files unless ``recorded`` (the sha in the .onnx's metadata) is the
    sha256 of ``checkpoint``."""
    if recorded is None:
        raise ValueError(f"{onnx_path}: records no source weights ({SOURCE_SHA_KEY} missing from its metadata), so it cannot be "
                         f"checked against {checkpoint}; re-export it with `{EXPORT_HINT.format(src=checkpoint, onnx=onnx_path)}`")
    actual = file_sha256(checkpoint)
    if recorded != actual:
        raise ValueError(f"{onnx_path} was exported from other weights than {checkpoint} (sha256 {recorded[:12]}... recorded, "
                         f"{actual[:12]}... found): re-export it with `{EXPORT_HINT.format(src=checkpoint, onnx=onnx_path)}`")


def read_metadata(onnx_path: Path) -> dict[str, str]:
    """The metadata_props of an .onnx (the graph's weights are not read)."""
    import onnx

    try:
        model = onnx.load(str(onnx_path), load_external_data=False)
    except Exception as e:  # DecodeError and friends: a cut-off or foreign file
        raise ValueError(f"{onnx_path}: not a readable ONNX model ({type(e).__name__}: {e}); "
                         f"re-export it with `windowcount export ... format=onnx`") from None
    return {p.key: p.value for p in model.metadata_props}


def onnx_for_checkpoint(checkpoint: str | Path, long_side: int = 384) -> Path:
    """The ``.onnx`` of a model file: ``NAME.onnx`` beside it when there, else one exported now
    (once) beside it when that folder is writable, else into :func:`cache_dir` (named by the
    weights' sha256). The caller checks the recorded sha (:func:`check_source`) when it reads it."""
    checkpoint = Path(checkpoint)
    beside = checkpoint.with_suffix(".onnx")
    if beside.is_file():
        return beside
    cached = cache_dir() / f"{checkpoint.stem}-{file_sha256(checkpoint)[:16]}.onnx"
    if cached.is_file():
        return cached
    out = beside if _writable_dir(checkpoint.parent) else cached
    log.warning("%s has no %s: exporting it once to %s (needs torch and onnx)", checkpoint, beside.name, out)
    out.parent.mkdir(parents=True, exist_ok=True)
    return export_onnx(checkpoint, out, long_side=long_side, write_config=False)


def _weights_to_float16(model: "onnx.ModelProto") -> None:  # noqa: F821
    """Store each float32 initializer that float16 holds exactly as float16 behind a Cast to
    float32 (constant-folded when the runtime loads the graph): half the file, the same numbers.
    The shipped weights are float16 already, and BatchNorm stays unfolded in the graph, so every
    large tensor qualifies; the others stay float32."""
    import numpy as np
    from onnx import TensorProto, helper, numpy_helper

    graph = model.graph
    casts, keep = [], []
    for init in graph.initializer:
        if init.data_type != TensorProto.FLOAT:
            keep.append(init)
            continue
        w = numpy_helper.to_array(init)
        h = w.astype(np.float16)
        if w.size < 16 or not np.array_equal(h.astype(np.float32), w):
            keep.append(init)
            continue
        half = numpy_helper.from_array(h, init.name + "__fp16")
        keep.append(half)
        casts.append(helper.make_node("Cast", [half.name], [init.name], to=TensorProto.FLOAT, name=init.name + "__cast"))
    del graph.initializer[:]
    graph.initializer.extend(keep)
    nodes = casts + list(graph.node)
    del graph.node[:]
    graph.node.extend(nodes)


def export_onnx(checkpoint: str | Path, out: str | Path, long_side: int = 384, opset: int = 17, weights: str = "float16",
                write_config: bool = True) -> Path:
    """Export a model file's network as ``out`` (.onnx, the module doc's graph) with the source's
    sha256 in its metadata; ``weights``: how initializers are stored (``float16``: lossless for
    float16 weights, half the size; ``float32``). ``write_config``: also write the model config
    ``out.yaml`` beside it (left as is when it holds the same config)."""
    import torch
    import yaml

    try:
        import onnx
    except ImportError as e:
        raise SystemExit("export: format=onnx needs the onnx package (pip install onnx==1.23.2)") from e
    from windowcount.models.checkpoint import load_network

    if weights not in WEIGHT_DTYPES:
        raise ValueError(f"export onnx: weights must be one of {WEIGHT_DTYPES}, got {weights!r}")
    checkpoint = Path(checkpoint)
    cfg, net = load_network(checkpoint)
    graph = _InferenceGraph(net).eval()
    out = Path(out).with_suffix(".onnx")
    x = torch.zeros(1, long_side, long_side, 3, dtype=torch.uint8)
    names = ["heatmaps", "tags"] + (["offsets"] if net.has_offsets else [])
    axes = {"image": {0: "batch", 1: "h", 2: "w"}, **{n: {0: "batch", 2: "h4", 3: "w4"} for n in names}}

    def write(path: Path) -> None:
        # PRESERVE keeps BatchNorm as its own node: its parameters (and the convolutions') stay
        # the float16 values of the weights file, so float16 storage loses nothing; the runtime
        # fuses it at load
        with torch.no_grad():
            torch.onnx.export(graph, (x,), str(path), input_names=["image"], output_names=names, dynamic_axes=axes,
                              opset_version=opset, dynamo=False, training=torch.onnx.TrainingMode.PRESERVE,
                              do_constant_folding=False)
        model = onnx.load(str(path))
        if weights == "float16":
            _weights_to_float16(model)
        meta = {SOURCE_SHA_KEY: file_sha256(checkpoint), FORMAT_KEY: FORMAT, "windowcount.source": checkpoint.name,
                "windowcount.config": yaml.safe_dump(cfg, sort_keys=False)}
        del model.metadata_props[:]
        for k, v in meta.items():
            model.metadata_props.add(key=k, value=v)
        onnx.checker.check_model(model)
        onnx.save(model, str(path))

    atomic_write_with(out, write)
    if write_config:
        cfg_path = out.with_suffix(".yaml")
        same = cfg_path.is_file() and yaml.safe_load(cfg_path.read_text()) == cfg
        if not same:
            atomic_write_text(cfg_path, yaml.safe_dump(cfg, sort_keys=False))
    return out


def _inference_graph_class():
    import torch

    class InferenceGraph(torch.nn.Module):
        """The network as the backends run it: uint8 BHWC in (exactly the torch backend's
        ``float() / 255``), heatmap probabilities out."""

        def __init__(self, net: torch.nn.Module) -> None:
            super().__init__()
            self.net = net

        def forward(self, image: torch.Tensor):
            x = image.permute(0, 3, 1, 2).float() / 255.0
            out = self.net(x)
            rest = () if out.offsets is None else (out.offsets,)
            return (torch.sigmoid(out.heatmaps), out.tags, *rest)

    return InferenceGraph


def _InferenceGraph(net):  # noqa: N802  (a class built lazily: this module must not import torch)
    return _inference_graph_class()(net)
