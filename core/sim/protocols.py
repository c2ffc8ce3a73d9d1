"""Trial protocols as objects (docs/design.md §5-§6): what physics a scene gets and how a trial is judged.

The one stepping function (trial.py) knows no protocol: it asks its trial's `Judge`, which the protocol
made, what to check after every tick and how to judge the end of the hold and of the pushes. A protocol
also says what the scene needs (the object's contact parameters, the default impratio, the lift's
filter), whether the pushes are part of every trial, whether results carry a structured verdict, whether
a discovery is re-validated, and how its outcomes are worded (explain.py asks it).

- `PAPER`: PBSS-GPD as graspstudio first ran it. condim 3, the object's own friction against the pad's by
  MuJoCo's larger-of-the-two rule, impratio 10, the score of §6 alone decides (score.classify), a drift
  beyond `trial.fall_distance_m` is `fall`; the optional pushes (`trial.disturb`) never change a label.
- `DEFAULT`: the credible protocol. The pair friction rule with torsional friction (contact.py), impratio
  1000, the lift filtered, the outcome rules of rules.py, the six pushes in every label, and a discovery
  kept only if its settled pose re-runs as `good`.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from graspstudio.core.config import Config, PhysicsConfig, TrialConfig
from graspstudio.core.errors import ConfigError
from graspstudio.core.sim import rules, score
from graspstudio.core.sim.contact import ObjectContact, pad_margins_m, pair_friction
from graspstudio.core.sim.disturbance import PAPER_PUSH_RULE, begin_disturbance
from graspstudio.core.sim.rules import Rule
from graspstudio.core.sim.state import TrialState, finish, no_contact_reason, record, touching, touching_fingers
from graspstudio.core.vocabulary import (
    DISTURB_DIRECTIONS,
    GRASP_OUTCOMES,
    PROTOCOLS,
    Outcome,
    Phase,
    Protocol,
    TrialResult,
)

if TYPE_CHECKING:
    from graspstudio.core.sim.scene import Scene

ROLLING_FRICTION_M = 0.0001
"""Rolling friction the object geoms carry (unused by condim 3 and 4; kept so the models are unchanged)."""


class Judge:
    """A protocol's judgement of one trial: asked by `step_trial` after every tick of close, settle, lift and
    hold, at the end of the hold and at the end of the pushes. One per trial (it may count ticks)."""

    def __init__(self, protocol: TrialProtocol) -> None:
        self.protocol = protocol

    def after_tick(self, state: TrialState, depth: float, pose: list[float], readings: list[float]) -> None:
        """The checks after a tick (`depth`: the deepest penetration, `pose`: the object's centre of mass and
        orientation in g_ref, `readings`: the tick's sensordata); may finish the trial."""
        raise NotImplementedError

    def end_of_hold(self, state: TrialState) -> None:
        """Judge the hold: finish the trial, or start the pushes (state.disturbance)."""
        raise NotImplementedError

    def end_of_pushes(self, state: TrialState) -> None:
        """Judge the trial after its six pushes (finish it)."""
        raise NotImplementedError


class TrialProtocol:
    """What a protocol decides; `judge(scene)` makes the judge of one trial."""

    name: Protocol
    impratio: float
    """physics.impratio when it is unset."""
    smooth_lift: bool
    """The lift servo follows its per-tick target through a one-tick filter (scene.smooth_lift)."""
    pushes_always: bool
    """The six pushes follow every grasp's hold (else only with trial.disturb)."""
    records_verdicts: bool
    """Results carry a structured `Verdict` (candidates.jsonl `verdict`)."""
    revalidates_discoveries: bool
    """A discovery is re-run from its settled pose and kept only if that is `good` (label.py)."""
    ramped_pushes: bool
    """The pushes ramp their load (the scene gets push actuators) and measure each direction's load margin;
    else a push is a step load."""

    def judge(self, scene: Scene) -> Judge:
        """A fresh judge for one trial in `scene`."""
        raise NotImplementedError

    def object_contact(self, *, pad_mu: float, object_mu: float) -> ObjectContact:
        """The object geoms' contact parameters for a pad friction and an object friction."""
        raise NotImplementedError

    def physics_impratio(self, physics: PhysicsConfig) -> float:
        """physics.impratio, or this protocol's when unset."""
        return self.impratio if physics.impratio is None else float(physics.impratio)

    def disturbs(self, trial: TrialConfig, disturb: bool | None = None) -> bool:
        """Whether a trial runs the pushes (`disturb` overrides trial.disturb where the protocol allows)."""
        if self.pushes_always:
            return True
        return trial.disturb if disturb is None else disturb

    def definitions(self, config: Config) -> tuple[tuple[str, str], ...]:
        """One line defining each outcome, with the config's thresholds."""
        raise NotImplementedError

    def words(self, config: Config) -> tuple[dict[str, Any], str, dict[str, str]]:
        """(the values its texts are written against, its push rule, its outcome definitions)."""
        raise NotImplementedError

    def explain_outcome(self, result: TrialResult, config: Config) -> tuple[str, list[str]]:
        """(headline, detail lines): the outcome and why, with the numbers and bounds that decided it."""
        raise NotImplementedError


class PaperProtocol(TrialProtocol):
    """PBSS-GPD as graspstudio first ran it (bit for bit)."""

    name = Protocol.PAPER
    impratio = 10.0
    smooth_lift = False
    pushes_always = False
    records_verdicts = False
    revalidates_discoveries = False
    ramped_pushes = False

    def judge(self, scene: Scene) -> Judge:
        """A judge by the score (score.classify)."""
        return PaperJudge(self, scene)

    def object_contact(self, *, pad_mu: float, object_mu: float) -> ObjectContact:
        """condim 3 and the object's own friction: MuJoCo's larger-of-the-two rule against the pad's."""
        # 0.005 is MuJoCo's default torsional coefficient, unused with condim 3 (kept: models unchanged).
        return ObjectContact(friction=(float(object_mu), 0.005, ROLLING_FRICTION_M), condim=3, priority=0)

    def definitions(self, config: Config) -> tuple[tuple[str, str], ...]:
        """The outcomes by the score (score.OUTCOME_RULES)."""
        return score.definitions(config.score, config.trial)

    def words(self, config: Config) -> tuple[dict[str, Any], str, dict[str, str]]:
        """score.score_values, the paper push rule, score.OUTCOME_RULES."""
        return score.score_values(config.score, config.trial), PAPER_PUSH_RULE, score.OUTCOME_RULES

    def explain_outcome(self, result: TrialResult, config: Config) -> tuple[str, list[str]]:
        """The score against τ_good / τ_discovery, or the drift or placement that ended it."""
        return score.explain_outcome(result, self.words(config)[0])


class DefaultProtocol(TrialProtocol):
    """The credible protocol: rules.py decides, the pushes are part of the label."""

    name = Protocol.DEFAULT
    impratio = 1000.0
    """Friction 1000× harder than the normal direction's impedance. MuJoCo's soft friction creeps well below
    the Coulomb limit: a 12.5 g ring held at its rim turns 6-11° during the hold at 10, 0.5-1.2° at 100,
    0.1° at 1000; a bar held off its centre keeps turning at ~1°/s at 100, at a rate that depends on the
    timestep (the at-rest rule then flipped 3-5% of the bar's labels between 2 ms and 1 ms; 1% at 1000).
    noslip stops creep too but costs 1.2-2.2× per trial; 1000 costs ~7%."""
    smooth_lift = True
    pushes_always = True
    records_verdicts = True
    revalidates_discoveries = True
    ramped_pushes = True
    torsional_friction_m = 0.002
    """condim 4 torsional coefficient, (3π/16)·μ·a with a ≈ 3.7 mm, μ ≈ 0.9 (contact.py)."""

    def judge(self, scene: Scene) -> Judge:
        """A judge by the outcome rules of rules.py."""
        return DefaultJudge(self, scene)

    def object_contact(self, *, pad_mu: float, object_mu: float) -> ObjectContact:
        """condim 4, μ_pair = √(μ_pad·μ_object) and torsional friction, at priority 1 (contact.py)."""
        friction = (pair_friction(pad_mu, float(object_mu)), self.torsional_friction_m, ROLLING_FRICTION_M)
        return ObjectContact(friction=friction, condim=4, priority=1)

    def definitions(self, config: Config) -> tuple[tuple[str, str], ...]:
        """The outcomes by the rules (rules.OUTCOME_RULES)."""
        return rules.definitions(config.rules, config.trial)

    def words(self, config: Config) -> tuple[dict[str, Any], str, dict[str, str]]:
        """rules.rule_values, rules.PUSH_RULE, rules.OUTCOME_RULES."""
        return rules.rule_values(config.rules, config.trial), rules.PUSH_RULE, rules.OUTCOME_RULES

    def explain_outcome(self, result: TrialResult, config: Config) -> tuple[str, list[str]]:
        """The verdict's reason and rule with the config fields that bound it, and every measure the rules judge."""
        return rules.explain_outcome(result, config.rules)


PAPER = PaperProtocol()
DEFAULT = DefaultProtocol()
PROTOCOL_OBJECTS: dict[Protocol, TrialProtocol] = {PAPER.name: PAPER, DEFAULT.name: DEFAULT}


def protocol_named(name: str) -> TrialProtocol:
    """The protocol `trial.protocol` names (a one-line ConfigError otherwise)."""
    try:
        return PROTOCOL_OBJECTS[Protocol(name)]
    except ValueError:
        raise ConfigError(f"trial.protocol must be one of {', '.join(PROTOCOLS)}, got {name!r}") from None


def protocol_of(config: Config) -> TrialProtocol:
    """The protocol of a config."""
    return protocol_named(config.trial.protocol)


def protocol_of_result(result: TrialResult, config: Config) -> TrialProtocol:
    """The protocol that labelled `result`: one with a verdict was judged by `default`, else the config's."""
    return DEFAULT if result.verdict is not None else protocol_of(config)


class PaperJudge(Judge):
    """`paper`: no contact by the end of closing, a drift beyond trial.fall_distance_m, then the score."""

    def __init__(self, protocol: TrialProtocol, scene: Scene) -> None:
        super().__init__(protocol)
        self.fall_distance_m = scene.config.trial.fall_distance_m

    def after_tick(self, state: TrialState, depth: float, pose: list[float], readings: list[float]) -> None:
        """`no_contact` at the end of closing; `fall` (early exit) once the drift passes its bound."""
        if state.record_start_tick is None:
            if state.tick >= state.schedule.close_end:
                finish(state, Outcome.NO_CONTACT, no_contact_reason(touching_fingers(state.scene, state.data)))
            return
        drift = record(state, pose)
        if drift > self.fall_distance_m:
            finish(
                state,
                Outcome.FALL,
                f"object moved {drift * 1e3:.0f} mm in the gripper at t={state.data.time:.2f} s ({state.phase})",
            )

    def end_of_hold(self, state: TrialState) -> None:
        """The score decides (score.classify); a grasp goes on to the pushes when trial.disturb asks for them."""
        full, second = state.score_hold()
        outcome = score.classify(full, second, state.scene.config.score)
        reason = (
            f"score {full.score:.3f} (v {full.speed_m_s * 1e3:.2f} mm/s, ω {full.angular_speed_rad_s:.3f} rad/s); "
            f"second half {second.score:.3f}"
        )
        if state.schedule.disturb_ticks > 0 and outcome in GRASP_OUTCOMES:
            state.disturbance = begin_disturbance(state.scene, state.data, outcome, reason)
            return
        finish(state, outcome, reason)

    def end_of_pushes(self, state: TrialState) -> None:
        """The hold's outcome and reason, whatever the pushes did."""
        finish(state, state.disturbance.outcome, state.disturbance.reason)


class DefaultJudge(Judge):
    """`default`: the outcome rules of rules.py, in the order a trial meets them."""

    def __init__(self, protocol: TrialProtocol, scene: Scene) -> None:
        super().__init__(protocol)
        self.rules = scene.config.rules
        self.runaway_m = max(self.rules.runaway_drift_m, scene.object.size_m)
        """Drift at which the part has left the gripper (rules.runaway_drift_m, at least the part's size)."""
        self.penetration_ticks = 0
        """Ticks in a row with penetration above rules.sustained_penetration_m."""
        self.contact_loss_ticks = 0
        """Ticks in a row, after the lift started, with at most one finger on the object."""

    def after_tick(self, state: TrialState, depth: float, pose: list[float], readings: list[float]) -> None:
        """Penetration, then (once both fingers touched) runaway drift, contact loss and the lift."""
        scene, data, schedule, tick, bounds = state.scene, state.data, state.schedule, state.tick, self.rules
        if depth > bounds.max_penetration_m:
            self._finish(state, Rule.PENETRATION, depth, bounds.max_penetration_m)
            return
        self.penetration_ticks = self.penetration_ticks + 1 if depth > bounds.sustained_penetration_m else 0
        if self.penetration_ticks * schedule.tick_s >= bounds.sustained_penetration_s - 1e-9:
            detail = f"for {bounds.sustained_penetration_s:.2f} s"
            self._finish(state, Rule.SUSTAINED_PENETRATION, depth, bounds.sustained_penetration_m, detail)
            return
        if state.record_start_tick is None:
            if tick >= schedule.close_end:
                # The part floats (its weight compensated) until the lift: only the gripper moves it, so a
                # part that moved was touched, however briefly, and knocked away.
                moved = math.dist(pose[:3], state.commanded_pose()[0])
                if moved > bounds.max_seating_m:
                    self._finish(state, Rule.KNOCKED_OUT, moved, bounds.max_seating_m)
                    return
                reason = no_contact_reason(touching_fingers(scene, data))
                finish(state, Outcome.NO_CONTACT, reason, rules.verdict(Rule.NO_CONTACT, time_s=float(data.time)))
            return
        drift = record(state, pose)
        if drift > self.runaway_m:
            # Before the lift nothing but the fingers moves the part: they squeezed it out.
            self._finish(
                state, Rule.SQUEEZED_OUT if tick <= schedule.settle_end else Rule.RUNAWAY, drift, self.runaway_m
            )
            return
        if tick > schedule.settle_end:
            # Contact lost while the lift starts and regained (a part drawn into the palm, re-seating) is no
            # fall; contact still lost at the end of the lift or in the hold is. A part dropped during the
            # lift is caught by the runaway drift or the lift rule.
            first, second = touching(scene, readings)
            self.contact_loss_ticks = 0 if first and second else self.contact_loss_ticks + 1
            lost_s = self.contact_loss_ticks * schedule.tick_s
            if tick >= schedule.lift_end and lost_s >= bounds.fall_contact_loss_s - 1e-9:
                self._finish(state, Rule.CONTACT_LOSS, lost_s, bounds.fall_contact_loss_s)
                return
        if tick == schedule.lift_end:
            rise = float(data.qpos[scene.object_qpos.start + 2]) - state.start_object_z_m
            needed = bounds.min_lift_fraction * schedule.lift_height_m
            if rise < needed:
                self._finish(state, Rule.LIFT, rise, needed)

    def end_of_hold(self, state: TrialState) -> None:
        """Score (reported), motion, pad engagement; a grasp goes on to the pushes."""
        scene, data, bounds = state.scene, state.data, self.rules
        state.score_hold()
        state.motion = rules.hold_motion(
            state.times_s,
            state.positions_m,
            state.quats,
            bounds,
            lift_start_s=scene.config.trial.settle_end_s,
            commanded=state.commanded_pose(),
        )
        approach = data.xmat[scene.g_ref_body].reshape(3, 3)[:, 2] if state.inner else None
        state.pad_margins_m = pad_margins_m(
            scene.model,
            data,
            scene.pad_geoms,
            scene.geom_is_object,
            approach_world=approach,
            surface_points_m=scene.surface_points_m,
            object_body=scene.object_body,
            engagement_depth_m=bounds.pad_engagement_depth_m,
        )
        hold = rules.judge_hold(state.motion, state.pad_margins_m, bounds, time_s=float(data.time), phase=Phase.HOLD)
        if hold.outcome not in GRASP_OUTCOMES:
            finish(state, hold.outcome, rules.describe(hold), hold)
            return
        state.verdict = hold
        state.disturbance = begin_disturbance(
            scene,
            data,
            hold.outcome,
            rules.describe(hold),
            fail_drift_m=bounds.push_max_drift_m,
            fail_rotation_rad=math.radians(bounds.push_max_rotation_deg),
            ramp_to_g=scene.config.trial.load_ramp_max_g,
            fail_penetration_m=bounds.max_penetration_m,
        )

    def end_of_pushes(self, state: TrialState) -> None:
        """A grasp whose load margin is below rules.min_load_margin_g in any direction is `bad` (`unstable` when
        the pads sank past rules.max_penetration_m there)."""
        test, bounds = state.disturbance, self.rules
        test.failed = [
            d for d, margin in zip(DISTURB_DIRECTIONS, test.margin_g, strict=True) if margin < bounds.min_load_margin_g
        ]
        decided = rules.judge_pushes(
            state.verdict,
            test.margin_g,
            test.broke,
            bounds,
            penetration_m=state.peak_penetration_m,
            time_s=float(state.data.time),
            phase=Phase.DISTURB,
        )
        finish(state, decided.outcome, rules.describe(decided), decided)

    @staticmethod
    def _finish(state: TrialState, rule: Rule, value: float, bound: float, detail: str = "") -> None:
        decided = rules.verdict(rule, value, bound, float(state.data.time), state.phase, detail=detail)
        finish(state, decided.outcome, rules.describe(decided), decided)
