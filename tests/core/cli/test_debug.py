"""`--debug` / GRASPSTUDIO_DEBUG=1: full tracebacks on errors; without it, one line and no traceback."""

from __future__ import annotations

import logging

import pytest

from graspstudio.core import cli


@pytest.fixture(autouse=True)
def _no_debug_env(monkeypatch):
    # setenv records the variable's absence, so the "1" that `main(["--debug", ...])` sets is undone after
    # the test (later tests and their subprocesses must not inherit debug mode).
    monkeypatch.setenv(cli.DEBUG_ENV, "0")
    yield
    logging.getLogger("graspstudio").handlers.clear()


def test_bad_input_is_one_line_without_debug(tmp_path, capsys):
    code = cli.main(["validate", str(tmp_path / "missing.stl"), "--candidates", str(tmp_path / "c.json")])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("where", ["before", "after"])
def test_debug_flag_shows_the_traceback_before_or_after_the_command(tmp_path, capsys, monkeypatch, where):
    args = ["validate", str(tmp_path / "missing.stl"), "--candidates", str(tmp_path / "c.json")]
    code = cli.main(["--debug", *args] if where == "before" else [*args, "--debug"])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback (most recent call last)" in err and err.strip().endswith("not found")


def test_an_internal_error_is_one_line_and_names_the_debug_flag(capsys, monkeypatch):
    def broken(args):
        raise RuntimeError("boom\nsecond line")

    parser = cli.build_parser()
    monkeypatch.setattr(cli, "build_parser", lambda: parser)
    grippers = parser._subparsers._group_actions[0].choices["grippers"]  # the command whose handler breaks
    grippers.set_defaults(handler=broken)
    code = cli.main(["grippers"])
    err = capsys.readouterr().err
    assert code == 1 and "Traceback" not in err
    assert (
        err.strip()
        == "graspstudio: internal error: RuntimeError: boom second line (rerun with --debug for the traceback)"
    )
