"""What the counting tests share: composing conf/count.yaml and writing one small synthetic flight."""
from __future__ import annotations

from pathlib import Path

from hydra import compose, initialize_config_dir

from windowcount.config import CONFIG_DIR


def count_cfg(**over):
    """conf/count.yaml with ``key=value`` overrides (progress bars off)."""
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        return compose("count", overrides=[f"{k}={v}" for k, v in over.items()] + ["progress=false"])


def write_small_flight(root: Path, seed_words=(5, 0), flight_id: str = "flight_0000") -> Path:
    """A small rendered flight (``small_config``) written to ``root/flight_id``."""
    from windowcount.synthetic.generator import build_facade, make_flight, small_config, write_flight

    gen = small_config()
    facade, rng = build_facade(gen, seed_words, flight_id)
    fl, _ = make_flight(facade, gen.flight, rng, gen.render, flight_id=flight_id)
    return write_flight(fl, root / flight_id)
