"""The window network: backbone (stride 32) + heatmap and tag heads (stride 4).

Li et al. 2020 (``model=paper``): two separate heads, each three [ConvTranspose 4x4 stride 2,
256 channels, BN, ReLU] stages then a 1x1 conv, 5 heatmap and 4 tag channels. Lighter variants:
fewer head channels, one deconv trunk shared by both outputs, and stages where a bilinear x2
upsampling + depthwise-separable 3x3 conv replaces the (heavy) transposed conv.
"""
from __future__ import annotations

import torch
from torch import nn

from src.models.backbones import build_backbone
from src.models.codec import NUM_CORNERS, NUM_HEATMAPS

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


class WindowNet(nn.Module):
    """Input (B, 3, H, W) float RGB in [0, 1], H and W multiples of 32.
    Output: heatmap logits (B, 5, H/4, W/4) and tags (B, 4, H/4, W/4)."""

    def __init__(self, backbone: dict, head: dict) -> None:
        super().__init__()
        self.backbone = build_backbone(**backbone)
        channels = int(head.get("channels", 256))
        num_deconv = int(head.get("num_deconv", 3))
        self.shared = bool(head.get("shared", False))
        cin = self.backbone.out_channels
        if self.shared:
            self.trunk = make_trunk(cin, channels, num_deconv)
            self.heatmap_head = nn.Conv2d(channels, NUM_HEATMAPS, 1)
            self.tag_head = nn.Conv2d(channels, NUM_CORNERS, 1)
        else:
            self.heatmap_head = nn.Sequential(make_trunk(cin, channels, num_deconv), nn.Conv2d(channels, NUM_HEATMAPS, 1))
            self.tag_head = nn.Sequential(make_trunk(cin, channels, num_deconv), nn.Conv2d(channels, NUM_CORNERS, 1))
        final = self.heatmap_head if self.shared else self.heatmap_head[-1]
        nn.init.constant_(final.bias, -2.19)  # prior probability 0.1 (CornerNet), stable early training
        self.register_buffer("mean", torch.tensor(self.backbone.mean).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(self.backbone.std).view(1, 3, 1, 1), persistent=False)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        feat = self.backbone((x - self.mean) / self.std)
        if self.shared:
            feat = self.trunk(feat)
        return self.heatmap_head(feat), self.tag_head(feat)


def count_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())
