"""The README as a user reads it: its figures are the committed ones, its commands and code run, its rules
are core's, its links resolve."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

import pytest

from graspstudio import core
from graspstudio.core.bench.report import README_BEGIN, README_END, readme_numbers, write_results
from graspstudio.core.config import Config
from graspstudio.core.errors import GripperError
from graspstudio.core.formats.tables import load_config
from graspstudio.core.sim.explain import definitions

REPO = Path(__file__).resolve().parents[1]
README = (REPO / "README.md").read_text(encoding="utf-8")


def _section(title: str) -> str:
    """The text of the README's `## title` section, up to the next `## ` heading."""
    match = re.search(rf"^## {re.escape(title)}\n(.*?)(?=^## |\Z)", README, flags=re.M | re.S)
    assert match, f"README has no section '## {title}'"
    return match.group(1)


def _code_blocks(text: str, language: str) -> list[str]:
    return re.findall(rf"^```{language}\n(.*?)^```", text, flags=re.M | re.S)


def _numbers_block(text: str) -> str:
    begin, end = text.index(README_BEGIN), text.index(README_END)
    return text[begin : end + len(README_END)]


def test_the_readme_numbers_are_what_the_committed_benchmark_results_render():
    results = json.loads((REPO / "bench" / "results.json").read_text(encoding="utf-8"))
    assert README.count(README_BEGIN) == 1 and README.count(README_END) == 1
    assert _numbers_block(README) == readme_numbers(results)


def test_bench_write_renews_the_readme_numbers_and_nothing_else(tmp_path):
    results = json.loads((REPO / "bench" / "results.json").read_text(encoding="utf-8"))
    stale = f"# Title\n\nbefore\n\n{README_BEGIN}\n| time | 99 s |\n{README_END}\n\nafter\n"
    (tmp_path / "README.md").write_text(stale, encoding="utf-8")
    write_results(results, tmp_path)
    renewed = (tmp_path / "README.md").read_text(encoding="utf-8")
    assert renewed == f"# Title\n\nbefore\n\n{readme_numbers(results)}\n\nafter\n"
    assert "99 s" not in renewed


def test_bench_write_leaves_a_readme_without_the_block_alone(tmp_path):
    results = json.loads((REPO / "bench" / "results.json").read_text(encoding="utf-8"))
    (tmp_path / "README.md").write_text("# Another project\n", encoding="utf-8")
    write_results(results, tmp_path)
    assert (tmp_path / "README.md").read_text(encoding="utf-8") == "# Another project\n"


def test_the_quick_start_is_make_demo_and_make_test_and_both_are_makefile_targets():
    quick_start = _code_blocks(_section("Quick start"), "sh")[0]
    commands = [line.split("#")[0].strip() for line in quick_start.splitlines() if line.strip()]
    assert commands == ["make demo", "make test"]
    targets = set(re.findall(r"^([A-Za-z][\w.-]*):", (REPO / "Makefile").read_text(encoding="utf-8"), flags=re.M))
    assert {command.split()[1] for command in commands} <= targets


def test_the_readme_python_version_is_the_one_pyproject_requires():
    requires = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))["project"]["requires-python"]
    assert requires.startswith(">=")
    assert f"Python ≥ {requires[2:]}" in README


def test_the_readme_outcome_tables_are_cores_definitions_under_both_protocols():
    default = dict(definitions(Config()))
    paper = dict(definitions(load_config(overrides=["trial.protocol=paper"])))
    outcomes = _section("Outcomes")
    for outcome, text in default.items():
        assert f"| `{outcome}` | {text} |" in outcomes, outcome
    protocols = _section("Choosing a protocol")
    differing = [outcome for outcome in paper if paper[outcome] != default[outcome]]
    assert differing
    for outcome in differing:
        assert f"| `{outcome}` | {paper[outcome]} |" in protocols, outcome


def test_every_configuration_value_the_readme_quotes_is_the_default():
    quoted = re.findall(r"`([a-z]+)\.([a-z_0-9]+) = ([^`]+)`", README)
    assert quoted
    for section, key, text in quoted:
        try:
            value = tomllib.loads(f"value = {text}")["value"]
        except tomllib.TOMLDecodeError:
            value = text
        assert getattr(getattr(Config(), section), key) == value, f"{section}.{key} = {text}"


def test_the_python_api_example_uses_the_public_api_and_runs(tmp_path):
    example = _code_blocks(_section("Python API"), "python")
    assert len(example) == 1
    imported = re.search(r"^from graspstudio\.core import (.+)$", example[0], flags=re.M)
    assert imported
    names = {name.strip() for name in imported.group(1).split(",")}
    assert names <= set(core.__all__)
    proc = subprocess.run(
        [sys.executable, "-c", example[0]], cwd=tmp_path, capture_output=True, text=True, timeout=300, check=False
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = proc.stdout.splitlines()
    assert re.match(r"\d+ candidates; the first: Pose\(", lines[0])
    verdict = lines[1].split(":")[0]
    assert verdict in dict(definitions(Config()))


def test_the_readme_gripper_description_is_accepted_up_to_the_mjcf_it_names(tmp_path):
    """Its keys and values pass the description's checks; what is left is the user's own MJCF file."""
    (block,) = re.findall(r"^  ```toml\n(.*?)^  ```", _section("Choosing a gripper"), flags=re.M | re.S)
    description = tmp_path / "my_gripper.toml"
    description.write_text(textwrap.dedent(block), encoding="utf-8")
    with pytest.raises(GripperError, match=r"gripper MJCF .*my_gripper\.xml not found"):
        core.load_gripper(str(description))


@pytest.mark.parametrize("target", sorted(set(re.findall(r"\]\(([^)#:]+)(?:#[^)]*)?\)", README))))
def test_every_file_the_readme_links_exists(target):
    assert (REPO / target).exists(), target


def test_every_section_the_readme_links_exists():
    headings = {
        re.sub(r"[^\w\- ]", "", title).strip().lower().replace(" ", "-")
        for title in re.findall(r"^#+ (.+)$", README, flags=re.M)
    }
    anchors = set(re.findall(r"\]\(#([^)]+)\)", README))
    assert anchors <= headings


def test_the_license_is_the_apache_license_pyproject_declares_with_a_notice():
    assert tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))["project"]["license"] == "Apache-2.0"
    license_text = (REPO / "LICENSE").read_text(encoding="utf-8")
    assert license_text.split()[:4] == ["Apache", "License", "Version", "2.0,"]
    assert "END OF TERMS AND CONDITIONS" in license_text
    assert "LICENSE" in (REPO / "NOTICE").read_text(encoding="utf-8")
