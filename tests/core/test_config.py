from pathlib import Path

import pytest

from sma_nodes.core.experiment.config import CampaignConfig, config_from_dict, load_config
from sma_nodes.core.support.errors import ConfigError

PAPER = Path(__file__).resolve().parents[2] / "sma_nodes" / "sma_nodes" / "config" / "paper.yaml"


def test_shipped_config_is_the_paper_setup():
    config = load_config(PAPER)
    assert config == CampaignConfig()
    assert (config.structure.dofs, config.structure.mass, config.structure.stiffness) == (
        3,
        1.0,
        10.0,
    )
    assert (config.sensors.rate_hz, config.trial.samples, config.trial.trials) == (5.0, 10000, 20)
    assert (
        config.damage.spring,
        config.damage.fraction,
        config.control.target_stiffness_fraction,
    ) == (3, 0.01, 0.05)


@pytest.mark.parametrize(
    "data, message",
    [
        ({"trial": {"sample": 10}}, r"cfg.yaml: trial.sample: unknown key"),
        ({"sensor": {}}, r"cfg.yaml: sensor: unknown section"),
        ({"structure": {"dofs": "three"}}, r"structure.dofs: expected an integer, got 'three'"),
        ({"structure": {"stiffness": -10.0}}, r"structure.stiffness: must be > 0"),
        ({"structure": {"mass": [1.0, 1.0]}}, r"structure.mass: expected 3 values"),
        ({"damage": {"fraction": 1.2}}, r"damage.fraction: must be < 1"),
        ({"damage": {"spring": 4}}, r"damage.spring: must be in 1..3"),
        ({"control": {"cases": ["open_loop", "velocity"]}}, r"control.cases: expected one of"),
        ({"trial": {"samples": 100}}, r"trial.samples: 100 is too few"),
        ({"trial": {"trials": True}}, r"trial.trials: expected an integer"),
        (
            {"identification": {"validation_orders": [16, 12]}},
            r"validation_orders: orders must increase",
        ),
        (
            {"identification": {"observer_order": 4}},
            r"validation_orders: 16 exceeds the highest order",
        ),
        ([1, 2], r"cfg.yaml: expected a mapping"),
    ],
)
def test_bad_configs_name_the_file_the_key_and_the_problem(data, message):
    with pytest.raises(ConfigError, match=message):
        config_from_dict(data, source="cfg.yaml")


def test_unreadable_and_invalid_files(tmp_path):
    with pytest.raises(ConfigError, match="missing.yaml: cannot read"):
        load_config(tmp_path / "missing.yaml")
    broken = tmp_path / "broken.yaml"
    broken.write_text("structure: [unclosed\n")
    with pytest.raises(ConfigError, match="broken.yaml: not valid YAML"):
        load_config(broken)


def test_shipped_node_parameters_match_the_campaign_config():
    import yaml

    params = yaml.safe_load((PAPER.parent / "paper_params.yaml").read_text())["/**"][
        "ros__parameters"
    ]
    campaign = load_config(PAPER).to_dict()
    for section, values in campaign.items():
        if section == "damage":
            continue  # the plant starts healthy; damage is injected at run time
        expected = {k: (0.0 if v is None else v) for k, v in values.items()}
        assert params[section] == expected, section
