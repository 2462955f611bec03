"""Fixed, seeded train/val/test splits by file name.

Rule (used by every dataset that has no official split): rank the files by
``sha256(f"{seed}:{name}")`` and cut the ranking into consecutive parts of
``round(fraction * n)`` files (train first, then val, test takes the rest). The split depends
only on the set of names and the seed, not on the file system's listing order or the
machine, and each file is in exactly one part.
"""
from __future__ import annotations

import hashlib
from collections.abc import Sequence

SPLITS: tuple[str, ...] = ("train", "val", "test", "all")
DEFAULT_FRACTIONS: dict[str, float] = {"train": 0.7, "val": 0.1, "test": 0.2}
DEFAULT_SEED = 0


def check_split(split: str, where: str) -> str:
    if split not in SPLITS:
        raise ValueError(f"{where}: split must be one of {'|'.join(SPLITS)}, got {split!r}")
    return split


def _rank_key(name: str, seed: int) -> str:
    return hashlib.sha256(f"{seed}:{name}".encode("utf-8")).hexdigest()


def hash_split(
    names: Sequence[str],
    split: str,
    fractions: dict[str, float] | None = None,
    seed: int = DEFAULT_SEED,
) -> list[str]:
    """The names of ``split`` (sorted), for the seeded hash-ranking rule above.

    ``fractions`` maps train/val/test to shares that sum to 1 (test may be omitted: it takes
    the rest). ``split="all"`` returns every name.
    """
    check_split(split, "hash_split")
    names = sorted(set(names))
    if split == "all":
        return names
    fr = dict(DEFAULT_FRACTIONS if fractions is None else fractions)
    f_train, f_val = float(fr.get("train", 0.0)), float(fr.get("val", 0.0))
    f_test = float(fr.get("test", max(0.0, 1.0 - f_train - f_val)))
    if min(f_train, f_val, f_test) < 0 or abs(f_train + f_val + f_test - 1.0) > 1e-6:
        raise ValueError(f"split fractions must be >= 0 and sum to 1, got {fr}")
    ranked = sorted(names, key=lambda n: _rank_key(n, seed))
    n = len(ranked)
    n_train = int(round(f_train * n))
    n_val = min(int(round(f_val * n)), n - n_train)
    parts = {
        "train": ranked[:n_train],
        "val": ranked[n_train : n_train + n_val],
        "test": ranked[n_train + n_val :],
    }
    return sorted(parts[split])
