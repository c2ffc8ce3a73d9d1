"""The text overlay of a recording: phase, time, running score, drift and outcome on a dark band (OpenCV)."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from graspstudio.core.sim.state import TrialState
from graspstudio.core.vocabulary import SCORED_OUTCOMES, Outcome, Phase

OUTCOME_RGB = {
    Outcome.GOOD: (70, 210, 90),
    Outcome.DISCOVERY: (80, 200, 240),
    Outcome.BAD: (245, 170, 50),
    Outcome.FALL: (245, 70, 60),
    Outcome.COLLISION: (245, 70, 60),
    Outcome.NO_CONTACT: (245, 70, 60),
    Outcome.UNSTABLE: (200, 90, 240),
}
"""Colour of the outcome line, by outcome."""


def overlay_lines(state: TrialState, title: str = "") -> list[tuple[str, tuple[int, int, int]]]:
    """The overlay's text lines and their colours: title, time and phase, score, outcome."""
    white, grey = (255, 255, 255), (215, 215, 215)
    lines = [(title, grey)] if title else []
    phase = "done" if state.phase == Phase.DONE else state.phase
    lines.append((f"t = {state.time_s:4.2f} s   phase: {phase}", white))
    final = state.done and state.full_score is not None and state.outcome in SCORED_OUTCOMES
    score = state.full_score if final else state.running_score()
    translation, rotation = state.drift()
    if state.done and state.outcome not in SCORED_OUTCOMES:
        score_text = "score 0" if state.outcome == Outcome.FALL else "score -"
    elif score is None:
        score_text = "score -"
    else:
        score_text = (
            f"score {score.score:.3f}  (v {score.speed_m_s * 1e3:.2f} mm/s, w {score.angular_speed_rad_s:.3f} rad/s)"
        )
    lines.append((f"{score_text}   drift {translation * 1e3:.1f} mm {math.degrees(rotation):.1f} deg", white))
    if state.done:
        failed = state.outcome not in SCORED_OUTCOMES and state.reason
        lines.append(
            (
                f"outcome: {state.outcome}" + (f" - {state.reason}" if failed else ""),
                OUTCOME_RGB.get(state.outcome or "", white),
            )
        )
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
    import cv2  # lazy: commands that never render do not pay for the OpenCV import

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
