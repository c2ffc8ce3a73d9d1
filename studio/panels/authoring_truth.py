"""The authoring panel's ground-truth list: the authored grasps added, selected (in the list or by a
click on their markers), deleted and undone, saved to and loaded from a grasps.xml (kind manual) inside
the run folder (a second Save overwrites), exported as isaac_grasp YAML, drawn as markers; the app
hears of every change (`on_ground_truth`).

`GroundTruthList` is a part of `AuthoringPanel` (panels/authoring.py): it owns the list, its file, its
markers and the "Add to ground truth" button and Ground truth folder, and is given the authored grasp to
add and a way to put the ghost at a listed one."""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np
import viser

from graspstudio.core.errors import InputError
from graspstudio.core.interop.isaac_grasp import isaac_grasp_text
from graspstudio.core.render.visual import gripper_marker_mesh
from graspstudio.core.run.folder import RUN_FILES
from graspstudio.core.transforms import Pose
from graspstudio.core.vocabulary import Candidate
from graspstudio.studio.context import StudioContext
from graspstudio.studio.groundtruth import DEFAULT_FILE, GroundTruth
from graspstudio.studio.paths import inside

TRUTH = "/author/truth"
TRUTH_COLOUR = (150, 20, 110)
"""Authored grasps: a deep magenta, the ghost's family but darker."""
NONE_OPTION = "(none)"


class GroundTruthList:
    """The authored grasps `ground_truth` and their list, file and markers.

    `authored()` is the grasp the ghost shows now (as a candidate), `tested_score()` the score of its
    last test when it still applies (None: untested), `colliding()` whether it collides as a trial would
    start it; `place(object_T_gripper, mode=..., opening_m=...)`
    puts the ghost at a listed grasp; `on_ground_truth(object_T_gripper poses)` hears of every change.
    """

    def __init__(
        self,
        *,
        context: StudioContext,
        authored: Callable[[], Candidate],
        tested_score: Callable[[], float | None],
        colliding: Callable[[], bool],
        place: Callable[..., None],
        on_ground_truth: Callable[[list[Pose]], None],
    ) -> None:
        self.context = context
        self.authored = authored
        self.tested_score = tested_score
        self.colliding = colliding
        self.place = place
        self.on_ground_truth = on_ground_truth
        self.ground_truth = GroundTruth()
        self.truth_markers: viser.BatchedMeshHandle | None = None
        self.last_export: str | None = None
        self.marker_vertices = np.zeros((0, 3))
        self.marker_faces = np.zeros((0, 3), dtype=np.int64)
        self._visible = True
        self._confirm_overwrite: Path | None = None
        gui = context.server.gui
        self.add_button = gui.add_button("Add to ground truth", icon=viser.Icon.PLUS, color="green")
        self.add_button.on_click(lambda event: self._add_clicked(event.client))
        with gui.add_folder("Ground truth"):
            self.list = gui.add_dropdown("Authored grasps", (NONE_OPTION,))
            self.select_button = gui.add_button("Select", hint="move the ghost to this grasp")
            self.select_button.on_click(lambda _: self.select(self.list_index()))
            self.delete_button = gui.add_button("Delete", icon=viser.Icon.TRASH, color="red")
            self.delete_button.on_click(lambda _: self.delete(self.list_index()))
            self.undo_button = gui.add_button("Undo", icon=viser.Icon.ARROW_BACK_UP, disabled=True)
            self.undo_button.on_click(lambda _: self.undo())
            self.file_name = gui.add_text("File (in the run folder)", DEFAULT_FILE)
            self.save_button = gui.add_button("Save", icon=viser.Icon.DEVICE_FLOPPY)
            self.save_button.on_click(lambda event: self._report(self.save, event.client, "Saved"))
            self.load_button = gui.add_button("Load", icon=viser.Icon.FOLDER_OPEN)
            self.load_button.on_click(lambda event: self._report(self.load, event.client, "Loaded"))
            self.list_text = gui.add_markdown("")
            self.export_button = gui.add_button(
                "Export isaac_grasp (YAML)",
                icon=viser.Icon.DOWNLOAD,
                hint="the list as `graspstudio export --format isaac_grasp` writes it, as a download",
            )
            self.export_button.on_click(lambda event: self._export_clicked(event.client))

    def on_session(self) -> None:
        """New session: the gripper's marker mesh, and the ground truth saved in the run folder (if any)."""
        session = self.context.session
        self.marker_vertices, self.marker_faces = gripper_marker_mesh(session.gripper.finger_geometry)
        self.ground_truth = GroundTruth()
        saved = session.folder.path / DEFAULT_FILE
        if saved.is_file():
            try:
                with session.reading():
                    self.ground_truth.load(saved, undoable=False)
            except Exception as exc:
                self.context.error(exc, title="Cannot read the saved ground truth")
        self._update_list()

    def set_visible(self, visible: bool) -> None:
        """Show or hide the authored grasps' markers (hidden while a trial plays)."""
        self._visible = visible
        if self.truth_markers is not None:
            self.truth_markers.visible = visible

    def add_current(self) -> int:
        """Add the authored grasp (the ghost's pose, mode and opening) to the ground truth; returns its index.
        One not tested at this pose is kept untested (no score), one that collides as a trial would start it
        is marked colliding: either is exported with confidence 0 and its flag."""
        grasp = self.authored()
        self.ground_truth.add(
            grasp.gripper_T_object,
            mode=grasp.mode,
            opening_m=grasp.opening_m,
            score=self.tested_score(),
            colliding=self.colliding(),
        )
        self._update_list(select=len(self.ground_truth) - 1)
        return len(self.ground_truth) - 1

    def _add_clicked(self, client: viser.ClientHandle | None) -> None:
        index = self.add_current()
        grasp = self.ground_truth.grasps[index]
        flags = [
            flag for flag, on in (("untested", grasp.score is None), ("colliding", grasp.authored_colliding)) if on
        ]
        if flags:
            self.context.notify(
                f"Added {' and '.join(flags)}",
                f"grasp {index} is kept {' and '.join(flags)}: exported with confidence 0 and flagged until it is "
                "tested at a free pose",
                client=client,
            )

    def list_index(self) -> int | None:
        """Index of the grasp chosen in the list."""
        value = self.list.value
        if value == NONE_OPTION:
            return None
        return int(value.split(":", 1)[0])

    def select(self, index: int | None) -> None:
        """Move the ghost to an authored grasp."""
        if index is None or not 0 <= index < len(self.ground_truth):
            return
        grasp = self.ground_truth.grasps[index]
        self.place(grasp.object_T_gripper, mode=grasp.mode, opening_m=grasp.opening_m)

    def delete(self, index: int | None) -> None:
        """Remove an authored grasp."""
        if index is None or not 0 <= index < len(self.ground_truth):
            return
        self.ground_truth.delete(index)
        self._update_list(select=min(index, len(self.ground_truth) - 1))

    def undo(self) -> bool:
        """Undo the last change to the list."""
        done = self.ground_truth.undo()
        self._update_list()
        return done

    def ground_truth_path(self) -> Path:
        """The file the Save and Load buttons use: the GUI's name, inside the run folder (checked)."""
        folder = self.context.session.folder.path
        path = inside(folder, self.file_name.value, suffixes=(".xml",))
        if path.name.lower() in RUN_FILES:
            raise InputError(f"{path.name!r} is one of the run's own outputs; choose another name for the ground truth")
        return path

    def save(self, *, overwrite: bool = False) -> Path:
        """Write the ground truth as grasps.xml (kind manual) in the run folder; returns the path.

        An existing file is overwritten only with `overwrite` or when Save is pressed a second time."""
        path = self.ground_truth_path()
        if path.exists() and not overwrite and self._confirm_overwrite != path:
            self._confirm_overwrite = path  # the next Save of this name overwrites it
            raise InputError(f"{path.name} exists: press Save again to overwrite it")
        self._confirm_overwrite = None
        session = self.context.session
        with session.writing():
            path.parent.mkdir(parents=True, exist_ok=True)
            self.ground_truth.save(
                path, prepared=session.prepared, gripper_name=session.spec.gripper, config=session.spec.config
            )
        return path

    def load(self) -> Path:
        """Replace the list with the grasps of the file (undoable); returns the path."""
        path = self.ground_truth_path()
        with self.context.session.reading():
            self.ground_truth.load(path)
        self._update_list(select=0 if len(self.ground_truth) else None)
        return path

    def _report(self, action: Callable[[], Path], client: viser.ClientHandle | None, title: str) -> None:
        try:
            path = action()
            self.context.notify(title, f"{len(self.ground_truth)} grasps: {path}", client=client)
        except Exception as exc:
            self.context.error(exc, client=client)

    def _label(self, index: int) -> str:
        grasp = self.ground_truth.grasps[index]
        opening = "" if grasp.opening_m is None else f", {grasp.opening_m * 1e3:.1f} mm"
        score = ", untested" if grasp.score is None else f", tested, score {grasp.score:.2f}"
        colliding = ", colliding" if grasp.authored_colliding else ""
        return f"{index}: {grasp.mode}{opening}{score}{colliding}"

    def export_isaac_grasp(self) -> tuple[str, str]:
        """The ground truth as isaac_grasp YAML (file name, text): core's writer with the defaults of
        `graspstudio export --format isaac_grasp` on the saved grasps.xml (object frame = the object
        file's name, pregrasp opening = the gripper's full opening)."""
        session = self.context.session
        text = isaac_grasp_text(
            self.ground_truth.renumbered(),
            object_frame=session.prepared.source_path.name,
            pregrasp_opening_m=float(session.gripper.finger_geometry.max_opening_m),
        )
        self.last_export = text
        return f"{Path(self.file_name.value).stem or 'ground_truth'}.yaml", text

    def _export_clicked(self, client: viser.ClientHandle | None) -> None:
        try:
            name, text = self.export_isaac_grasp()
            target = client if client is not None else self.context.server
            target.send_file_download(name, text.encode("utf-8"), save_immediately=True)
        except Exception as exc:
            self.context.error(exc, client=client, title="Export failed")

    def _draw_truth(self) -> None:
        """Every authored grasp as a marker (click one to move the ghost there)."""
        scene = self.context.server.scene
        grasps = self.ground_truth.grasps
        if self.truth_markers is not None:
            self.truth_markers.remove()
            self.truth_markers = None
        if not grasps:
            return
        poses = [g.object_T_gripper for g in grasps]
        fingers = self.context.session.gripper.finger_geometry
        scales = np.ones((len(grasps), 3), dtype=np.float32)
        scales[:, 0] = [1.0 if g.opening_m is None else max(g.opening_m, 0.004) / fingers.max_opening_m for g in grasps]
        self.truth_markers = scene.add_batched_meshes_simple(
            TRUTH,
            vertices=self.marker_vertices,
            faces=self.marker_faces,
            batched_wxyzs=np.array([p.quat for p in poses], dtype=np.float32),
            batched_positions=np.array([p.pos for p in poses], dtype=np.float32),
            batched_scales=scales,
            batched_colors=np.tile(np.array(TRUTH_COLOUR, dtype=np.uint8), (len(grasps), 1)),
            lod="off",
            material="toon3",
            opacity=0.8,
            flat_shading=True,
            cast_shadow=False,
            receive_shadow=False,
            visible=self._visible,
        )
        self.truth_markers.on_click(self._on_truth_click)

    def _on_truth_click(self, event: viser.SceneNodePointerEvent) -> None:
        if event.instance_index is not None and 0 <= event.instance_index < len(self.ground_truth):
            self._update_list(select=int(event.instance_index), redraw=False)
            self.select(int(event.instance_index))

    def _update_list(self, select: int | None = None, *, redraw: bool = True) -> None:
        labels = tuple(self._label(i) for i in range(len(self.ground_truth))) or (NONE_OPTION,)
        self.list.options = labels
        if select is not None and 0 <= select < len(self.ground_truth):
            self.list.value = labels[select]
        self.undo_button.disabled = not self.ground_truth.can_undo
        n = len(self.ground_truth)
        self.list_text.content = f"{n} authored grasp{'s' if n != 1 else ''} (kind manual)"
        if redraw:
            self._draw_truth()
            self.on_ground_truth([g.object_T_gripper for g in self.ground_truth.grasps])
