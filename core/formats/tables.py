"""TOML files: the one reader of the TOML a user gives (config files, gripper descriptions, batch manifests),
with one-line errors naming the file, and the config file loader."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from graspstudio.core.config import Config, apply_override, config_from_dict
from graspstudio.core.errors import ConfigError, GraspStudioError, InputError
from graspstudio.core.formats.fileio import read_input_text


def read_toml(
    path: str | Path, *, expected: str, missing: str, error: type[GraspStudioError] = InputError
) -> dict[str, Any]:
    """The tables of a TOML file; a missing, unreadable or malformed file is one `error` line naming it."""
    path = Path(path)
    try:
        return tomllib.loads(read_input_text(path, expected=expected, missing=missing))
    except InputError as exc:
        raise error(exc.problem, path=path) from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"not valid TOML ({exc})", path=path) from None


def load_config(
    path: str | Path | None = None, overrides: list[str] | None = None, *, base: Config | None = None
) -> Config:
    """`base` (default: the defaults), then the TOML file at `path` (if any), then `section.key=value` overrides."""
    config = base or Config()
    if path is not None:
        data = read_toml(path, expected="a TOML config file", missing="config file not found", error=ConfigError)
        config = config_from_dict(data, base=config, source=str(path))
    for item in overrides or []:
        config = apply_override(config, item)
    return config
