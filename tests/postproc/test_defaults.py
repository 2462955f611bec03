"""The post-processing defaults are written once in code (PostProcessor's own keys, MatchSettings)
and conf/postproc/default.yaml gives the same values: a library caller and the CLI get the same
results (before, match_templates fell back to match_side 0 and min_contrast 0 against the yaml's
32 and 0.5)."""
import dataclasses
import inspect

import pytest
import yaml

from windowcount.config import CONFIG_DIR
from windowcount.postproc.post_processor import PostProcessor
from windowcount.postproc.template_match import MatchSettings, match_templates


def _yaml() -> dict:
    node = yaml.safe_load((CONFIG_DIR / "postproc" / "default.yaml").read_text())
    node.pop("_target_")
    return node


def _code() -> dict:
    own = {k: p.default for k, p in inspect.signature(PostProcessor.__init__).parameters.items()
           if p.default is not inspect.Parameter.empty}
    return {**own, **{k: v for k, v in dataclasses.asdict(MatchSettings()).items()}}


def _same(a, b) -> bool:
    return list(a) == list(b) if isinstance(a, (list, tuple)) else a == b


def test_every_postproc_default_in_code_is_the_yaml_one():
    code, conf = _code(), _yaml()
    assert set(code) == set(conf), f"keys only in code {set(code) - set(conf)}, only in the yaml {set(conf) - set(code)}"
    differ = {k: (code[k], conf[k]) for k in conf if not _same(code[k], conf[k])}
    assert not differ, f"code default vs conf/postproc/default.yaml: {differ}"


def test_the_instantiated_postprocessor_has_the_defaults_of_a_bare_one():
    import hydra
    from omegaconf import OmegaConf

    node = OmegaConf.load(CONFIG_DIR / "postproc" / "default.yaml")
    built, bare = hydra.utils.instantiate(node), PostProcessor()
    assert built.settings == bare.settings == MatchSettings()
    assert (built.enabled, built.nms_iou, built.max_overlap) == (bare.enabled, bare.nms_iou, bare.max_overlap)


def test_match_templates_takes_the_settings_or_their_keys():
    assert "settings" in inspect.signature(match_templates).parameters
    s = MatchSettings(match_side=0, angles=[0, 2.5])
    assert s.angles == (0.0, 2.5) and isinstance(s.match_side, int)
    with pytest.raises(ValueError, match="postproc.min_contrast"):
        MatchSettings(min_contrast=-1)
    with pytest.raises(TypeError, match="unknown key.*'min_contrst'"):
        PostProcessor(min_contrst=0.5)
