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
DEVICES = ("cpu", "cuda", "auto")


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


def resolve_device(device: str, backend: str) -> str:
    """``device`` (cpu | cuda | auto) as the ``backend`` can run it: ``cpu`` or ``cuda`` (auto:
    cuda where the backend has it, else cpu); ``cuda`` where it has none is a ValueError saying
    what would give it."""
    device = str(device)
    if device not in DEVICES:
        raise ValueError(f"device: unknown device {device!r}; expected one of {'|'.join(DEVICES)}")
    if device == "cpu":
        return "cpu"
    if backend == "torch":
        import torch

        if torch.cuda.is_available():
            return "cuda"
        if device == "cuda":
            raise ValueError("device=cuda: torch sees no CUDA GPU here; give device=cpu (or device=auto)")
        return "cpu"
    if backend == "onnxruntime":
        import onnxruntime as ort

        if "CUDAExecutionProvider" in ort.get_available_providers():
            return "cuda"
        if device == "cuda":
            raise ValueError("device=cuda: this onnxruntime has no CUDA provider (the onnxruntime-gpu package gives it, "
                             "with a CUDA GPU); give device=cpu, or backend=torch on a CUDA machine")
        return "cpu"
    if device == "cuda":
        raise ValueError(f"device=cuda: backend={backend} runs on the CPU here; give device=cpu, or backend=torch")
    return "cpu"


def onnx_backend(backend: str, checkpoint: str | Path, threads: int | None = None, long_side: int = 384,
                 device: str = "cpu") -> MapsBackend:
    """The ``onnxruntime`` or ``openvino`` backend on the ``.onnx`` of ``checkpoint`` (exported
    once when missing, :func:`~windowcount.models.onnx_file.onnx_for_checkpoint`), checked to
    belong to it."""
    from windowcount.models.onnx_file import onnx_for_checkpoint

    check_backend(backend)
    path = onnx_for_checkpoint(checkpoint, long_side)
    if backend == "onnxruntime":
        from windowcount.models.backend_onnxruntime import OnnxRuntimeBackend

        return OnnxRuntimeBackend(path, Path(checkpoint), threads, cuda=resolve_device(device, backend) == "cuda")
    if backend == "openvino":
        from windowcount.models.backend_openvino import OpenVinoBackend

        resolve_device(device, backend)  # the CPU only: device=cuda is refused with a word
        return OpenVinoBackend(path, Path(checkpoint), threads)
    raise ValueError(f"detector.backend: {backend!r} does not run an .onnx; expected onnxruntime|openvino")
