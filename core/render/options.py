"""How a trial is recorded: frame rate, size, views, contacts, shadows, overlay, tail and encoding quality."""

from __future__ import annotations

from dataclasses import dataclass

from graspstudio.core.render.video import DEFAULT_CRF


@dataclass(frozen=True)
class RecordOptions:
    """How a trial is recorded."""

    fps: int = 30
    width: int = 640
    height: int = 480
    contacts: bool = False
    """Show contact points and contact forces (the object turns half transparent)."""
    side_view: bool = False
    """Add a second view along the closing axis; each view is then width/2 wide."""
    track: bool = False
    """Camera follows the gripper/object midpoint (default: fixed, framing the whole lift)."""
    shadows: bool = False
    """Shadows cost ~7x on a CPU renderer."""
    overlay: bool = True
    tail_s: float = 0.3
    """Seconds of the final state appended when a trial ends early."""
    crf: int = DEFAULT_CRF
    """H.264 constant rate factor (lower: better and larger)."""

    def __post_init__(self) -> None:
        if not 1 <= self.fps <= 240:
            raise ValueError(f"fps must be 1..240, got {self.fps}")
        step = 4 if self.side_view else 2
        if self.width < 16 or self.height < 16 or self.width % step or self.height % 2:
            raise ValueError(
                f"video size {self.width}x{self.height}: width and height must be even and at least 16"
                + (" (width a multiple of 4 with the side view)" if self.side_view else "")
            )
        if self.tail_s < 0:
            raise ValueError("tail_s must be >= 0")

    @property
    def view_size(self) -> tuple[int, int]:
        """(width, height) of one rendered view."""
        return (self.width // 2 if self.side_view else self.width), self.height
