"""The trial's schedule: phase boundaries in ticks, and the per-tick controls (the tick table).

A tick is `trial.record_every_steps` physics steps: controls are set once per tick and the object's
pose recorded once per tick (docs/design.md §5).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import TYPE_CHECKING

from graspstudio.core.grippers.base import CTRL_CLOSED
from graspstudio.core.vocabulary import DISTURB_DIRECTIONS, Phase

if TYPE_CHECKING:
    from graspstudio.core.sim.scene import Scene

TickControls = tuple[Phase, float, float, bool]
"""(phase, finger command, lift target, object floating) of one tick."""


@dataclass(frozen=True)
class Schedule:
    """Phase boundaries in ticks (a tick = `record_every_steps` physics steps)."""

    steps_per_tick: int
    tick_s: float
    close_end: int
    settle_end: int
    lift_end: int
    hold_end: int
    lift_height_m: float
    disturb_ticks: int = 0
    """Ticks of each of the six disturbance pushes after the hold; 0 = no disturbance test."""
    disturb_force_mg: float = 1.0

    @staticmethod
    def from_scene(scene: Scene, *, disturb: bool | None = None) -> Schedule:
        """Ticks of each phase boundary for the scene's timestep and trial config (`disturb` overrides
        `trial.disturb`)."""
        trial = scene.config.trial
        disturb = trial.disturb if disturb is None else disturb
        steps = trial.record_every_steps
        tick_s = scene.model.opt.timestep * steps

        def ticks(t_s: float) -> int:
            return max(1, int(round(t_s / tick_s)))

        return Schedule(
            steps_per_tick=steps,
            tick_s=tick_s,
            close_end=ticks(trial.close_end_s),
            settle_end=ticks(trial.settle_end_s),
            lift_end=ticks(trial.lift_end_s),
            hold_end=ticks(trial.hold_end_s),
            lift_height_m=trial.lift_height_m,
            disturb_ticks=ticks(trial.disturb_duration_s) if disturb else 0,
            disturb_force_mg=trial.disturb_force_mg,
        )

    @property
    def disturb_end(self) -> int:
        """Tick at which the disturbance pushes end (= hold_end without the test)."""
        return self.hold_end + len(DISTURB_DIRECTIONS) * self.disturb_ticks

    def disturb_direction(self, tick: int) -> int:
        """Index into DISTURB_DIRECTIONS of the push that tick `tick` (>= hold_end) belongs to."""
        return (tick - self.hold_end) // self.disturb_ticks

    def push_starts(self, tick: int) -> bool:
        """Tick `tick` (>= hold_end) is the first of a push."""
        return (tick - self.hold_end) % self.disturb_ticks == 0

    def push_end(self, direction: int) -> int:
        """Tick at which push `direction` (an index into DISTURB_DIRECTIONS) ends."""
        return self.hold_end + (direction + 1) * self.disturb_ticks

    def phase(self, tick: int) -> Phase:
        """Phase that tick `tick` (0-based, the tick about to run) belongs to."""
        if tick < self.close_end:
            return Phase.CLOSE
        if tick < self.settle_end:
            return Phase.SETTLE
        if tick < self.lift_end:
            return Phase.LIFT
        if tick < self.hold_end:
            return Phase.HOLD
        if tick < self.disturb_end:
            return Phase.DISTURB
        return Phase.DONE

    def finger_ctrl(self, tick: int, *, inner: bool) -> float:
        """Finger command during tick `tick`: a linear ramp to closed (outer) or to open (inner)."""
        closing = min(1.0, (tick + 1) / self.close_end)
        return CTRL_CLOSED * ((1.0 - closing) if inner else closing)

    def lift_target_m(self, tick: int) -> float:
        """Lift command during tick `tick`: a smooth (smoothstep) ramp over the lift phase."""
        if tick < self.settle_end:
            return 0.0
        s = min(1.0, (tick + 1 - self.settle_end) / (self.lift_end - self.settle_end))
        return self.lift_height_m * s * s * (3.0 - 2.0 * s)

    def gravity_compensated(self, tick: int) -> bool:
        """The object floats (it can be pushed, it cannot fall) until the lift starts."""
        return tick < self.settle_end

    def ticks(self, *, inner: bool) -> tuple[TickControls, ...]:
        """The controls of every tick up to the end of the hold (computed once per schedule and mode)."""
        return _tick_table(self, inner)


@functools.lru_cache(maxsize=64)
def _tick_table(schedule: Schedule, inner: bool) -> tuple[TickControls, ...]:
    # Computed once per schedule: the trial's hot loop only indexes it.
    return tuple(
        (
            schedule.phase(t),
            schedule.finger_ctrl(t, inner=inner),
            schedule.lift_target_m(t),
            schedule.gravity_compensated(t),
        )
        for t in range(schedule.hold_end)
    )
