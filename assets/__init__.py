"""The bundled objects and example candidate files, shipped as package data (`graspstudio.assets`)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

DEFAULT_OBJECT_NAME = "bar"
"""The object of `graspstudio run` (and `make demo`) when none is given."""
BUNDLED_OBJECTS = ("bar", "cylinder", "ring", "l_bracket", "hex_nut")
"""The bundled meshes, in the order benchmarks and reports list them."""


def _resource_path(*parts: str) -> Path:
    # The package installs as plain files (never zipped), so a resource is a real path trimesh can open.
    return Path(str(resources.files(__name__).joinpath(*parts)))


def objects_dir() -> Path:
    """The folder of the bundled meshes (bar, cylinder, ring, l_bracket, hex_nut as STL in metres)."""
    return _resource_path("objects")


def object_path(name: str = DEFAULT_OBJECT_NAME) -> Path:
    """The bundled mesh called `name` (without extension)."""
    return objects_dir() / f"{name}.stl"


def bundled_object_names() -> tuple[str, ...]:
    """Names of the bundled meshes, sorted."""
    return tuple(sorted(p.stem for p in objects_dir().glob("*.stl")))


def candidates_path(name: str) -> Path:
    """A bundled example candidate file (e.g. `bar_examples.json`)."""
    return _resource_path("candidates", name)
