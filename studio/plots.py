"""The playback plots (viser uPlot): drift, grip force and finger opening, object speeds; a second trial
(compare) overlaid dashed on the same time axis; the bounds of the rules that judge what a plot shows,
drawn over the span of the trial they apply to (the deciding one in red).

The data is sent once per trial (and per comparison): the time cursor is not a series. viser 1.1.1 sends
a plot's whole data for any change, so a cursor moved by the server costs every frame; the page script
(studio/page_script.py) draws the cursor over the plots from the tick slider instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import viser
from viser import uplot

from graspstudio.core.config import Config
from graspstudio.core.sim.rules import Rule
from graspstudio.core.sim.timeline import Timeline
from graspstudio.core.vocabulary import Phase
from graspstudio.studio.rule_values import rule_bound

DASH = (6.0, 4.0)
BOUND_COLOUR = "#888888"
DECIDING_COLOUR = "#e00000"


def time_axis(timelines: list[Timeline]) -> np.ndarray:
    """The times of the longest timeline (every timeline of a scene has the same tick)."""
    return max((t.times_s for t in timelines), key=len)


def padded(values: np.ndarray, n: int) -> np.ndarray:
    """`values` with nan as 0 (drift and speeds count from two-finger contact), extended to length n with
    its last value (a trial that ended earlier stays as it ended)."""
    values = np.nan_to_num(np.asarray(values, float), nan=0.0, posinf=0.0, neginf=0.0)
    out = np.full(n, values[-1] if len(values) else 0.0)
    out[: min(n, len(values))] = values[:n]
    return out


PLOTS = {
    "drift": (
        "Object drift in the gripper (since two-finger contact)",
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

BOUNDS: dict[str, tuple[tuple[Rule, str, str], ...]] = {
    "drift": ((Rule.SLIP, "mm", "lift"), (Rule.ROTATION, "deg", "lift"), (Rule.PUSH, "mm", "push")),
    "speed": ((Rule.AT_REST, "mm/s", "rest"), (Rule.AT_REST_ANGULAR, "deg/s", "rest")),
}
"""Per plot, the rules whose bound is drawn: (rule, the plot's scale, the span it applies to: from the
lift to the end of the hold, the last rest window of the hold, or the pushes)."""
_TO_SCALE = {"mm": 1e3, "deg": math.degrees(1.0), "mm/s": 1e3, "deg/s": math.degrees(1.0)}


@dataclass(frozen=True)
class BoundLine:
    """A rule's bound drawn over the span it applies to (nan elsewhere)."""

    rule: Rule
    scale: str
    values: np.ndarray


def _values(timeline: Timeline, key: str) -> list[np.ndarray]:
    if key == "drift":
        return [1e3 * timeline.drift_m, np.degrees(timeline.drift_rad)]
    if key == "grip":
        return [timeline.grip_force_n[:, 0], timeline.grip_force_n[:, 1], 1e3 * timeline.finger_opening_m]
    return [1e3 * timeline.speed_m_s, np.degrees(timeline.angular_speed_rad_s)]


def _span(timeline: Timeline, which: str, config: Config, n: int) -> np.ndarray:
    """(n,) True over the rows a rule's span covers."""
    bands = timeline.phase_bands()
    rows = np.zeros(n, dtype=bool)
    lift = [b for b in bands if b[0] == Phase.LIFT]
    hold = [b for b in bands if b[0] == Phase.HOLD]
    if which == "push":
        for label, a, b in bands:
            if label.startswith(Phase.DISTURB):
                rows[a : b + 1] = True
    elif which == "lift" and lift and hold:
        rows[lift[0][1] : hold[-1][2] + 1] = True
    elif which == "rest" and hold:
        end = hold[-1][2]
        times = timeline.times_s
        start = int(np.searchsorted(times, times[end] - config.rules.rest_window_s - 1e-9))
        rows[start : end + 1] = True
    return rows


def bound_lines(timeline: Timeline, key: str, config: Config, n: int) -> list[BoundLine]:
    """The bound lines of plot `key` for a timeline (n rows on the plot's time axis)."""
    lines = []
    for rule, scale, span in BOUNDS.get(key, ()):
        bound, _ = rule_bound(rule, config)
        rows = _span(timeline, span, config, n)
        if bound is None or not rows.any():
            continue
        values = np.where(rows, bound * _TO_SCALE[scale], np.nan)
        lines.append(BoundLine(rule, scale, values))
    return lines


class TrialPlots:
    """The three plots of the playback panel."""

    def __init__(self, gui: viser.GuiApi) -> None:
        self.gui = gui
        self.handles: dict[str, viser.GuiUplotHandle] = {}
        self.shown: tuple[int, ...] = ()
        """Which timelines (by id) the plots show now: their data is sent again only when this changes."""
        self.bounds: dict[str, list[BoundLine]] = {}
        for key in PLOTS:
            self.handles[key] = self._add(key)

    def _add(self, key: str) -> viser.GuiUplotHandle:
        title, labels, (left, right) = PLOTS[key]
        series = [uplot.Series(label="t (s)")] + [
            uplot.Series(label=label, stroke=colour, width=2, scale=scale) for label, colour, scale in labels
        ]
        return self.gui.add_uplot(
            data=tuple(np.linspace(0.0, 1.0, 2) for _ in series),
            series=tuple(series),
            scales={"x": uplot.Scale(time=False, auto=False, range=(0.0, 1.0))},
            axes=(
                uplot.Axis(),
                uplot.Axis(scale=left, label=left),
                uplot.Axis(scale=right, label=right, side=1),
            ),
            title=title,
            aspect=2.0,
        )

    def update(self, timelines: list[Timeline], config: Config | None = None, *, deciding: str | None = None) -> None:
        """Plot the timelines (one, or two to compare: the second dashed) with the bound lines of the first
        (`deciding`: the rule that decided it, drawn red). Sent only when the timelines change."""
        shown = (*(id(t) for t in timelines), hash(deciding))
        if shown == self.shown:
            return
        self.shown = shown
        x = time_axis(timelines)
        n = len(x)
        duration = max(float(x[-1]), 1e-3)
        for key, handle in self.handles.items():
            _, labels, _ = PLOTS[key]
            series = [uplot.Series(label="t (s)")]
            data = [x]
            for index, timeline in enumerate(timelines[:2]):
                for (label, colour, scale), values in zip(labels, _values(timeline, key), strict=True):
                    if index == 0:
                        series.append(uplot.Series(label=label, stroke=colour, width=2, scale=scale))
                    else:
                        series.append(
                            uplot.Series(label=f"{label} B", stroke=colour, width=1.5, scale=scale, dash=DASH)
                        )
                    data.append(padded(values, n))
            lines = bound_lines(timelines[0], key, config, n) if config is not None else []
            self.bounds[key] = lines
            for line in lines:
                red = deciding is not None and line.rule == deciding
                series.append(
                    uplot.Series(
                        label=f"{line.rule.value} bound",
                        stroke=DECIDING_COLOUR if red else BOUND_COLOUR,
                        width=2 if red else 1,
                        scale=line.scale,
                        dash=DASH,
                        points={"show": False},
                    )
                )
                data.append(line.values)
            # Fixed ranges (nan in a series leaves an automatic scale without one): from 0, or the data's
            # least value, to a tenth above the largest of the data and the bounds.
            scales: dict[str, uplot.Scale] = {"x": uplot.Scale(time=False, auto=False, range=(0.0, duration))}
            for scale in {s["scale"] for s in series[1:] if s.get("scale")}:
                values = [d for s, d in zip(series[1:], data[1:], strict=True) if s.get("scale") == scale]
                finite = np.concatenate([v[np.isfinite(v)] for v in values]) if values else np.zeros(1)
                low = min(0.0, float(finite.min())) if finite.size else 0.0
                high = float(finite.max()) if finite.size else 1.0
                span = max(high - low, 1e-6)
                scales[scale] = uplot.Scale(auto=False, range=(low, high + 0.1 * span))
            handle.series = tuple(series)
            handle.scales = scales
            handle.data = tuple(np.asarray(d, dtype=float) for d in data)

    def reset(self) -> None:
        """Forget what is shown (the next update sends the data again)."""
        self.shown = ()
