"""A still picture of a gripper for `graspstudio grippers check`: the open hand, g_ref, the closing axis
and the pad region, rendered offscreen with `mujoco.Renderer` (the backend of backend.py)."""

from __future__ import annotations

import copy
import math
from pathlib import Path

import mujoco
import numpy as np

from graspstudio.core.render.backend import RenderError, renderer_failure_message, require_rendering
from graspstudio.core.sim.scene import Scene

GREF_RGBA = (0.85, 0.1, 0.1, 1.0)
AXIS_RGBA = (0.05, 0.2, 1.0, 1.0)
APPROACH_RGBA = (0.1, 0.6, 0.2, 1.0)
PAD_REGION_RGBA = (0.95, 0.8, 0.1, 0.22)
BACKGROUND_RGB = (235, 236, 238)


def render_gripper_picture(scene: Scene, path: Path, *, width: int = 800, height: int = 600) -> Path:
    """Write a PNG of the open, empty gripper in `scene` with g_ref (red), the closing axis (blue), the
    approach (green) and the pad region between the open fingers (translucent yellow box)."""
    import cv2  # lazy: only this picture and the recorder need OpenCV

    model = scene.model
    data = scene.new_data()
    data.qpos[scene.gripper_qpos] = scene.qpos_open
    data.qpos[scene.object_qpos] = [0.0, 0.0, 10.0, 1.0, 0.0, 0.0, 0.0]  # the object out of the picture
    mujoco.mj_forward(model, data)
    fingers = scene.gripper.finger_geometry
    world_R = data.xmat[scene.g_ref_body].reshape(3, 3)
    origin = data.xpos[scene.g_ref_body].copy()

    geoms = np.flatnonzero((model.geom_bodyid != 0) & (model.geom_bodyid != scene.object_body))
    corners = []
    for g in geoms:
        half = model.geom_aabb[g, 3:]
        centre = model.geom_aabb[g, :3]
        rot = data.geom_xmat[g].reshape(3, 3)
        for s in np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], dtype=float):
            corners.append(data.geom_xpos[g] + rot @ (centre + s * half))
    lo, hi = np.min(corners, axis=0), np.max(corners, axis=0)

    render_model = copy.copy(model)  # visual settings only; the physics model is not touched
    render_model.vis.global_.offwidth = max(int(render_model.vis.global_.offwidth), width)
    render_model.vis.global_.offheight = max(int(render_model.vis.global_.offheight), height)
    render_model.vis.headlight.ambient[:] = 0.45
    render_model.vis.headlight.diffuse[:] = 0.6
    render_model.stat.extent = max(1.0, float(np.max(hi - lo)) * 20.0)  # the parked object would widen the clip planes
    # Nothing renders pure black, so that pure black marks the background (replaced by a light grey below).
    render_model.geom_rgba[:, :3] = np.maximum(render_model.geom_rgba[:, :3], 0.05)
    if render_model.nmat:
        render_model.mat_rgba[:, :3] = np.maximum(render_model.mat_rgba[:, :3], 0.05)
    require_rendering()
    try:
        renderer = mujoco.Renderer(render_model, height=height, width=width)
    except Exception as exc:  # no usable GL: one line naming what to install
        raise RenderError(renderer_failure_message(exc)) from None
    try:
        camera = mujoco.MjvCamera()
        camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        camera.lookat[:] = 0.5 * (lo + hi)
        camera.azimuth, camera.elevation = 70.0, -25.0  # mostly along the finger width: both fingers in view
        extent = float(np.max(hi - lo))
        fovy = float(render_model.vis.global_.fovy)
        camera.distance = 0.6 * extent / math.tan(math.radians(0.5 * fovy)) + 0.5 * extent
        option = mujoco.MjvOption()
        renderer.update_scene(data, camera, option)
        scn = renderer.scene
        opening = fingers.max_opening_m
        # Pad region: between the open fingers' inner faces, the pad width, from the tips back the pad length.
        centre = origin + world_R @ np.array([0.0, 0.0, -0.5 * fingers.finger_length_m])
        size = np.array([0.5 * opening, 0.5 * fingers.finger_width_m, 0.5 * fingers.finger_length_m])
        _add(scn, mujoco.mjtGeom.mjGEOM_BOX, size, centre, world_R, PAD_REGION_RGBA)
        _add(scn, mujoco.mjtGeom.mjGEOM_SPHERE, np.full(3, 0.025 * extent + 0.001), origin, np.eye(3), GREF_RGBA)
        reach = 0.5 * opening + 0.25 * extent
        for sign in (1.0, -1.0):  # the closing axis, both ways from g_ref
            _arrow(scn, origin, origin + sign * reach * world_R[:, 0], 0.02 * extent, AXIS_RGBA)
        _arrow(scn, origin, origin + 0.3 * extent * world_R[:, 2], 0.02 * extent, APPROACH_RGBA)
        image = renderer.render().copy()
        image[(image == 0).all(axis=2)] = BACKGROUND_RGB
    finally:
        renderer.close()
    legend = [
        (f"{scene.gripper.name}: open {opening * 1e3:.1f} mm", (20, 20, 20)),
        ("red: g_ref (TCP)   blue: closing axis (+x)   green: approach (+z)", (20, 20, 20)),
        (
            f"yellow: pad region {fingers.finger_width_m * 1e3:.0f} x {fingers.finger_length_m * 1e3:.0f} mm",
            (20, 20, 20),
        ),
    ]
    for row, (text, colour) in enumerate(legend):
        cv2.putText(image, text, (12, 28 + 26 * row), cv2.FONT_HERSHEY_SIMPLEX, 0.62, colour, 2, cv2.LINE_AA)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    if not cv2.imwrite(str(tmp), cv2.cvtColor(image, cv2.COLOR_RGB2BGR)):
        raise RenderError(f"cannot write {path}")
    tmp.replace(path)
    return path


def _slot(scn: mujoco.MjvScene) -> mujoco.MjvGeom | None:
    if scn.ngeom >= scn.maxgeom:
        return None
    geom = scn.geoms[scn.ngeom]
    scn.ngeom += 1
    return geom


def _add(scn: mujoco.MjvScene, kind: int, size: np.ndarray, pos: np.ndarray, rot: np.ndarray, rgba: tuple) -> None:
    geom = _slot(scn)
    if geom is not None:
        mujoco.mjv_initGeom(geom, kind, size, pos, rot.ravel(), np.array(rgba, dtype=np.float32))
        geom.emission = 0.5  # markers keep their colour whatever the lighting


def _arrow(scn: mujoco.MjvScene, a: np.ndarray, b: np.ndarray, width: float, rgba: tuple) -> None:
    geom = _slot(scn)
    if geom is not None:
        mujoco.mjv_initGeom(
            geom,
            mujoco.mjtGeom.mjGEOM_ARROW,
            np.zeros(3),
            np.zeros(3),
            np.eye(3).ravel(),
            np.array(rgba, dtype=np.float32),
        )
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_ARROW, width, a, b)
        geom.emission = 0.5


__all__ = ["render_gripper_picture"]
