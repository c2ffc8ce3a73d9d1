"""The playback plots (viser uPlot): drift, grip force and finger opening, object speeds, each with a
time cursor at the tick shown; a second trial (compare) is overlaid dashed on the same time axis."""

from __future__ import annotations

import numpy as np
import viser
from viser import uplot

from graspstudio.core.sim.timeline import Timeline

CURSOR_COLOUR = "#222222"
DASH = (6.0, 4.0)


def time_axis(timelines: list[Timeline]) -> np.ndarray:
    """The times of the longest timeline (every timeline of a scene has the same tick)."""
    return max((t.times_s for t in timelines), key=len)


def padded(values: np.ndarray, n: int) -> np.ndarray:
    """`values` with nan as 0 (drift and speeds count from two-finger contact), extended to length n with
    its last value (a trial that ended earlier stays as it ended). uPlot finds no range for an auto
    scale whose series hold nan, so the data series hold none (the cursor's scale is fixed)."""
    values = np.nan_to_num(np.asarray(values, float), nan=0.0, posinf=0.0, neginf=0.0)
    out = np.full(n, values[-1] if len(values) else 0.0)
    out[: min(n, len(values))] = values[:n]
    return out


def with_cursor(x: np.ndarray, ys: list[np.ndarray], t: float) -> tuple[np.ndarray, list[np.ndarray], np.ndarray]:
    """x and ys with two samples inserted at time t, and a cursor series that is 0 and 1 there only (a
    vertical line on its own fixed 0..1 scale) and nan elsewhere."""
    i = int(np.searchsorted(x, t, side="right"))
    x_out = np.insert(x, [i, i], [t, t])
    ys_out = []
    for y in ys:
        value = y[max(0, i - 1)] if len(y) else np.nan
        ys_out.append(np.insert(y, [i, i], [value, value]))
    cursor = np.full(len(x_out), np.nan)  # a gap everywhere but at the cursor
    cursor[i], cursor[i + 1] = 0.0, 1.0
    return x_out, ys_out, cursor


def _series(labels: list[tuple[str, str, str]], compare: bool) -> tuple[uplot.Series, ...]:
    out = [uplot.Series(label="t (s)")]
    for label, colour, scale in labels:
        out.append(uplot.Series(label=label, stroke=colour, width=2, scale=scale))
    if compare:
        for label, colour, scale in labels:
            out.append(uplot.Series(label=f"{label} B", stroke=colour, width=1.5, scale=scale, dash=DASH))
    out.append(uplot.Series(label="now", stroke=CURSOR_COLOUR, width=1, scale="cursor", points={"show": False}))
    return tuple(out)


PLOTS = {
    "drift": (
        "Object drift in the gripper frame",
        [("translation (mm)", "#d62728", "mm"), ("rotation (deg)", "#1f77b4", "deg")],
        ("mm", "deg"),
    ),
    "grip": (
        "Grip force per finger and finger opening",
        [("finger 0 (N)", "#e67814", "N"), ("finger 1 (N)", "#14a0e6", "N"), ("opening (mm)", "#555555", "mm")],
        ("N", "mm"),
    ),
    "speed": (
        "Object speed in the gripper",
        [("speed (mm/s)", "#d62728", "mm/s"), ("angular speed (deg/s)", "#1f77b4", "deg/s")],
        ("mm/s", "deg/s"),
    ),
}


def _values(timeline: Timeline, key: str) -> list[np.ndarray]:
    if key == "drift":
        return [1e3 * timeline.drift_m, np.degrees(timeline.drift_rad)]
    if key == "grip":
        return [timeline.grip_force_n[:, 0], timeline.grip_force_n[:, 1], 1e3 * timeline.finger_opening_m]
    return [1e3 * timeline.speed_m_s, np.degrees(timeline.angular_speed_rad_s)]


class TrialPlots:
    """The three plots of the playback panel."""

    def __init__(self, gui: viser.GuiApi) -> None:
        self.gui = gui
        self.handles: dict[str, viser.GuiUplotHandle] = {}
        self.compare = False
        self.duration_s = 1.0
        for key in PLOTS:
            self.handles[key] = self._add(key, compare=False)

    @staticmethod
    def _scales(key: str, duration_s: float) -> dict[str, uplot.Scale]:
        # The time axis is fixed to the trial: the client keeps a scale's range across data updates, so
        # an automatic x range would stay at what the first (placeholder) data gave.
        scales = {
            "x": uplot.Scale(time=False, auto=False, range=(0.0, float(duration_s))),
            "cursor": uplot.Scale(auto=False, range=(0.0, 1.0)),
        }
        for _, _, scale in PLOTS[key][1]:
            scales[scale] = uplot.Scale(auto=True)
        return scales

    def _add(self, key: str, *, compare: bool) -> viser.GuiUplotHandle:
        title, labels, (left, right) = PLOTS[key]
        series = _series(labels, compare)
        scales = self._scales(key, 1.0)
        empty = tuple(np.linspace(0.0, 1.0, 2) for _ in series)
        return self.gui.add_uplot(
            data=empty,
            series=series,
            scales=scales,
            axes=(
                uplot.Axis(),
                uplot.Axis(scale=left, label=left),
                uplot.Axis(scale=right, label=right, side=1),
            ),
            title=title,
            aspect=2.0,
        )

    def set_compare(self, compare: bool) -> None:
        """Show one trial's series, or two (the second dashed)."""
        if compare == self.compare:
            return
        self.compare = compare
        for key, handle in self.handles.items():
            series = _series(PLOTS[key][1], compare)
            handle.series = series
            handle.data = tuple(np.zeros(2) for _ in series)

    def update(self, timelines: list[Timeline], tick: int) -> None:
        """Plot the timelines (one, or two to compare) with the cursor at `tick` of the first."""
        self.set_compare(len(timelines) > 1)
        x = time_axis(timelines)
        duration = max(float(x[-1]), 1e-3)
        if duration != self.duration_s:
            self.duration_s = duration
            for key, handle in self.handles.items():
                handle.scales = self._scales(key, duration)
        t = float(timelines[0].times_s[tick])
        for key, handle in self.handles.items():
            ys = [padded(v, len(x)) for tl in timelines[:2] for v in _values(tl, key)]
            x_out, ys_out, cursor = with_cursor(x, ys, t)
            handle.data = (x_out, *ys_out, cursor)
