"""Batch inputs: the jobs of a folder of meshes (every mesh × every gripper) or of a TOML manifest."""

from __future__ import annotations

import tomllib
from pathlib import Path

from graspstudio.core.config import Config, config_from_dict
from graspstudio.core.errors import ConfigError, InputError
from graspstudio.core.formats.fileio import read_input_text
from graspstudio.core.geometry.mesh import CAD_EXTENSIONS, MESH_EXTENSIONS
from graspstudio.core.run.job import Job
from graspstudio.core.vocabulary import SAMPLING_MODES, SamplingMode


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
    try:
        manifest = tomllib.loads(
            read_input_text(source, expected="a TOML manifest", missing="batch folder or manifest not found")
        )
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"manifest is not valid TOML ({exc})", path=source) from None
    entries = manifest.get("objects")
    if not isinstance(entries, list) or not entries:
        raise InputError("manifest needs at least one [[objects]] table", path=source)
    jobs = []
    for index, entry in enumerate(entries):
        where = f"[[objects]] #{index + 1}"
        if not isinstance(entry, dict) or not isinstance(entry.get("path"), str):
            raise InputError(f"{where} needs a path (a string)", path=source)
        unknown = set(entry) - {"path", "units", "mode", "grippers", "mass_kg", "density_kg_m3", "friction"}
        if unknown:
            raise InputError(f"{where}: unknown key(s) {', '.join(sorted(unknown))}", path=source)
        object_changes = {k: entry[k] for k in ("units", "mass_kg", "density_kg_m3", "friction") if k in entry}
        try:  # the same type and range checks as a config file's [object] section
            entry_config = config_from_dict({"object": object_changes}, base=config, source=f"{source}: {where}")
        except ConfigError as exc:
            raise InputError(exc.problem) from None
        entry_mode = entry.get("mode", mode)
        if entry_mode not in SAMPLING_MODES:
            raise InputError(
                f"{where}: mode = {entry_mode!r} is not allowed: must be one of {', '.join(SAMPLING_MODES)}",
                path=source,
            )
        entry_grippers = entry.get("grippers", grippers)
        if isinstance(entry_grippers, str):
            entry_grippers = [entry_grippers]  # `grippers = "parallel_jaw"`: one gripper, not one per character
        if (
            not isinstance(entry_grippers, list)
            or not entry_grippers
            or not all(isinstance(g, str) and g for g in entry_grippers)
        ):
            raise InputError(
                f"{where}: grippers = {entry_grippers!r} must be a gripper name or a list of them", path=source
            )
        for gripper in entry_grippers:
            jobs.append(
                Job(
                    object_path=(source.parent / entry["path"]).resolve(),
                    gripper=gripper,
                    config=entry_config,
                    mode=str(entry_mode),
                )
            )
    return jobs
