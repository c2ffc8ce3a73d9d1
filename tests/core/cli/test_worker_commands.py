"""Which command lines start the pool's forkserver before the parser imports the engine."""

from __future__ import annotations

import pytest

from graspstudio.core import cli


def _commands_with_workers() -> set[str]:
    parser = cli.build_parser()
    commands = next(a for a in parser._actions if a.dest == "command").choices
    return {
        name
        for name, sub in commands.items()
        if name in cli._core_command_modules() and any("--workers" in a.option_strings for a in sub._actions)
    }


def test_the_worker_commands_are_the_core_commands_with_a_workers_option():
    assert set(cli.WORKER_COMMANDS) == _commands_with_workers()


@pytest.mark.parametrize(
    ("argv", "uses"),
    [
        (["run"], True),
        (["run", "part.stl", "--workers", "2"], True),
        (["batch", "parts/", "--workers=4"], True),
        (["run", "--workers", "1"], False),
        (["validate", "part.stl", "--workers=1"], False),
        (["run", "--executor", "ray"], False),
        (["audit", "out/run", "--executor=ray"], False),
        (["sample", "part.stl"], False),
        (["export", "out/run"], False),
        ([], False),
    ],
)
def test_a_command_line_uses_workers_unless_one_worker_or_ray(argv, uses, monkeypatch):
    monkeypatch.setattr(cli, "available_cores", lambda: 2)
    assert cli.command_uses_workers(argv) is uses


def test_on_one_core_only_an_explicit_workers_count_makes_a_pool(monkeypatch):
    monkeypatch.setattr(cli, "available_cores", lambda: 1)
    assert not cli.command_uses_workers(["run"])
    assert cli.command_uses_workers(["run", "--workers", "2"])
