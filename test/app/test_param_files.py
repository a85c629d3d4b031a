"""The parameter files in config/ are current and every key in them is a declared parameter."""

from __future__ import annotations

import yaml

from terrain_mapping.app.param_files import CONFIG_DIR, NODE_PARAMS, render
from terrain_mapping.domain.config import field_specs


def test_the_parameter_files_in_config_are_generated_from_the_code():
    for node in NODE_PARAMS():
        path = CONFIG_DIR / f"{node}.yaml"
        assert path.read_text() == render(node), (
            f"{path} is stale: run python -m terrain_mapping.app.param_files"
        )


def test_every_key_of_a_parameter_file_is_a_config_field_with_a_valid_default():
    for node, groups in NODE_PARAMS().items():
        params = yaml.safe_load((CONFIG_DIR / f"{node}.yaml").read_text())[node]["ros__parameters"]
        declared = {prefix + spec.name for prefix, cls in groups for spec in field_specs(cls)}
        assert set(params) == declared
        for prefix, cls in groups:
            values = {k[len(prefix):]: v for k, v in params.items() if k.startswith(prefix) and
                      k[len(prefix):] in {s.name for s in field_specs(cls)}}
            cls(**values)  # validates: raises ConfigError on a bad default
