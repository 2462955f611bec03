"""Network shapes, the paper model's size, and backbone weight loading."""
from __future__ import annotations

import numpy as np
import pytest
import torch
from torchvision.models import shufflenet_v2_x0_5

from windowcount.models.backbones import EfficientNetLite0Backbone, ShuffleNetV2Backbone, lite0_weights_path
from windowcount.models.network import WindowNet



def count_parameters(module) -> int:
    return sum(p.numel() for p in module.parameters())

def test_paper_network_matches_li_et_al() -> None:
    net = WindowNet({"name": "shufflenet_v2", "width": 1.0}, {"channels": 256, "num_deconv": 3, "shared": False})
    total = count_parameters(net)
    heads = count_parameters(net.heatmap_head) + count_parameters(net.tag_head)
    assert 13.7e6 < total < 13.9e6  # "about 13.8 M parameters"
    assert 0.90 < heads / total < 0.92  # "91% of them in the heads"
    deconvs = [m for m in net.heatmap_head.modules() if isinstance(m, torch.nn.ConvTranspose2d)]
    assert len(deconvs) == 3 and all(m.kernel_size == (4, 4) and m.stride == (2, 2) and m.out_channels == 256 for m in deconvs)
    hm, tg, off = net(torch.rand(1, 3, 384, 256))
    assert off is None
    assert hm.shape == (1, 5, 96, 64) and tg.shape == (1, 4, 96, 64)


@pytest.mark.parametrize(
    "width,head",
    [
        (0.5, {"channels": 64, "num_deconv": 1, "shared": True}),
        (1.5, {"channels": 32, "num_deconv": 0, "shared": False}),
        (2.0, {"channels": 32, "num_deconv": 2, "shared": True}),
    ],
)
def test_light_variants_keep_stride_4(width: float, head: dict) -> None:
    net = WindowNet({"name": "shufflenet_v2", "width": width}, head).eval()
    hm, tg, _ = net(torch.rand(2, 3, 128, 192))
    assert hm.shape == (2, 5, 32, 48) and tg.shape == (2, 4, 32, 48)
    assert count_parameters(net) < 13.8e6 / 2


def test_backbone_loads_a_torchvision_state_dict(tmp_path) -> None:
    ref = shufflenet_v2_x0_5(weights=None)
    torch.nn.init.constant_(ref.conv1[0].weight, 0.123)
    path = tmp_path / "shufflenet_x0_5.pth"
    torch.save(ref.state_dict(), path)
    bb = ShuffleNetV2Backbone(0.5, str(path))
    assert torch.allclose(bb.conv1[0].weight, torch.full_like(bb.conv1[0].weight, 0.123))
    with pytest.raises(ValueError, match="not a torchvision ShuffleNetV2 x1.0"):
        ShuffleNetV2Backbone(1.0, str(path))  # wrong width: shapes differ
    with pytest.raises(FileNotFoundError):
        ShuffleNetV2Backbone(0.5, str(tmp_path / "missing.pth"))


def test_efficientnet_lite0_imagenet_weights_load_strictly() -> None:
    bb = EfficientNetLite0Backbone("imagenet")  # strict=True inside
    sd = torch.load(lite0_weights_path(), map_location="cpu", weights_only=True)
    assert torch.equal(bb._blocks[3]._depthwise_conv.weight, sd["_blocks.3._depthwise_conv.weight"])
    assert bb(torch.rand(1, 3, 64, 96)).shape == (1, 1280, 2, 3)
    assert not hasattr(bb, "_fc")


def test_unknown_backbone_and_width_rejected() -> None:
    with pytest.raises(ValueError, match="width"):
        ShuffleNetV2Backbone(0.75)
    with pytest.raises(ValueError, match="backbone"):
        WindowNet({"name": "resnet"}, {})


def test_efficientnet_lite0_recognises_a_facade_as_a_building(shared_data) -> None:
    """The definition and the (x - 127) / 128 input scaling match the published weights: the
    ImageNet classifier calls a CMP facade a building class."""
    import cv2
    from torchvision.models import ResNet18_Weights

    cats = ResNet18_Weights.IMAGENET1K_V1.meta["categories"]
    sd = torch.load(lite0_weights_path(), map_location="cpu", weights_only=True)
    bb = EfficientNetLite0Backbone("imagenet").eval()
    fc = torch.nn.Linear(1280, 1000)
    fc.load_state_dict({"weight": sd["_fc.weight"], "bias": sd["_fc.bias"]})
    img = cv2.imread(str(shared_data / "cmp_facade" / "base" / "cmp_b0004.jpg"))[..., ::-1]
    x = torch.from_numpy(cv2.resize(img, (224, 224)).astype("float32") / 255).permute(2, 0, 1)[None]
    mean, std = torch.tensor(bb.mean).view(1, 3, 1, 1), torch.tensor(bb.std).view(1, 3, 1, 1)
    with torch.no_grad():
        top = fc(bb((x - mean) / std).mean((2, 3)))[0].topk(3).indices
    assert {cats[i] for i in top} & {"palace", "library", "prison", "castle", "monastery", "church"}


@pytest.mark.parametrize("backbone", [{"name": "shufflenet_v2", "width": 0.5}, {"name": "efficientnet_lite0", "weights": None}])
def test_fpn_neck_and_offset_head_keep_stride_4(backbone: dict) -> None:
    net = WindowNet(backbone, {"channels": 32, "neck": "fpn", "offsets": True}).eval()
    feats = net.backbone.features(torch.rand(1, 3, 128, 192))
    assert [f.shape[-1] for f in feats] == [48, 24, 12, 6]  # strides 4, 8, 16, 32
    assert tuple(f.shape[1] for f in feats) == tuple(net.backbone.feature_channels)
    hm, tg, off = net(torch.rand(2, 3, 128, 192))
    assert hm.shape == (2, 5, 32, 48) and tg.shape == (2, 4, 32, 48) and off.shape == (2, 8, 32, 48)
    with pytest.raises(ValueError, match="neck"):
        WindowNet(backbone, {"channels": 32, "neck": "bifpn"})


def test_offset_head_trains_with_every_neck() -> None:
    """The offset loss reaches the offset head (gradients flow), with and without the FPN."""
    from windowcount.codec.window_codec import CodecConfig, encode
    from windowcount.models.losses import WindowLoss
    from windowcount.structures import boxes_to_quads

    t = encode(boxes_to_quads(np.array([[20, 20, 60, 70], [80, 30, 120, 90]], np.float32)), 32, 32, CodecConfig())
    batch = {k: torch.from_numpy(v)[None] for k, v in t.items()}
    for head in ({"channels": 16, "neck": "fpn", "offsets": True}, {"channels": 16, "num_deconv": 1, "shared": True, "offsets": True}):
        net = WindowNet({"name": "shufflenet_v2", "width": 0.5}, head)
        out = net(torch.rand(1, 3, 128, 128))
        losses = WindowLoss(heatmap="focal")(out.heatmaps, out.tags, batch, out.offsets)
        assert losses["offset"] > 0
        losses["loss"].backward()
        assert net.offset_head[-1].weight.grad.abs().sum() > 0 if isinstance(net.offset_head, torch.nn.Sequential) else net.offset_head.weight.grad.abs().sum() > 0
