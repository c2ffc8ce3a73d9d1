"""graspstudio's browser studio (viser), built on core's public API only (DESIGN §11).

`studio.cli` imports without viser (the `graspstudio` command registers `studio` either way); the
studio itself needs the `studio` extra.
"""

from __future__ import annotations

from typing import Any

__all__ = ["Studio"]


def __getattr__(name: str) -> Any:
    if name == "Studio":
        from graspstudio.studio.app import Studio

        return Studio
    raise AttributeError(f"module 'studio' has no attribute {name!r}")
