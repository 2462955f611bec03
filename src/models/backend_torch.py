"""The ``torch`` backend: the PyTorch network in eager mode (training's network, any device)."""
from __future__ import annotations

import numpy as np
import torch

from windowcount.models.network import predict_maps


class TorchBackend:
    """A :class:`~windowcount.models.backends.MapsBackend` on a torch module returning
    :class:`~windowcount.models.network.NetOutput` logits."""

    name = "torch"

    def __init__(self, net: torch.nn.Module, device: str | torch.device = "cpu", channels_last: bool = True,
                 threads: int | None = None) -> None:
        if threads:
            torch.set_num_threads(int(threads))
        self.device = torch.device(device)
        self.net = net.to(self.device).eval()
        self.channels_last = channels_last
        if channels_last:
            self.net = self.net.to(memory_format=torch.channels_last)
        self.has_offsets = bool(getattr(net, "has_offsets", False))

    @torch.no_grad()
    def maps(self, batch: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        x = torch.from_numpy(np.ascontiguousarray(batch)).to(self.device).permute(0, 3, 1, 2).float().div_(255.0)
        if self.channels_last:
            x = x.contiguous(memory_format=torch.channels_last)
        hm, tg, off = predict_maps(self.net, x)
        return hm.cpu().numpy(), tg.cpu().numpy(), None if off is None else off.cpu().numpy()
