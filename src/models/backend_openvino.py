"""The ``openvino`` backend: the model's ``.onnx`` on OpenVINO's CPU plugin (optional package)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from windowcount.models.onnx_file import FORMAT, FORMAT_KEY, SOURCE_SHA_KEY, check_source, read_metadata

INSTALL = "pip install openvino==2026.5.0"


class OpenVinoBackend:
    """A :class:`~windowcount.models.backends.MapsBackend` on an ``.onnx`` of
    :func:`~windowcount.models.onnx_file.export_onnx`, checked to come from ``checkpoint``;
    float32 inference (no bf16 / f16 downcast)."""

    name = "openvino"

    def __init__(self, onnx_path: str | Path, checkpoint: str | Path, threads: int | None = None) -> None:
        try:
            import openvino as ov
        except ImportError as e:
            raise ImportError(f"detector.backend=openvino needs the openvino package: {INSTALL}") from e
        onnx_path = Path(onnx_path)
        meta = read_metadata(onnx_path)
        check_source(onnx_path, Path(checkpoint), meta.get(SOURCE_SHA_KEY))
        if meta.get(FORMAT_KEY) != FORMAT:
            raise ValueError(f"{onnx_path}: its graph is not of this version's form ({FORMAT}); "
                             f"re-export it with `windowcount export ckpt={checkpoint} out={onnx_path} format=onnx`")
        core = ov.Core()
        config = {"PERFORMANCE_HINT": "LATENCY", "INFERENCE_PRECISION_HINT": "f32"}
        if threads:
            config["INFERENCE_NUM_THREADS"] = int(threads)
        self.compiled = core.compile_model(core.read_model(str(onnx_path)), "CPU", config)
        self.request = self.compiled.create_infer_request()
        self.path = onnx_path
        self.outputs = [o.get_any_name() for o in self.compiled.outputs]
        self.has_offsets = "offsets" in self.outputs

    def maps(self, batch: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        res = self.request.infer({"image": np.ascontiguousarray(batch, np.uint8)})
        out = {name: np.array(res[o]) for name, o in zip(self.outputs, self.compiled.outputs)}
        return out["heatmaps"], out["tags"], out.get("offsets")
