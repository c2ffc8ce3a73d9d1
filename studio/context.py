"""What every panel is given: the viser server, the lock, the current session, notifications and a way
to run long work off the GUI thread. The app owns one `StudioContext` and switches its session; panels
read `context.session` each time, so they always see the current one."""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import viser

from graspstudio.core.cli import debug_enabled
from graspstudio.core.errors import GraspStudioError, one_line
from graspstudio.core.geometry.objects import PreparedObject
from graspstudio.studio.session import Session

logger = logging.getLogger("graspstudio.studio")


def run_in_thread(target: Callable[..., object], *args: object, name: str = "studio-task") -> threading.Thread:
    """Start `target(*args)` on a daemon thread (the GUI must never wait for long work).

    An exception that escapes `target` is logged: one line, or the full traceback with --debug
    (GRASPSTUDIO_DEBUG=1); the panels report user-facing errors themselves through `StudioContext.error`.
    """

    def guarded() -> None:
        try:
            target(*args)
        except Exception as exc:
            logger.error("%s failed: %s", name, one_line(exc), exc_info=exc if debug_enabled() else None)

    thread = threading.Thread(target=guarded, name=name, daemon=True)
    thread.start()
    return thread


@dataclass(eq=False)
class StudioContext:
    """The shared state and services of one studio, handed to each panel."""

    server: viser.ViserServer
    session: Session
    """The session shown now (the app replaces it when another object or run folder is opened)."""
    out_root: Path
    """Where run folders are created and listed."""
    workers: int | None = None
    """Worker processes for Validate all (None: all cores; 1: in the studio process)."""
    max_upload_bytes: int = 50 * 1024 * 1024
    lock: threading.RLock = field(default_factory=threading.RLock)
    """Guards the session and the candidate set against the GUI, validation and playback threads."""

    def configure_lighting(self, *, full: bool) -> None:
        """Shadows and the environment map (`full`), or one shadowless light: the studio starts plain,
        because software WebGL draws several times fewer frames with shadows, and a change of lighting
        recompiles every shader (seconds with no frame there), so it is never switched while a trial plays."""
        scene = self.server.scene
        scene.configure_default_lights(True, cast_shadow=full)
        if full:
            scene.configure_environment_map()
        else:
            scene.configure_environment_map(hdri=None)

    @property
    def prepared(self) -> PreparedObject:
        """The current prepared object."""
        return self.session.prepared

    def object_bounds(self) -> np.ndarray:
        """(2, 3) bounds of the object mesh in its own frame."""
        return np.asarray(self.session.prepared.mesh.bounds, dtype=float)

    def object_size(self) -> float:
        """The largest extent of the object's bounding box (what markers and axes are sized by)."""
        bounds = self.object_bounds()
        return float(np.max(bounds[1] - bounds[0]))

    def notify(
        self,
        title: str,
        body: str = "",
        *,
        client: viser.ClientHandle | None = None,
        color: str | None = None,
        seconds: float | None = 6.0,
    ) -> None:
        """A notification in one tab (the one that asked) or in every tab."""
        clients = [client] if client is not None else list(self.server.get_clients().values())
        for c in clients:
            try:
                c.add_notification(title, body, auto_close_seconds=seconds, color=color)
            except Exception:  # a tab closing right now must not break the caller
                pass

    def error(self, exc: BaseException, *, client: viser.ClientHandle | None = None, title: str = "Error") -> None:
        """Report a user-facing error in the browser (one line, no traceback; the log has the traceback)."""
        logger.debug("%s", title, exc_info=exc)
        message = str(exc) if isinstance(exc, GraspStudioError) else f"{type(exc).__name__}: {exc}"
        self.notify(title, one_line(message, max_chars=500), client=client, color="red", seconds=12.0)

    def run_in_thread(
        self, target: Callable[..., object], *args: object, name: str = "studio-task"
    ) -> threading.Thread:
        """Start `target(*args)` on a daemon thread."""
        return run_in_thread(target, *args, name=name)
