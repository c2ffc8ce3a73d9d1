"""Helpers shared by the studio tests: free ports, a small candidate set on the bundled bar with known
outcomes, a studio started in-process, and fake viser events."""

from __future__ import annotations

import socket
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import pytest

pytest.importorskip("viser")

from helpers import bar_candidate, bundled  # noqa: E402

# (position of the bar's centre in g_ref, extra yaw): good, bad (the bar's end overlaps the pads by 0.5 mm:
# pad engagement), collision, no_contact, discovery (turned 10° off the pads: the closing jaws seat it flat,
# more than the seating bound), good (2° off: seated within the bound).
SMALL_SET = [
    ((0.0, 0.0, -0.015), 0.0),
    ((0.0, 0.0395, -0.015), 0.0),
    ((0.0425, 0.0, -0.015), 0.0),
    ((0.0, 0.0, 0.02), 0.0),
    ((0.002, 0.0, -0.015), 10.0),
    ((0.001, 0.0, -0.015), 2.0),
]
SMALL_SET_OUTCOMES = ["good", "bad", "collision", "no_contact", "discovery", "good"]


def small_candidates():
    """Six bar candidates with a mix of outcomes (see SMALL_SET_OUTCOMES)."""
    return [bar_candidate(pos, yaw_deg=yaw, id=i) for i, (pos, yaw) in enumerate(SMALL_SET)]


def free_port() -> int:
    """A TCP port nobody listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def make_studio(out_root: Path, **kwargs: Any):
    """A studio on the bundled bar, serving on a free port, its run folders under `out_root`."""
    from graspstudio.studio.app import Studio

    kwargs.setdefault("workers", 1)
    kwargs.setdefault("source", bundled("bar"))
    return Studio(port=free_port(), out_root=out_root, **kwargs)


def wait_for(predicate: Callable[[], Any], timeout: float = 30.0, interval: float = 0.02) -> Any:
    """Poll until `predicate()` is truthy; its value, or AssertionError after `timeout` seconds."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {predicate}")
        time.sleep(interval)


@dataclass
class FakeClickEvent:
    """What a scene-node click callback receives (the fields the studio reads)."""

    ray_origin: tuple[float, float, float] = (0.0, 0.0, 1.0)
    ray_direction: tuple[float, float, float] = (0.0, 0.0, -1.0)
    instance_index: int | None = None
    client: Any = None
