"""The frame pass's pairing rule and sizes in code are conf/count.yaml's ``depth:`` and
``attitude:`` values (the pipeline reads the yaml's; a library caller gets the code's)."""
import inspect

import yaml

from windowcount.config import CONFIG_DIR
from windowcount.mapping.attitude import LINE_MAX_SIDE, line_segments
from windowcount.mapping.depth import ORB_FEATURES, orb_features
from windowcount.pipelines.frame_pass import PairRule


def test_the_frame_pass_defaults_are_count_yaml_ones():
    conf = yaml.safe_load((CONFIG_DIR / "count.yaml").read_text())
    depth = conf["depth"]
    rule = PairRule(depth=True, steps=True)
    assert (rule.min_dh_m, rule.max_dh_m, rule.max_gap, rule.n_features) == \
        (depth["min_dh_m"], depth["max_dh_m"], depth["max_gap"], depth["orb_features"])
    assert ORB_FEATURES == depth["orb_features"] and LINE_MAX_SIDE == conf["attitude"]["line_max_side"]
    assert inspect.signature(orb_features).parameters["n_features"].default == ORB_FEATURES
    assert inspect.signature(line_segments).parameters["max_side"].default == LINE_MAX_SIDE
