"""Configuration: frozen dataclasses with defaults, loadable from TOML, overridable as `section.field=value`.

The one source of each setting's range or choices, default, command-line flag and help: a field's
`bounded(...)` metadata holds the range, choices, flag and metavar, its docstring (the string right after
it) is its help, and core/cli makes the options from them. Rules across fields (of one section or several)
are `CONFIG_RULES`, checked whenever a Config is made.

Units are in the field names (`_m`, `_s`, `_kg`, `_rad`, ...). The numbers are graspstudio's own
choices (the paper's are not published); each one is backed by a physics test.
"""

from __future__ import annotations

import dataclasses
import tomllib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

from graspstudio.core.checks import ID_LIMIT, Checked, bounded, dataclass_from_table
from graspstudio.core.errors import ConfigError
from graspstudio.core.vocabulary import DISTURB_DIRECTIONS, PROTOCOLS

MAX_CANDIDATES = 1_000_000
"""The most candidates one run (or one candidate file) may hold."""
RENAMED_KEYS: dict[str, str] = {"trial.max_penetration_m": "trial.max_initial_penetration_m"}
"""Keys an earlier version wrote (run.json, grasps.xml, config files) and the names they have now: read as
the new name, so older run folders stay readable."""


@dataclass(frozen=True)
class PhysicsConfig(Checked):
    """MuJoCo solver options of the trial scene."""

    SECTION: ClassVar[str] = "physics"

    timestep_s: float = bounded(0.002, gt=0.0, le=0.01)
    integrator: str = bounded("implicitfast", choices=("euler", "implicit", "implicitfast", "rk4"))
    cone: str = bounded("elliptic", choices=("elliptic", "pyramidal"))
    impratio: float | None = bounded(None, gt=0.0, le=1000.0)
    """Ratio of friction to normal constraint impedance (elliptic cones); None = the protocol's default:
    1000 under `default` (harder friction: MuJoCo's soft friction otherwise creeps, a ring held at its rim
    turns 6-11° in the hold at 10, 0.1° at 1000; core/sim/protocols.py), 10 under `paper`."""
    noslip_iterations: int = bounded(0, ge=0, le=1000)
    solver_iterations: int = bounded(50, ge=1, le=10000)
    """Upper bound on constraint-solver iterations per step (MuJoCo's default is 100)."""


@dataclass(frozen=True)
class TrialConfig(Checked):
    """Phase schedule and pass/fail checks of one trial (docs/design.md §5)."""

    SECTION: ClassVar[str] = "trial"

    protocol: str = bounded("default", choices=PROTOCOLS, flag="--protocol")
    """The trial protocol. `paper` reproduces PBSS-GPD as graspstudio ran it before protocol presets
    (condim 3, contact friction max(pad, object), the score of §6 alone, pushes optional and never in
    the label). `default` is the credible protocol: the pair friction rule, torsional friction, pushes
    in the label and the outcome rules v2 of core/sim/rules.py ([rules]). docs/design.md §5-§6."""
    close_end_s: float = bounded(0.5, gt=0.0, le=60.0)
    """End of the close phase (the fingers ramp shut from t = 0); the phase ends increase (CONFIG_RULES)."""
    settle_end_s: float = bounded(0.7, gt=0.0, le=60.0)
    lift_end_s: float = bounded(1.7, gt=0.0, le=60.0)
    hold_end_s: float = bounded(2.7, gt=0.0, le=60.0)
    """End of the hold, and of the trial (without pushes)."""
    lift_height_m: float = bounded(0.10, gt=0.0, le=1.0)
    record_every_steps: int = bounded(10, ge=1, le=10000)
    """Physics steps per tick: controls are updated and the pose recorded once per tick."""
    fall_distance_m: float = bounded(0.03, gt=0.0, le=1.0)
    max_initial_penetration_m: float = bounded(0.001, ge=0.0, le=0.1)
    """Gripper/object penetration at placement above this is outcome `collision` (no simulation); the
    penetration bounds during a trial are the rules' (rules.max_penetration_m)."""
    disturb: bool = bounded(False, flag="--disturb")
    """Under `paper`: the disturbance test after the hold (good and discovery trials only), pushing the object
    along ±x, ±y, ±z of g_ref in turn, each push from the state at the end of the hold; off by default, and it
    never changes a paper trial's outcome or score. Under `default` the pushes always run and count in the
    label (rules.push_max_drift_m / push_max_rotation_deg)."""
    disturb_force_mg: float = bounded(1.0, ge=0.0, le=1000.0)
    """Push force in units of the object's weight m·g (k in k·m·g), applied at its centre of mass."""
    disturb_duration_s: float = bounded(0.3, gt=0.0, le=10.0)
    """Duration of each of the six pushes. Under `paper` a push is a step load of disturb_force_mg · m·g and
    fails when the object moves more than fall_distance_m in the gripper; under `default` it is a ramp from 0
    to load_ramp_max_g · m·g over this time, and the load at which it first breaks the rules' drift or
    rotation bound is that direction's load margin."""
    load_ramp_max_g: float = bounded(10.0, gt=0.0, le=1000.0)
    """`default`: the load a push ramps up to (in g, k in k·m·g at the centre of mass): the cap of the load
    margin (a grasp that survives every ramp reports it)."""


@dataclass(frozen=True)
class ScoreConfig(Checked):
    """Score of the recorded object motion in the gripper frame, and the outcome thresholds (docs/design.md §6)."""

    SECTION: ClassVar[str] = "score"

    v_max_m_s: float = bounded(0.01, gt=0.0, le=10.0)
    omega_max_rad_s: float = bounded(0.2, gt=0.0, le=100.0)
    weight_translation: float = bounded(0.5, ge=0.0, le=1.0)
    """w_t; the rotation weight is 1 - w_t."""
    tau_good: float = bounded(0.8, ge=0.0, le=1.0)
    tau_discovery: float = bounded(0.9, ge=0.0, le=1.0)


@dataclass(frozen=True)
class RulesConfig(Checked):
    """Outcome rules v2 of the `default` protocol (core/sim/rules.py; docs/design.md §6). Unused by `paper`."""

    SECTION: ClassVar[str] = "rules"

    max_rotation_deg: float = bounded(5.0, ge=0.0, le=180.0)
    """`good`: total rotation of the object in the gripper over lift and hold (from the start of the lift)."""
    max_slip_m: float = bounded(0.003, ge=0.0, le=0.1)
    """`good`: centre-of-mass displacement in the gripper over the same span."""
    max_seating_m: float = bounded(0.005, ge=0.0, le=1.0)
    """`good`: centre-of-mass displacement in the gripper from the commanded pose to the start of the lift (the
    jaws closing and squeezing): beyond it the grasp stored would not be the one made (a discovery, re-run at
    its settled pose). 5 mm: what a part centring between the jaws moves, not one pushed across the hand."""
    max_seating_deg: float = bounded(5.0, ge=0.0, le=180.0)
    """`good`: rotation in the gripper over the same span as max_seating_m (5°, as max_rotation_deg)."""
    rest_window_s: float = bounded(0.2, gt=0.0, le=10.0)
    """At rest at the end of the hold: mean speeds over this last stretch of the hold..."""
    rest_speed_m_s: float = bounded(0.001, ge=0.0, le=1.0)
    rest_angular_speed_rad_s: float = bounded(0.02, ge=0.0, le=10.0)
    min_pad_margin_m: float = bounded(0.0015, ge=0.0, le=0.05)
    """Each pad engaged at least this far inside its edges at the end of the hold: by the force-weighted
    contact centroid, or by the part's surface near the pad face (contact.pad_margins_m)."""
    pad_engagement_depth_m: float = bounded(0.001, gt=0.0, le=0.01)
    """The part's surface within this distance of a pad face counts as engaging it (about a rubber
    pad's compliance under the grip: a face tilted 1° over a 20 mm pad is 0.35 mm off at its far edge)."""
    push_max_drift_m: float = bounded(0.005, gt=0.0, le=0.1)
    """A push (trial.disturb_force_mg · m·g, trial.disturb_duration_s) fails above this drift..."""
    push_max_rotation_deg: float = bounded(10.0, gt=0.0, le=180.0)
    """...or above this rotation of the object in the gripper."""
    min_load_margin_g: float = bounded(1.0, ge=0.0, le=1000.0)
    """`good` survives this load (in g) in every push direction: a push that breaks the drift or rotation
    bound below it fails the grasp (`bad`)."""
    fall_contact_loss_s: float = bounded(0.1, gt=0.0, le=10.0)
    """`fall`: at the end of the lift or in the hold, the object has touched at most one finger this long..."""
    min_lift_fraction: float = bounded(0.5, ge=0.0, le=1.0)
    """...or has risen less than this fraction of trial.lift_height_m by the end of the lift..."""
    runaway_drift_m: float = bounded(0.08, gt=0.0, le=10.0)
    """...or has moved more than max(this, the object's size) in the gripper (early exit)."""
    max_penetration_m: float = bounded(0.003, gt=0.0, le=0.1)
    """`unstable`: gripper/object penetration above this at any tick..."""
    sustained_penetration_m: float = bounded(0.001, gt=0.0, le=0.1)
    """...or above this for `sustained_penetration_s` in a row."""
    sustained_penetration_s: float = bounded(0.1, gt=0.0, le=10.0)


@dataclass(frozen=True)
class ObjectConfig(Checked):
    """Object preparation: units, physical properties, convex decomposition (docs/design.md §4)."""

    SECTION: ClassVar[str] = "object"

    units: str = bounded("auto", choices=("auto", "m", "mm", "cm"), flag="--units")
    """Units of the mesh file; `auto` decides from the size and says what it chose."""
    density_kg_m3: float = bounded(1000.0, gt=0.0, le=100000.0)
    mass_kg: float | None = bounded(None, gt=0.0, le=1000.0)
    """Explicit mass; overrides the density when set."""
    com_m: tuple[float, float, float] | None = None
    """The part's own centre of mass, in metres in the mesh file's frame (after `units`), e.g. a hammer's
    near its head; unset: the volume centroid (uniform density). Set, the inertia is moved to it (parallel
    axis); it must lie within the mesh's bounding box."""
    friction: float = bounded(0.5, gt=0.0, le=10.0)
    """Sliding friction coefficient of the object's surface (0.5: a rigid plastic or metal part). Under the
    `default` protocol the contact uses sqrt(pad · object) (core/sim/contact.py); under `paper` MuJoCo's
    larger-of-the-two rule, so against the 1.0 pad any value up to 1.0 gives 1.0, as before presets."""
    coacd_threshold: float = bounded(0.03, gt=0.0, le=1.0)
    """CoACD concavity threshold; 0.03 (with PCA) keeps the bundled objects' hulls within 0.7 mm of the mesh."""
    coacd_max_parts: int = bounded(16, ge=1, le=256)
    coacd_preprocess: str = bounded("auto", choices=("auto", "on", "off"))
    """auto | on | off (CoACD's manifold preprocessing)."""
    coacd_pca: bool = bounded(True)
    """Align the mesh to its principal axes before cutting (CoACD's pca): cuts follow an L-bracket's plates."""
    max_hull_distance_m: float = bounded(0.001, gt=0.0, le=0.1)
    """Preparation warns when a collision part reaches farther than this outside the mesh surface."""
    max_hull_vertices: int | None = bounded(None, ge=0, le=100_000)
    """Each collision part keeps at most this many hull vertices (unset or 0 = all; see
    decomposition.limit_hull_vertices): fewer make contacts cheaper, and can change labels: 32 kept the
    default gripper's labels but not the Robotiq 2F-85's on the bundled cylinder (good 408 -> 281 of 630).
    Not when the limit cuts the parts more than max_hull_distance_m short of the mesh (a round part of more
    than ~50 mm radius): then they keep all."""
    cache_dir: str = ""
    """Decomposition cache; empty means $XDG_CACHE_HOME/graspstudio (or ~/.cache/graspstudio)."""


@dataclass(frozen=True)
class SamplerConfig(Checked):
    """GPD-style candidate sampler (docs/design.md §7)."""

    SECTION: ClassVar[str] = "sampler"

    num_samples: int = bounded(200, ge=1, le=1_000_000, flag="--samples", metavar="K")
    """Surface points sampled (the grasp sites)."""
    num_orientations: int = bounded(8, ge=1, le=360, flag="--orientations", metavar="K")
    """Hand rotations about the curvature axis over [-pi/2, pi/2)."""
    num_placements: int = bounded(5, ge=1, le=100, flag="--placements", metavar="K")
    """Lateral finger placements tried per orientation."""
    deepen_step_m: float = bounded(0.005, gt=0.0, le=0.1, flag="--deepen-step", metavar="M")
    """Step in metres by which a hand is pushed deeper along its approach while the fingers and the palm
    stay free (GPD's stepwise deepening)."""
    friction_angle_deg: float = bounded(20.0, gt=0.0, lt=90.0, flag="--friction-angle", metavar="DEG")
    """Half-angle in degrees of the friction cone of a candidate's `antipodal` flag: each jaw has contacts
    whose surface normals lie within it about the closing axis (a flag, not a rejection)."""
    neighbour_radius_m: float = bounded(0.01, gt=0.0, le=1.0)
    max_candidates: int = bounded(1000, ge=1, le=MAX_CANDIDATES, flag="--num", metavar="N")
    """At most this many candidates: an even spread of them (farthest-point order) is kept."""
    duplicate_distance_m: float = bounded(0.003, ge=0.0, le=1.0)
    duplicate_angle_deg: float = bounded(10.0, ge=0.0, le=180.0)
    seed: int = bounded(0, ge=0, lt=ID_LIMIT, flag="--seed", metavar="S")
    """Random seed of the sampler: the same seed gives the same candidates."""
    cloud_spacing_m: float = bounded(0.002, gt=0.0, le=0.1)
    """Mean spacing of the reference surface points (KD-tree) for local frames and the finger/palm
    collision checks: their number follows the object's area (1,000 to 20,000 points)."""
    clearance_m: float = bounded(0.001, ge=0.0, le=0.05)
    """Free margin kept around the fingers and the palm (the trial flags > 1 mm initial penetration)."""
    min_bite_m: float = bounded(0.01, ge=0.0, le=0.2)
    """Min-bite rule: each jaw's pad contact (the points within contact_band_m of its extreme material; outer:
    the part, inner: the wall) must reach at least this far behind the fingertips. 10 mm is 22 % of the
    default 45 mm finger (pad) length: the contact stays on the pad after the outcome rules' few mm of
    slip, a 2 mm pose error and the 1.5 mm pad-edge margin, with the 5 mm deepening step rounding down."""
    contact_band_m: float = bounded(0.001, gt=0.0, le=0.02)
    """Points within this distance of a jaw's extreme material are the ones its pad touches (the trial's
    1 mm penetration bound); the min-bite and corner-pinch rules look only at them."""
    antipodal_band_m: float = bounded(0.003, gt=0.0, le=0.05)
    """Points within this distance of a jaw's extreme contact count as that jaw's contacts."""
    max_contact_angle_deg: float = bounded(40.0, ge=0.0, le=90.0)
    """Each jaw needs a contact whose surface normal is within this angle of the closing axis (no edge pinches)."""
    num_straddle_turns: int = bounded(3, ge=0, le=12, flag="--straddle-turns", metavar="N")
    """Straddling hands (one finger each side of a wall or a rim, closing across the surface): approach
    directions in the tangent plane, this many over a half turn from the curvature axis, each both ways; 0:
    none (GPD's hands about the curvature axis only)."""
    max_rounds: int = bounded(4, ge=1, le=100, flag="--rounds", metavar="K")
    """Sampling budget: at most this many rounds of `num_samples` surface samples each. Rounds stop earlier
    once there are `max_candidates` candidates or `coverage_target` of the surface is covered; rounds after
    the first draw half their samples near the contacts found so far (denser where grasps are)."""
    coverage_target: float = bounded(0.85, gt=0.0, le=1.0)
    """Rounds stop once this fraction of the surface (area weighted) has a candidate's contact within
    `coverage_radius_m`."""
    coverage_radius_m: float = bounded(0.005, gt=0.0, le=0.1)
    """A surface point counts as covered when a candidate's contact lies within this distance of it."""
    # Corner-pinch rule (no field): each jaw needs 3 pad-contact points whose surface normals lie inside the
    # pair's friction cone, atan(√(μ_pad·μ_object)) about the closing axis (core/sim/contact.py).


@dataclass(frozen=True)
class RobustnessConfig(Checked):
    """Perturbed re-trials of each good/discovery grasp (label robustness; see core/run/robustness.py)."""

    SECTION: ClassVar[str] = "robustness"

    trials: int = bounded(0, ge=0, le=10000, flag="--robustness", metavar="K|auto")
    """K re-trials per grasp with the gripper pose, friction and object mass perturbed; a grasp's robustness
    is the fraction that stay good or discovery (0 = no robustness figures). With `adaptive`: the most
    re-trials a grasp gets."""
    pose_noise_m: float = bounded(0.002, ge=0.0, le=0.1, flag="--pose-noise", metavar="LEN,ANGLE")
    """σ of the Gaussian gripper-pose translation error, per axis of g_ref."""
    pose_noise_deg: float = bounded(3.0, ge=0.0, le=180.0, flag="--pose-noise", metavar="LEN,ANGLE")
    """σ of the Gaussian gripper-pose rotation error (rotation vector about the TCP), per axis of g_ref."""
    param_noise_fraction: float = bounded(0.3, ge=0.0, lt=1.0, flag="--param-noise", metavar="F")
    """Friction and object mass are each scaled by a factor drawn uniformly from [1 - F, 1 + F]."""
    seed: int = bounded(0, ge=0, lt=ID_LIMIT, flag="--robustness-seed", metavar="S")
    """Seed of the re-trials' noise: each re-trial's comes from (seed, candidate id, trial index), whatever
    the workers and their order."""
    min_robustness: float = bounded(0.0, ge=0.0, le=1.0, flag="--min-robustness", metavar="R")
    """Only grasps with at least this robustness count: in a run's grasps.xml (all stay in candidates.jsonl), and
    in what `export` and `evaluate` take from a run."""
    adaptive: bool = False
    """`--robustness auto`: re-trials of a grasp stop once the Wilson interval of its robustness lies wholly
    above or below `min_robustness`; `trials` is then the most re-trials a grasp gets (core/run/adaptive.py)."""
    batch_trials: int = bounded(4, ge=1, le=10000)
    """Adaptive: re-trials are run and judged in fixed batches of this many per grasp (scheduling-independent)."""
    confidence: float = bounded(0.95, ge=0.5, lt=1.0)
    """Adaptive: the confidence level of the Wilson score interval."""


@dataclass(frozen=True)
class AuditConfig(Checked):
    """The label audit of a run (core/run/audit.py): `graspstudio audit`, `run` and `run --audit`."""

    SECTION: ClassVar[str] = "audit"

    sample: int = bounded(50, ge=0, le=1_000_000)
    """Candidates re-run at half the timestep and perturbed by `graspstudio audit` and `run --audit`."""
    run_sample: int = bounded(10, ge=0, le=1_000_000)
    """The same for a plain `run`, at most 10 % of its candidates (its summary.json always carries an audit;
    kept small so runs stay fast)."""
    seed: int = bounded(0, ge=0, lt=ID_LIMIT)
    """Seed of the sample and of the perturbations."""
    grip_force_n: float = bounded(20.0, gt=0.0, le=10_000.0)
    """Squeeze force per pad for the analytic check when the gripper declares none (the parallel jaw does)."""


@dataclass(frozen=True)
class Config:
    """The whole configuration of a run; making one checks CONFIG_RULES (ConfigRuleError)."""

    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    trial: TrialConfig = field(default_factory=TrialConfig)
    score: ScoreConfig = field(default_factory=ScoreConfig)
    rules: RulesConfig = field(default_factory=RulesConfig)
    object: ObjectConfig = field(default_factory=ObjectConfig)
    sampler: SamplerConfig = field(default_factory=SamplerConfig)
    robustness: RobustnessConfig = field(default_factory=RobustnessConfig)
    audit: AuditConfig = field(default_factory=AuditConfig)

    def __post_init__(self) -> None:
        check_config(self)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """Plain nested dict (what TOML and the grasp file carry)."""
        return dataclasses.asdict(self)

    def replace(self, **sections: Any) -> Config:
        """A copy with some sections replaced."""
        return dataclasses.replace(self, **sections)


SECTIONS: dict[str, type] = {f.name: f.default_factory for f in dataclasses.fields(Config)}  # type: ignore[misc]
"""The sections of a Config (TOML tables) and their classes, in order."""


# ------------------------------------------------------------------------------------ cross-field rules


@dataclass(frozen=True)
class ConfigRule:
    """A rule across fields, of one section or several, checked whenever a Config is made."""

    name: str
    keys: tuple[str, ...]
    """The `section.key`s it reads (a broken rule is reported against the sources that set them)."""
    problem: Callable[[Config], str | None]
    """What is wrong with a config, as one line; None when the rule holds."""


class ConfigRuleError(ConfigError):
    """A Config breaks one of CONFIG_RULES."""

    def __init__(self, rule: ConfigRule, problem: str) -> None:
        super().__init__(problem)
        self.rule = rule


MAX_TRIAL_STEPS = 10_000_000
"""The most physics steps a trial may take to the end of its hold (2.7 s at 0.27 µs): a finer timestep is
a slip of the keyboard, and would run for hours per trial."""
PHASES = (("close", "close_end_s"), ("settle", "settle_end_s"), ("lift", "lift_end_s"), ("hold", "hold_end_s"))
"""The trial's phases, in order, and the trial key at which each ends (the close phase starts at 0)."""


def key_text(key: str) -> str:
    """`section.key`, with its flag when it has one: 'robustness.min_robustness (--min-robustness)'."""
    section, name = key.split(".", 1)
    meta = next(f.metadata for f in dataclasses.fields(SECTIONS[section]) if f.name == name)
    return f"{key} ({meta['flag']})" if "flag" in meta else key


def _phases_in_order(config: Config) -> str | None:
    ends = [(f"trial.{key}", getattr(config.trial, key)) for _, key in PHASES]
    if all(a < b for (_, a), (_, b) in zip(ends, ends[1:], strict=False)):
        return None
    return "must hold: " + " < ".join(f"{key} ({value!r})" for key, value in ends)


def _a_tick_fits_every_phase(config: Config) -> str | None:
    # Controls are set and the pose recorded once per tick, and each phase ends on a tick: a tick longer than
    # a phase would leave it no tick at all (the lift ramp would divide by zero ticks).
    steps, timestep = config.trial.record_every_steps, config.physics.timestep_s
    tick_s = steps * timestep
    start = 0.0
    for phase, key in PHASES:
        end = getattr(config.trial, key)
        if tick_s > (end - start) * (1.0 + 1e-9):
            return (
                f"trial.record_every_steps × physics.timestep_s = {steps} × {timestep:g} s: records every "
                f"{tick_s:g} s, longer than the {end - start:g} s {phase} phase (to trial.{key})"
            )
        start = end
    return None


def pushes_run(trial: TrialConfig) -> bool:
    """Whether trials end with the six disturbance pushes: always under `default`, with trial.disturb under
    `paper` (TrialConfig.disturb)."""
    return trial.disturb or trial.protocol == "default"


def trial_steps(config: Config) -> float:
    """Physics steps of the longest trial a config runs: to the end of the hold, then the pushes if they run."""
    trial = config.trial
    length_s = trial.hold_end_s + (len(DISTURB_DIRECTIONS) * trial.disturb_duration_s if pushes_run(trial) else 0.0)
    return length_s / config.physics.timestep_s


def _trial_length_text(config: Config) -> str:
    trial = config.trial
    pushes = f" and {len(DISTURB_DIRECTIONS)} pushes of {trial.disturb_duration_s:g} s" if pushes_run(trial) else ""
    return f"the trial (to trial.hold_end_s = {trial.hold_end_s:g} s{pushes})"


def _a_trial_takes_a_sane_number_of_steps(config: Config) -> str | None:
    steps = trial_steps(config)
    if steps <= MAX_TRIAL_STEPS:
        return None
    return (
        f"physics.timestep_s = {config.physics.timestep_s:g} s: {_trial_length_text(config)} would take "
        f"{steps:,.0f} physics steps, more than {MAX_TRIAL_STEPS:,}"
    )


def _the_audit_can_halve_the_timestep(config: Config) -> str | None:
    # Every run ends with a label audit that re-runs trials at half the timestep with twice the steps per
    # tick (core/run/audit.py): a config that cannot be halved would fail only after its outputs are written.
    steps_per_tick = 2 * config.trial.record_every_steps
    most = next(f.metadata["le"] for f in dataclasses.fields(TrialConfig) if f.name == "record_every_steps")
    if steps_per_tick > most:
        return (
            f"trial.record_every_steps = {config.trial.record_every_steps}: the label audit re-runs trials at half "
            f"the timestep with twice the steps per tick ({steps_per_tick}), more than {most}"
        )
    if 2 * trial_steps(config) > MAX_TRIAL_STEPS:
        return (
            f"physics.timestep_s = {config.physics.timestep_s:g} s: the label audit re-runs trials at half the "
            f"timestep, where {_trial_length_text(config)} would take {2 * trial_steps(config):,.0f} physics steps, "
            f"more than {MAX_TRIAL_STEPS:,}"
        )
    return None


def _min_robustness_needs_retrials(config: Config) -> str | None:
    r = config.robustness
    if r.min_robustness > 0.0 and r.trials == 0:
        return (
            f"{key_text('robustness.min_robustness')} = {r.min_robustness:g} needs robustness figures: "
            "add --robustness K (robustness.trials > 0)"
        )
    return None


def _adaptive_cap_holds_a_batch(config: Config) -> str | None:
    r = config.robustness
    if r.adaptive and r.trials < r.batch_trials:
        return (
            f"--robustness auto: robustness.trials (the cap, {r.trials}) must be >= robustness.batch_trials "
            f"({r.batch_trials})"
        )
    return None


def _adaptive_has_a_threshold(config: Config) -> str | None:
    r = config.robustness
    if r.adaptive and not 0.0 < r.min_robustness < 1.0:
        return (
            f"--robustness auto needs --min-robustness R in (0, 1) to decide against "
            f"(robustness.min_robustness), got {r.min_robustness:g}"
        )
    return None


_TRIAL_LENGTH_KEYS = (
    "physics.timestep_s",
    "trial.hold_end_s",
    "trial.disturb_duration_s",
    "trial.disturb",
    "trial.protocol",
)
"""What the number of physics steps of a trial depends on."""

CONFIG_RULES: tuple[ConfigRule, ...] = (
    ConfigRule(
        "phases in order",
        ("trial.close_end_s", "trial.settle_end_s", "trial.lift_end_s", "trial.hold_end_s"),
        _phases_in_order,
    ),
    ConfigRule(
        "a tick fits every phase",
        ("trial.record_every_steps", "physics.timestep_s", *(f"trial.{key}" for _, key in PHASES)),
        _a_tick_fits_every_phase,
    ),
    ConfigRule(
        "a trial takes at most MAX_TRIAL_STEPS steps",
        _TRIAL_LENGTH_KEYS,
        _a_trial_takes_a_sane_number_of_steps,
    ),
    ConfigRule(
        "the audit can halve the timestep",
        ("trial.record_every_steps", *_TRIAL_LENGTH_KEYS),
        _the_audit_can_halve_the_timestep,
    ),
    ConfigRule(
        "min_robustness needs re-trials",
        ("robustness.min_robustness", "robustness.trials"),
        _min_robustness_needs_retrials,
    ),
    ConfigRule(
        "the adaptive cap holds a batch",
        ("robustness.adaptive", "robustness.trials", "robustness.batch_trials"),
        _adaptive_cap_holds_a_batch,
    ),
    ConfigRule(
        "adaptive re-trials decide against a threshold",
        ("robustness.adaptive", "robustness.min_robustness"),
        _adaptive_has_a_threshold,
    ),
)
"""Every rule across config fields, in the order they are checked (Config.__post_init__)."""


def check_config(config: Config) -> None:
    """Raise ConfigRuleError for the first of CONFIG_RULES that `config` breaks."""
    for rule in CONFIG_RULES:
        problem = rule.problem(config)
        if problem:
            raise ConfigRuleError(rule, problem)


# ------------------------------------------------------------------------------------ building a Config


def without_robustness(config: Config) -> dict[str, Any]:
    """The configuration that shapes a trial, as a plain dict: everything but the robustness and audit
    sections and trial.disturb (what the robustness stage may change in a finished run)."""
    data = config.to_dict()
    data.pop("robustness", None)
    data.pop("audit", None)
    data["trial"] = {k: v for k, v in data["trial"].items() if k != "disturb"}
    return data


class ConfigBuilder:
    """A Config made in layers on a base (the defaults, a run's config): a file, --set, command-line flags.

    Each layer's values are type- and range-checked as their section takes them (an error names that
    layer's source); the rules across fields are checked once, by `build()`, on the whole result (an error
    names the sources that set the rule's keys), so no layer is judged half-applied.
    """

    def __init__(self, base: Config | None = None) -> None:
        base = base or Config()
        self._sections: dict[str, Any] = {name: getattr(base, name) for name in SECTIONS}
        # `section.key` -> the source of the layer that last set it (layers without a source are left out).
        self._sources: dict[str, str] = {}

    def section(self, name: str) -> Any:
        """The section `name` as the layers so far leave it."""
        return self._sections[name]

    def apply(self, data: Mapping[str, Any], *, source: str | None = None) -> ConfigBuilder:
        """Lay `{section: {key: value}}` on (a TOML document's tables); `source` names it in errors."""
        where = source or ""
        for name, values in data.items():
            if name not in SECTIONS:
                problem = f"unknown section [{name}] (known: {', '.join(SECTIONS)})"
                raise ConfigError(f"{where}: {problem}" if where else problem)
            renamed = {
                old.split(".", 1)[1]: new.split(".", 1)[1]
                for old, new in RENAMED_KEYS.items()
                if old.startswith(f"{name}.")
            }
            self._sections[name] = dataclass_from_table(
                SECTIONS[name],
                values,
                base=self._sections[name],
                prefix=f"{name}.",
                where=where,
                unknown="unknown key",
                renamed=renamed,
            )
            if source:
                for key in values:
                    self._sources[f"{name}.{renamed.get(key, key)}"] = source
        return self

    def build(self) -> Config:
        """The Config, checked against CONFIG_RULES."""
        try:
            return Config(**self._sections)
        except ConfigRuleError as exc:
            sources = list(dict.fromkeys(self._sources[k] for k in exc.rule.keys if k in self._sources))
            if not sources:
                raise
            raise ConfigRuleError(exc.rule, f"{', '.join(sources)}: {exc.problem}") from None


def config_from_dict(data: Mapping[str, Any], *, base: Config | None = None, source: str = "config") -> Config:
    """A Config from a nested dict, unknown keys rejected, starting from `base` (default: defaults)."""
    return ConfigBuilder(base).apply(data, source=source).build()


MAX_OVERRIDE_CHARS = 10_000
"""The longest value a `--set` may give (no setting needs more than a path)."""


def overrides_table(items: Iterable[str]) -> dict[str, dict[str, Any]]:
    """`section.key=value` overrides as one nested dict (a later one wins); each value is parsed as a TOML
    value (bare words as strings)."""
    table: dict[str, dict[str, Any]] = {}
    for item in items:
        if "=" not in item or "." not in item.split("=", 1)[0]:
            raise ConfigError(f"override {item!r} must look like section.key=value")
        dotted, raw = item.split("=", 1)
        section, key = dotted.strip().split(".", 1)
        if len(raw) > MAX_OVERRIDE_CHARS:
            raise ConfigError(
                f"--set {dotted.strip()}: the value is {len(raw):,} characters, more than {MAX_OVERRIDE_CHARS:,}"
            )
        try:
            value = tomllib.loads(f"v = {raw.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw.strip()
        except (ValueError, RecursionError) as exc:  # more digits than Python converts, lists nested too deep
            reason = (
                "nested too deep" if isinstance(exc, RecursionError) else "a number of more digits than Python reads"
            )
            raise ConfigError(f"--set {dotted.strip()}: not a value graspstudio can read ({reason})") from None
        table.setdefault(section, {})[key] = value
    return table


def apply_override(config: Config, item: str) -> Config:
    """Apply one `section.key=value` override; the value is parsed as a TOML value (bare words as strings)."""
    return config_from_dict(overrides_table([item]), base=config, source="--set")


def config_to_toml(config: Config) -> str:
    """TOML text of a Config (None values are left out: TOML has no null)."""
    lines: list[str] = []
    for section, values in config.to_dict().items():
        lines.append(f"[{section}]")
        for key, value in values.items():
            if value is None:
                continue
            if isinstance(value, bool):
                text = "true" if value else "false"
            elif isinstance(value, str):
                text = '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
            else:
                text = repr(value)
            lines.append(f"{key} = {text}")
        lines.append("")
    return "\n".join(lines)
