"""Inference backends: onnxruntime (and openvino when installed) give torch's windows, with the
shipped model and with a tiny random network exported here; the .onnx is found, exported when
missing and refused when it comes from other weights; unknown backends are named; predicting
with onnxruntime never imports torch."""
from __future__ import annotations

import json
import logging
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from windowcount.config import CHECKPOINT_DIR
from windowcount.geometry import box_iou
from windowcount.models import onnx_file
from windowcount.models.detector import WindowDetector
from windowcount.models.network import WindowNet
from windowcount.provenance import file_sha256
from windowcount.structures import Detections

TINY = {"name": "tiny", "backbone": {"name": "shufflenet_v2", "width": 0.5, "weights": None},
        "head": {"channels": 16, "neck": "fpn", "offsets": True},
        "codec": {"input_long_side": 128, "decoder": "center", "score_threshold": 0.3}, "channels_last": True}
ONNX_BACKENDS = ["onnxruntime", pytest.param("openvino", marks=pytest.mark.skipif(
    __import__("importlib").util.find_spec("openvino") is None, reason="openvino not installed"))]


def write_tiny(folder: Path, seed: int = 0) -> Path:
    """A random tiny network as NAME.safetensors (float16, as shipped) + NAME.yaml; BatchNorm
    statistics randomised so that their folding matters."""
    torch.manual_seed(seed)
    net = WindowNet(TINY["backbone"], TINY["head"])
    for m in net.modules():
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.uniform_(-0.2, 0.2)
            m.running_var.uniform_(0.5, 1.5)
    net.eval()
    with torch.no_grad():
        # logits of spread 1.5 around 0 on the test images (not the training prior's flat 0.1): a
        # random network's maps are otherwise nearly flat, with near-equal neighbours whose order
        # float noise may swap
        x = torch.from_numpy(np.stack([im[:64, :64] for im in tiny_images()])).permute(0, 3, 1, 2).float() / 255
        logit = net(x).heatmaps
        final = net.heatmap_head[-1]
        scale = 1.5 / logit.std(dim=(0, 2, 3)).clamp_min(1e-6)
        final.weight.mul_(scale.view(-1, 1, 1, 1))
        final.bias.copy_((final.bias - logit.mean(dim=(0, 2, 3))) * scale)
    from safetensors.torch import save_file

    path = folder / "tiny.safetensors"
    save_file({k: (v.half() if v.is_floating_point() else v).contiguous() for k, v in net.state_dict().items()}, str(path))
    path.with_suffix(".yaml").write_text(yaml.safe_dump(TINY, sort_keys=False))
    return path


class _Records(logging.Handler):
    def __init__(self) -> None:
        super().__init__()
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.messages.append(record.getMessage())


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> dict:
    """The tiny model, its .onnx exported by the first onnxruntime load (the missing-.onnx path)."""
    path = write_tiny(tmp_path_factory.mktemp("tiny"))
    rec = _Records()
    logger = logging.getLogger(onnx_file.__name__)
    logger.addHandler(rec)
    try:
        ort = WindowDetector.from_checkpoint(path, backend="onnxruntime", threads=1)
    finally:
        logger.removeHandler(rec)
    return {"path": path, "ort": ort, "torch": WindowDetector.from_checkpoint(path), "log": rec.messages}


def tiny_images() -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    a = rng.integers(0, 256, (90, 120, 3), dtype=np.uint8)
    b = np.repeat(np.repeat(rng.integers(0, 256, (25, 15, 3), dtype=np.uint8), 8, 0), 8, 1)  # 200 x 120, blocks
    return [a, b]


def assert_agree(ref: list[Detections], got: list[Detections], threshold: float) -> None:
    """Same windows: each matched (IoU > 0.98, score within 1e-3), counts equal but for windows
    scoring within 1e-3 of the threshold."""
    for a, b in zip(ref, got):
        near = lambda d: int(np.sum(np.abs(d.scores - threshold) < 1e-3))  # noqa: E731
        assert abs(len(a) - len(b)) <= max(near(a), near(b)), (len(a), len(b))
        if len(a) == 0 or len(b) == 0:
            continue
        iou = box_iou(a.boxes, b.boxes)
        j = iou.argmax(1)
        sure = np.abs(a.scores - threshold) >= 1e-3
        assert iou.max(1)[sure].min() > 0.98
        np.testing.assert_allclose(a.scores[sure], b.scores[j][sure], atol=1e-3)


def test_a_missing_onnx_is_exported_once_beside_the_model(tiny):
    onnx_path = tiny["path"].with_suffix(".onnx")
    assert tiny["ort"].backend.path == onnx_path and onnx_path.is_file()
    assert any("exporting it once" in m and "needs torch and onnx" in m for m in tiny["log"]), tiny["log"]
    meta = onnx_file.read_metadata(onnx_path)
    assert meta[onnx_file.SOURCE_SHA_KEY] == file_sha256(tiny["path"])
    mtime = onnx_path.stat().st_mtime_ns
    assert onnx_file.onnx_for_checkpoint(tiny["path"]) == onnx_path and onnx_path.stat().st_mtime_ns == mtime  # not again


def test_a_read_only_folder_exports_to_the_cache(tmp_path, monkeypatch):
    model = write_tiny(tmp_path)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.setattr(onnx_file, "_writable_dir", lambda d: False)
    calls = []
    monkeypatch.setattr(onnx_file, "export_onnx", lambda src, out, **kw: calls.append(Path(out)) or Path(out))
    out = onnx_file.onnx_for_checkpoint(model)
    assert calls == [out] and out.parent == tmp_path / "cache" / "windowcount" / "onnx"
    assert out.name == f"tiny-{file_sha256(model)[:16]}.onnx"


@pytest.mark.parametrize("flip_tta", [False, True])
def test_tiny_network_maps_agree(tiny, flip_tta):
    """The graph itself: the maps of the torch network to float precision, for a batch of two
    image sizes at two input sizes (dynamic height and width), with and without flip TTA. (A
    random network's windows are a poor check: its flat maps hold near-equal neighbours, whose
    order float noise swaps; the shipped model's windows are compared below.)"""
    for side in (128, 224):
        batch, _ = tiny["torch"]._letterboxed(tiny_images(), side, None)
        ref, got = tiny["torch"]._maps(batch, flip_tta), tiny["ort"]._maps(batch, flip_tta)
        assert ref[0].std() > 0.1  # not flat
        for r, g in zip(ref, got):
            assert r.shape == g.shape
            np.testing.assert_allclose(g, r, atol=1e-5, rtol=1e-5)


SHIPPED = CHECKPOINT_DIR / "window_detector.safetensors"


@pytest.fixture(scope="module")
def cmp_images(shared_data) -> list[np.ndarray]:
    from windowcount.datasets.cmp import CmpFacade

    ds = CmpFacade(str(shared_data / "cmp_facade"), split="val")
    imgs = [ds[i].image for i in range(2)]
    assert imgs[0].shape != imgs[1].shape  # a batch of two sizes
    return imgs


@pytest.fixture(scope="module")
def shipped_torch() -> WindowDetector:
    return WindowDetector.from_checkpoint(SHIPPED)


@pytest.fixture(scope="module", params=ONNX_BACKENDS)
def shipped_onnx(request) -> WindowDetector:
    return WindowDetector.from_checkpoint(SHIPPED, backend=request.param, threads=2)


@pytest.mark.parametrize("images,kwargs", [
    (2, {"long_side": 384}),  # a batch of two sizes
    (1, {"window_px": 20}),  # the adaptive size (as evaluate.py, a smaller target: a faster test)
    (1, {"long_side": 384, "flip_tta": True}),
    (1, {"long_side": 320, "tiles": {"tile_scale": 2.0}}),
])
def test_shipped_model_windows_agree_on_real_images(shipped_torch, shipped_onnx, cmp_images, images, kwargs):
    imgs = cmp_images[:images]
    ref = shipped_torch.predict_batch(imgs, score_threshold=0.05, **kwargs)
    got = shipped_onnx.predict_batch(imgs, score_threshold=0.05, **kwargs)
    assert sum(map(len, ref)) > 20
    assert_agree(ref, got, 0.05)


def test_the_shipped_onnx_belongs_to_the_shipped_weights():
    meta = onnx_file.read_metadata(CHECKPOINT_DIR / "window_detector.onnx")
    assert meta[onnx_file.SOURCE_SHA_KEY] == file_sha256(CHECKPOINT_DIR / "window_detector.safetensors")
    assert meta[onnx_file.FORMAT_KEY] == onnx_file.FORMAT


@pytest.mark.parametrize("backend", ONNX_BACKENDS)
def test_an_onnx_of_other_weights_is_refused(tiny, tmp_path, backend):
    model = write_tiny(tmp_path, seed=1)  # other weights ...
    shutil.copy(tiny["path"].with_suffix(".onnx"), model.with_suffix(".onnx"))  # ... beside the first model's graph
    with pytest.raises(ValueError) as e:
        WindowDetector.from_checkpoint(model, backend=backend)
    msg = str(e.value)
    assert str(model) in msg and str(model.with_suffix(".onnx")) in msg and "format=onnx" in msg and "windowcount export" in msg


def test_unknown_backend_is_named(tiny):
    with pytest.raises(ValueError, match=r"detector.backend: unknown backend 'tensorrt'; expected one of torch\|onnxruntime\|openvino"):
        WindowDetector.from_checkpoint(tiny["path"], backend="tensorrt")


def test_openvino_missing_says_how_to_install(tiny, monkeypatch):
    monkeypatch.setitem(sys.modules, "openvino", None)  # as if not installed
    with pytest.raises(ImportError, match=r"pip install openvino==2026\.5\.0"):
        WindowDetector.from_checkpoint(tiny["path"], backend="openvino")


def test_the_task_backend_reaches_the_factory(tiny):
    from omegaconf import OmegaConf

    from windowcount.pipelines.detector_loading import detector_factory

    node = {"_target_": "windowcount.models.detector.WindowDetector.from_checkpoint", "_partial_": True}
    det = detector_factory(OmegaConf.create({"backend": "onnxruntime", "threads": 1, "detector": node}))(str(tiny["path"]))
    assert det.backend.name == "onnxruntime"
    with pytest.raises(ValueError, match="detector.backend"):
        detector_factory(OmegaConf.create({"backend": "magic", "detector": node}))(str(tiny["path"]))
    # a factory without a backend parameter is called as it is
    fake = {"_target_": "os.path.basename", "_partial_": True}
    assert detector_factory(OmegaConf.create({"backend": "onnxruntime", "detector": fake}))("a/b.safetensors") == "b.safetensors"


def test_onnxruntime_prediction_never_imports_torch():
    code = (
        "import sys, numpy as np\n"
        "from windowcount.config import CHECKPOINT_DIR\n"
        "from windowcount.models.detector import WindowDetector\n"
        "d = WindowDetector.from_checkpoint(CHECKPOINT_DIR / 'window_detector.safetensors', backend='onnxruntime', threads=1)\n"
        "img = np.zeros((120, 160, 3), np.uint8); img[30:60, 40:70] = 255\n"
        "d.predict(img, window_px=40)\n"
        "print(__import__('json').dumps(sorted(m for m in sys.modules if m == 'torch' or m.startswith('torch.'))))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert json.loads(r.stdout.strip().splitlines()[-1]) == []
