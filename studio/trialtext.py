"""What the playback panel writes about a trial at a tick, as markdown/HTML strings (no viser here): the
status line, the actuator and joint table, the phase bands and the verdict."""

from __future__ import annotations

import html

import mujoco
import numpy as np

from graspstudio.core.sim.explain import Explanation
from graspstudio.core.sim.timeline import Timeline
from graspstudio.core.vocabulary import TrialResult
from graspstudio.studio.trials import phase_at

BAND_COLOURS = {
    "place": "#bbbbbb",
    "close": "#8ecae6",
    "settle": "#90be6d",
    "lift": "#f9c74f",
    "hold": "#f8961e",
    "disturb": "#e76f51",
}


def _num(value: float, digits: int) -> str:
    return "-" if not np.isfinite(value) else f"{value:.{digits}f}"


def status_text(timeline: Timeline, tick: int) -> str:
    """Tick, phase, time, which fingers touch, drift, grip force, opening and running score."""
    drift_mm, drift_deg = 1e3 * timeline.drift_m[tick], np.degrees(timeline.drift_rad[tick])
    left, right = timeline.grip_force_n[tick]
    fingers = set(timeline.contact_finger[timeline.contacts(tick)]) & {0, 1}
    touching = "both fingers" if len(fingers) == 2 else "one finger" if fingers else "no finger"
    return (
        f"tick **{tick}**/{timeline.num_ticks} · phase **{phase_at(timeline, tick)}** · "
        f"t = {timeline.times_s[tick]:.2f} s · {touching} touching  \n"
        f"drift {_num(drift_mm, 1)} mm / {_num(drift_deg, 1)}° · grip {left:.1f} N / {right:.1f} N · "
        f"opening {1e3 * timeline.finger_opening_m[tick]:.1f} mm · running score {_num(timeline.running_score[tick], 3)}"
    )


def actuator_table(timeline: Timeline, model: mujoco.MjModel, tick: int) -> str:
    """Each actuator's control and force, and each joint's value (but the object's free joint)."""
    lines = ["| actuator | ctrl | force |", "|---|---|---|"]
    for i, name in enumerate(timeline.actuator_names):
        lines.append(f"| {name} | {timeline.ctrl[tick, i]:.4g} | {timeline.actuator_force[tick, i]:.4g} |")
    lines += ["", "| joint | qpos |", "|---|---|"]
    for j, name in enumerate(timeline.joint_names):
        if int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_FREE):  # the object: its pose is drawn
            continue
        lines.append(f"| {name} | {timeline.qpos[tick, int(model.jnt_qposadr[j])]:.5g} |")
    return "\n".join(lines)


def bands_html(timeline: Timeline, *, span: tuple[int, int] | None = None, duration_s: float | None = None) -> str:
    """The phases as coloured bands under the tick slider: a band starts at its first tick's place on the
    slider's track (the page script lays the strip exactly under the track) and a click on it seeks there.
    `span` limits it to the ticks the slider covers (one push alone); `duration_s` is the plots' time axis
    (the longer of two compared trials), for the page script's plot cursor and plot clicks."""
    first, last = span if span is not None else (0, timeline.num_ticks)
    total = max(1, last - first)
    bands = [(label, max(a, first), min(b, last)) for label, a, b in timeline.phase_bands() if b >= first and a <= last]
    cells = []
    for index, (label, a, b) in enumerate(bands):
        end = bands[index + 1][1] if index + 1 < len(bands) else last
        width = 100.0 * max(end - a, 0) / total
        if index + 1 == len(bands) and width == 0.0:
            width = 100.0 / total  # the last tick alone (a push opened at its end)
        colour = BAND_COLOURS.get(label.split(" ")[0], "#cccccc")
        title = html.escape(
            f"{label}: ticks {a}-{b}, {timeline.times_s[a]:.2f}-{timeline.times_s[b]:.2f} s (click to go there)"
        )
        text = html.escape(label.split(" ")[-1]) if width >= 7.0 else ""
        cells.append(
            f'<div data-gs-tick="{a}" title="{title}" style="flex:0 0 {width:.4f}%;background:{colour};cursor:pointer;'
            f'font-size:10px;line-height:16px;overflow:hidden;white-space:nowrap;text-align:center">{text}</div>'
        )
    duration = float(timeline.times_s[-1]) if duration_s is None else float(duration_s)
    return (
        f'<div data-gs-bands data-gs-tick-s="{timeline.tick_s:.9g}" data-gs-ticks="{last}" data-gs-first="{first}" '
        f'data-gs-duration="{duration:.9g}" style="display:flex;height:16px;border-radius:3px;overflow:hidden">'
        + "".join(cells)
        + "</div>"
    )


def verdict_markdown(
    result: TrialResult, verdict: Explanation, batch: TrialResult | None = None, *, played: TrialResult | None = None
) -> str:
    """The outcome (the label), the verdict's headline and details, the outcome of the trial played when the
    label differs (a re-validated discovery), and whether the batch result is the same."""
    text = f"**Outcome: {result.outcome}** · score {result.score:.3f}  \n**{verdict.headline}**  \n" + "  \n".join(
        verdict.lines
    )
    if played is not None and played.outcome != result.outcome:
        text += (
            f"  \nthe trial shown ended as **{played.outcome}** ({played.reason}); its label follows the re-run of "
            "its settled pose"
        )
    if batch is not None:
        same = batch.outcome == result.outcome and abs(batch.score - result.score) < 1e-9
        text += f"  \nbatch result: {batch.outcome}, score {batch.score:.3f} ({'the same' if same else 'DIFFERENT'})"
    return text
