"""Where things live, and the OmegaConf resolvers every entry point and config-composing test uses.

Two ways to run: from a checkout (``pip install -e .``: configs in ``<repo>/conf``, data beside
the repo in ``../shared/data``, caches in the repo as before) or installed from a
wheel (configs and the shipped model files inside the package; data and caches in the
user's folders, outputs in the working folder's run folders; nothing written to site-packages).
"""
from __future__ import annotations

import os
from importlib import resources
from pathlib import Path
from typing import Sequence

from omegaconf import OmegaConf

PACKAGE_DIR = Path(__file__).resolve().parent


def _source_root() -> Path | None:
    """The checkout's root when the package is imported from one (src/ beside pyproject.toml)."""
    root = PACKAGE_DIR.parent
    return root if PACKAGE_DIR.name == "src" and (root / "pyproject.toml").is_file() and (root / "conf").is_dir() else None


PROJECT_ROOT: Path | None = _source_root()
CONFIG_DIR = Path(str(resources.files("windowcount.conf")))
CHECKPOINT_DIR = Path(str(resources.files("windowcount.checkpoints")))  # the shipped model files (read only)


def _user_dir(env: str, fallback: str) -> Path:
    base = os.environ.get(env)
    return (Path(base) if base else Path.home() / fallback) / "windowcount"


def default_data_dir() -> str:
    """Env ``FACADE_DATA_DIR``; in a checkout ``../shared/data`` beside it (else ``<repo>/data``);
    installed ``$XDG_DATA_HOME/windowcount/data`` (``~/.local/share/...``)."""
    env = os.environ.get("FACADE_DATA_DIR")
    if env:
        return env
    if PROJECT_ROOT is not None:
        shared = PROJECT_ROOT.parent / "shared" / "data"
        return str(shared if shared.is_dir() else PROJECT_ROOT / "data")
    return str(_user_dir("XDG_DATA_HOME", ".local/share") / "data")


def default_cache_dir() -> str:
    """``<repo>/data_cache`` in a checkout; installed ``$XDG_CACHE_HOME/windowcount`` (``~/.cache/...``)."""
    return str(PROJECT_ROOT / "data_cache" if PROJECT_ROOT is not None else _user_dir("XDG_CACHE_HOME", ".cache"))


def default_root_dir() -> str:
    """The checkout's root; installed, the working folder (outputs and demo files go there)."""
    return str(PROJECT_ROOT if PROJECT_ROOT is not None else Path.cwd())


def register_resolvers() -> None:
    """Idempotent: safe to call from every entry point."""
    for name, fn in (("project_root", default_root_dir), ("default_data_dir", default_data_dir),
                     ("default_cache_dir", default_cache_dir),
                     ("shipped_checkpoint_dir", lambda: str(CHECKPOINT_DIR)), ("run_dir", run_dir)):
        if not OmegaConf.has_resolver(name):
            OmegaConf.register_new_resolver(name, fn)


def run_dir(task_overrides: Sequence[str] | None, default: str) -> str:
    """Hydra's run folder: the ``output_dir=`` the user gave, so nothing else (no ``outputs/``) is
    created beside it; else ``default`` (``outputs/<task>/<date>_<time>``)."""
    for o in task_overrides or ():
        key, sep, value = str(o).lstrip("+").partition("=")
        if sep and key == "output_dir" and value not in ("", "null"):
            return value.strip("'\"")
    return default
