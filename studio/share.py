"""Share a trial: a self-contained folder that plays it in a browser without graspstudio running.

The 3D playback is viser's own static client with the trial embedded: a private viser server (never
shown to anyone) gets the scene nodes of the trial (bodies see-through, studio/trialview.py), then every
tick's stored poses and force arrows (under the object's node, so they stay on its contacts) with a sleep
of one tick between them, through viser's scene serializer; the recording sets its own initial
camera on the trial, so the page is framed opened on its own too. `StateSerializer.as_html()` writes
its client build (one HTML file) with that recording inlined, so `trial.html` opens from `file://`.
Beside it: `index.html` (the verdict, drift and grip-force plots as inline SVG, and the player in a
frame), `verdict.txt`, `trial.json` (candidate, result = the label, the played trial's result, perturbation) and `timeline.npz` (the arrays).
"""

from __future__ import annotations

import contextlib
import html
import io
import json
import shutil
import socket
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
import viser

from graspstudio.core.formats.fileio import atomic_write_text
from graspstudio.core.sim.explain import Explanation
from graspstudio.core.sim.scene import Scene
from graspstudio.core.sim.timeline import Timeline, force_scale_m_per_n
from graspstudio.studio.trialview import TrialView, camera_framing, root_pose

PLAYER = "trial.html"
INDEX = "index.html"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def record_scene_html(
    timeline: Timeline,
    scene: Scene,
    object_mesh: trimesh.Trimesh,
    *,
    view: str = "world",
    forces: bool = True,
) -> tuple[str, dict[str, tuple[float, float, float]]]:
    """The trial as viser's standalone HTML (every tick, one tick of sleep apart) and a camera framing."""
    bounds = np.asarray(object_mesh.bounds, float)
    size = float(np.max(bounds[1] - bounds[0]))
    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host="127.0.0.1", port=_free_port(), verbose=False)
    try:
        server.scene.set_up_direction("+z")
        server.scene.add_grid(
            "/grid", width=20 * size, height=20 * size, cell_size=size / 5, position=(0.0, 0.0, bounds[0][2] - size)
        )
        trial = TrialView(server, scene, object_mesh, object_size_m=size)
        trial.visible = True
        trial.set_xray(forces)  # the arrows show through the fingers and the part
        scale, _ = force_scale_m_per_n(timeline, size)
        poses = [root_pose(timeline, tick, view, bounds, scene.g_ref_body) for tick in range(timeline.num_ticks + 1)]
        shown = np.array(
            [T[:3, :3] @ timeline.xpos[tick, scene.object_body] + T[:3, 3] for tick, T in enumerate(poses)]
        )
        camera = camera_framing(shown, size)
        serializer = server.get_scene_serializer()
        # The recording's own initial camera: trial.html opened on its own (no camera in its URL) is framed too.
        server.initial_camera.position = camera["position"]
        server.initial_camera.look_at = camera["look_at"]
        server.initial_camera.up = camera["up"]
        for tick, viser_T_world in enumerate(poses):
            trial.show(timeline, tick, viser_T_world, contacts=forces, forces=forces, normals=False, force_scale=scale)
            serializer.insert_sleep(timeline.tick_s)
        page = serializer.as_html()
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()
    return page, camera


@dataclass(frozen=True)
class SharedTrial:
    """What the share panel exports: a timeline, which of the candidate's trials it is, and the view."""

    timeline: Timeline
    label: str
    view: str = "world"


def _svg_plot(times: np.ndarray, series: list[tuple[str, str, np.ndarray]], title: str) -> str:
    """A small line plot as inline SVG (no script)."""
    width, height, pad = 560, 180, 34
    finite = [v[np.isfinite(v)] for _, _, v in series]
    top = max([float(np.max(v)) for v in finite if v.size] + [1e-9])
    bottom = min([float(np.min(v)) for v in finite if v.size] + [0.0])
    t0, t1 = float(times[0]), float(max(times[-1], times[0] + 1e-9))

    def xy(t: float, v: float) -> str:
        x = pad + (t - t0) / (t1 - t0) * (width - 2 * pad)
        y = height - pad - (v - bottom) / (top - bottom + 1e-12) * (height - 2 * pad)
        return f"{x:.1f},{y:.1f}"

    lines = []
    for label, colour, values in series:
        points = " ".join(xy(t, v) for t, v in zip(times, values, strict=True) if np.isfinite(v))
        lines.append(
            f'<polyline fill="none" stroke="{colour}" stroke-width="2" points="{points}"><title>{html.escape(label)}</title></polyline>'
        )
    legend = " · ".join(f'<tspan fill="{c}">{html.escape(label)}</tspan>' for label, c, _ in series)
    return (
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" role="img">'
        f'<text x="{pad}" y="14" font-size="12">{html.escape(title)}: {legend}</text>'
        f'<line x1="{pad}" y1="{height - pad}" x2="{width - pad}" y2="{height - pad}" stroke="#888"/>'
        f'<text x="{pad}" y="{height - 10}" font-size="11">{t0:.1f} s</text>'
        f'<text x="{width - pad - 30}" y="{height - 10}" font-size="11">{t1:.1f} s</text>'
        f'<text x="2" y="{pad}" font-size="11">{top:.3g}</text>' + "".join(lines) + "</svg>"
    )


def _index_html(timeline: Timeline, verdict: Explanation, title: str, camera: dict) -> str:
    query = "&".join(
        f"{key}={','.join(f'{v:.5g}' for v in camera[name])}"
        for key, name in (
            ("initialCameraPosition", "position"),
            ("initialCameraLookAt", "look_at"),
            ("initialCameraUp", "up"),
        )
    )
    drift = _svg_plot(
        timeline.times_s,
        [
            ("translation (mm)", "#d62728", 1e3 * timeline.drift_m),
            ("rotation (deg)", "#1f77b4", np.degrees(timeline.drift_rad)),
        ],
        "Object drift in the gripper",
    )
    grip = _svg_plot(
        timeline.times_s,
        [
            ("finger 0 (N)", "#e67814", timeline.grip_force_n[:, 0]),
            ("finger 1 (N)", "#14a0e6", timeline.grip_force_n[:, 1]),
            ("opening (mm)", "#555555", 1e3 * timeline.finger_opening_m),
        ],
        "Grip force and finger opening",
    )
    details = "".join(f"<li>{html.escape(line)}</li>" for line in verdict.lines)
    defs = "".join(f"<li><b>{html.escape(o)}</b>: {html.escape(d)}</li>" for o, d in verdict.definitions)
    bands = " · ".join(
        f"{html.escape(label)} {timeline.times_s[a]:.2f}–{timeline.times_s[b]:.2f} s"
        for label, a, b in timeline.phase_bands()
    )
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>body{{font-family:sans-serif;margin:16px;max-width:1200px}} iframe{{width:100%;height:560px;border:1px solid #ccc}}</style>
</head><body>
<h2>{html.escape(title)}</h2>
<p><b>{html.escape(verdict.headline)}</b></p>
<ul>{details}</ul>
<p>phases: {bands}</p>
<iframe src="{PLAYER}?{query}" title="trial playback"></iframe>
<p><a href="{PLAYER}?{query}">open the player full-size</a> (viser's static client; the playback bar scrubs)</p>
<div>{drift}{grip}</div>
<details><summary>what each outcome means</summary><ul>{defs}</ul></details>
</body></html>
"""


def export_trial(
    timeline: Timeline,
    scene: Scene,
    object_mesh: trimesh.Trimesh,
    verdict: Explanation,
    folder: str | Path,
    *,
    title: str | None = None,
    view: str = "world",
) -> Path:
    """Write the share folder for one trial (replacing an old one); returns the folder."""
    folder = Path(folder)
    title = title or f"Trial of candidate {timeline.candidate.id} ({timeline.labelled_result.outcome})"
    page, camera = record_scene_html(timeline, scene, object_mesh, view=view)
    partial = folder.with_name(folder.name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)
    partial.mkdir(parents=True)
    (partial / PLAYER).write_text(page, encoding="utf-8")
    (partial / INDEX).write_text(_index_html(timeline, verdict, title, camera), encoding="utf-8")
    (partial / "verdict.txt").write_text(verdict.text() + "\n", encoding="utf-8")
    info = {
        "candidate": timeline.candidate.to_dict(),
        "result": timeline.labelled_result.to_dict(),
        "played_result": timeline.result.to_dict(),
        "perturbation": timeline.perturbation.to_dict(),
        "tick_s": timeline.tick_s,
        "camera": camera,
    }
    atomic_write_text(partial / "trial.json", json.dumps(info, indent=2) + "\n")
    np.savez_compressed(
        partial / "timeline.npz",
        times_s=timeline.times_s,
        xpos=timeline.xpos,
        xquat=timeline.xquat,
        qpos=timeline.qpos,
        ctrl=timeline.ctrl,
        actuator_force=timeline.actuator_force,
        finger_opening_m=timeline.finger_opening_m,
        grip_force_n=timeline.grip_force_n,
        drift_m=timeline.drift_m,
        drift_rad=timeline.drift_rad,
        contact_start=timeline.contact_start,
        contact_pos=timeline.contact_pos,
        contact_force_n=timeline.contact_force_n,
        contact_normal=timeline.contact_normal,
    )
    if folder.exists():
        shutil.rmtree(folder)
    partial.rename(folder)
    return folder


def zip_folder(folder: str | Path) -> bytes:
    """The folder as a zip archive (what the studio offers as a download)."""
    folder = Path(folder)
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for path in sorted(folder.rglob("*")):
            if path.is_file():
                archive.write(path, f"{folder.name}/{path.relative_to(folder)}")
    return buffer.getvalue()
