"""Grippers in the standard form (docs/design.md §3): the parametric parallel jaw, the MuJoCo Menagerie
grippers, a user's MJCF or URDF, looked up by name or by a TOML description file, each with the finger
geometry the sampler needs and its calibration (g_ref at the closed fingertips).

Above `geometry`, `formats` and the vocabulary; it builds MjSpecs and never runs a trial (the gripper check
that does is `core.run.gripper_check`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from graspstudio.core.checks import dataclass_from_table
from graspstudio.core.errors import GripperError, one_line
from graspstudio.core.formats.tables import read_toml
from graspstudio.core.grippers import menagerie
from graspstudio.core.grippers.base import FingerGeometry, Gripper
from graspstudio.core.grippers.mjcf import MjcfGripper
from graspstudio.core.grippers.mjcf_description import description_from_toml
from graspstudio.core.grippers.parallel_jaw import ParallelJawGripper, ParallelJawParams
from graspstudio.core.grippers.urdf import UrdfGripper, urdf_description_from_toml

DEFAULT_GRIPPER = "parallel_jaw"

# name -> (factory, one-line description)
_REGISTRY: dict[str, tuple[Callable[[], Gripper], str]] = {
    "parallel_jaw": (ParallelJawGripper, "parametric parallel-jaw gripper (embedded, 85 mm opening)"),
}


# name -> (source, availability): where a gripper comes from, and whether it can be built offline now.
_SOURCES: dict[str, tuple[str, Callable[[], tuple[bool, str]]]] = {}


def register_gripper(
    name: str,
    factory: Callable[[], Gripper],
    description: str,
    *,
    source: str = "embedded",
    availability: Callable[[], tuple[bool, str]] | None = None,
) -> None:
    """Make a gripper available by name; `availability()` says (offline now?, where from) without fetching."""
    _REGISTRY[name] = (factory, description)
    _SOURCES[name] = (source, availability or (lambda: (True, "built in")))


def gripper_source(name: str) -> tuple[str, bool, str]:
    """(source, available offline now, where from or what is missing) of a registered gripper."""
    source, availability = _SOURCES.get(name, ("embedded", lambda: (True, "built in")))
    available, where = availability()
    return source, available, where


def _register_menagerie() -> None:
    for entry in menagerie.ENTRIES.values():
        register_gripper(
            entry.name,
            lambda entry=entry: menagerie.load_menagerie_gripper(entry.name),
            entry.summary,
            source="menagerie",
            availability=lambda entry=entry: menagerie.availability(entry),
        )


_register_menagerie()


def known_grippers() -> dict[str, str]:
    """Registered gripper names and their descriptions."""
    return {name: description for name, (_, description) in _REGISTRY.items()}


def load_gripper(name_or_path: str) -> Gripper:
    """A gripper by registered name, or from a TOML description file (`type = "parallel_jaw"`, ...)."""
    if name_or_path in _REGISTRY:
        return _REGISTRY[name_or_path][0]()
    path = Path(name_or_path)
    if path.suffix == ".toml":
        return gripper_from_toml(path)
    raise GripperError(f"unknown gripper {name_or_path!r} (known: {', '.join(_REGISTRY)}; or a gripper .toml file)")


def gripper_from_toml(path: Path) -> Gripper:
    """A gripper from a description file; `type` picks the family, the other keys are its parameters. The
    gripper is compiled once here, so a description MuJoCo refuses is one line naming the file, before any
    output exists."""
    gripper = _gripper_from_description(path)
    try:
        gripper.build_spec().compile()
    except ValueError as exc:  # MuJoCo's compiler: masses or inertias it cannot step, ...
        raise GripperError(f"MuJoCo cannot build this gripper ({one_line(exc, max_chars=160)})", path=path) from None
    return gripper


def _gripper_from_description(path: Path) -> Gripper:
    data = read_toml(path, expected="a gripper .toml file", missing="gripper file not found", error=GripperError)
    kind = data.pop("type", None)
    name = str(data.pop("name", path.stem))
    if kind == "parallel_jaw":
        params = dataclass_from_table(
            ParallelJawParams, data, path=path, error=GripperError, unknown="unknown gripper parameter(s)"
        )
        return ParallelJawGripper(params, name=name)
    if kind == "mjcf":
        return MjcfGripper(description_from_toml(data, path, name))
    if kind == "urdf":
        return UrdfGripper(urdf_description_from_toml(data, path, name))
    raise GripperError(f"unknown gripper type {kind!r} (known: parallel_jaw, mjcf, urdf)", path=path)


__all__ = [
    "DEFAULT_GRIPPER",
    "FingerGeometry",
    "Gripper",
    "ParallelJawGripper",
    "ParallelJawParams",
    "gripper_from_toml",
    "gripper_source",
    "known_grippers",
    "load_gripper",
    "register_gripper",
]
