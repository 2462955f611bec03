"""Provenance of a result file: schema version, package version, model file and sha256, config.

Every JSON result (``count.json``, ``metrics.json``, ``predict.json``) carries one such
block under ``"provenance"`` so a number can be traced to the code, the model and the settings
that made it.
"""
from __future__ import annotations

import hashlib
from functools import lru_cache
from importlib import metadata
from pathlib import Path
from typing import Any, Mapping

SCHEMA_VERSION = 1  # bump when a result file's keys change meaning


def package_version() -> str:
    try:
        return metadata.version("windowcount")
    except metadata.PackageNotFoundError:  # imported from a checkout that was never installed
        return "0+unknown"


@lru_cache(maxsize=32)
def _sha256(path: str, size: int, mtime_ns: int) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def file_sha256(path: str | Path) -> str:
    """sha256 of a file (cached per path, size and modification time)."""
    p = Path(path)
    st = p.stat()
    return _sha256(str(p.resolve()), st.st_size, st.st_mtime_ns)


def file_record(path: str | Path | None) -> dict[str, Any] | None:
    """``{"file", "path", "sha256"}`` of a model or input file; None when no file was used."""
    if path is None:
        return None
    p = Path(path)
    return {"file": p.name, "path": str(p), "sha256": file_sha256(p) if p.is_file() else None}


def provenance(config: Any = None, models: dict[str, str | Path | None] | str | Path | None = None,
               inputs: Mapping[str, str | Path] | None = None) -> dict[str, Any]:
    """The block a result file records. ``config``: a DictConfig or mapping (resolved here);
    ``models``: one model path, or named paths (e.g. Table I's ``pretrained`` / ``trained``);
    ``inputs``: named input files the result rests on besides the model (e.g. count's
    ``detections``), recorded as ``inputs: {name: {file, path, sha256}}`` when given."""
    from omegaconf import DictConfig, OmegaConf

    if isinstance(config, DictConfig):
        config = OmegaConf.to_container(config, resolve=True, throw_on_missing=False)
    if isinstance(models, (str, Path)) or models is None:
        model = file_record(models)
        named = None
    else:
        named = {k: file_record(v) for k, v in models.items()}
        model = next(iter(named.values()), None) if len(named) == 1 else None
    out: dict[str, Any] = {"schema_version": SCHEMA_VERSION, "package": "windowcount", "version": package_version(), "model": model}
    if named is not None and len(named) > 1:
        out["models"] = named
    if inputs is not None:
        out["inputs"] = {k: file_record(v) for k, v in inputs.items()}
    out["config"] = config
    return out
