"""The browser studio (DESIGN §11): one `Studio` owns the viser server and the session it shows.

The viser world frame is the object's own (CAD) frame: the object mesh sits at the identity, candidate
markers and the authoring gizmo are `object_T_gripper` poses. A played trial is drawn under `/sim`,
whose pose maps the simulation world into that frame (see `PlaybackPanel`).

Every GUI element is shared by all connected tabs (server-level handles), so several tabs see the
same session; nothing is kept per tab, so a closed tab leaves nothing behind.

Handles are kept as attributes of the panels, and every button's work is a public method, so tests
drive the studio in-process (setting `handle.value` runs its callbacks) as well as in a browser.
"""

from __future__ import annotations

import contextlib
import io
import threading
from pathlib import Path
from typing import Any

import numpy as np
import viser

from graspstudio.core.formats.candidates import Candidate
from graspstudio.core.config import Config
from graspstudio.core.errors import GraspStudioError
from graspstudio.core.grippers import DEFAULT_GRIPPER
from graspstudio.studio.cli import DEFAULT_HOST, DEFAULT_MAX_UPLOAD_BYTES, DEFAULT_PORT, LOCAL_HOSTS
from graspstudio.studio.session import Session, is_run_folder

__all__ = ["DEFAULT_HOST", "DEFAULT_MAX_UPLOAD_BYTES", "DEFAULT_PORT", "LOCAL_HOSTS", "Studio", "open_session"]

OBJECT_COLOUR = (120, 170, 215)


def default_object() -> Path:
    """The bundled default object (what `graspstudio run` uses with no OBJECT)."""
    from graspstudio.core.cli.common import DEFAULT_OBJECT

    return DEFAULT_OBJECT


def open_session(source: str | Path | None, *, gripper: str = DEFAULT_GRIPPER, config: Config | None = None,
                 out_root: str | Path = "out") -> Session:
    """A session on a mesh file or an existing run folder (None: the bundled default object)."""
    if source is not None and Path(source).is_dir():
        if not is_run_folder(source):
            from graspstudio.core.errors import InputError

            raise InputError("is a folder but not a run folder (no run.json)", path=source)
        return Session.for_run(source)
    return Session.for_object(source if source is not None else default_object(), gripper=gripper,
                              config=config, out_root=out_root)


class Studio:
    """The studio: a viser server, the current session and the four panels (candidates, playback,
    authoring, recording)."""

    def __init__(self, *, source: str | Path | None = None, gripper: str = DEFAULT_GRIPPER,
                 config: Config | None = None, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                 out_root: str | Path | None = None, workers: int | None = None,
                 max_upload_bytes: int = DEFAULT_MAX_UPLOAD_BYTES, session: Session | None = None) -> None:
        from graspstudio.studio.panels.authoring import AuthoringPanel
        from graspstudio.studio.panels.candidates import CandidatesPanel
        from graspstudio.studio.panels.playback import PlaybackPanel
        from graspstudio.studio.panels.recording import RecordingPanel

        if out_root is None:
            out_root = Path(source).parent if source is not None and Path(source).is_dir() else Path("out")
        self.out_root = Path(out_root)
        self.workers = workers
        self.max_upload_bytes = int(max_upload_bytes)
        self.lock = threading.RLock()
        """Guards the session and the candidate set against the GUI, validation and playback threads."""
        self.session = session or open_session(source, gripper=gripper, config=config, out_root=self.out_root)
        self.host = host
        # viser prints a banner of its own; the CLI prints the URL.
        with contextlib.redirect_stdout(io.StringIO()):
            self.server = viser.ViserServer(host=host, port=port, label="graspstudio", verbose=False)
        self.server.gui.configure_theme(control_width="large", show_share_button=False)
        self.server.scene.set_up_direction("+z")
        self.object_handle: viser.MeshHandle | None = None
        self.grid_handle: viser.GridHandle | None = None
        self.object_frame_handle: viser.FrameHandle | None = None
        self._add_object()
        self.tabs = self.server.gui.add_tab_group()
        with self.tabs.add_tab("Candidates", icon=viser.Icon.LIST):
            self.candidates = CandidatesPanel(self)
        with self.tabs.add_tab("Playback", icon=viser.Icon.PLAYER_PLAY):
            self.playback = PlaybackPanel(self)
        with self.tabs.add_tab("Authoring", icon=viser.Icon.HAND_GRAB):
            self.authoring = AuthoringPanel(self)
        with self.tabs.add_tab("Record", icon=viser.Icon.VIDEO):
            self.recording = RecordingPanel(self)
        self.frame_camera()

    # ------------------------------------------------------------------ server

    @property
    def port(self) -> int:
        """The port actually in use (viser moves up when the asked one is busy)."""
        return self.server.get_port()

    @property
    def url(self) -> str:
        """Where to point the browser."""
        host = self.host
        if host in ("0.0.0.0", "::"):
            host = "localhost"
        if ":" in host:
            host = f"[{host}]"
        return f"http://{host}:{self.port}"

    def stop(self) -> None:
        """Stop playback and the server."""
        self.playback.close()
        self.server.stop()

    def __enter__(self) -> "Studio":
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def notify(self, title: str, body: str = "", *, client: viser.ClientHandle | None = None,
               color: str | None = None, seconds: float | None = 6.0) -> None:
        """A notification in one tab (the one that asked) or in every tab."""
        clients = [client] if client is not None else list(self.server.get_clients().values())
        for c in clients:
            try:
                c.add_notification(title, body, auto_close_seconds=seconds, color=color)
            except Exception:  # a tab closing right now must not break the caller
                pass

    def error(self, exc: BaseException, *, client: viser.ClientHandle | None = None, title: str = "Error") -> None:
        """Report a user-facing error in the browser (one line, no traceback)."""
        message = str(exc) if isinstance(exc, GraspStudioError) else f"{type(exc).__name__}: {exc}"
        self.notify(title, message, client=client, color="red", seconds=12.0)

    # ------------------------------------------------------------------ scene

    @property
    def prepared(self):
        """The current prepared object."""
        return self.session.prepared

    def object_bounds(self) -> np.ndarray:
        """(2, 3) bounds of the object mesh in its own frame."""
        return np.asarray(self.session.prepared.mesh.bounds, dtype=float)

    def _add_object(self) -> None:
        mesh = self.session.prepared.mesh
        bounds = self.object_bounds()
        size = float(np.max(bounds[1] - bounds[0]))
        self.object_handle = self.server.scene.add_mesh_simple(
            "/object", vertices=np.asarray(mesh.vertices, dtype=np.float32), faces=np.asarray(mesh.faces, dtype=np.uint32),
            color=OBJECT_COLOUR, flat_shading=False, side="double",
        )
        self.object_frame_handle = self.server.scene.add_frame(
            "/object_frame", axes_length=0.5 * size, axes_radius=0.01 * size, origin_radius=0.02 * size,
        )
        cell = _nice_cell(size)
        extent = 20.0 * cell * 5
        self.grid_handle = self.server.scene.add_grid(
            "/grid", width=extent, height=extent, cell_size=cell, section_size=5 * cell,
            position=(0.0, 0.0, float(bounds[0][2]) - 0.5 * size), shadow_opacity=0.0,
        )

    def frame_camera(self, clients: bool = False) -> None:
        """Frame the camera on the object (for new tabs; with `clients`, also move open tabs' cameras)."""
        bounds = self.object_bounds()
        centre = 0.5 * (bounds[0] + bounds[1])
        size = float(np.max(bounds[1] - bounds[0]))
        position = centre + 3.2 * size * np.array([0.55, -0.75, 0.45])
        camera = self.server.initial_camera
        camera.position = tuple(position)
        camera.look_at = tuple(centre)
        camera.up = (0.0, 0.0, 1.0)
        camera.near = max(1e-4, 0.01 * size)
        camera.far = 1000.0 * size
        if clients:
            for client in self.server.get_clients().values():
                client.camera.position = tuple(position)
                client.camera.look_at = tuple(centre)

    def set_session(self, session: Session) -> None:
        """Switch to another object or run folder: scene, candidates and authoring follow."""
        with self.lock:
            self.playback.unload()
            self.session = session
            self._add_object()
            self.candidates.on_session()
            self.playback.on_session()
            self.authoring.on_session()
            self.recording.on_session()
        self.frame_camera(clients=True)

    def set_static_visible(self, visible: bool) -> None:
        """Show or hide what inspection and authoring draw (hidden while a trial plays)."""
        if self.object_handle is not None:
            self.object_handle.visible = visible
        self.candidates.set_visible(visible)
        self.authoring.set_visible(visible)

    # ------------------------------------------------------------------ selection

    def selected_candidate(self) -> Candidate | None:
        """The candidate selected in the candidates panel."""
        return self.candidates.selected_candidate()


def _nice_cell(size: float) -> float:
    """A grid cell of 1, 2 or 5 times a power of ten, about a fifth of the object's size."""
    target = max(size / 5.0, 1e-4)
    power = 10.0 ** np.floor(np.log10(target))
    for factor in (1.0, 2.0, 5.0, 10.0):
        if factor * power >= target:
            return float(factor * power)
    return float(10.0 * power)


def run_in_thread(target: Any, *args: Any, name: str = "studio-task") -> threading.Thread:
    """Start `target(*args)` on a daemon thread (the GUI must never wait for long work)."""
    thread = threading.Thread(target=target, args=args, name=name, daemon=True)
    thread.start()
    return thread
