"""TOML files: the one reader of the TOML a user gives (config files, gripper descriptions, batch manifests),
with one-line errors naming the file, and the config file loader."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from graspstudio.core.config import Config, ConfigBuilder, overrides_table
from graspstudio.core.errors import ConfigError, GraspStudioError, InputError, one_line
from graspstudio.core.formats.fileio import read_input_text
from graspstudio.core.formats.parsing import MAX_NESTING, TOO_MANY_DIGITS

MAX_TOML_BYTES = 16 << 20
"""The largest TOML file read (16 MiB: config files, gripper descriptions and manifests are a few kB)."""


def read_toml(
    path: str | Path, *, expected: str, missing: str, error: type[GraspStudioError] = InputError
) -> dict[str, Any]:
    """The tables of a TOML file; a missing, unreadable or malformed file is one `error` line naming it."""
    path = Path(path)
    try:
        return tomllib.loads(read_input_text(path, expected=expected, missing=missing, max_bytes=MAX_TOML_BYTES))
    except InputError as exc:
        raise error(exc.problem, path=path) from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"not valid TOML ({one_line(exc, max_chars=160)})", path=path) from None
    except ValueError:  # an integer of more digits than Python converts
        raise error(f"not valid TOML ({TOO_MANY_DIGITS})", path=path) from None
    except RecursionError:
        raise error(f"not valid TOML (nested more than {MAX_NESTING} levels deep)", path=path) from None


def config_builder(
    path: str | Path | None = None, overrides: list[str] | None = None, *, base: Config | None = None
) -> ConfigBuilder:
    """`base` (default: the defaults) with the TOML file at `path` (if any), then the `section.key=value`
    overrides, laid on; more layers may follow before `build()` makes (and checks) the Config."""
    builder = ConfigBuilder(base)
    if path is not None:
        data = read_toml(path, expected="a TOML config file", missing="config file not found", error=ConfigError)
        builder.apply(data, source=str(path))
    if overrides:
        builder.apply(overrides_table(overrides), source="--set")
    return builder


def load_config(
    path: str | Path | None = None, overrides: list[str] | None = None, *, base: Config | None = None
) -> Config:
    """`base` (default: the defaults), then the TOML file at `path` (if any), then `section.key=value` overrides."""
    return config_builder(path, overrides, base=base).build()
