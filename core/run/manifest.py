"""Batch inputs: the jobs of a folder of meshes (every mesh × every gripper) or of a TOML manifest."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from graspstudio.core.checks import bounded, dataclass_from_table
from graspstudio.core.config import Config, config_from_dict
from graspstudio.core.errors import ConfigError, InputError
from graspstudio.core.formats.tables import read_toml
from graspstudio.core.geometry.mesh import CAD_EXTENSIONS, MESH_EXTENSIONS
from graspstudio.core.run.job import Job
from graspstudio.core.vocabulary import SAMPLING_MODES, SamplingMode

OBJECT_KEYS = ("units", "mass_kg", "density_kg_m3", "friction")
"""Keys of an [[objects]] table that set that object's [object] section (checked as a config file's)."""


@dataclass(frozen=True)
class ManifestEntry:
    """One [[objects]] table of a batch manifest (besides OBJECT_KEYS)."""

    path: str
    """The mesh file, relative to the manifest."""
    mode: str | None = bounded(None, choices=SAMPLING_MODES)
    """Grasp mode of this object; default: the batch's --mode."""
    grippers: tuple[str, ...] | None = None
    """A gripper name or a list of them; default: the batch's --gripper list."""


def jobs_from_source(source: Path, *, grippers: list[str], config: Config, mode: str = SamplingMode.OUTER) -> list[Job]:
    """Jobs from a folder of meshes (every mesh × every gripper) or a TOML manifest.

    Manifest: `[[objects]]` tables with `path` (relative to the manifest), and optionally `units`,
    `mode`, `grippers` (else the --gripper list) and `mass_kg` / `density_kg_m3` / `friction`.
    """
    if source.is_dir():
        meshes = sorted(p for p in source.iterdir() if p.suffix.lower().lstrip(".") in MESH_EXTENSIONS + CAD_EXTENSIONS)
        if not meshes:
            raise InputError("no mesh files in this folder", path=source)
        return [Job(object_path=m, gripper=g, config=config, mode=mode) for m in meshes for g in grippers]
    manifest = read_toml(source, expected="a TOML manifest", missing="batch folder or manifest not found")
    entries = manifest.get("objects")
    if not isinstance(entries, list) or not entries:
        raise InputError("manifest needs at least one [[objects]] table", path=source)
    jobs = []
    for index, table in enumerate(entries):
        where = f"[[objects]] #{index + 1}"
        if not isinstance(table, dict) or not isinstance(table.get("path"), str):
            raise InputError(f"{where} needs a path (a string)", path=source)
        entry = dataclass_from_table(
            ManifestEntry, table, path=source, where=where, error=InputError, passthrough=OBJECT_KEYS
        )
        object_changes = {k: table[k] for k in OBJECT_KEYS if k in table}
        try:  # the same type and range checks as a config file's [object] section
            entry_config = config_from_dict({"object": object_changes}, base=config, source=f"{source}: {where}")
        except ConfigError as exc:
            raise InputError(exc.problem) from None
        for gripper in entry.grippers or grippers:
            jobs.append(
                Job(
                    object_path=(source.parent / entry.path).resolve(),
                    gripper=gripper,
                    config=entry_config,
                    mode=str(entry.mode or mode),
                )
            )
    return jobs
