"""OmegaConf resolvers shared by every entry point and by tests that compose configs."""
from __future__ import annotations

import os
from pathlib import Path

from omegaconf import OmegaConf

PROJECT_ROOT = Path(__file__).resolve().parents[1]
CONFIG_DIR = PROJECT_ROOT / "conf"


def default_data_dir() -> str:
    """``../shared/data`` beside the repo when it exists, else ``<repo>/data``."""
    env = os.environ.get("FACADE_DATA_DIR")
    if env:
        return env
    shared = PROJECT_ROOT.parent / "shared" / "data"
    return str(shared if shared.is_dir() else PROJECT_ROOT / "data")


def register_resolvers() -> None:
    """Idempotent: safe to call from every entry point."""
    if not OmegaConf.has_resolver("project_root"):
        OmegaConf.register_new_resolver("project_root", lambda: str(PROJECT_ROOT))
    if not OmegaConf.has_resolver("default_data_dir"):
        OmegaConf.register_new_resolver("default_data_dir", default_data_dir)
