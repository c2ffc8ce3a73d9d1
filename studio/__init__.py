"""graspstudio's browser studio (viser), built on core's public API only (docs/design.md §11).

`graspstudio.studio.cli` does not import viser (every `graspstudio` command loads it to register
`studio`); `Studio` is loaded on first use.
"""

from __future__ import annotations

from typing import Any

__all__ = ["Studio"]


def __getattr__(name: str) -> Any:
    if name == "Studio":
        from graspstudio.studio.app import Studio  # lazy: viser is slow to import

        return Studio
    raise AttributeError(f"module 'graspstudio.studio' has no attribute {name!r}")
