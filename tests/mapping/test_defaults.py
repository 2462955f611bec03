"""The counting defaults are written once in code and conf/mapping/pinhole.yaml gives the same
values: CountParams, its fusion keys taken from FusionParams."""
import dataclasses

import yaml

from windowcount.config import CONFIG_DIR
from windowcount.mapping.counting import CountParams
from windowcount.mapping.fusion import FusionParams


def _conf(name: str) -> dict:
    return yaml.safe_load((CONFIG_DIR / name).read_text())


def test_every_mapping_default_in_code_is_the_yaml_one():
    conf = _conf("mapping/pinhole.yaml")
    code = dataclasses.asdict(CountParams())
    only_yaml = set(conf) - set(code) - {"pitch_source", "auto_candidates", "heights", "lateral"}  # count's choices
    assert not only_yaml and not set(code) - set(conf), (only_yaml, set(code) - set(conf))
    differ = {k: (code[k], conf[k]) for k in code if code[k] != conf[k]}
    assert not differ, f"CountParams default vs conf/mapping/pinhole.yaml: {differ}"


def test_the_fusion_defaults_are_the_counting_ones():
    fusion = dataclasses.asdict(FusionParams())
    assert fusion == {k: v for k, v in dataclasses.asdict(CountParams()).items() if k in fusion}
    assert CountParams().fusion_params == FusionParams()
