"""The browser studio (docs/design.md §11): one `Studio` owns the viser server and the session it shows.

The viser world frame is the object's own (CAD) frame: the object mesh sits at the identity, candidate
markers and the authoring gizmo are `object_T_gripper` poses. A played trial is drawn under `/sim`,
whose pose maps the simulation world into that frame (see `PlaybackPanel`).

Every GUI element is shared by all connected tabs (server-level handles), so several tabs see the
same session; nothing is kept per tab, so a closed tab leaves nothing behind.

The app composes the panels: each gets the shared `StudioContext` (server, lock, session,
notifications, background threads), the observable `Selection` where it needs the selected candidate,
and callbacks for what it asks of the rest ("play this candidate", "show these candidates", "open this
session"). No panel imports the app or another panel.

Each panel is composed of parts that own their state and controls (`studio.candidates.markers`,
`studio.playback.drawing`); handles are kept as attributes of the panel or part that owns them, and every
button's work is a public method, so tests drive the studio in-process (setting `handle.value` runs its
callbacks) as well as in a browser.
"""

from __future__ import annotations

import contextlib
import io
import secrets
import socket
from pathlib import Path

import numpy as np
import viser

from graspstudio import assets
from graspstudio.core.config import Config
from graspstudio.core.errors import InputError
from graspstudio.core.geometry.objects import PreparedObject
from graspstudio.core.grippers import DEFAULT_GRIPPER
from graspstudio.core.vocabulary import Candidate, TrialResult
from graspstudio.studio.context import StudioContext
from graspstudio.studio.guard import guard_port, release_port
from graspstudio.studio.markers import OBJECT_COLOUR
from graspstudio.studio.messages import guard_messages
from graspstudio.studio.page_script import install_page_script, page_script
from graspstudio.studio.panels.authoring import AuthoringPanel
from graspstudio.studio.panels.candidates import CandidatesPanel
from graspstudio.studio.panels.playback import KEYS, PlaybackPanel
from graspstudio.studio.panels.recording import RecordingPanel
from graspstudio.studio.panels.share import SharePanel
from graspstudio.studio.panels.sources import SourcesPanel
from graspstudio.studio.player import TrialPlayer
from graspstudio.studio.selection import Selection
from graspstudio.studio.serving import DEFAULT_HOST, DEFAULT_MAX_UPLOAD_BYTES, DEFAULT_PORT, LOCAL_HOSTS
from graspstudio.studio.session import Session, is_run_folder

__all__ = ["DEFAULT_HOST", "DEFAULT_MAX_UPLOAD_BYTES", "DEFAULT_PORT", "LOCAL_HOSTS", "Studio", "open_session"]


def open_session(
    source: str | Path | None,
    *,
    gripper: str = DEFAULT_GRIPPER,
    config: Config | None = None,
    out_root: str | Path = "out",
) -> Session:
    """A session on a mesh file or an existing run folder (None: the bundled default object)."""
    if source is not None and Path(source).is_dir():
        if not is_run_folder(source):
            raise InputError("is a folder but not a run folder (no run.json)", path=source)
        return Session.for_run(source)
    return Session.for_object(
        source if source is not None else assets.object_path(), gripper=gripper, config=config, out_root=out_root
    )


def _free_port(host: str, port: int) -> int:
    """The first port from `port` on that can be bound on `host` (viser would take the same one)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    for candidate in range(port, min(port + 1000, 65536)):
        with socket.socket(family, socket.SOCK_STREAM) as probe:
            try:
                probe.bind((host, candidate))
            except OSError:
                continue
            return candidate
    return port


class Studio:
    """The studio: a viser server, the current session, the selection and the panels (sources and
    candidates, playback, authoring, recording), wired together."""

    def __init__(
        self,
        *,
        source: str | Path | None = None,
        gripper: str = DEFAULT_GRIPPER,
        config: Config | None = None,
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        out_root: str | Path | None = None,
        workers: int | None = None,
        max_upload_bytes: int = DEFAULT_MAX_UPLOAD_BYTES,
        session: Session | None = None,
        token: str | None = None,
    ) -> None:
        if out_root is None:
            out_root = Path(source).parent if source is not None and Path(source).is_dir() else Path("out")
        out_root = Path(out_root)
        session = session or open_session(source, gripper=gripper, config=config, out_root=out_root)
        self.host = host
        # A studio reachable from other machines needs the token in its URL; a local one is guarded
        # by the Host/Origin checks alone (studio/origin_guard.py).
        self.token = token if token is not None else (None if host in LOCAL_HOSTS else secrets.token_urlsafe(16))
        port = _free_port(host, port)
        guard_port(port, host=host, token=self.token)  # before viser listens: no unguarded moment
        # viser prints a banner of its own; the CLI prints the URL.
        with contextlib.redirect_stdout(io.StringIO()):
            server = viser.ViserServer(host=host, port=port, label="graspstudio", verbose=False)
        if server.get_port() != port:  # another process took the port in between
            guard_port(server.get_port(), host=host, token=self.token)
        self.messages = guard_messages(server)  # every client message checked before viser applies it
        self.context = StudioContext(
            server=server, session=session, out_root=out_root, workers=workers, max_upload_bytes=int(max_upload_bytes)
        )
        self.server = server
        self.lock = self.context.lock
        """Guards the session and the candidate set against the GUI, validation and playback threads."""
        self.selection = Selection()
        """The selected candidate: the candidates panel sets it, playback and recording read it."""
        server.gui.configure_theme(control_width="large", show_share_button=False)
        server.scene.set_up_direction("+z")
        self.context.configure_lighting(full=False)
        self.object_handle: viser.MeshHandle | None = None
        self.grid_handle: viser.GridHandle | None = None
        self.object_frame_handle: viser.FrameHandle | None = None
        self._add_object()
        context, selection = self.context, self.selection
        self.tabs = server.gui.add_tab_group()
        with self.tabs.add_tab("Candidates", icon=viser.Icon.LIST) as candidates_tab:
            # The selection's details first; where candidates come from below (collapsed).
            self.candidates = CandidatesPanel(
                context, selection, back=self._back_to_candidates, reset_view=lambda: self.frame_camera(clients=True)
            )
            self.sources = SourcesPanel(
                context, on_candidates=self._show_candidates, open_session=self.set_session, container=candidates_tab
            )
        with self.tabs.add_tab("Play", icon=viser.Icon.PLAYER_PLAY):
            self.playback = PlaybackPanel(
                context,
                selection,
                show_static=self.set_static_visible,
                show_grid=self.set_grid_visible,
                candidates=self.candidate_list,
            )
            self.share = SharePanel(context, trial=self.playback.trial_to_share)
        with self.tabs.add_tab("Author", icon=viser.Icon.HAND_GRAB):
            self.authoring = AuthoringPanel(
                context,
                play=self.play,
                selection=selection,
                on_ghost_shown=self.candidates.set_authoring,
                on_ground_truth=self.candidates.set_ground_truth,
                leave_trial=self.playback.unload,
            )
        with self.tabs.add_tab("Record", icon=viser.Icon.VIDEO):
            self.recording = RecordingPanel(context, target=self.trial_to_record)
        selection.subscribe(lambda _: self.recording.refresh())
        # viser gives an element's DOM node the element's uuid as its id (no public name for it).
        script = page_script(
            tick_slider=self.playback.scrubber._impl.uuid,
            keys=KEYS,
            commit_on_enter=(self.candidates.picker.id_field._impl.uuid,),
        )
        install_page_script(self.server, script)
        self._route_object_clicks()
        self.frame_camera()

    # ------------------------------------------------------------------ wiring

    def _show_candidates(self, candidates: list[Candidate]) -> None:
        """New candidates from the sources panel (sampled: no results yet) go to the candidates panel."""
        self.candidates.set_candidates(candidates)

    def play(self, candidate: Candidate) -> TrialPlayer:
        """Play `candidate`'s trial in the playback panel, from the start."""
        return self.playback.load(candidate, autoplay=True)

    def candidate_list(self) -> list[tuple[Candidate, TrialResult | None]]:
        """The candidates shown and their results (what playback offers to compare with)."""
        candidate_set = self.candidates.set
        results = list(candidate_set.results) + [None] * (len(candidate_set.candidates) - len(candidate_set.results))
        return list(zip(candidate_set.candidates, results, strict=True))

    def trial_to_record(self) -> Candidate | None:
        """What the recording panel records: the selected candidate (it follows the selection), else
        the trial loaded in playback (an authored grasp under test)."""
        return self.selection.candidate or self.playback.candidate

    def _back_to_candidates(self) -> None:
        """The candidates panel's "Back to candidates": unload the played trial."""
        self.playback.unload()

    def _route_object_clicks(self) -> None:
        """Clicks (and, in snap mode, drags) on the object mesh go to the authoring panel."""
        if self.object_handle is not None:
            self.authoring.attach_object(self.object_handle)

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
        return f"http://{host}:{self.port}" + (f"/{self.token}/" if self.token else "")

    @property
    def session(self) -> Session:
        """The session shown now."""
        return self.context.session

    @property
    def out_root(self) -> Path:
        """Where run folders are created and listed."""
        return self.context.out_root

    def stop(self) -> None:
        """Stop playback and the server."""
        self.playback.shutdown()
        self.server.stop()
        release_port(self.port)

    def __enter__(self) -> "Studio":
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ------------------------------------------------------------------ scene

    @property
    def prepared(self) -> PreparedObject:
        """The current prepared object."""
        return self.context.prepared

    def object_bounds(self) -> np.ndarray:
        """(2, 3) bounds of the object mesh in its own frame."""
        return self.context.object_bounds()

    def _add_object(self) -> None:
        mesh = self.session.prepared.mesh
        bounds = self.object_bounds()
        size = self.context.object_size()
        self.object_handle = self.server.scene.add_mesh_simple(
            "/object",
            vertices=np.asarray(mesh.vertices, dtype=np.float32),
            faces=np.asarray(mesh.faces, dtype=np.uint32),
            color=OBJECT_COLOUR,
            flat_shading=False,
            side="double",
        )
        self.object_frame_handle = self.server.scene.add_frame(
            "/object_frame",
            axes_length=0.5 * size,
            axes_radius=0.01 * size,
            origin_radius=0.02 * size,
        )
        cell = _nice_cell(size)
        extent = 20.0 * cell * 5
        self.grid_handle = self.server.scene.add_grid(
            "/grid",
            width=extent,
            height=extent,
            cell_size=cell,
            section_size=5 * cell,
            position=(0.0, 0.0, float(bounds[0][2]) - 0.5 * size),
            shadow_opacity=0.0,
        )

    def frame_camera(self, clients: bool = False) -> None:
        """Frame the camera on the object (for new tabs; with `clients`, also move open tabs' cameras)."""
        bounds = self.object_bounds()
        centre = 0.5 * (bounds[0] + bounds[1])
        size = self.context.object_size()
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
            self.context.session = session
            self._add_object()
            self.sources.on_session()
            self.candidates.on_session()
            self.playback.on_session()
            self.authoring.on_session()
            self._route_object_clicks()
        self.frame_camera(clients=True)

    def set_static_visible(self, visible: bool) -> None:
        """A trial is loaded (False) or unloaded (True): the static object and the ghost give way to the
        simulated ones, the markers are hidden under a "trial loaded" banner."""
        if self.object_handle is not None:
            self.object_handle.visible = visible
        self.candidates.set_trial(None if visible else self.playback.candidate)
        self.authoring.set_visible(visible)
        self.recording.refresh()

    def set_grid_visible(self, visible: bool) -> None:
        """Show or hide the floor grid (playback hides it while a trial plays)."""
        if self.grid_handle is not None:
            self.grid_handle.visible = visible


def _nice_cell(size: float) -> float:
    """A grid cell of 1, 2 or 5 times a power of ten, about a fifth of the object's size."""
    target = max(size / 5.0, 1e-4)
    power = 10.0 ** np.floor(np.log10(target))
    for factor in (1.0, 2.0, 5.0, 10.0):
        if factor * power >= target:
            return float(factor * power)
    return float(10.0 * power)
