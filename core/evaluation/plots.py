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


def plot_centering(path: str | Path, series: Sequence[tuple[str, np.ndarray]]) -> None:
    """Histogram of centering distances (mm)."""
    plt = _pyplot()
    top = max([float(np.nanmax(v)) for _, v in series if len(v)] + [1.0])
    fig, ax = plt.subplots(figsize=FIGSIZE)
    _hist(ax, series, np.linspace(0.0, top * 1.05, 21))
    ax.set_xlabel("distance from the centre of mass to the closing line (mm)")
    ax.set_ylabel("grasps")
    ax.set_title("centering", fontsize=10)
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


def gripper_segments(grasps: GraspPoses, openings_m: np.ndarray, vertices_m: np.ndarray) -> np.ndarray:
    """(n, 3, 2, 3) line segments per grasp in object coordinates: closing line, and the two fingers.

    Where a grasp's opening is unknown, the object's extent along its closing axis stands in for it.
    """
    n = len(grasps)
    if n == 0:
        return np.zeros((0, 3, 2, 3))
    vertices_m = np.asarray(vertices_m, dtype=float)
    size_m = float(np.max(np.ptp(vertices_m, axis=0)))
    tcp, x, z = grasps.positions, grasps.closing_axes, grasps.approach_axes
    sample = vertices_m[:: max(1, len(vertices_m) // 4000)]
    projected = sample @ x.T  # (m, n)
    extent = 2.0 * np.max(np.abs(projected - np.sum(tcp * x, axis=1)), axis=0) + 0.1 * size_m
    openings = np.asarray(openings_m, dtype=float).reshape(n)
    opening = np.where(np.isfinite(openings), openings, extent).reshape(n, 1)
    finger = 0.25 * size_m
    a, b = tcp - 0.5 * opening * x, tcp + 0.5 * opening * x
    return np.stack(
        [
            np.stack([a, b], axis=1),
            np.stack([a, a - finger * z], axis=1),
            np.stack([b, b - finger * z], axis=1),
        ],
        axis=1,
    )


def plot_grasps(
    path: str | Path,
    mesh: trimesh.Trimesh,
    com_m: np.ndarray,
    grasps: GraspPoses,
    openings_m: np.ndarray,
    kinds: Sequence[str],
    *,
    title: str = "",
) -> None:
    """The object mesh (matplotlib 3D) with each grasp drawn as its closing line plus two fingers."""
    plt = _pyplot()
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection  # lazy: matplotlib, as _pyplot

    vertices = np.asarray(mesh.vertices, dtype=float) * 1000.0
    faces = np.asarray(mesh.faces)
    if len(faces) > MAX_FACES_DRAWN:
        faces = faces[np.random.default_rng(0).choice(len(faces), MAX_FACES_DRAWN, replace=False)]
    fig = plt.figure(figsize=(5.0, 4.4))
    ax = fig.add_subplot(projection="3d")
    ax.add_collection3d(
        Poly3DCollection(
            vertices[faces], facecolor=(0.7, 0.7, 0.75, 0.35), edgecolor=(0.4, 0.4, 0.45, 0.15), linewidths=0.2
        )
    )
    shown = np.arange(len(grasps))[:MAX_GRASPS_DRAWN]
    segments = gripper_segments(grasps, openings_m, vertices / 1000.0)[shown] * 1000.0
    for kind in dict.fromkeys(kinds[i] for i in shown):
        idx = [j for j, i in enumerate(shown) if kinds[i] == kind]
        ax.add_collection3d(
            Line3DCollection(
                segments[idx].reshape(-1, 2, 3),
                colors=KIND_COLOURS.get(kind, "tab:purple"),
                linewidths=1.0,
                label=f"{kind} ({len(idx)})",
            )
        )
    com = np.asarray(com_m, dtype=float) * 1000.0
    ax.scatter([com[0]], [com[1]], [com[2]], color="red", s=20, depthshade=False)
    points = np.concatenate([vertices, segments.reshape(-1, 3)]) if len(segments) else vertices
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre, half = (lo + hi) / 2.0, max(float(np.max(hi - lo)) / 2.0, 1e-3)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (mm)", fontsize=8)
    ax.set_ylabel("y (mm)", fontsize=8)
    ax.set_zlabel("z (mm)", fontsize=8)
    ax.tick_params(labelsize=7)
    more = f", first {MAX_GRASPS_DRAWN} of {len(grasps)}" if len(grasps) > MAX_GRASPS_DRAWN else ""
    ax.set_title(f"{title} grasps{more}".strip(), fontsize=10)
    if len(shown):
        ax.legend(fontsize=7, loc="upper left")
    _save(fig, path)
