"""What the playback panel writes about a trial at a tick, as markdown/HTML strings (no viser here): the
status line, the actuator and joint table, the phase bands and the verdict."""

from __future__ import annotations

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


def bands_html(timeline: Timeline) -> str:
    """The phases as coloured bands, as wide as their share of the trial (sits under the tick slider)."""
    total = max(1, timeline.num_ticks + 1)
    cells = []
    for label, a, b in timeline.phase_bands():
        colour = BAND_COLOURS.get(label.split(" ")[0], "#cccccc")
        width = 100.0 * (b - a + 1) / total
        cells.append(
            f'<div title="{label}: ticks {a}-{b}" style="width:{width:.3f}%;background:{colour};'
            f'font-size:10px;overflow:hidden;white-space:nowrap;text-align:center">{label.split(" ")[-1]}</div>'
        )
    return '<div style="display:flex;height:16px;border-radius:3px;overflow:hidden">' + "".join(cells) + "</div>"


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
