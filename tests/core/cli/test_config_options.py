"""The options of config fields are made from the fields: one option per flag, the field's docstring as its
help, its default shown; the rules across fields refuse a command line with one line, exit 2, nothing
written."""

from __future__ import annotations

import argparse
import ast
import dataclasses
import hashlib
import inspect
import textwrap

import pytest
import trimesh

from graspstudio.core import cli
from graspstudio.core.cli import build_parser, main
from graspstudio.core.cli.common import config_from_args
from graspstudio.core.config import CONFIG_RULES, Config


def _commands() -> dict[str, argparse.ArgumentParser]:
    (commands,) = [a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(commands.choices)


def _docstrings(cls: type) -> dict[str, str]:
    """The string literal after each field of `cls`, read here from the source (not through core)."""
    body = ast.parse(textwrap.dedent(inspect.getsource(cls))).body[0].body
    return {
        node.target.id: " ".join(after.value.value.split())
        for node, after in zip(body, body[1:], strict=False)
        if isinstance(node, ast.AnnAssign) and isinstance(after, ast.Expr) and isinstance(after.value, ast.Constant)
    }


def _flagged_fields() -> list[tuple[str, dataclasses.Field, str]]:
    """(section.key, field, docstring) of every config field with a flag."""
    out = []
    for section in dataclasses.fields(Config):
        docs = _docstrings(section.default_factory)
        for f in dataclasses.fields(section.default_factory):
            if "flag" in f.metadata:
                out.append((f"{section.name}.{f.name}", f, docs.get(f.name, "")))
    return out


def _shown_default(key: str, value) -> str:
    if key == "robustness.pose_noise_m":
        return f"{value * 1e3:g}mm"
    if key == "robustness.pose_noise_deg":
        return f"{value:g}deg"
    if isinstance(value, bool):
        return "off" if not value else "on"
    return f"{value:g}" if isinstance(value, float) else str(value)


def test_every_flagged_field_has_exactly_one_option_showing_its_docstring_and_default():
    run = _commands()["run"]
    fields = _flagged_fields()
    assert {key for key, _, _ in fields} >= {
        "sampler.max_candidates",
        "object.units",
        "trial.protocol",
        "trial.disturb",
    }
    for key, f, doc in fields:
        assert doc, f"{key} has a flag but no docstring to be its help"
        actions = [a for a in run._actions if f.metadata["flag"] in a.option_strings]
        assert len(actions) == 1, (key, actions)
        help_text = actions[0].help.replace("%%", "%")
        assert doc in help_text, (key, help_text)
        assert key in help_text and "default: " in help_text
        assert _shown_default(key, f.default) in help_text.split("default: ", 1)[1], (key, help_text)
        if "choices" in f.metadata:
            assert tuple(actions[0].choices) == f.metadata["choices"]


def test_every_core_command_that_has_a_field_flag_shows_the_same_docstring():
    flags = {f.metadata["flag"]: doc for _, f, doc in _flagged_fields()}
    core = {module.replace("_", "-") for module in cli._core_command_modules()}
    commands = {name: parser for name, parser in _commands().items() if name in core}
    assert {"run", "sample", "batch", "record", "evaluate", "robustness"} <= set(commands)
    seen = set()
    for name, parser in commands.items():
        for action in parser._actions:
            for option in action.option_strings:
                if option in flags:
                    seen.add(option)
                    assert flags[option] in action.help.replace("%%", "%"), (name, option)
        parser.format_help()  # argparse %-formats every help: a stray % would raise here
    assert seen == set(flags)


def test_config_help_names_every_section():
    sections = [f.name for f in dataclasses.fields(Config)]
    assert len(sections) == 8
    with_config = {
        name: p for name, p in _commands().items() if any("--config" in a.option_strings for a in p._actions)
    }
    assert {"run", "sample", "validate", "batch", "record"} <= set(with_config)
    for name, parser in with_config.items():
        (action,) = [a for a in parser._actions if "--config" in a.option_strings]
        for section in sections:
            assert section in action.help, (name, section)


def test_field_flags_set_their_fields_on_top_of_the_config_file(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("[sampler]\nmax_candidates = 5\nseed = 9\n[robustness]\ntrials = 4\n")
    parser = _commands()["run"]
    plain = config_from_args(parser.parse_args(["--config", str(path)]))
    assert (plain.sampler.max_candidates, plain.sampler.seed, plain.robustness.trials) == (5, 9, 4)
    assert plain.object.units == "auto" and plain.trial.disturb is False  # flags left out change nothing
    args = parser.parse_args(
        ["--config", str(path), "--num", "7", "--friction-angle", "15", "--units", "mm", "--protocol", "paper",
         "--disturb", "--robustness", "3", "--pose-noise", "1mm,2deg", "--min-robustness", "0.5"]
    )  # fmt: skip
    config = config_from_args(args)
    assert (config.sampler.max_candidates, config.sampler.seed, config.sampler.friction_angle_deg) == (7, 9, 15.0)
    assert (config.object.units, config.trial.protocol, config.trial.disturb) == ("mm", "paper", True)
    robustness = config.robustness
    assert (robustness.trials, robustness.adaptive, robustness.min_robustness) == (3, False, 0.5)
    assert robustness.pose_noise_m == pytest.approx(0.001) and robustness.pose_noise_deg == 2.0
    auto = config_from_args(parser.parse_args(["--robustness", "auto", "--min-robustness", "0.8"])).robustness
    assert auto.adaptive and auto.trials == 32


def test_the_robustness_command_starts_from_the_runs_config():
    parser = _commands()["robustness"]
    run = Config().replace(robustness=dataclasses.replace(Config().robustness, trials=5, param_noise_fraction=0.1))
    config = config_from_args(parser.parse_args(["somewhere"]), base=run, default_trials=8)
    assert (config.robustness.trials, config.robustness.param_noise_fraction) == (5, 0.1)
    fresh = config_from_args(
        parser.parse_args(["somewhere", "--min-robustness", "0.5"]), base=Config(), default_trials=8
    )
    assert (fresh.robustness.trials, fresh.robustness.min_robustness) == (8, 0.5)


def _snapshot(root):
    return {str(p): p.is_dir() or hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(root.rglob("*"))}


RULE_CASES = [
    ("phases in order", "--set trial.hold_end_s=1.0", "trial.hold_end_s (1.0)"),
    (
        "a tick fits every phase",
        "--set trial.record_every_steps=600",
        "records every 1.2 s, longer than the 0.5 s close",
    ),
    (
        "a tick fits every phase",
        "--set trial.close_end_s=1 --set trial.settle_end_s=2 --set trial.lift_end_s=3 --set trial.hold_end_s=3.5 "
        "--set trial.record_every_steps=300",
        "longer than the 0.5 s hold phase",
    ),
    ("a tick fits every phase", "--config {ws}/slow.toml", "slow.toml: trial.record_every_steps × physics.timestep_s"),
    ("a trial takes at most MAX_TRIAL_STEPS steps", "--set physics.timestep_s=1e-7", "more than 10,000,000"),
    (
        "the audit can halve the timestep",
        "--set physics.timestep_s=1e-5 --set trial.record_every_steps=6000",
        "twice the steps per tick (12000), more than",
    ),
    ("min_robustness needs re-trials", "--min-robustness 0.5", "--robustness K"),
    (
        "the adaptive cap holds a batch",
        "--robustness auto --min-robustness 0.5 --set robustness.batch_trials=40",
        "(40)",
    ),
    ("adaptive re-trials decide against a threshold", "--robustness auto", "needs --min-robustness R in (0, 1)"),
]


@pytest.mark.parametrize("rule, options, fragment", RULE_CASES, ids=[f"{c[0]}: {c[1]}" for c in RULE_CASES])
def test_a_broken_cross_field_rule_is_one_line_exit_2_and_nothing_written(tmp_path, capsys, rule, options, fragment):
    trimesh.creation.box(extents=[0.03, 0.02, 0.04]).export(tmp_path / "box.stl")
    (tmp_path / "slow.toml").write_text("[trial]\nrecord_every_steps = 6000\n")  # 12 s ticks
    before = _snapshot(tmp_path)
    capsys.readouterr()
    argv = f"run {tmp_path}/box.stl --workers 1 --out {tmp_path}/new {options.format(ws=tmp_path)}".split()
    assert main(argv) == 2
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("graspstudio: error: "), lines
    assert fragment in lines[0], lines[0]
    assert _snapshot(tmp_path) == before


def test_the_cases_cover_every_rule():
    assert {c[0] for c in RULE_CASES} == {rule.name for rule in CONFIG_RULES}
