"""read_model_file on broken files (issue 15): ValueError naming the file and the expected form,
never a bare EOFError / KeyError / SafetensorError / ConstructorError."""
import pickle

import pytest
import torch

from windowcount.models.checkpoint import read_model_file

CFG = "name: x\nbackbone: {name: b}\nhead: {name: h}\ncodec: {}\n"


def _safetensors(tmp_path, name="m"):
    from safetensors.torch import save_file

    p = tmp_path / f"{name}.safetensors"
    save_file({"w": torch.zeros(64)}, str(p))
    p.with_suffix(".yaml").write_text(CFG)
    return p


def test_good_safetensors_reads(tmp_path):
    cfg, sd = read_model_file(_safetensors(tmp_path))
    assert cfg["head"] == {"name": "h"} and sd["w"].dtype == torch.float32


@pytest.mark.parametrize("cut", [0, 5, -100])
def test_truncated_safetensors_names_the_file(tmp_path, cut):
    p = _safetensors(tmp_path)
    data = p.read_bytes()
    p.write_bytes(data[:cut] if cut >= 0 else data[:cut])
    with pytest.raises(ValueError, match=r"m\.safetensors: not a readable safetensors file .*re-export"):
        read_model_file(p)


@pytest.mark.parametrize("data, what", [(b"", "empty file"), (b"hello", "not a Lightning checkpoint"),
                                        (None, "not a Lightning checkpoint")])
def test_broken_ckpt_names_the_file(tmp_path, data, what):
    p = tmp_path / "last.ckpt"
    if data is None:  # a cut-off zip archive (an interrupted write)
        torch.save({"state_dict": {}, "hyper_parameters": {}}, p)
        data = p.read_bytes()[:100]
    p.write_bytes(data)
    with pytest.raises(ValueError, match=rf"last\.ckpt: {what}"):
        read_model_file(p)


class _Code:  # a global that weights_only loading must refuse
    pass


def test_pickled_code_is_refused_naming_the_file(tmp_path):
    p = tmp_path / "evil.ckpt"
    p.write_bytes(pickle.dumps({"state_dict": _Code}))
    with pytest.raises(ValueError, match=r"evil\.ckpt: refused: .*weights-only"):
        read_model_file(p)


@pytest.mark.parametrize("text, msg", [("backbone: [1,\n", r"m\.yaml: invalid YAML"),
                                       ("backbone: !!python/object/apply:os.system ['echo']\n", r"m\.yaml: invalid YAML"),
                                       (b"head: \xff\n", r"m\.yaml: line 1: not UTF-8")])
def test_bad_model_config_names_the_file(tmp_path, text, msg):
    p = _safetensors(tmp_path)
    cfg = p.with_suffix(".yaml")
    cfg.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(ValueError, match=msg):
        read_model_file(p)


def test_reexport_keeps_weights_and_integer_buffers(tmp_path):
    """Re-exporting a shipped .safetensors with decoding overrides (windowcount export ckpt=X.safetensors
    +codec.KEY=...) writes the same tensors: float16 weights bit for bit, integer buffers as integers."""
    from safetensors.torch import load_file, save_file

    from windowcount.models.checkpoint import export

    src = tmp_path / "m.safetensors"
    tensors = {"w": torch.randn(64).half(), "bn.num_batches_tracked": torch.tensor(123457, dtype=torch.int64)}
    save_file(tensors, str(src))
    src.with_suffix(".yaml").write_text(CFG)
    out = export(src, tmp_path / "out" / "m", codec={"peak_threshold": 0.2})
    got = load_file(str(out))
    assert got["bn.num_batches_tracked"].dtype == torch.int64 and int(got["bn.num_batches_tracked"]) == 123457
    assert got["w"].dtype == torch.float16 and torch.equal(got["w"], tensors["w"])
    assert "peak_threshold: 0.2" in out.with_suffix(".yaml").read_text()
