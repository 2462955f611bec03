"""The window network: backbone (stride 32) + heatmap and tag heads (stride 4).

Li et al. 2020 (``model=paper``): two separate heads, each three [ConvTranspose 4x4 stride 2,
256 channels, BN, ReLU] stages then a 1x1 conv, 5 heatmap and 4 tag channels. Lighter variants:
fewer head channels, one deconv trunk shared by both outputs, and stages where a bilinear x2
upsampling + depthwise-separable 3x3 conv replaces the (heavy) transposed conv.

Beyond the paper (``head.neck: fpn``): a feature-pyramid neck that fuses the backbone's stride
4/8/16 maps into the stride-4 output, because corners are local evidence that stride-32 features
alone place poorly; and (``head.offsets: true``) an 8-channel map of the four corners' offsets
from the window center, read at center peaks (``codec.decoder: center | fusion``).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from windowcount.models.backbones import build_backbone
from windowcount.codec.window_codec import NUM_CORNERS, NUM_HEATMAPS, NUM_OFFSETS, flip_merge, flip_merge_offsets

NECKS = ("none", "fpn")


class NetOutput(NamedTuple):
    """Raw network outputs at stride 4: heatmap logits (B, 5, h, w), tags (B, 4, h, w) and
    corner offsets from the center in map cells (B, 8, h, w), or None without an offset head."""

    heatmaps: torch.Tensor
    tags: torch.Tensor
    offsets: torch.Tensor | None = None

NUM_UP_STAGES = 3  # stride 32 -> 4


def _deconv_stage(cin: int, cout: int) -> list[nn.Module]:
    return [nn.ConvTranspose2d(cin, cout, 4, stride=2, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True)]


def _upsample_stage(cin: int, cout: int) -> list[nn.Module]:
    return [
        nn.Upsample(scale_factor=2, mode="bilinear", align_corners=False),
        nn.Conv2d(cin, cin, 3, padding=1, groups=cin, bias=False),
        nn.BatchNorm2d(cin),
        nn.ReLU(inplace=True),
        nn.Conv2d(cin, cout, 1, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    ]


def make_trunk(cin: int, channels: int, num_deconv: int) -> nn.Sequential:
    """Three x2 stages: ``num_deconv`` transposed convs first, then upsample+conv stages."""
    if not 0 <= num_deconv <= NUM_UP_STAGES:
        raise ValueError(f"head.num_deconv {num_deconv}: expected 0..{NUM_UP_STAGES}")
    layers: list[nn.Module] = []
    if num_deconv == 0:  # reduce channels before the cheap stages
        layers += [nn.Conv2d(cin, channels, 1, bias=False), nn.BatchNorm2d(channels), nn.ReLU(inplace=True)]
        cin = channels
    for i in range(NUM_UP_STAGES):
        layers += _deconv_stage(cin, channels) if i < num_deconv else _upsample_stage(cin, channels)
        cin = channels
    return nn.Sequential(*layers)


def _conv_bn_relu(cin: int, cout: int) -> list[nn.Module]:
    return [nn.Conv2d(cin, cout, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True)]


def _dw_separable(c: int, cout: int | None = None) -> list[nn.Module]:
    cout = c if cout is None else cout
    return [nn.Conv2d(c, c, 3, padding=1, groups=c, bias=False), nn.BatchNorm2d(c), nn.ReLU(inplace=True), *_conv_bn_relu(c, cout)]


class FPNNeck(nn.Module):
    """Top-down feature pyramid: 1x1 laterals of the stride 4/8/16/32 maps, upsample-and-add from
    the coarsest, a depthwise-separable 3x3 after each merge; output ``channels`` at stride 4."""

    def __init__(self, in_channels: tuple[int, ...], channels: int) -> None:
        super().__init__()
        self.laterals = nn.ModuleList(nn.Sequential(*_conv_bn_relu(c, channels)) for c in in_channels)
        self.smooth = nn.ModuleList(nn.Sequential(*_dw_separable(channels)) for _ in in_channels[:-1])

    def forward(self, feats: list[torch.Tensor]) -> torch.Tensor:
        x = self.laterals[-1](feats[-1])
        for i in range(len(feats) - 2, -1, -1):
            lat = self.laterals[i](feats[i])
            x = F.interpolate(x, size=lat.shape[-2:], mode="bilinear", align_corners=False) + lat
            x = self.smooth[i](x)
        return x


def _output_head(channels: int, out: int) -> nn.Sequential:
    """Depthwise 3x3 (a little spatial context per output) + 1x1 to the output channels."""
    return nn.Sequential(nn.Conv2d(channels, channels, 3, padding=1, groups=channels, bias=False), nn.BatchNorm2d(channels), nn.ReLU(inplace=True),
                         nn.Conv2d(channels, out, 1))


class WindowNet(nn.Module):
    """Input (B, 3, H, W) float RGB in [0, 1], H and W multiples of 32.
    Output: :class:`NetOutput` (heatmap logits (B, 5, H/4, W/4), tags (B, 4, H/4, W/4), offsets)."""

    def __init__(self, backbone: dict, head: dict) -> None:
        super().__init__()
        self.backbone = build_backbone(**backbone)
        channels = int(head.get("channels", 256))
        num_deconv = int(head.get("num_deconv", 3))
        self.shared = bool(head.get("shared", False))
        self.neck = str(head.get("neck", "none"))
        if self.neck not in NECKS:
            raise ValueError(f"head.neck {self.neck!r}: expected one of {NECKS}")
        self.has_offsets = bool(head.get("offsets", False))
        cin = self.backbone.out_channels
        if self.neck == "fpn":
            self.fpn = FPNNeck(tuple(self.backbone.feature_channels), channels)
            self.heatmap_head = _output_head(channels, NUM_HEATMAPS)
            self.tag_head = _output_head(channels, NUM_CORNERS)
            if self.has_offsets:
                self.offset_head = _output_head(channels, NUM_OFFSETS)
            final = self.heatmap_head[-1]
        elif self.shared:
            self.trunk = make_trunk(cin, channels, num_deconv)
            self.heatmap_head = nn.Conv2d(channels, NUM_HEATMAPS, 1)
            self.tag_head = nn.Conv2d(channels, NUM_CORNERS, 1)
            if self.has_offsets:
                self.offset_head = nn.Conv2d(channels, NUM_OFFSETS, 1)
            final = self.heatmap_head
        else:
            self.heatmap_head = nn.Sequential(make_trunk(cin, channels, num_deconv), nn.Conv2d(channels, NUM_HEATMAPS, 1))
            self.tag_head = nn.Sequential(make_trunk(cin, channels, num_deconv), nn.Conv2d(channels, NUM_CORNERS, 1))
            if self.has_offsets:
                self.offset_head = nn.Sequential(make_trunk(cin, channels, num_deconv), nn.Conv2d(channels, NUM_OFFSETS, 1))
            final = self.heatmap_head[-1]
        nn.init.constant_(final.bias, -2.19)  # prior probability 0.1 (CornerNet), stable early training
        self.register_buffer("mean", torch.tensor(self.backbone.mean).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(self.backbone.std).view(1, 3, 1, 1), persistent=False)

    def forward(self, x: torch.Tensor) -> NetOutput:
        x = (x - self.mean) / self.std
        if self.neck == "fpn":
            feat = self.fpn(self.backbone.features(x))
        else:
            feat = self.backbone(x)
            if self.shared:
                feat = self.trunk(feat)
        offsets = self.offset_head(feat) if self.has_offsets else None
        return NetOutput(self.heatmap_head(feat), self.tag_head(feat), offsets)


def predict_maps(net: WindowNet, x: torch.Tensor, flip_tta: bool = False) -> NetOutput:
    """The network on a prepared batch: heatmap probabilities, tags and offsets in float32,
    merged with the pass on the horizontally flipped batch if ``flip_tta`` (by the codec's numpy
    merge, the one every inference backend uses; tensors on ``x``'s device come back)."""
    out = net(x)
    hm, tg = torch.sigmoid(out.heatmaps.float()), out.tags.float()
    off = None if out.offsets is None else out.offsets.float()
    if flip_tta:
        out_f = net(x.flip(-1))
        back = lambda a: torch.from_numpy(np.ascontiguousarray(a)).to(x.device)  # noqa: E731
        m_hm, m_tg = flip_merge(hm, tg, torch.sigmoid(out_f.heatmaps.float()), out_f.tags.float())
        hm, tg = back(m_hm), back(m_tg)
        if off is not None:
            off = back(flip_merge_offsets(off, out_f.offsets.float()))
    return NetOutput(hm, tg, off)
