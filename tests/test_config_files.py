"""Config files (retinakit.config.load_config): layers merge in order, typed against the stage's
dataclass, and every bad input is one ConfigError line naming its source and key."""

from __future__ import annotations

import pytest

from retinakit.config import config_to_yaml, load_config
from retinakit.data.collect import CollectConfig
from retinakit.errors import ConfigError


def test_layers_merge_in_order_and_round_trip_through_yaml(tmp_path):
    path = tmp_path / "collect.yaml"
    path.write_text("n: 40\nseed: 2\nrandomise: [objects, colours]\n")
    config = load_config(CollectConfig, path, {"seed": 5}, ["width=320", "colour=[0.1,0.2,0.3]"])
    assert (config.n, config.seed, config.width) == (40, 5, 320)
    assert config.randomise == ("objects", "colours") and config.colour == (0.1, 0.2, 0.3)
    assert config.height == CollectConfig().height  # untouched fields keep the dataclass default
    again = tmp_path / "again.yaml"
    again.write_text(config_to_yaml(config))
    assert load_config(CollectConfig, again) == config


@pytest.mark.parametrize("layer, expected", [
    ({"nn": 3}, "Did you mean: 'n'?"),
    ({"n": "abc"}, "key 'n'"),
    (["colour=[1,2]"], "length 2"),
])
def test_bad_values_are_one_line_naming_the_source(layer, expected):
    with pytest.raises(ConfigError) as caught:
        load_config(CollectConfig, layer, origin="exp.yaml")
    message = str(caught.value)
    assert message.startswith("exp.yaml") and expected in message and "\n" not in message


def test_bad_yaml_and_missing_files_are_one_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("n: [1\n")
    with pytest.raises(ConfigError, match=r"bad.yaml: line 2: not valid YAML"):
        load_config(CollectConfig, bad)
    with pytest.raises(ConfigError, match="no such config file"):
        load_config(CollectConfig, tmp_path / "absent.yaml")
