"""Shared fixtures: bundled objects, the default gripper, compiled scenes (built once per session); and the tiers
every test is given here, once (see "Tiers" below)."""

from __future__ import annotations

import os
import tempfile
import tomllib
from pathlib import Path

import pytest
from helpers import REPO, UNSETTLED_CASE, bundled
from tier_probe import trial_probe

from graspstudio.core.config import Config, ObjectConfig, TrialConfig
from graspstudio.core.formats.tables import load_config
from graspstudio.core.geometry.objects import prepare_object
from graspstudio.core.grippers import ParallelJawGripper, load_gripper
from graspstudio.core.sim.scene import build_scene

PAPER = Config().replace(trial=TrialConfig(protocol="paper"))


@pytest.fixture(scope="session")
def bar_object():
    return prepare_object(bundled("bar"), ObjectConfig())


@pytest.fixture(scope="session")
def ring_object():
    return prepare_object(bundled("ring"), ObjectConfig())


@pytest.fixture(scope="session")
def bar_scene(bar_object):
    return build_scene(bar_object, ParallelJawGripper(), Config())


@pytest.fixture(scope="session")
def unsettled_scene():
    """The scene of helpers.UNSETTLED_CASE: where UNSETTLED_DISCOVERY is a discovery that fails re-validation."""
    name, gripper, overrides = UNSETTLED_CASE
    config = load_config(None, list(overrides))
    try:
        hand = load_gripper(gripper)
    except Exception as exc:  # the Menagerie files come from test-only packages
        pytest.skip(f"{gripper} is not available here ({exc})")
    return build_scene(prepare_object(bundled(name), config.object), hand, config)


@pytest.fixture(scope="session")
def paper_bar_scene(bar_object):
    """The bar under the `paper` protocol (for tests of paper-era labels and scores)."""
    return build_scene(bar_object, ParallelJawGripper(), PAPER)


@pytest.fixture(scope="session")
def ring_scene(ring_object):
    return build_scene(ring_object, ParallelJawGripper(), Config())


# Tiers. Every test gets exactly one of the markers declared in pyproject.toml, here and nowhere else:
# - `browser`: it uses the `browser` fixture (Playwright + chromium);
# - `sim`: tests/tiers.toml lists it or its module: it runs MuJoCo trials (in this process, a worker pool or the
#   CLI), or a fixture it uses does;
# - `fast`: every other test.
# A trial is what tier_probe/trial_probe.py watches (a TrialState built, a mujoco.rollout), in this process and in
# every Python process started from it. A `fast` test that runs a trial fails, naming the table, so the table
# cannot go stale unseen; `pytest --record-tiers` rewrites the table's entries for the modules it ran.

TIERS = ("fast", "sim", "browser")
TIER_TABLE = REPO / "tests" / "tiers.toml"
FAST_TIMEOUT_S = 120
"""A fast test's time limit unless it sets its own (the others have the ini's `timeout`): generous for a loaded
machine."""

_TIER = pytest.StashKey[str]()
_RECORD = pytest.StashKey[dict]()
_probe_file = Path(tempfile.gettempdir(), f"graspstudio-trials-{os.getpid()}")
_trials_by_fixture: dict[str, int] = {}
_recorded: dict[str, dict] | None = None
"""Under --record-tiers, in the process that writes the table: node id -> what its test ran."""


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--record-tiers",
        action="store_true",
        help="rewrite tests/tiers.toml's entries for the modules run from the trials their tests run",
    )


def pytest_configure(config: pytest.Config) -> None:
    global _recorded
    # Every Python process started from here on (xdist workers, CLI runs, pool workers) notes its trials in
    # this process's file (a worker gives its own), and so does this process.
    _probe_file.write_bytes(b"")
    os.environ[trial_probe.ENV] = str(_probe_file)
    probe_folder = str(Path(trial_probe.__file__).parent)
    paths = [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    os.environ["PYTHONPATH"] = os.pathsep.join([probe_folder, *(p for p in paths if p != probe_folder)])
    trial_probe.watch_imports()
    if config.getoption("--record-tiers"):
        if config.option.keyword or config.option.markexpr or config.getoption("--deselect"):
            raise pytest.UsageError("--record-tiers records whole modules: run it without -k, -m or --deselect")
        _recorded = {}


def pytest_unconfigure(config: pytest.Config) -> None:
    _probe_file.unlink(missing_ok=True)


def _trials_noted() -> int:
    """Trials noted so far by this process and those it started (one line each)."""
    return _probe_file.stat().st_size


def _test_key(nodeid: str) -> str:
    """The node id without its parameters: the table's unit where a module mixes tiers."""
    return nodeid.split("[", 1)[0]


def _fixture_key(fixturedef: pytest.FixtureDef) -> str:
    return f"{fixturedef.baseid}::{fixturedef.argname}"


def _fixture_defs(item: pytest.Item) -> list[pytest.FixtureDef]:
    """Every fixture the test uses, directly or through other fixtures."""
    return [fd for defs in item._fixtureinfo.name2fixturedefs.values() for fd in defs]


def _read_table() -> tuple[set[str], set[str]]:
    """The sim modules and the sim tests of modules that mix tiers."""
    try:
        table = tomllib.loads(TIER_TABLE.read_text(encoding="utf-8")).get("sim", {})
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise pytest.UsageError(f"{TIER_TABLE}: {exc}") from None
    modules, tests = set(table.get("modules", [])), set(table.get("tests", []))
    for module in sorted(modules | {_module(t) for t in tests}):
        if not (REPO / module).is_file():
            raise pytest.UsageError(f"{TIER_TABLE}: {module} is not a test module (run pytest --record-tiers)")
    for test in sorted(tests):
        if _module(test) in modules:
            raise pytest.UsageError(f"{TIER_TABLE}: {test} is listed and so is its module")
    return modules, tests


def _module(key: str) -> str:
    return key.split("::", 1)[0]


def _defines(owner: object, names: list[str]) -> bool:
    """Whether `owner.a.b...` exists for names [a, b, ...] (a test function, or a class and its method)."""
    for name in names:
        owner = getattr(owner, name, None)
        if owner is None:
            return False
    return True


@pytest.hookimpl(tryfirst=True)  # before `-m` selects by these markers
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    sim_modules, sim_tests = _read_table()
    grouping = config.pluginmanager.hasplugin("xdist")
    for item in items:
        hand_marked = [m.name for m in item.iter_markers() if m.name in TIERS]
        if hand_marked:
            raise pytest.UsageError(f"{item.nodeid}: @pytest.mark.{hand_marked[0]}: tests/conftest.py gives tiers")
        key = _test_key(item.nodeid)
        if "browser" in item.fixturenames:
            tier = "browser"
        elif _module(key) in sim_modules or key in sim_tests:
            tier = "sim"
        else:
            tier = "fast"
            # A test the table has yet to list may be slow; a test that sets its own limit keeps it.
            if not config.getoption("--record-tiers") and item.get_closest_marker("timeout") is None:
                item.add_marker(pytest.mark.timeout(FAST_TIMEOUT_S))
        item.add_marker(getattr(pytest.mark, tier))
        item.stash[_TIER] = tier
        # Tests that share a module-scoped fixture go to one xdist worker (`--dist loadgroup`), which builds it
        # once; the others are spread one by one.
        if grouping and any(fd.baseid and fd.scope in ("module", "class", "package") for fd in _fixture_defs(item)):
            item.add_marker(pytest.mark.xdist_group(_module(key)))
    # A listed test its module no longer defines (renamed, removed) is an error, not a silent fast test.
    modules = {_module(item.nodeid): item.module for item in items if getattr(item, "module", None)}
    for test in sorted(sim_tests):
        module = modules.get(_module(test))
        if module is not None and not _defines(module, test.split("::")[1:]):
            raise pytest.UsageError(f"{TIER_TABLE}: {test} is not a test of its module (run pytest --record-tiers)")


@pytest.hookimpl(wrapper=True)
def pytest_fixture_setup(fixturedef: pytest.FixtureDef, request: pytest.FixtureRequest):
    before = _trials_noted()
    try:
        return (yield)
    finally:
        if _trials_noted() > before:
            key = _fixture_key(fixturedef)
            _trials_by_fixture[key] = _trials_by_fixture.get(key, 0) + _trials_noted() - before


def _watch(item: pytest.Item, phase: str):
    """Around one phase of a test: what ran trials is recorded under --record-tiers; else a fast test that ran
    any fails."""
    before, fixtures_before = _trials_noted(), dict(_trials_by_fixture)
    passed = False
    try:
        result = yield
        passed = True
        return result
    finally:
        trials = _trials_noted() - before
        fixtures = sorted(k for k, n in _trials_by_fixture.items() if n != fixtures_before.get(k, 0))
        if _RECORD in item.stash:
            record = item.stash[_RECORD]
            record["trial_fixtures"] = sorted({*record["trial_fixtures"], *fixtures})
            record["own_trials"] += trials if phase != "setup" else 0
        elif trials and passed and item.stash.get(_TIER, None) == "fast":
            where = f"its fixture {', '.join(fixtures)}" if fixtures else "it"
            pytest.fail(
                f"{item.nodeid} is in the fast tier, but {where} ran MuJoCo trials in the {phase}: list it as sim "
                f"in tests/tiers.toml (pytest --record-tiers on its module does)",
                pytrace=False,
            )


@pytest.hookimpl(wrapper=True)
def pytest_runtest_setup(item: pytest.Item):
    if item.config.getoption("--record-tiers"):
        item.stash[_RECORD] = {
            "tier": item.stash[_TIER],
            "browser": "browser" in item.fixturenames,
            "fixtures": sorted({_fixture_key(fd) for fd in _fixture_defs(item)}),
            "trial_fixtures": [],
            "own_trials": 0,
        }
    return (yield from _watch(item, "setup"))


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item: pytest.Item):
    return (yield from _watch(item, "call"))


@pytest.hookimpl(wrapper=True)
def pytest_runtest_teardown(item: pytest.Item, nextitem: pytest.Item | None):
    return (yield from _watch(item, "teardown"))


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo):
    report = yield
    if call.when == "teardown" and _RECORD in item.stash:
        report.user_properties.append(("tier_record", item.stash[_RECORD]))
    return report


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    # Here (in the xdist controller where there is one) the records of every worker arrive.
    if _recorded is None:
        return
    entry = _recorded.setdefault(report.nodeid, {"skipped": False})
    entry["skipped"] |= report.skipped
    for name, value in report.user_properties:
        if name == "tier_record":
            entry.update(value)


def pytest_sessionfinish(session: pytest.Session) -> None:
    if _recorded is not None and not hasattr(session.config, "workerinput"):
        _write_table(_recorded)


def _write_table(recorded: dict[str, dict]) -> None:
    """Replace the table's entries for the modules this run saw; keep the others (and a skipped test's tier)."""
    trial_fixtures = {key for entry in recorded.values() for key in entry.get("trial_fixtures", ())}
    tiers: dict[str, set[str]] = {}
    for nodeid, entry in recorded.items():
        if "tier" not in entry:
            continue
        if entry["browser"]:
            tier = "browser"
        elif entry["skipped"]:
            tier = entry["tier"]
        elif entry["own_trials"] or trial_fixtures.intersection(entry["fixtures"]):
            tier = "sim"
        else:
            tier = "fast"
        tiers.setdefault(_test_key(nodeid), set()).add(tier)
    old_modules, old_tests = _read_table()
    seen = {_module(key) for key in tiers}
    modules = {m for m in old_modules if m not in seen}
    tests = {t for t in old_tests if _module(t) not in seen}
    for module in seen:
        keys = {key: tiers[key] - {"browser"} for key in tiers if _module(key) == module}
        sim = {key for key, found in keys.items() if "sim" in found}
        if sim and sim == {key for key, found in keys.items() if found}:
            modules.add(module)
        else:
            tests |= sim

    def listing(name: str, values: set[str]) -> str:
        return f"{name} = [\n" + "".join(f'    "{v}",\n' for v in sorted(values)) + "]\n"

    TIER_TABLE.write_text(
        "# The tests that run MuJoCo trials (in the test process, a worker pool or the CLI), or use a fixture that\n"
        "# does: the `sim` tier. tests/conftest.py gives the others `browser` (those using the `browser` fixture)\n"
        "# or `fast`, and fails a fast test that runs a trial. Written by `pytest --record-tiers` (whole modules).\n"
        "[sim]\n"
        "# Modules whose every test (but its browser tests) is sim.\n"
        + listing("modules", modules)
        + "# Sim tests of modules that mix tiers (a test's parameters share its tier).\n"
        + listing("tests", tests),
        encoding="utf-8",
    )
