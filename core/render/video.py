"""MP4 writing: RGB frames to an H.264 (yuv420p, +faststart) file that browsers and common players open.

The video is written with imageio (imageio-ffmpeg) to a temp file beside the target, renamed at the end,
so a failure never leaves a half-written MP4.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Callable, Iterable

import imageio.v2 as imageio
import numpy as np

from graspstudio.core.errors import one_line
from graspstudio.core.render.backend import RenderError

DEFAULT_CRF = 23
"""H.264 constant rate factor of the recordings (lower: better and larger)."""


def write_mp4(
    path: str | Path,
    frames: Iterable[np.ndarray],
    *,
    fps: int,
    crf: int = DEFAULT_CRF,
    rename: Callable[[], Path] | None = None,
) -> tuple[Path, int]:
    """Write RGB frames as an H.264 (yuv420p, +faststart) MP4 with imageio; return (path, frame count).

    The video goes to a temp file beside `path` that is renamed at the end, so a failure never leaves a
    half-written MP4. `rename`, when given, is called after the last frame and names the final file
    instead of `path` (e.g. after the trial's outcome).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".partial.mp4", dir=path.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    count = 0
    try:
        try:
            writer = imageio.get_writer(
                str(tmp),
                format="FFMPEG",
                mode="I",
                fps=fps,
                codec="libx264",
                pixelformat="yuv420p",
                quality=None,
                macro_block_size=1,
                ffmpeg_log_level="error",
                output_params=["-crf", str(int(crf)), "-preset", "veryfast", "-movflags", "+faststart"],
            )
        except Exception as exc:
            raise RenderError(f"cannot start the MP4 writer (imageio-ffmpeg): {one_line(exc)}") from None
        try:
            for frame in frames:
                writer.append_data(frame)
                count += 1
        finally:
            writer.close()
        if count == 0:
            raise RenderError(f"{path}: no frames to write")
        final = Path(rename()) if rename is not None else path
        final.parent.mkdir(parents=True, exist_ok=True)
        os.replace(tmp, final)
        return final, count
    finally:
        tmp.unlink(missing_ok=True)
