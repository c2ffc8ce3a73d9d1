"""MP4 debug recordings of trials (DESIGN §8 HST, §12), headless on CPU.

A recording replays one trial through the engine's single stepping function (`start_trial`, then
`step_trial` tick by tick) and renders the state between ticks with `mujoco.Renderer`, so the recorded
result is exactly `run_trial`'s. There is no second physics loop: rendering only reads `MjData`.

Frame timing: frame k shows the trial at the tick nearest k / fps (ticks are 20 ms), from the placement
(frame 0) to the end of the trial, so a trial of T seconds has floor(T × fps) + 1 frames (a full 2.7 s
trial at 30 fps: 82); the last frame of a full trial shows its end and outcome. A trial that ends early
(fall, no_contact, collision, unstable) gets a short tail (`tail_s`) of its final state.

Frames: a free camera framing the gripper and the object over the whole lift (or tracking their
midpoint) against a light wall with a 2 cm grid (a height reference for the lift), an optional second
side view, shadows off by default, optional contact points and forces, and a text overlay (OpenCV) with
phase, time, running score and outcome. Written with imageio as H.264
yuv420p (+faststart), which browsers and common players open; a temp file is renamed at the end.

The GL backend (`MUJOCO_GL`) is chosen by `core.render.backend` before mujoco is imported.
"""

from __future__ import annotations

import copy
import math
import os
import re
import statistics
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Iterator, Sequence

import mujoco
import numpy as np

from graspstudio import assets
from graspstudio.core.formats.candidates import Candidate
from graspstudio.core.run.executors import Executor, SceneSpec
from graspstudio.core.render.backend import RenderError, renderer_failure_message, require_rendering
from graspstudio.core.sim.scene import Scene
from graspstudio.core.sim.trial import TrialResult, TrialState, run_trial, start_trial, step_trial, trial_result
from graspstudio.core.vocabulary import Outcome, Phase

DEFAULT_RECORDINGS_DIR = Path("recordings")
DEFAULT_CRF = 23
RECORD_WHICH = ("all", "failures")
"""`validate --record`: every trial, or only those whose outcome is not `good`."""

# Camera: looking along world +y (the finger-width axis) sees both fingers close from the sides; the
# side view looks along world +x (the closing axis). Slightly from above.
MAIN_AZIMUTH_DEG = 90.0
SIDE_AZIMUTH_DEG = 0.0
ELEVATION_DEG = -15.0
FRAME_MARGIN = 1.3
BACKDROP_RGBA = (0.80, 0.81, 0.83, 1.0)
GRID_RGBA = (0.70, 0.71, 0.74, 1.0)
GRID_SPACING_M = 0.02
"""Backdrop grid spacing (x5 for parts larger than 30 cm)."""
OUTCOME_RGB = {
    Outcome.GOOD: (70, 210, 90),
    Outcome.DISCOVERY: (80, 200, 240),
    Outcome.BAD: (245, 170, 50),
    Outcome.FALL: (245, 70, 60),
    Outcome.COLLISION: (245, 70, 60),
    Outcome.NO_CONTACT: (245, 70, 60),
    Outcome.UNSTABLE: (200, 90, 240),
}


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


@dataclass(frozen=True)
class Recording:
    """A written recording and the trial it shows."""

    path: Path
    result: TrialResult
    frames: int
    fps: int
    wall_s: float
    """Wall time of the whole recording: renderer, trial, rendering, encoding."""

    @property
    def duration_s(self) -> float:
        """Video length."""
        return self.frames / self.fps


def default_recording_name(object_name: str, gripper_name: str, candidate_id: int, outcome: str) -> str:
    """`<object>__<gripper>__c<id>__<outcome>.mp4` (file-name-safe)."""

    def safe(text: str) -> str:
        return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("._") or "x"

    return f"{safe(object_name)}__{safe(Path(gripper_name).stem)}__c{candidate_id}__{safe(outcome)}.mp4"


# --------------------------------------------------------------------------------------------------
# Frames


@dataclass
class _View:
    camera: mujoco.MjvCamera
    azimuth_deg: float
    backdrop_pos: np.ndarray = field(default_factory=lambda: np.zeros(3))
    grid_half: tuple[float, float] = (0.1, 0.1)
    """(across, vertical) half extent of the backdrop grid: what the camera sees of the wall, and a margin."""
    background: np.ndarray | None = None
    """The backdrop alone, rendered once for a fixed camera and laid behind each frame."""


def visible_bounds(scene: Scene, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
    """World axis-aligned box around the visible gripper and object geoms in the current state."""
    model = scene.model
    geoms = np.flatnonzero(
        (model.geom_bodyid != 0) & (model.geom_group < 3) & (model.geom_type != mujoco.mjtGeom.mjGEOM_PLANE)
    )
    if geoms.size == 0:
        geoms = np.flatnonzero(model.geom_bodyid != 0)
    aabb = model.geom_aabb[geoms]
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    local = aabb[:, None, :3] + signs[None] * aabb[:, None, 3:]
    rot = data.geom_xmat[geoms].reshape(-1, 3, 3)
    world = np.einsum("nij,nkj->nki", rot, local) + data.geom_xpos[geoms][:, None, :]
    return world.min(axis=(0, 1)), world.max(axis=(0, 1))


def _camera_distance(
    lo: np.ndarray, hi: np.ndarray, azimuth_deg: float, fovy_deg: float, aspect: float, top_fraction: float = 0.0
) -> tuple[float, float]:
    """(distance, visible half height at the look-at point) that fit the box below a top band of the image."""
    extent = hi - lo
    az = math.radians(azimuth_deg)
    forward, across = np.array([math.cos(az), math.sin(az)]), np.array([-math.sin(az), math.cos(az)])
    width = abs(across[0]) * extent[0] + abs(across[1]) * extent[1]
    depth = abs(forward[0]) * extent[0] + abs(forward[1]) * extent[1]
    half = FRAME_MARGIN * max(0.5 * extent[2], 0.5 * width / aspect, 0.01) / (1.0 - top_fraction)
    return half / math.tan(math.radians(0.5 * fovy_deg)) + 0.5 * depth, half


class TrialRenderer:
    """Renders the states of trials of one scene as RGB frames. Create, use and `close` it in one thread.

    Rendering uses a copy of the scene's model whose visual settings (lights, offscreen buffer, contact
    scale, clip planes) are adjusted; the physics model is never touched.
    """

    def __init__(self, scene: Scene, options: RecordOptions | None = None) -> None:
        self.scene = scene
        self.options = options or RecordOptions()
        width, height = self.options.view_size
        model = copy.copy(scene.model)
        vis = model.vis
        vis.global_.offwidth = max(int(vis.global_.offwidth), width)
        vis.global_.offheight = max(int(vis.global_.offheight), height)
        # The parked object at z = 10 m inflates the model's extent; clip planes scale with it.
        model.stat.extent = max(1.0, 20.0 * scene.object.size_m)
        vis.headlight.ambient[:] = 0.35
        vis.headlight.diffuse[:] = 0.55
        vis.headlight.specular[:] = 0.15
        vis.map.force = max(scene.object.size_m, 0.02) / 100.0  # 100 N spans the object
        vis.quality.shadowsize = min(int(vis.quality.shadowsize), 1024)  # small shadow maps when shadows are on
        vis.map.shadowclip = max(0.4, 4.0 * scene.object.size_m) / model.stat.extent  # ... over the scene only
        # Fewer facets on round primitives (contact arrows above all): ~2x faster with --contacts on a CPU.
        vis.quality.numslices = min(int(vis.quality.numslices), 12)
        vis.quality.numstacks = min(int(vis.quality.numstacks), 4)
        # Nothing renders pure black, so that pure black marks the background (see `render`).
        model.geom_rgba[:, :3] = np.maximum(model.geom_rgba[:, :3], 0.03)
        if model.nmat:
            model.mat_rgba[:, :3] = np.maximum(model.mat_rgba[:, :3], 0.03)
        if self.options.contacts:
            visual = model.geom_bodyid == scene.object_body
            model.geom_rgba[visual, 3] = np.minimum(model.geom_rgba[visual, 3], 0.55)
        self._model = model
        self._option = mujoco.MjvOption()
        self._option.flags[mujoco.mjtVisFlag.mjVIS_CONTACTPOINT] = self.options.contacts
        self._option.flags[mujoco.mjtVisFlag.mjVIS_CONTACTFORCE] = self.options.contacts
        require_rendering()
        try:
            self._renderer = mujoco.Renderer(model, height=height, width=width)
        except Exception as exc:  # no usable GL: one line naming what to install
            raise RenderError(renderer_failure_message(exc)) from None
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.options.shadows
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        azimuths = [MAIN_AZIMUTH_DEG] + ([SIDE_AZIMUTH_DEG] if self.options.side_view else [])
        self._views = [_View(mujoco.MjvCamera(), az) for az in azimuths]
        # A fixed camera sees the same backdrop in every frame: render it once and lay it behind each frame
        # (~3x cheaper on a CPU than drawing the wall and its grid every frame). Shadows fall on the wall,
        # and a tracking camera moves against it: those draw it every frame.
        self._composite = not (self.options.track or self.options.shadows)
        self._background_option = mujoco.MjvOption()
        self._background_option.geomgroup[:] = 0
        self._background_option.sitegroup[:] = 0
        self._grid_spacing = GRID_SPACING_M
        self._lookat_raise = 0.0
        self._light_target = np.zeros(3)
        self.title = ""

    def start(self, state: TrialState, *, title: str = "") -> None:
        """Frame the cameras on the trial's placement (and the lift ahead, unless tracking)."""
        scene, data = self.scene, state.data
        lo, hi = visible_bounds(scene, data)
        if not self.options.track:
            hi = hi + np.array([0.0, 0.0, state.schedule.lift_height_m])
        centre = 0.5 * (lo + hi)
        width, height = self.options.view_size
        fovy = float(self._model.vis.global_.fovy)
        top = overlay_layout(height)[2] / height if self.options.overlay else 0.0
        self._lookat_raise = 0.0
        for view in self._views:
            camera = view.camera
            camera.type = mujoco.mjtCamera.mjCAMERA_FREE
            camera.azimuth = view.azimuth_deg
            camera.elevation = ELEVATION_DEG
            camera.distance, half = _camera_distance(lo, hi, view.azimuth_deg, fovy, width / height, top)
            # Centre the box in the part of the image below the overlay band.
            self._lookat_raise = max(self._lookat_raise, top * half)
            camera.lookat[:] = centre + np.array([0.0, 0.0, top * half])
            az = math.radians(view.azimuth_deg)
            behind = np.array([math.cos(az), math.sin(az), 0.0])
            offset = 0.5 * float(np.abs(hi - lo)[:2].max()) + 0.1 * camera.distance + 0.02
            view.backdrop_pos = centre + behind * offset
            seen = (camera.distance + offset) * math.tan(math.radians(0.5 * fovy)) / math.cos(math.radians(ELEVATION_DEG))
            slack = self.scene.config.trial.lift_height_m if self.options.track else 0.0
            view.grid_half = (1.3 * seen * width / height, 1.3 * seen + slack)
        self._light_target = centre
        size = max(float((hi - lo).max()), 0.05)
        self._grid_spacing = GRID_SPACING_M if size <= 0.3 else 5 * GRID_SPACING_M
        for view in self._views:
            view.background = None
            if self._composite:
                self._renderer.update_scene(data, view.camera, self._background_option)
                self._add_backdrop(view)
                self._add_light()
                view.background = self._renderer.render()
        self.title = title or (
            f"{scene.object.name} | {scene.gripper.name} | candidate {state.candidate.id} ({state.candidate.mode})"
        )

    def render(self, state: TrialState) -> np.ndarray:
        """One video frame (height x width x 3, uint8) of the trial's current state."""
        import cv2  # here, not at module level: commands that never render do not pay for the import

        images = []
        for view in self._views:
            if self.options.track:
                view.camera.lookat[:] = 0.5 * (
                    state.data.xpos[self.scene.g_ref_body] + state.data.xipos[self.scene.object_body]
                ) + np.array([0.0, 0.0, self._lookat_raise])
            self._renderer.update_scene(state.data, view.camera, self._option)
            if view.background is None:
                self._add_backdrop(view)
            self._add_light()
            image = self._renderer.render()
            if view.background is not None:  # pure black = nothing drawn there (cv2: ~30x faster than numpy)
                cv2.copyTo(view.background, cv2.inRange(image, _BLACK, _BLACK), image)
            images.append(image)
        frame = images[0] if len(images) == 1 else np.ascontiguousarray(np.concatenate(images, axis=1))
        if self.options.overlay:
            draw_overlay(frame, overlay_lines(state, self.title))
        return frame

    def _free_geom(self) -> mujoco.MjvGeom | None:
        scn = self._renderer.scene
        if scn.ngeom >= scn.maxgeom:
            return None
        geom = scn.geoms[scn.ngeom]
        scn.ngeom += 1
        return geom

    def _add_backdrop(self, view: _View) -> None:
        """A light wall behind the scene with a 2 cm grid: contrast, and a height reference for the lift."""
        az = math.radians(view.azimuth_deg)
        # Columns: across the view, away from the camera, up (a right-handed frame).
        rot = np.array([[math.sin(az), -math.cos(az), 0.0], [math.cos(az), math.sin(az), 0.0], [0.0, 0.0, 1.0]]).T
        geom = self._free_geom()
        if geom is None:
            return
        mujoco.mjv_initGeom(
            geom, mujoco.mjtGeom.mjGEOM_BOX, np.array([5.0, 0.001, 5.0]), view.backdrop_pos,
            rot.ravel(), np.array(BACKDROP_RGBA, dtype=np.float32),
        )
        across = rot[:, 0]
        front = view.backdrop_pos - rot[:, 1] * 0.0015
        span, half_z = view.grid_half
        lo_z, hi_z = front[2] - half_z, front[2] + half_z
        spacing = self._grid_spacing
        offsets = np.arange(math.floor(lo_z / spacing), math.ceil(hi_z / spacing) + 1) * spacing
        for z in offsets:  # horizontal lines
            geom = self._free_geom()
            if geom is None:
                return
            a = front + across * span
            b = front - across * span
            a[2] = b[2] = z
            _line(geom, a, b)
        centre_across = float(front @ across)
        steps = np.arange(math.floor((centre_across - span) / spacing), math.ceil((centre_across + span) / spacing) + 1)
        for s in steps * spacing:  # vertical lines
            geom = self._free_geom()
            if geom is None:
                return
            base = front + across * (s - centre_across)
            a, b = base.copy(), base.copy()
            a[2], b[2] = lo_z, hi_z
            _line(geom, a, b)

    def _add_light(self) -> None:
        """A directional key light from above the camera (it casts the shadows when they are on)."""
        scn = self._renderer.scene
        if scn.nlight >= len(scn.lights):
            return
        light = scn.lights[scn.nlight]
        scn.nlight += 1
        # Every field, as the slot is reused from frame to frame.
        light.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
        light.dir[:] = _KEY_LIGHT_DIR
        light.pos[:] = self._light_target - 1.0 * _KEY_LIGHT_DIR
        light.ambient[:] = 0.0
        light.diffuse[:] = 0.35
        light.specular[:] = 0.1
        light.attenuation[:] = (1.0, 0.0, 0.0)
        light.cutoff = 45.0
        light.exponent = 10.0
        light.bulbradius = 0.02
        light.intensity = 0.0
        light.range = 10.0
        light.softness = 0.0
        light.castshadow = int(self.options.shadows)
        light.headlight = 0
        light.id = -1
        light.texid = -1

    def close(self) -> None:
        """Free the GL context (call it in the thread that rendered)."""
        renderer = getattr(self, "_renderer", None)
        if renderer is not None:
            renderer.close()
            self._renderer = None

    def __enter__(self) -> "TrialRenderer":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_KEY_LIGHT_DIR = np.array([0.25, 0.6, -1.0]) / np.linalg.norm([0.25, 0.6, -1.0])
_BLACK = (0, 0, 0)
_ZEROS3 = np.zeros(3)
_EYE9 = np.eye(3).ravel()
_GRID_RGBA32 = np.array(GRID_RGBA, dtype=np.float32)


def _line(geom: mujoco.MjvGeom, a: np.ndarray, b: np.ndarray) -> None:
    """A grid line. The slot may hold a stale geom from an earlier frame: initialise every field first."""
    mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_LINE, _ZEROS3, _ZEROS3, _EYE9, _GRID_RGBA32)
    mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_LINE, 1.0, a, b)


def overlay_lines(state: TrialState, title: str = "") -> list[tuple[str, tuple[int, int, int]]]:
    """The overlay's text lines and their colours: title, time and phase, score, outcome."""
    white, grey = (255, 255, 255), (215, 215, 215)
    lines = [(title, grey)] if title else []
    phase = "done" if state.phase == Phase.DONE else state.phase
    lines.append((f"t = {state.time_s:4.2f} s   phase: {phase}", white))
    final = state.done and state.full_score is not None and state.outcome in (Outcome.GOOD, Outcome.DISCOVERY, Outcome.BAD)
    score = state.full_score if final else state.running_score()
    translation, rotation = state.drift()
    if state.done and state.outcome not in (Outcome.GOOD, Outcome.DISCOVERY, Outcome.BAD):
        score_text = "score 0" if state.outcome == Outcome.FALL else "score -"
    elif score is None:
        score_text = "score -"
    else:
        score_text = (
            f"score {score.score:.3f}  (v {score.speed_m_s * 1e3:.2f} mm/s, w {score.angular_speed_rad_s:.3f} rad/s)"
        )
    lines.append((f"{score_text}   drift {translation * 1e3:.1f} mm {math.degrees(rotation):.1f} deg", white))
    if state.done:
        failed = state.outcome not in (Outcome.GOOD, Outcome.DISCOVERY, Outcome.BAD) and state.reason
        lines.append((f"outcome: {state.outcome}" + (f" - {state.reason}" if failed else ""), OUTCOME_RGB.get(state.outcome or "", white)))
    else:
        lines.append(("outcome: running", grey))
    return lines


OVERLAY_LINES = 4


def overlay_layout(height: int, lines: int = OVERLAY_LINES) -> tuple[float, int, int]:
    """(font scale, line height px, band height px) of the overlay for a frame height."""
    scale = max(0.35, 0.45 * height / 480.0)
    line_h = int(round(20 * scale / 0.45))
    return scale, line_h, min(height, line_h * lines + line_h // 2)


def draw_overlay(frame: np.ndarray, lines: Sequence[tuple[str, tuple[int, int, int]]]) -> None:
    """Text lines on a darkened band at the top of an RGB frame (in place)."""
    import cv2

    height, width = frame.shape[:2]
    scale, line_h, band = overlay_layout(height, len(lines))
    frame[:band] = cv2.convertScaleAbs(frame[:band], alpha=0.35)
    for i, (text, colour) in enumerate(lines):
        y = line_h * (i + 1)
        cv2.putText(frame, _fit(text, width, scale), (8, y), cv2.FONT_HERSHEY_SIMPLEX, scale, colour, 1, cv2.LINE_AA)


def _fit(text: str, width: int, scale: float) -> str:
    """Cut a line that would run off the frame (about 19 px per character at scale 1)."""
    text = text.replace("\u03c9", "w").encode("ascii", "replace").decode("ascii")  # Hershey fonts are ASCII
    limit = max(8, int((width - 16) / (19.0 * scale)))
    return text if len(text) <= limit else text[: limit - 3] + "..."


# --------------------------------------------------------------------------------------------------
# Trial -> frames -> MP4


def trial_frames(state: TrialState, renderer: TrialRenderer, options: RecordOptions | None = None) -> Iterator[np.ndarray]:
    """Step the trial with `step_trial` and yield a frame at each frame time (the tick nearest k / fps).

    Ends with the trial; a trial that ended early gets `tail_s` more frames of its final state.
    """
    options = options or renderer.options
    tick_s, end_tick = state.schedule.tick_s, state.schedule.disturb_end  # = hold_end without the disturbance test
    last_k = math.floor(end_tick * tick_s * options.fps + 1e-9)
    for k in range(last_k + 1):
        # The tick nearest the frame time; the last frame shows the end of the trial (and its outcome).
        target_tick = end_tick if k == last_k else int(round(k / options.fps / tick_s))
        while state.tick < target_tick and not state.done:
            step_trial(state)
        if state.tick < target_tick and k > math.floor(state.time_s * options.fps + 1e-9):
            break  # the trial ended early, before this frame's time
        yield renderer.render(state)
    if state.tick < end_tick:  # early exit: show the final state a moment longer
        final = renderer.render(state)
        for _ in range(int(round(options.tail_s * options.fps))):
            yield final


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
    import imageio.v2 as imageio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".partial.mp4", dir=path.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    count = 0
    try:
        try:
            writer = imageio.get_writer(
                str(tmp), format="FFMPEG", mode="I", fps=fps, codec="libx264", pixelformat="yuv420p",
                quality=None, macro_block_size=1, ffmpeg_log_level="error",
                output_params=["-crf", str(int(crf)), "-preset", "veryfast", "-movflags", "+faststart"],
            )
        except Exception as exc:
            raise RenderError(f"cannot start the MP4 writer (imageio-ffmpeg): {' '.join(str(exc).split())[:200]}") from None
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


def record_trial(
    scene: Scene,
    candidate: Candidate,
    out: str | Path | None = None,
    options: RecordOptions | None = None,
    *,
    out_dir: str | Path = DEFAULT_RECORDINGS_DIR,
    renderer: TrialRenderer | None = None,
    data: mujoco.MjData | None = None,
    title: str = "",
) -> Recording:
    """Run one trial through `start_trial`/`step_trial`, rendering it to an MP4; return the recording.

    `out` is the MP4 path; by default `out_dir/<object>__<gripper>__c<id>__<outcome>.mp4`. A
    `renderer` (reused across trials) is used as given, else one is created here and closed.
    """
    begin = time.perf_counter()
    own = renderer is None
    renderer = renderer if renderer is not None else TrialRenderer(scene, options)
    options = renderer.options
    try:
        state = start_trial(scene, candidate, data=data)
        renderer.start(state, title=title)
        if out is not None:
            path, count = write_mp4(out, trial_frames(state, renderer, options), fps=options.fps, crf=options.crf)
        else:
            folder = Path(out_dir)
            name = lambda outcome: folder / default_recording_name(  # noqa: E731
                scene.object.name, scene.gripper.name, candidate.id, outcome
            )
            path, count = write_mp4(
                name("recording"), trial_frames(state, renderer, options), fps=options.fps, crf=options.crf,
                rename=lambda: name(state.outcome or "unfinished"),
            )
    finally:
        if own:
            renderer.close()
    return Recording(path=path, result=trial_result(state), frames=count, fps=options.fps, wall_s=time.perf_counter() - begin)


def same_result(a: TrialResult, b: TrialResult) -> bool:
    """Whether two results of one candidate agree in everything but wall time."""
    strip = lambda r: {k: v for k, v in r.to_dict().items() if k != "wall_time_s"}  # noqa: E731
    return strip(a) == strip(b)


class RecordingExecutor(Executor):
    """HST with recordings: trials run one after the other in this process, each (`which="all"`) or
    each non-good one (`which="failures"`) written to an MP4 in `out_dir`.

    With "failures" a trial runs first without rendering; when it is not good the same candidate is
    recorded (the trial is deterministic: the recording's result is the one reported). One renderer
    serves every recording and is closed at the end.
    """

    def __init__(
        self,
        scene: Scene | None = None,
        *,
        which: str = "all",
        out_dir: str | Path = DEFAULT_RECORDINGS_DIR,
        options: RecordOptions | None = None,
    ) -> None:
        if which not in RECORD_WHICH:
            raise ValueError(f"which must be one of {RECORD_WHICH}, got {which!r}")
        self._scene = scene
        self.which = which
        self.out_dir = Path(out_dir)
        self.options = options or RecordOptions()
        self.recordings: list[Recording] = []
        self.mismatches: list[int] = []
        """Candidates whose recorded result differed from the unrendered run (should never happen)."""
        self._renderer: TrialRenderer | None = None

    def start_renderer(self) -> None:
        """Create the renderer now, in the calling thread (it must be the one that runs the trials), so
        that a machine that cannot render says so before any work is done. Needs the scene."""
        if self._renderer is None and self._scene is not None:
            self._renderer = TrialRenderer(self._scene, self.options)

    def run(self, spec: SceneSpec, candidates: Sequence[Candidate]) -> Iterator[TrialResult]:
        """Run (and record) the trials in this process, yielding each result."""
        scene = self._scene if self._scene is not None else spec.build()
        data = scene.new_data()
        try:
            for candidate in candidates:
                plain = None
                if self.which == "failures":
                    plain = run_trial(scene, candidate, data=data)
                    if plain.outcome == Outcome.GOOD:
                        yield plain
                        continue
                if self._renderer is None:
                    self._renderer = TrialRenderer(scene, self.options)
                recording = record_trial(scene, candidate, renderer=self._renderer, data=data, out_dir=self.out_dir)
                self.recordings.append(recording)
                if plain is not None and not same_result(plain, recording.result):
                    self.mismatches.append(candidate.id)
                yield recording.result
        finally:
            self.close()

    def close(self) -> None:
        """Free the renderer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


# --------------------------------------------------------------------------------------------------
# Benchmark


def bench_recording(
    *, repeats: int = 3, options: RecordOptions | None = None, out_dir: str | Path | None = None
) -> float:
    """Median wall time (s) of recording one full 2.7 s trial to MP4 (default 30 fps, 640x480).

    The trial is the bundled bar grasped in the centre (outcome good, so it runs to the end of the
    hold). The scene is built first and not timed; each timed recording creates and closes its own
    renderer, steps the trial, renders, encodes and writes the file.
    """
    from graspstudio.core.config import Config
    from graspstudio.core.grippers import ParallelJawGripper
    from graspstudio.core.geometry.objects import prepare_object
    from graspstudio.core.sim.scene import build_scene
    from graspstudio.core.geometry.transforms import Pose, quat_from_axis_angle

    bar = assets.object_path("bar")
    config = Config()
    scene = build_scene(prepare_object(bar, config.object), ParallelJawGripper(), config)
    quat = quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), math.radians(90.0))
    candidate = Candidate(id=0, mode="outer", gripper_T_object=Pose.from_arrays([0.0, 0.0, -0.015], quat))
    times = []
    with tempfile.TemporaryDirectory(dir=out_dir) as folder:
        for i in range(max(1, repeats)):
            recording = record_trial(scene, candidate, Path(folder) / f"bench_{i}.mp4", options)
            if recording.result.outcome != Outcome.GOOD:
                raise RuntimeError(f"benchmark trial was {recording.result.outcome}, expected good")
            times.append(recording.wall_s)
    return statistics.median(times)
