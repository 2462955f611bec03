"""Training images/s and inference ms/image of each model config on this machine.

    python -m benchmarks.bench_model [--models paper shufflenet_small ...] [--threads 2] [--out FILE.json]

Training: Adam steps on batch ``--batch`` of ``--size`` x ``--size`` images with the real loss
(random targets with 30 windows per image), fp32 and bf16-mixed autocast, channels_last as the
model config says. Inference: ``WindowDetector.predict`` on a 960x720 frame at the model's
input long side (resize + network + decoding), batch 1. Decoding alone: ideal maps of 30
windows. Timings are medians over ``--steps`` after one warm-up. CPU load from other processes
changes the numbers: run on an idle machine. Also the FLOPs of a training step per image (torch's
flop counter) and the GFLOP/s achieved, beside the CPU's vector flags: the peak they allow bounds
the training speed (2 AVX2 cores at 2.45 GHz: 2 x 2 FMA x 8 fp32 x 2 FLOP x 2.45 GHz = 157 GFLOP/s).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from typing import Callable

os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402
from hydra import compose, initialize_config_dir  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

import windowcount  # noqa: E402,F401
from windowcount.atomic_io import atomic_write_text  # noqa: E402
from windowcount.config import CONFIG_DIR  # noqa: E402
from windowcount.codec.window_codec import CodecConfig, decode, encode  # noqa: E402
from windowcount.codec.letterbox import make_letterbox  # noqa: E402
from windowcount.models.detector import WindowDetector  # noqa: E402
from windowcount.models.lit_module import WindowDetectorModule  # noqa: E402
from windowcount.structures import boxes_to_quads  # noqa: E402

from benchmarks.machine import cpu_flags, cpu_model  # noqa: E402


def model_config(name: str) -> dict:
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("train", overrides=[f"model={name}", "output_dir=/tmp"])
    m = OmegaConf.to_container(cfg.model, resolve=True)
    m.pop("_target_", None)
    m.pop("_convert_", None)
    return m


def windows(n: int, h: int, w: int) -> np.ndarray:
    cols = int(np.ceil(np.sqrt(n * w / h)))
    rows = int(np.ceil(n / cols))
    k = np.arange(n)
    cw, ch = w / cols, h / rows
    x1, y1 = (k % cols) * cw + 0.2 * cw, (k // cols) * ch + 0.2 * ch
    return boxes_to_quads(np.stack([x1, y1, x1 + 0.6 * cw, y1 + 0.6 * ch], 1))


def _median_time(fn, steps: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(steps):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def _training_step(cfg: dict, batch: int, size: int, bf16: bool) -> Callable[[], None]:
    """One Adam step of the model on a batch of random images with 30 windows each (a closure)."""
    module = WindowDetectorModule(**cfg)
    module.train()
    opt = torch.optim.Adam(module.parameters(), lr=1e-3)
    codec = CodecConfig.from_dict(cfg["codec"])
    t = encode(windows(30, size, size), size // 4, size // 4, codec)
    b = {
        "image": torch.randint(0, 256, (batch, 3, size, size), dtype=torch.uint8),
        **{k: torch.from_numpy(v)[None].repeat(batch, *([1] * v.ndim)) for k, v in t.items()},
    }

    def step() -> None:
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            out = module(b["image"])
            loss = module.criterion(out.heatmaps, out.tags, b, out.offsets)["loss"]
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    return step


def bench_training(cfg: dict, batch: int, size: int, steps: int, bf16: bool) -> float:
    return batch / _median_time(_training_step(cfg, batch, size, bf16), steps)


def training_gflop(cfg: dict, batch: int, size: int) -> float:
    """GFLOP per image of one training step: 3 x the forward pass's (the backward costs about twice
    the forward) as torch's flop counter counts them (convolutions and matrix products, 2 FLOP per
    multiply-add; its count of the backward itself is too high for grouped convolutions): what a
    CPU's peak bounds."""
    from torch.utils.flop_counter import FlopCounterMode

    module = WindowDetectorModule(**cfg)
    module.train()
    with FlopCounterMode(display=False) as counter, torch.no_grad():
        module(torch.randint(0, 256, (batch, 3, size, size), dtype=torch.uint8))
    return 3 * counter.get_total_flops() / batch / 1e9


def bench_inference(cfg: dict, steps: int, bf16: bool) -> float:
    det = WindowDetector.from_config({**cfg, "backbone": {**cfg["backbone"], "weights": None}})
    img = np.random.default_rng(0).integers(0, 256, (720, 960, 3), dtype=np.uint8)

    def run() -> None:
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            det.predict(img)

    return 1000 * _median_time(run, steps)


def bench_decode(n: int, steps: int) -> float:
    codec = CodecConfig()
    lb = make_letterbox(720, 960, codec.input_long_side)
    q = lb.to_input(windows(n, 720, 960))
    t = encode(q, lb.pad_h // 4, lb.pad_w // 4, codec)
    hm = torch.from_numpy(t["heatmaps"])[None]
    tags = np.zeros((4, hm.shape[2] * hm.shape[3]), np.float32)
    for c in range(4):
        tags[c, t["tag_index"][:n, c]] = np.arange(n) * 12.0
    tg = torch.from_numpy(tags.reshape(1, 4, hm.shape[2], hm.shape[3]))
    return 1000 * _median_time(lambda: decode(hm, tg, [lb], codec), steps)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--models", nargs="+", default=sorted(f.stem for f in (CONFIG_DIR / "model").glob("*.yaml")))
    p.add_argument("--batch", type=int, default=8)
    p.add_argument("--size", type=int, default=384)
    p.add_argument("--steps", type=int, default=5)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--precisions", nargs="+", choices=["fp32", "bf16"], default=["fp32", "bf16"],
                   help="fp32 only on a CPU without bf16 instructions (bf16 is emulated there, far slower)")
    p.add_argument("--out", default=None, help="also write the results as JSON here")
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    res = {
        "machine": {"cpu": cpu_model(), "cores": os.cpu_count(), "threads": a.threads, "torch": torch.__version__,
                    "cpu_flags": cpu_flags(),
                    "loadavg_at_start": os.getloadavg()[0]},
        "decode_ms": {str(n): round(bench_decode(n, 20), 2) for n in (10, 30, 60)},
        "models": {},
    }
    print(json.dumps(res["decode_ms"]), flush=True)
    for name in a.models:
        cfg = model_config(name)
        r = {"params_M": round(sum(p.numel() for p in WindowDetectorModule(**cfg).parameters()) / 1e6, 3)}
        r["train_gflop_per_img"] = round(training_gflop(cfg, a.batch, a.size), 1)
        for tag in a.precisions:
            bf16 = tag == "bf16"
            r[f"train_img_s_{tag}"] = round(bench_training(cfg, a.batch, a.size, a.steps, bf16), 2)
            r[f"train_gflop_s_{tag}"] = round(r[f"train_img_s_{tag}"] * r["train_gflop_per_img"], 1)  # achieved
            r[f"infer_ms_{tag}"] = round(bench_inference(cfg, a.steps * 2, bf16), 1)
        res["models"][name] = r
        print(name, json.dumps(r), flush=True)
    res["machine"]["loadavg_at_end"] = os.getloadavg()[0]
    if a.out:
        atomic_write_text(a.out, json.dumps(res, indent=2))
    print(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
