"""Shared fixtures. Real data lives in ../shared/data; tests that need it skip when absent."""
from __future__ import annotations

import os
from pathlib import Path

import pytest
import torch

from windowcount.config import CONFIG_DIR, default_data_dir

os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")
torch.set_num_threads(min(2, os.cpu_count() or 1))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """Root of the real data (../shared/data); skips the test when it is not there."""
    root = Path(default_data_dir())
    if not root.is_dir() or not any(root.iterdir()):
        pytest.skip(f"real data not found at {root}")
    return root


@pytest.fixture(scope="session")
def config_dir() -> Path:
    return CONFIG_DIR


@pytest.fixture
def one_thread():
    """One torch thread for a training test: on this shared 2-core VM other processes keep the
    cores busy, and 2 OpenMP threads then spin-wait each other (measured: a forward pass 50x
    slower than with 1 thread)."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)
