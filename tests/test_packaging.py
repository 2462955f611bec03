"""The wheel holds the package, every config and the shipped model files; and declares the command."""
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MODEL_FILES = ["window_detector.safetensors", "window_detector.yaml", "window_detector.onnx", "pretrained/source_fpn.safetensors", "pretrained/source_fpn.yaml",
               "pretrained/combined_fpn.safetensors", "pretrained/combined_fpn.yaml",  # experiment=drone_fpn's init_from
               "paper_shufflenet.safetensors", "paper_shufflenet.yaml"]  # the paper's network (issue 16)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("wheel")
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w", str(out), str(ROOT)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    # every folder of package data is listed as a package: no setuptools warning on install
    assert "is absent from the `packages` configuration" not in r.stdout + r.stderr, (r.stdout + r.stderr)[-3000:]
    (whl,) = out.glob("windowcount-*.whl")
    return zipfile.ZipFile(whl)


def test_wheel_holds_every_module_config_and_model(wheel):
    names = set(wheel.namelist())
    modules = {f"windowcount/{p.relative_to(ROOT / 'src').as_posix()}" for p in (ROOT / "src").rglob("*.py")}
    assert modules <= names, sorted(modules - names)
    configs = {f"windowcount/conf/{p.relative_to(ROOT / 'conf').as_posix()}" for p in (ROOT / "conf").rglob("*.yaml")}
    assert configs <= names, sorted(configs - names)
    for f in MODEL_FILES:
        info = wheel.getinfo(f"windowcount/checkpoints/{f}")
        assert info.file_size == (ROOT / "checkpoints" / f).stat().st_size
    for f in ("report.html.j2", "report.css", "report.js"):  # report.html's template, style and script
        assert f"windowcount/report/{f}" in names, f
    assert not any(n.startswith(("src/", "tests/", "conf/")) for n in names)  # nothing outside the package


def test_wheel_declares_the_command(wheel):
    (ep,) = [n for n in wheel.namelist() if n.endswith("entry_points.txt")]
    text = wheel.read(ep).decode()
    assert "windowcount = windowcount.cli.main:main" in text


def test_model_card_records_each_model_files_sha256():
    from windowcount.provenance import file_sha256

    card = (ROOT / "checkpoints" / "README.md").read_text()
    for f in MODEL_FILES:
        if f.endswith(".safetensors"):
            assert file_sha256(ROOT / "checkpoints" / f) in card, f
