"""The ``onnxruntime`` backend: the model's ``.onnx`` on ONNX Runtime's CPU provider."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from windowcount.models.onnx_file import FORMAT, FORMAT_KEY, SOURCE_SHA_KEY, check_source


class OnnxRuntimeBackend:
    """A :class:`~windowcount.models.backends.MapsBackend` on an ``.onnx`` of
    :func:`~windowcount.models.onnx_file.export_onnx`, checked to come from ``checkpoint``."""

    name = "onnxruntime"

    def __init__(self, onnx_path: str | Path, checkpoint: str | Path, threads: int | None = None, cuda: bool = False) -> None:
        try:
            import onnxruntime as ort
        except ImportError as e:
            raise ImportError("detector.backend=onnxruntime needs onnxruntime: pip install onnxruntime==1.32.0") from e
        opts = ort.SessionOptions()
        opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        opts.inter_op_num_threads = 1
        if threads:
            opts.intra_op_num_threads = int(threads)
        # no busy-waiting between ops: count.py decodes and matches frames in threads beside the
        # network, and spinning threads took their cores (29-frame flight 7.0 -> 5.7 s, network alone unchanged)
        opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
        opts.log_severity_level = 3  # warnings about unused initializers of the float16 casts are noise
        onnx_path = Path(onnx_path)
        try:
            providers = (["CUDAExecutionProvider"] if cuda else []) + ["CPUExecutionProvider"]
            self.session = ort.InferenceSession(str(onnx_path), opts, providers=providers)
        except Exception as e:  # InvalidProtobuf, Fail, ...: a cut-off or foreign file
            raise ValueError(f"{onnx_path}: onnxruntime cannot load it ({type(e).__name__}: {e}); "
                             f"re-export it with `windowcount export ckpt={checkpoint} out={onnx_path} format=onnx`") from None
        meta = self.session.get_modelmeta().custom_metadata_map
        check_source(onnx_path, Path(checkpoint), meta.get(SOURCE_SHA_KEY))
        if meta.get(FORMAT_KEY) != FORMAT:
            raise ValueError(f"{onnx_path}: its graph is not of this version's form ({FORMAT}); "
                             f"re-export it with `windowcount export ckpt={checkpoint} out={onnx_path} format=onnx`")
        self.path = onnx_path
        self.outputs = [o.name for o in self.session.get_outputs()]
        self.has_offsets = "offsets" in self.outputs

    def maps(self, batch: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        out = dict(zip(self.outputs, self.session.run(self.outputs, {"image": np.ascontiguousarray(batch, np.uint8)})))
        return out["heatmaps"], out["tags"], out.get("offsets")
