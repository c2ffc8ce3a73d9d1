"""The renderer of recordings: trial states as RGB frames with `mujoco.Renderer`, headless on CPU.

Rendering only reads `MjData`; it never steps the physics. A free camera frames the gripper and the
object over the whole lift (or tracks their midpoint) against a light wall with a 2 cm grid (a height
reference for the lift), with an optional second side view, shadows off by default, optional contact
points and forces, and the text overlay (`overlay.py`).

The GL backend (`MUJOCO_GL`) is chosen by `graspstudio.core.render.backend` when `graspstudio.core` is
imported, before anything imports mujoco.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from graspstudio.core.render.backend import RenderError, renderer_failure_message, require_rendering
from graspstudio.core.render.options import RecordOptions
from graspstudio.core.render.overlay import draw_overlay, overlay_layout, overlay_lines
from graspstudio.core.sim.scene import Scene
from graspstudio.core.sim.state import TrialState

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
        # MuJoCo draws a contact force F as an arrow F * map.force / stat.meanmass long: 100 N spans the object
        # until `start` is given the trial's own scale.
        vis.map.force = model.stat.meanmass * max(scene.object.size_m, 0.02) / 100.0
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

    def start(
        self, state: TrialState, *, title: str = "", force_m_per_n: float | None = None, force_reference_n: float = 0.0
    ) -> None:
        """Frame the cameras on the trial's placement (and the lift ahead, unless tracking); with
        `force_m_per_n`, contact force arrows that long per newton (the title states `force_reference_n`'s
        arrow), as the studio draws them."""
        scene, data = self.scene, state.data
        scale_text = ""
        if force_m_per_n is not None:
            self._model.vis.map.force = self._model.stat.meanmass * force_m_per_n
            if force_reference_n > 0:
                scale_text = f" | arrows {1e3 * force_reference_n * force_m_per_n:.0f} mm = {force_reference_n:g} N"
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
            seen = (
                (camera.distance + offset) * math.tan(math.radians(0.5 * fovy)) / math.cos(math.radians(ELEVATION_DEG))
            )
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
        self.title = (
            title
            or f"{scene.object.name} | {scene.gripper.name} | candidate {state.candidate.id} ({state.candidate.mode})"
        ) + scale_text

    def render(self, state: TrialState) -> np.ndarray:
        """One video frame (height x width x 3, uint8) of the trial's current state."""
        import cv2  # lazy: commands that never render do not pay for the OpenCV import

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
            geom,
            mujoco.mjtGeom.mjGEOM_BOX,
            np.array([5.0, 0.001, 5.0]),
            view.backdrop_pos,
            rot.ravel(),
            np.array(BACKDROP_RGBA, dtype=np.float32),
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
