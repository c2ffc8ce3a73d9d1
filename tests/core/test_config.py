"""Configuration: defaults, TOML, overrides, errors."""

from __future__ import annotations

import pytest

from graspstudio.core.config import Config, apply_override, config_to_toml
from graspstudio.core.errors import ConfigError
from graspstudio.core.formats.tables import load_config


def test_defaults_match_the_design():
    config = Config()
    assert config.physics.timestep_s == 0.002 and config.physics.impratio is None  # protocol: 100 default, 10 paper
    assert (config.trial.close_end_s, config.trial.settle_end_s, config.trial.lift_end_s, config.trial.hold_end_s) == (
        0.5,
        0.7,
        1.7,
        2.7,
    )
    assert config.trial.fall_distance_m == 0.03
    assert (
        config.score.v_max_m_s,
        config.score.omega_max_rad_s,
        config.score.tau_good,
        config.score.tau_discovery,
    ) == (0.01, 0.2, 0.8, 0.9)
    assert config.object.density_kg_m3 == 1000.0 and config.object.friction == 0.5
    assert config.trial.protocol == "default"
    assert (config.rules.max_rotation_deg, config.rules.max_slip_m, config.rules.min_pad_margin_m) == (
        5.0,
        0.003,
        0.0015,
    )


def test_protocol_names_are_checked():
    from graspstudio.core.sim.protocols import DEFAULT, PAPER, protocol_named

    assert protocol_named("paper") is PAPER and protocol_named("default") is DEFAULT
    with pytest.raises(ConfigError, match="trial.protocol"):
        protocol_named("papr")


def test_toml_file_then_overrides(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("[trial]\nfall_distance_m = 0.02\n[object]\nmass_kg = 0.5\n")
    config = load_config(path, ["score.tau_good=0.85", 'object.units="mm"'])
    assert config.trial.fall_distance_m == 0.02
    assert config.object.mass_kg == 0.5
    assert config.score.tau_good == 0.85
    assert config.object.units == "mm"


def test_round_trip_through_toml(tmp_path):
    config = apply_override(Config(), "sampler.num_samples=7")
    path = tmp_path / "c.toml"
    path.write_text(config_to_toml(config))
    assert load_config(path) == config


@pytest.mark.parametrize(
    "text, match",
    [
        ("[trial]\nfall_distance = 0.02\n", "unknown key trial.fall_distance"),
        ("[nope]\nx = 1\n", "unknown section"),
        ("[trial]\nfall_distance_m = 'far'\n", "must be float"),
        ("[trial\n", "not valid TOML"),
    ],
)
def test_bad_config_files_name_the_problem(tmp_path, text, match):
    path = tmp_path / "c.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=match):
        load_config(path)


def test_bad_override_is_rejected():
    with pytest.raises(ConfigError, match="section.key=value"):
        apply_override(Config(), "fall_distance_m=0.1")
