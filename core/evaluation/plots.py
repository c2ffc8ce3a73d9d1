"""Small PNG plots for evaluation reports (matplotlib, Agg backend: no display needed).

Every function takes a list of (label, data) series so the same plot serves one run (`evaluate`)
and several overlaid (`compare`).
"""

from __future__ import annotations

from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Mapping, Sequence

import numpy as np
import trimesh

from graspstudio.core.geometry.similarity import GraspPoses

if TYPE_CHECKING:  # matplotlib itself is imported lazily (see _pyplot)
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

FIGSIZE = (5.0, 3.4)
DPI = 100
MAX_FACES_DRAWN = 6000
MAX_GRASPS_DRAWN = 300
KIND_COLOURS = {"validated": "tab:green", "discovered": "tab:orange", "manual": "tab:blue"}


def _pyplot() -> ModuleType:
    """matplotlib.pyplot on the Agg backend."""
    import matplotlib  # lazy: ~0.4 s that only evaluate/compare need, not every command

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy: after choosing the Agg backend

    return plt


def _save(fig: Figure, path: str | Path) -> None:
    plt = _pyplot()
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def _hist(ax: Axes, series: Sequence[tuple[str, np.ndarray]], bins: np.ndarray) -> None:
    drawn = False
    for label, values in series:
        values = np.asarray(values, dtype=float)
        values = values[np.isfinite(values)]
        if len(values) == 0:
            continue
        ax.hist(
            values,
            bins=bins,
            histtype="step" if len(series) > 1 else "bar",
            linewidth=1.5,
            alpha=1.0 if len(series) > 1 else 0.8,
            label=f"{label} (n={len(values)})",
        )
        drawn = True
    if drawn:
        ax.legend(fontsize=7)
    else:
        ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes)


def plot_scores(path: str | Path, series: Sequence[tuple[str, np.ndarray]]) -> None:
    """Histogram of trial scores in [0, 1]."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=FIGSIZE)
    _hist(ax, series, np.linspace(0.0, 1.0, 21))
    ax.set_xlabel("score")
    ax.set_ylabel("candidates")
    ax.set_title("trial scores", fontsize=10)
    _save(fig, path)


def plot_margins(path: str | Path, margins_g: np.ndarray, robustness: np.ndarray, *, cap_g: float) -> None:
    """Histograms of the grasps' load margins (g, up to the ramp's cap) and robustness (where measured)."""
    plt = _pyplot()
    fig, (left, right) = plt.subplots(1, 2, figsize=(2 * FIGSIZE[0], FIGSIZE[1]))
    _hist(left, [("load margin", margins_g[np.isfinite(margins_g)])], np.linspace(0.0, cap_g, 21))
    left.set_xlabel("load margin (g)")
    left.set_ylabel("grasps")
    left.set_title("the load at which a push first broke the grasp", fontsize=10)
    _hist(right, [("robustness", robustness[np.isfinite(robustness)])], np.linspace(0.0, 1.0, 11))
    right.set_xlabel("robustness")
    right.set_title("held fraction of perturbed re-trials", fontsize=10)
    _save(fig, path)


def plot_outcomes(path: str | Path, series: Sequence[tuple[str, Mapping[str, int]]]) -> None:
    """Bar chart of outcome counts, one group of bars per outcome."""
    plt = _pyplot()
    keys: list[str] = []
    for _, counts in series:
        keys += [k for k in counts if k not in keys]
    fig, ax = plt.subplots(figsize=FIGSIZE)
    width = 0.8 / max(1, len(series))
    x = np.arange(len(keys))
    for i, (label, counts) in enumerate(series):
        ax.bar(x + (i - (len(series) - 1) / 2) * width, [counts.get(k, 0) for k in keys], width, label=label)
    ax.set_xticks(x, keys, rotation=30, ha="right", fontsize=8)
    ax.set_ylabel("candidates")
    ax.set_title("outcomes", fontsize=10)
    if len(series) > 1:
        ax.legend(fontsize=7)
    _save(fig, path)


def plot_centering(path: str | Path, series: Sequence[tuple[str, np.ndarray, np.ndarray, np.ndarray]]) -> None:
    """Histograms (mm) of the distance to the closing line (the paper's figure), the lateral offset and the
    depth behind the fingertips; each series is (label, distances, lateral, depth)."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(FIGSIZE[0] * 2.2, FIGSIZE[1]))
    titles = (
        "distance to the closing line (paper)",
        "lateral offset across the pads",
        "depth behind the fingertips",
    )
    for k, (ax, caption) in enumerate(zip(axes, titles, strict=True)):
        values = [(label, np.asarray(parts[k], dtype=float)) for label, *parts in series]
        finite = [v[np.isfinite(v)] for _, v in values]
        lo = min([float(v.min()) for v in finite if len(v)] + [0.0])
        hi = max([float(v.max()) for v in finite if len(v)] + [1.0])
        _hist(ax, values, np.linspace(lo, hi * 1.05 + 1e-9, 21))
        ax.set_xlabel("mm", fontsize=8)
        ax.set_title(caption, fontsize=9)
    axes[0].set_ylabel("grasps")
    _save(fig, path)


def plot_similarity(path: str | Path, series: Sequence[tuple[str, np.ndarray, np.ndarray]]) -> None:
    """Two histograms: best S per ground-truth grasp (coverage) and per system grasp (precision)."""
    plt = _pyplot()
    fig, (left, right) = plt.subplots(1, 2, figsize=(FIGSIZE[0] * 1.5, FIGSIZE[1]), sharex=True)
    bins = np.linspace(0.0, 1.0, 21)
    _hist(left, [(label, truth) for label, truth, _ in series], bins)
    _hist(right, [(label, system) for label, _, system in series], bins)
    left.set_title("best S per ground-truth grasp (coverage)", fontsize=9)
    right.set_title("best S per system grasp (precision)", fontsize=9)
    for ax in (left, right):
        ax.set_xlabel("similarity S")
    left.set_ylabel("grasps")
    _save(fig, path)


OUTCOME_COLOURS = {
    "good": "#2ca02c",
    "validated": "#2ca02c",
    "discovery": "#ff7f0e",
    "discovered": "#ff7f0e",
    "bad": "#d4b000",
    "fall": "#d62728",
    "no_contact": "#8c8c8c",
    "collision": "#1f1f1f",
    "unstable": "#9467bd",
    "squeezed_out": "#a0145a",
    "manual": "#1f77b4",
}


def contact_points(
    mesh: trimesh.Trimesh, grasps: GraspPoses, *, pad_length_m: float = 0.045, samples: int = 10
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where each grasp's fingers first meet the surface: for each side, rays along the closing axis from
    outside the part towards the centre line, at depths 0..pad_length_m behind the TCP (the pad's length);
    the hit furthest out along the closing axis is where that finger touches first.
    Returns (points (k, 3) m, surface normals (k, 3), grasp index (k,))."""
    n = len(grasps)
    if n == 0:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, dtype=int)
    reach = 2.0 * float(np.max(mesh.extents)) + 1.0
    x, z = grasps.closing_axes, grasps.approach_axes
    depths = np.linspace(0.0, pad_length_m, samples)
    # (side, depth, grasp) rays
    centres = grasps.positions[None, :, :] - depths[:, None, None] * z[None]
    origins, directions, owner, side = [], [], [], []
    for sign in (1.0, -1.0):
        origins.append((centres + sign * reach * x[None]).reshape(-1, 3))
        directions.append(np.broadcast_to(-sign * x[None], centres.shape).reshape(-1, 3))
        owner.append(np.tile(np.arange(n), samples))
        side.append(np.full(samples * n, sign))
    origins, directions = np.concatenate(origins), np.concatenate(directions)
    owner, side = np.concatenate(owner), np.concatenate(side)
    points, rays, faces = mesh.ray.intersects_location(origins, directions, multiple_hits=False)
    if len(rays) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, dtype=int)
    best: dict[tuple[int, float], int] = {}
    outward = np.sum((points - grasps.positions[owner[rays]]) * x[owner[rays]], axis=1) * side[rays]
    for k, ray in enumerate(rays):
        key = (int(owner[ray]), float(side[ray]))
        if key not in best or outward[k] > outward[best[key]]:
            best[key] = k
    chosen = np.array(sorted(best.values()), dtype=int)
    if len(chosen) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, dtype=int)
    return points[chosen], mesh.face_normals[faces[chosen]], owner[rays[chosen]]


def _shaded(mesh: trimesh.Trimesh, view: np.ndarray) -> np.ndarray:
    """Face colours of a light grey part lit from the camera (and a little from above)."""
    light = view + np.array([0.0, 0.0, 0.6])
    light /= np.linalg.norm(light)
    shade = 0.55 + 0.45 * np.clip(mesh.face_normals @ light, 0.0, 1.0)
    return np.column_stack([0.78 * shade, 0.80 * shade, 0.84 * shade, np.ones(len(shade))])


def _view_vector(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
    return np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])


def _equal_axes(ax, lo: np.ndarray, hi: np.ndarray) -> None:
    centre, half = (lo + hi) / 2.0, max(float(np.max(hi - lo)) / 2.0, 1e-3)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))


def plot_grasps(
    path: str | Path,
    mesh: trimesh.Trimesh,
    com_m: np.ndarray,
    grasps: GraspPoses,
    labels: Sequence[str],
    *,
    title: str = "",
) -> None:
    """The part from two sides with each grasp's two contact points on its surface, coloured by outcome
    (or kind), and the approach directions as points on a unit sphere, in the same colours."""
    plt = _pyplot()
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # lazy: matplotlib, as _pyplot

    labels = [str(label) for label in labels]
    order = [k for k in OUTCOME_COLOURS if k in labels] + sorted(set(labels) - set(OUTCOME_COLOURS))
    points, normals, owner = contact_points(mesh, grasps)
    vertices = np.asarray(mesh.vertices, dtype=float)
    faces = np.asarray(mesh.faces)
    if len(faces) > MAX_FACES_DRAWN:
        keep = np.random.default_rng(0).choice(len(faces), MAX_FACES_DRAWN, replace=False)
    else:
        keep = np.arange(len(faces))
    size = float(np.max(mesh.extents))
    fig = plt.figure(figsize=(12.0, 4.6))
    views = ((-60.0, 25.0, "front"), (120.0, 25.0, "back"))
    for column, (azimuth, elevation, side) in enumerate(views, start=1):
        ax = fig.add_subplot(1, 3, column, projection="3d")
        ax.computed_zorder = False  # the points stay on top of the part (only the facing side is drawn)
        view = _view_vector(azimuth, elevation)
        ax.add_collection3d(
            Poly3DCollection(
                vertices[faces[keep]] * 1000.0, facecolors=_shaded(mesh, view)[keep], edgecolor="none", zorder=1
            )
        )
        # Only the points on the side facing the camera: matplotlib does not hide what the part covers.
        facing = normals @ view > 0.05
        lifted = (points + 0.01 * size * normals) * 1000.0  # just off the surface, so they are not buried
        for label in order:
            idx = [i for i in np.flatnonzero(facing) if labels[owner[i]] == label]
            if idx:
                p = lifted[idx]
                ax.scatter(
                    p[:, 0],
                    p[:, 1],
                    p[:, 2],
                    s=14,
                    color=OUTCOME_COLOURS.get(label, "tab:purple"),
                    edgecolors="white",
                    linewidths=0.3,
                    depthshade=False,
                    zorder=2,
                )
        com = np.asarray(com_m, dtype=float) * 1000.0
        lo, hi = vertices.min(axis=0) * 1000.0, vertices.max(axis=0) * 1000.0
        _equal_axes(ax, lo, hi)
        ax.view_init(elev=elevation, azim=azimuth)
        ax.set_title(f"contact points, {side}", fontsize=10)
        ax.tick_params(labelsize=6)
        ax.set_xlabel("x (mm)", fontsize=7)
        ax.set_ylabel("y (mm)", fontsize=7)
        ax.set_zlabel("z (mm)", fontsize=7)
        del com
    ax = fig.add_subplot(1, 3, 3, projection="3d")
    ax.computed_zorder = False
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 37), np.linspace(0, np.pi, 19))
    ax.plot_wireframe(np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v), color=(0.75, 0.75, 0.78), linewidth=0.4)
    # The direction the gripper comes from: minus its approach axis (g_ref +z points into the part).
    towards = -grasps.approach_axes
    # Sampled grasps share approach directions: a little jitter shows how many, and of which outcome.
    towards = towards + np.random.default_rng(0).normal(scale=0.035, size=towards.shape)
    towards /= np.maximum(np.linalg.norm(towards, axis=1, keepdims=True), 1e-12)
    view = _view_vector(-60.0, 25.0)
    for label in order:
        idx = [i for i in range(len(grasps)) if labels[i] == label]
        if not idx:
            continue
        d = towards[idx] * 1.02
        front = d @ view >= 0
        colour = OUTCOME_COLOURS.get(label, "tab:purple")
        ax.scatter(*d[front].T, s=16, color=colour, depthshade=False, label=f"{label} ({len(idx)})")
        ax.scatter(*d[~front].T, s=10, color=colour, alpha=0.25, depthshade=False)
    _equal_axes(ax, np.full(3, -1.05), np.full(3, 1.05))
    ax.view_init(elev=25.0, azim=-60.0)
    ax.set_title("approach directions (where the gripper comes from)", fontsize=10)
    ax.set_axis_off()
    if len(grasps):
        fig.legend(
            *ax.get_legend_handles_labels(), loc="lower center", ncol=min(7, len(order)), fontsize=9, frameon=False
        )
    fig.suptitle(f"{title}: {len(grasps)} grasps, two contact points each".strip(": "), fontsize=11)
    fig.tight_layout(rect=(0, 0.07, 1, 0.95))
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
