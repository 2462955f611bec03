"""Inference backends of :class:`~windowcount.models.detector.WindowDetector`: what runs the
network. A backend maps a letterboxed uint8 batch (B, H, W, 3) RGB to numpy float32 heatmap
probabilities (B, 5, H/4, W/4), tags (B, 4, H/4, W/4) and offsets (B, 8, H/4, W/4) or None; the
codec decodes those whatever ran them.

``torch`` runs the PyTorch network (:mod:`windowcount.models.backend_torch`, the one module of
inference that imports torch); ``onnxruntime`` and ``openvino`` run the model's ``.onnx``
(:mod:`windowcount.models.onnx_file`). Each is imported only when asked for.
"""
from __future__ import annotations

from pathlib import Path
from typing import Protocol

import numpy as np

BACKENDS = ("torch", "onnxruntime", "openvino")


class MapsBackend(Protocol):
    """The network pass of a detector (see the module doc)."""

    name: str
    has_offsets: bool

    def maps(self, batch: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]: ...


def check_backend(backend: str) -> str:
    """``backend`` when known; ValueError naming the key and the choices otherwise."""
    if backend not in BACKENDS:
        raise ValueError(f"detector.backend: unknown backend {backend!r}; expected one of {'|'.join(BACKENDS)}")
    return backend


def onnx_backend(backend: str, checkpoint: str | Path, threads: int | None = None, long_side: int = 384) -> MapsBackend:
    """The ``onnxruntime`` or ``openvino`` backend on the ``.onnx`` of ``checkpoint`` (exported
    once when missing, :func:`~windowcount.models.onnx_file.onnx_for_checkpoint`), checked to
    belong to it."""
    from windowcount.models.onnx_file import onnx_for_checkpoint

    check_backend(backend)
    path = onnx_for_checkpoint(checkpoint, long_side)
    if backend == "onnxruntime":
        from windowcount.models.backend_onnxruntime import OnnxRuntimeBackend

        return OnnxRuntimeBackend(path, Path(checkpoint), threads)
    if backend == "openvino":
        from windowcount.models.backend_openvino import OpenVinoBackend

        return OpenVinoBackend(path, Path(checkpoint), threads)
    raise ValueError(f"detector.backend: {backend!r} does not run an .onnx; expected onnxruntime|openvino")
