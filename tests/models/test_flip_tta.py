"""Flip test-time augmentation (``flip_tta=True``): the second pass really sees the mirrored
image, and its outputs are flipped back with the corner slots swapped.

A correct merge makes the whole prediction exactly mirror-equivariant, whatever the network:
TTA(mirror(x)) = mirror(TTA(x)), because both average the network on x and on mirror(x). A
second pass run on the unflipped image instead gives a map symmetric in itself (its own mirror
averaged in), which breaks that identity for any network that is not itself equivariant, and
differs from the manual average of the two passes."""
from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from windowcount.config import CHECKPOINT_DIR
from windowcount.geometry import box_iou
from windowcount.models.detector import WindowDetector
from windowcount.models.network import NetOutput, predict_maps
from windowcount.synthetic.toy_facade import synthetic_facade
from windowcount.structures import HFLIP_CORNER_PERM

PERM = list(HFLIP_CORNER_PERM)
CENTER = 4


class TinyNet(torch.nn.Module):
    """A network as predict_maps sees one (NetOutput of heatmap logits, tags, offsets at stride
    4), from one random 5x5 conv: not flip-equivariant."""

    def __init__(self) -> None:
        super().__init__()
        g = torch.Generator().manual_seed(0)
        self.conv = torch.nn.Conv2d(3, 5 + 4 + 8, 5, padding=2)
        with torch.no_grad():
            self.conv.weight.copy_(torch.randn(self.conv.weight.shape, generator=g))
            self.conv.bias.copy_(torch.randn(self.conv.bias.shape, generator=g))

    def forward(self, x: torch.Tensor) -> NetOutput:
        y = F.avg_pool2d(self.conv(x), 4)
        return NetOutput(y[:, :5], y[:, 5:9], y[:, 9:])


@pytest.fixture(scope="module")
def net() -> TinyNet:
    return TinyNet().eval()


@pytest.fixture(scope="module")
def x() -> torch.Tensor:
    g = torch.Generator().manual_seed(1)
    img = torch.rand(2, 3, 64, 96, generator=g)
    img[..., :40] *= 0.3  # a dark left side: the image differs from its mirror
    return img


def _mirror_heat(hm: torch.Tensor) -> torch.Tensor:
    """Heatmaps of the mirrored image: flip x, swap TL<->TR and BR<->BL (center stays)."""
    return hm.flip(-1)[:, PERM + [CENTER]]


def _mirror_offsets(off: torch.Tensor) -> torch.Tensor:
    b, _, h, w = off.shape
    o = off.flip(-1).reshape(b, 4, 2, h, w)[:, PERM]
    o = o * torch.tensor([-1.0, 1.0]).view(1, 1, 2, 1, 1)
    return o.reshape(b, 8, h, w)


def test_the_network_is_not_flip_equivariant(net, x) -> None:
    """The premise of the tests below: without TTA, mirroring the input changes the output."""
    with torch.no_grad():
        a, b = predict_maps(net, x), predict_maps(net, x.flip(-1))
    assert (b.heatmaps - _mirror_heat(a.heatmaps)).abs().max() > 1e-2
    assert (b.offsets - _mirror_offsets(a.offsets)).abs().max() > 1e-2


def test_tta_equals_the_manual_average_with_the_mirrored_pass(net, x) -> None:
    with torch.no_grad():
        got = predict_maps(net, x, flip_tta=True)
        o, of = net(x), net(x.flip(-1))
    hm = 0.5 * (torch.sigmoid(o.heatmaps) + _mirror_heat(torch.sigmoid(of.heatmaps)))
    torch.testing.assert_close(got.heatmaps, hm, atol=1e-6, rtol=1e-5)
    # tags: the two passes' embeddings side by side (B, 4, 2, H, W), the second flipped back
    assert got.tags.shape == (2, 4, 2, 16, 24)
    torch.testing.assert_close(got.tags[:, :, 0], o.tags, atol=1e-6, rtol=1e-5)
    torch.testing.assert_close(got.tags[:, :, 1], of.tags.flip(-1)[:, PERM], atol=1e-6, rtol=1e-5)
    torch.testing.assert_close(got.offsets, 0.5 * (o.offsets + _mirror_offsets(of.offsets)), atol=1e-6, rtol=1e-5)


def test_tta_maps_are_exactly_mirror_equivariant(net, x) -> None:
    with torch.no_grad():
        a = predict_maps(net, x, flip_tta=True)
        b = predict_maps(net, x.flip(-1), flip_tta=True)
    torch.testing.assert_close(b.heatmaps, _mirror_heat(a.heatmaps), atol=1e-6, rtol=1e-5)
    torch.testing.assert_close(b.offsets, _mirror_offsets(a.offsets), atol=1e-6, rtol=1e-5)
    # the mirrored image's tag pair is the original's, flipped back and in the other order
    torch.testing.assert_close(b.tags, a.tags.flip(-1)[:, PERM].flip(2), atol=1e-6, rtol=1e-5)


@pytest.fixture(scope="module")
def shipped() -> WindowDetector:
    return WindowDetector.from_checkpoint(CHECKPOINT_DIR / "window_detector.safetensors")


def _asymmetric_facade() -> np.ndarray:
    present = np.ones(12, bool)
    present[[2, 3, 7, 11]] = False  # right-hand windows missing: not its own mirror
    img, quads, _ = synthetic_facade(width=384, height=288, storeys=3, per_storey=4, win_w=34, win_h=48, seed=1, present=present)
    assert len(quads) == 8
    return img


def test_shipped_detector_with_tta_finds_mirrored_windows_on_the_mirrored_image(shipped) -> None:
    """384x288 at long side 384: no resize, no padding, so mirroring commutes with the letterbox
    and the TTA windows of the mirrored image are those of the image, mirrored, to float precision."""
    img = _asymmetric_facade()
    w = img.shape[1]
    a = shipped.predict(img, long_side=w, flip_tta=True)
    b = shipped.predict(np.ascontiguousarray(img[:, ::-1]), long_side=w, flip_tta=True)
    assert len(a) == len(b) == 8  # every window found, nothing on the blank wall
    mb = b.boxes.copy()
    mb[:, [0, 2]] = w - b.boxes[:, [2, 0]]
    iou = box_iou(a.boxes, mb)
    j = iou.argmax(1)
    assert sorted(j.tolist()) == list(range(len(b)))  # one to one
    assert iou.max(1).min() > 0.995, np.round(iou.max(1), 4)
    np.testing.assert_allclose(a.scores, b.scores[j], atol=1e-4)
    # and TTA changes the result (it is not the plain pass): the merged scores differ from it
    plain = shipped.predict(img, long_side=w)
    assert len(plain) == len(a) and np.abs(np.sort(plain.scores) - np.sort(a.scores)).max() > 1e-3
