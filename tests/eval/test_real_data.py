"""The metrics on real CMP annotations (skipped without ../shared/data)."""
import numpy as np
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate

from windowcount.config import CONFIG_DIR
from windowcount.pipelines.eval_run import compute_metrics, run_evaluation
from windowcount.structures import Detections


def test_cmp_jittered_ground_truth(shared_data):
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose(config_name="evaluate", overrides=[f"data.root={shared_data}/cmp_facade"])
    ds = instantiate(cfg.data)
    n = min(6, len(ds))
    rng = np.random.default_rng(0)
    state = {"i": 0}

    def jittered_oracle(image):
        # Ground truth of the current image, 20% dropped, corners moved by ~1 px, plus one FP.
        s = ds.annotations(state["i"])
        state["i"] += 1
        h, w = image.shape[:2]
        keep = rng.random(len(s)) >= 0.2
        q = s.quads[keep] + rng.normal(0, 1.0, (int(keep.sum()), 4, 2))
        fp = np.array([[[0, 0], [5, 0], [5, 5], [0, 5]]], np.float32) + [w / 2, h - 6]
        q = np.concatenate([q, fp]).astype(np.float32)
        return Detections(q, rng.uniform(0.5, 1.0, len(q)), "model")

    res = run_evaluation({"oracle": jittered_oracle}, None, ds, limit=n, progress=False)
    m = compute_metrics(res)["oracle"]
    d = m.detail["model"]
    assert d["n_gt"] == sum(int((~ds.annotations(i).ignore).sum()) for i in range(n)) > 0
    # Small windows can fall under IoU 0.5 after 1 px jitter, so recall is close to, not exactly, 0.8.
    assert 0.7 < m.all["recall"] <= 0.85
    assert m.all["accuracy_model"] == m.all["recall"]  # every score is above 0.5
    # Quad IoU of jittered axis-aligned quads vs pycocotools on their boxes: close, not equal.
    assert abs(m.all["ap"] - m.all["ap50_coco"]) < 0.05
    assert len(m.per_building) == n  # CMP: one facade per image
