"""Sources panel: where the candidates come from. Generate them (sampler parameters in the GUI), open a
run folder under the output root, or upload a mesh (which opens in a run folder of its own).

New candidates go to `on_candidates`, a new session to `open_session`: the app wires both (to the
candidates panel and to the studio's session switch)."""

from __future__ import annotations

import contextlib
import dataclasses
import os
import shutil
import tempfile
import threading
from pathlib import Path
from typing import Callable

import viser

from graspstudio.core.config import SamplerConfig
from graspstudio.core.errors import InputError, ObjectError
from graspstudio.core.formats.fileio import fsync_directory
from graspstudio.core.geometry.mesh import CAD_EXTENSIONS, MESH_EXTENSIONS
from graspstudio.core.geometry.objects import prepare_object
from graspstudio.core.run.claim import holds_run
from graspstudio.core.run.folder import default_run_dir
from graspstudio.core.sampling.explain import SamplerReport, explain_lines
from graspstudio.core.sampling.sampler import sample_candidates
from graspstudio.core.vocabulary import SAMPLING_MODES, Candidate, SamplingMode
from graspstudio.studio.bounds import bounded_int
from graspstudio.studio.context import StudioContext
from graspstudio.studio.guard import limit_uploads
from graspstudio.studio.paths import inside, sanitize_file_name
from graspstudio.studio.session import Session, find_run_folders

NO_RUN_FOLDERS = "(none)"
SETTINGS_SECTIONS = ("sampler", "trial", "score", "physics", "robustness")
"""The config sections the Run settings folder lists (the sampler and the trial protocol)."""


def sampling_text(report: SamplerReport) -> str:
    """The sampler's report as the panel shows it: for an empty or thin result its headline first, then the
    coverage, the rejections by rule, the nearest misses and what to try, as the CLI prints them."""
    lines = explain_lines(report)
    title = f"**Sampling: {report.candidates} candidates**"
    if report.thin:
        title, lines = f"**Sampling: {lines[0]}**", lines[1:]
    return "\n".join([title, *(f"- {line}" for line in lines)])


def run_settings_text(session: Session) -> str:
    """The session's gripper and its run's sampler and protocol settings, as markdown lines."""
    config = session.spec.config
    lines = [f"- gripper: **{session.gripper.name}** ({session.spec.gripper})"]
    for section in SETTINGS_SECTIONS:
        values = getattr(config, section, None)
        if values is None or not dataclasses.is_dataclass(values):
            continue
        fields = ", ".join(f"{f.name} {getattr(values, f.name)}" for f in dataclasses.fields(values))
        lines.append(f"- **{section}**: {fields}")
    return "\n".join(lines)


class SourcesPanel:
    """Generate, Open and Upload; the object and run folder the studio shows now."""

    def __init__(
        self,
        context: StudioContext,
        *,
        on_candidates: Callable[[list[Candidate]], None],
        open_session: Callable[[Session], None],
        container: viser.GuiTabHandle | None = None,
    ) -> None:
        self.context = context
        self.container = container
        """Where the panel is (its folders are built there again when they fold away)."""
        self.on_candidates = on_candidates
        self.open_session = open_session
        self.generating = False
        self.generate_message = ""
        gui = context.server.gui
        self.info = gui.add_markdown("")
        # What the sampling said, kept on the panel (a notification closes itself): why a result is thin.
        self.sampling = gui.add_markdown("", visible=False)
        with gui.add_folder("Run settings", expand_by_default=False):
            self.settings = gui.add_markdown("")
        self.refused_uploads: list[tuple[str, int]] = []
        """(file name, declared size) of uploads refused at their start for their size."""
        self._build_generate()
        self._build_open()
        limit_uploads(context.server, max_bytes=lambda: self.context.max_upload_bytes, refused=self._refused_upload)
        # A tab that goes away mid-upload must not leave the button disabled for the others.
        context.server.on_client_disconnect(lambda _client: setattr(self.upload, "disabled", False))
        self.on_session()

    # ------------------------------------------------------------------ the Generate and Open folders

    def _build_generate(self, order: float | None = None) -> None:
        gui = self.context.server.gui
        with gui.add_folder("Generate", expand_by_default=False, order=order) as self.generate_folder:
            sampler = self.context.session.spec.config.sampler
            self.mode = gui.add_dropdown("Mode", SAMPLING_MODES, initial_value=SamplingMode.OUTER)
            self.num_samples = gui.add_number("Surface samples", sampler.num_samples, min=1, max=100000, step=1)
            self.num_orientations = gui.add_number("Orientations", sampler.num_orientations, min=1, max=64, step=1)
            self.num_placements = gui.add_number("Placements", sampler.num_placements, min=1, max=64, step=1)
            self.max_candidates = gui.add_number("Max candidates", sampler.max_candidates, min=1, max=100000, step=1)
            self.seed = gui.add_number("Seed", sampler.seed, min=0, max=2**31 - 1, step=1)
            self.generate_button = gui.add_button("Generate candidates", icon=viser.Icon.WAND)
            self.generate_button.on_click(lambda event: self.generate_async(client=event.client))

    def _build_open(self, order: float | None = None) -> None:
        gui = self.context.server.gui
        with gui.add_folder("Open", expand_by_default=False, order=order) as self.open_folder:
            self.run_folders = gui.add_dropdown("Run folder", self._run_folder_options())
            self.refresh_button = gui.add_button("Refresh list", icon=viser.Icon.REFRESH)
            self.refresh_button.on_click(lambda _: self.refresh_run_folders())
            self.load_button = gui.add_button("Load run folder", icon=viser.Icon.FOLDER_OPEN)
            self.load_button.on_click(lambda event: self.load_run_async(self.run_folders.value, client=event.client))
            self.upload = gui.add_upload_button(
                "Upload mesh",
                icon=viser.Icon.UPLOAD,
                hint=f"STL, OBJ, PLY, GLB/GLTF, OFF or STEP, at most {self.context.max_upload_bytes / 1e6:.0f} MB",
            )
            self.upload.on_upload(
                lambda event: self.upload_async(
                    event.target.value.name, event.target.value.content, client=event.client
                )
            )

    def collapse_folders(self) -> None:
        """Fold Generate and Open away (once a run is loaded). viser 1.1.1 folds a folder only when it
        is created (`expand_by_default`; the open state lives in each browser), so both are built
        again, in the same places, with the loaded run's sampler settings."""
        generate_order, open_order = self.generate_folder.order, self.open_folder.order
        self.generate_folder.remove()
        self.open_folder.remove()
        with self.container if self.container is not None else contextlib.nullcontext():
            self._build_generate(order=generate_order)
            self._build_open(order=open_order)

    # ------------------------------------------------------------------ session

    def on_session(self) -> None:
        """Show the current object, gripper and run folder."""
        session = self.context.session
        self.info.content = (
            f"**{session.prepared.name}** ({session.prepared.source_path.name}, {session.prepared.units}) · "
            f"gripper **{session.gripper.name}**  \nrun folder `{session.folder.path}`"
        )
        self.settings.content = run_settings_text(session)
        self.show_sampling(session.sampler_report)

    def show_sampling(self, report: SamplerReport | None) -> None:
        """Show what a sampling said (hidden when nothing is known)."""
        self.sampling.content = "" if report is None else sampling_text(report)
        self.sampling.visible = report is not None

    def _run_folder_options(self) -> tuple[str, ...]:
        names = tuple(p.name for p in find_run_folders(self.context.out_root))
        return names or (NO_RUN_FOLDERS,)

    def refresh_run_folders(self) -> None:
        """Re-list the run folders under the output root."""
        self.run_folders.options = self._run_folder_options()

    # ------------------------------------------------------------------ generate

    def sampler_config(self) -> SamplerConfig:
        """The session's sampler config with the GUI's values."""
        base = self.context.session.spec.config.sampler
        return dataclasses.replace(
            base,
            num_samples=bounded_int(self.num_samples),
            num_orientations=bounded_int(self.num_orientations),
            num_placements=bounded_int(self.num_placements),
            max_candidates=bounded_int(self.max_candidates),
            seed=bounded_int(self.seed),
        )

    def generate(self) -> int:
        """Sample candidates with the GUI's parameters (blocking), save them in the run folder and show
        them; returns how many were found."""
        context = self.context
        session = context.session
        result = sample_candidates(
            session.prepared, session.gripper.finger_geometry, self.sampler_config(), mode=self.mode.value
        )
        candidates = list(result.candidates)
        with context.lock:
            session.save_candidates(candidates)
            session.sampler_report = result.report
            self.show_sampling(result.report)
            self.on_candidates(candidates)
        self.generate_message = result.message
        return len(candidates)

    def generate_async(self, *, client: viser.ClientHandle | None = None) -> threading.Thread | None:
        """Sample on a background thread, with a notification when done."""
        if self.generating:
            self.context.notify("Busy", "candidates are being generated", client=client)
            return None
        self.generating = True
        self.generate_button.disabled = True

        def work() -> None:
            try:
                n = self.generate()
                body = f"{n} candidates" + (f": {self.generate_message}" if self.generate_message else "")
                self.context.notify("Candidates generated", body, client=client)
            except Exception as exc:
                self.context.error(exc, client=client, title="Sampling failed")
            finally:
                self.generating = False
                self.generate_button.disabled = False

        return self.context.run_in_thread(work, name="studio-generate")

    # ------------------------------------------------------------------ open a run folder

    def load_run(self, name: str) -> Session:
        """Open a run folder (by name, under the output root) as the session (blocking)."""
        out_root = self.context.out_root
        path = out_root / name
        if name not in {p.name for p in find_run_folders(out_root)}:
            raise InputError("not a run folder under the studio's output root", path=path)
        session = Session.for_run(path)
        self.open_session(session)
        self.collapse_folders()
        return session

    def load_run_async(self, name: str, *, client: viser.ClientHandle | None = None) -> threading.Thread:
        """Open a run folder on a background thread."""

        def work() -> None:
            try:
                session = self.load_run(name)
                self.context.notify(
                    "Run folder loaded",
                    f"{len(session.candidates)} candidates, {len(session.results)} with results",
                    client=client,
                )
            except Exception as exc:
                self.context.error(exc, client=client, title="Cannot load the run folder")

        return self.context.run_in_thread(work, name="studio-load")

    # ------------------------------------------------------------------ upload a mesh

    def accept_upload(self, name: str, content: bytes) -> Session:
        """Take an uploaded mesh (size and type checked), save it in its own run folder and open it."""
        context = self.context
        limit = context.max_upload_bytes
        if len(content) > limit:
            raise InputError(
                f"{name}: {len(content) / 1e6:.1f} MB is more than the upload limit of {limit / 1e6:.0f} MB"
            )
        if not content:
            raise InputError(f"{name}: the file is empty")
        safe = sanitize_file_name(name)
        extension = Path(safe).suffix.lower().lstrip(".")
        if extension not in MESH_EXTENSIONS + CAD_EXTENSIONS:
            raise InputError(f"{name}: not a mesh file (use one of {', '.join(MESH_EXTENSIONS + CAD_EXTENSIONS)})")
        current = context.session
        folder = self._upload_folder(Path(safe).stem, content, current.gripper.name)
        folder.mkdir(parents=True, exist_ok=True)
        path = inside(folder, safe)
        # Prepared from a temporary folder first: the run's mesh is replaced only by one that prepares.
        staging = Path(tempfile.mkdtemp(prefix=".upload-", dir=folder))
        try:
            staged = staging / safe
            staged.write_bytes(content)
            try:
                prepare_object(staged, current.spec.config.object)
            except Exception as exc:
                if isinstance(exc, InputError):
                    raise type(exc)(f"{name}: {exc.problem}") from None
                raise ObjectError(f"{name}: cannot be used ({exc})") from None
            os.replace(staged, path)
            fsync_directory(folder)
        finally:
            shutil.rmtree(staging, ignore_errors=True)
            with contextlib.suppress(OSError):
                folder.rmdir()  # a folder made for an upload that was refused (only if empty)
        session = Session.for_object(path, gripper=current.spec.gripper, config=current.spec.config, run_dir=folder)
        self.open_session(session)
        return session

    def _upload_folder(self, stem: str, content: bytes, gripper_name: str) -> Path:
        """`<out>/<stem>__<gripper>/`, or `<stem>-2__...` and on when that folder holds a run of another mesh."""
        for n in range(1, 1000):
            name = stem if n == 1 else f"{stem}-{n}"
            folder = default_run_dir(name, gripper_name, self.context.out_root)
            existing = [p for p in folder.glob(f"{stem}.*") if p.is_file()] if folder.is_dir() else []
            if not (folder.is_dir() and holds_run(folder)) or any(p.read_bytes() == content for p in existing):
                return folder
        raise InputError(f"too many run folders named {stem}")

    def _refused_upload(self, client_id: int, filename: str, size_bytes: int) -> None:
        """An upload declared over the limit: refused before its bytes came, said to its tab."""
        limit = self.context.max_upload_bytes
        self.refused_uploads.append((filename, size_bytes))
        client = self.context.server.get_clients().get(client_id)
        self.context.error(
            InputError(f"{filename}: {size_bytes / 1e6:.1f} MB is more than the upload limit of {limit / 1e6:.0f} MB"),
            client=client,
            title="Upload rejected",
        )
        self.upload.disabled = False

    def upload_async(self, name: str, content: bytes, *, client: viser.ClientHandle | None = None) -> threading.Thread:
        """Handle an upload on a background thread (preparing a mesh can take seconds)."""

        def work() -> None:
            try:
                session = self.accept_upload(name, content)
                self.context.notify(
                    "Mesh loaded", f"{session.prepared.name}: " + "; ".join(session.prepared.report), client=client
                )
            except Exception as exc:
                self.context.error(exc, client=client, title="Upload rejected")

        return self.context.run_in_thread(work, name="studio-upload")
