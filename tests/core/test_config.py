"""Configuration: defaults, TOML, overrides, errors."""

from __future__ import annotations

import dataclasses

import pytest

from graspstudio.core.checks import field_docs
from graspstudio.core.config import (
    CONFIG_RULES,
    Config,
    ConfigRuleError,
    PhysicsConfig,
    RobustnessConfig,
    TrialConfig,
    apply_override,
    config_to_toml,
)
from graspstudio.core.errors import ConfigError
from graspstudio.core.formats.tables import load_config


def test_defaults_match_the_design():
    config = Config()
    assert config.physics.timestep_s == 0.002 and config.physics.impratio is None  # protocol: 1000 default, 10 paper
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


def test_the_impratio_docstring_gives_the_protocols_own_numbers():
    from graspstudio.core.sim.protocols import DEFAULT, PAPER

    doc = field_docs(PhysicsConfig)["impratio"]
    assert f"{DEFAULT.impratio:g} under `default`" in doc and f"{PAPER.impratio:g} under `paper`" in doc


# A Config breaking each rule, made directly (no file, no command line): the rules hold whenever one is made.
BROKEN = {
    "phases in order": {"trial": TrialConfig(lift_end_s=0.6)},
    "a tick fits every phase": {"trial": TrialConfig(record_every_steps=6000)},
    "a trial takes at most MAX_TRIAL_STEPS steps": {"physics": PhysicsConfig(timestep_s=1e-7)},
    "the audit can halve the timestep": {  # 60 ms ticks fit, but the audit's 12000 steps per tick do not
        "physics": PhysicsConfig(timestep_s=1e-5),
        "trial": TrialConfig(record_every_steps=6000),
    },
    "min_robustness needs re-trials": {"robustness": RobustnessConfig(min_robustness=0.5)},
    "the adaptive cap holds a batch": {
        "robustness": RobustnessConfig(trials=2, adaptive=True, batch_trials=4, min_robustness=0.5)
    },
    "adaptive re-trials decide against a threshold": {"robustness": RobustnessConfig(trials=8, adaptive=True)},
}


@pytest.mark.parametrize("name", [rule.name for rule in CONFIG_RULES])
def test_a_config_breaking_a_cross_field_rule_cannot_be_made(name):
    with pytest.raises(ConfigRuleError) as info:
        Config(**BROKEN[name])
    assert info.value.rule.name == name and "\n" not in str(info.value)
    with pytest.raises(ConfigRuleError):
        Config().replace(**BROKEN[name])  # nor by replacing a section


def test_the_record_interval_rule_says_how_long_a_tick_is_against_the_phase():
    with pytest.raises(ConfigRuleError, match=r"records every 12 s, longer than the 0.5 s close phase"):
        Config(trial=TrialConfig(record_every_steps=6000))
    hold_only = TrialConfig(close_end_s=1.0, settle_end_s=2.0, lift_end_s=3.0, hold_end_s=3.5, record_every_steps=300)
    with pytest.raises(ConfigRuleError, match=r"records every 0.6 s, longer than the 0.5 s hold phase"):
        Config(trial=hold_only)
    # A tick exactly one phase long is fine (100 x 2 ms = the 0.2 s settle).
    assert Config(trial=TrialConfig(record_every_steps=100)).trial.record_every_steps == 100


def test_the_rules_judge_the_whole_result_not_each_override_in_turn():
    # Each of these overrides alone breaks a rule; together they are a good config.
    config = load_config(
        None, ["trial.close_end_s=1.0", "trial.settle_end_s=1.5", "trial.lift_end_s=2.5", "trial.hold_end_s=3.5"]
    )
    assert config.trial.hold_end_s == 3.5
    config = load_config(None, ["robustness.min_robustness=0.5", "robustness.trials=4"])
    assert config.robustness.trials == 4


def test_a_broken_rule_names_the_file_that_set_its_keys(tmp_path):
    path = tmp_path / "slow.toml"
    path.write_text("[trial]\nrecord_every_steps = 6000\n")
    with pytest.raises(ConfigError) as info:
        load_config(path, ["score.tau_good=0.85"])
    assert str(info.value).startswith(f"{path}: trial.record_every_steps") and "--set" not in str(info.value)
    with pytest.raises(ConfigError) as info:
        load_config(path, ["physics.timestep_s=0.001", "trial.record_every_steps=1000"])
    assert str(info.value).startswith("--set: trial.record_every_steps × physics.timestep_s = 1000 × 0.001 s")


def test_the_adaptive_confidence_range_is_the_fields_own():
    (confidence,) = [f for f in dataclasses.fields(RobustnessConfig) if f.name == "confidence"]
    assert (confidence.metadata["ge"], confidence.metadata["lt"]) == (0.5, 1.0)
    with pytest.raises(ConfigError, match=r"robustness.confidence = 0.4 is out of range: must be in \[0.5, 1\)"):
        load_config(None, ["robustness.confidence=0.4"])
