"""Configuration: frozen dataclasses with defaults, loadable from TOML, overridable as `section.field=value`.

Units are in the field names (`_m`, `_s`, `_kg`, `_rad`, ...). The numbers are graspstudio's own
choices (the paper's are not published); each one is backed by a physics test.
"""

from __future__ import annotations

import dataclasses
import tomllib
import typing
from dataclasses import dataclass, field
from typing import Any, ClassVar

from graspstudio.core.checks import ID_LIMIT, Checked, bounded
from graspstudio.core.errors import ConfigError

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
    100 under `default` (harder friction: MuJoCo's soft friction otherwise creeps, a ring held at its rim
    turns 6-11° in the hold under a torque of 3 % of its torsional capacity), 10 under `paper`."""
    noslip_iterations: int = bounded(0, ge=0, le=1000)
    solver_iterations: int = bounded(50, ge=1, le=10000)
    """Upper bound on constraint-solver iterations per step (MuJoCo's default is 100)."""


@dataclass(frozen=True)
class TrialConfig(Checked):
    """Phase schedule and pass/fail checks of one trial (docs/design.md §5)."""

    SECTION: ClassVar[str] = "trial"
    RULES: ClassVar[tuple[tuple[str, ...], ...]] = (("close_end_s", "settle_end_s", "lift_end_s", "hold_end_s"),)

    protocol: str = bounded("default", choices=("default", "paper"), flag="--protocol")
    """default | paper. `paper` reproduces PBSS-GPD as graspstudio ran it before protocol presets
    (condim 3, contact friction max(pad, object), the score of §6 alone, pushes optional and never in
    the label). `default` is the credible protocol: the pair friction rule, torsional friction, pushes
    in the label and the outcome rules v2 of core/sim/rules.py ([rules]). docs/design.md §5-§6."""
    close_end_s: float = bounded(0.5, gt=0.0, le=60.0)
    settle_end_s: float = bounded(0.7, gt=0.0, le=60.0)
    lift_end_s: float = bounded(1.7, gt=0.0, le=60.0)
    hold_end_s: float = bounded(2.7, gt=0.0, le=60.0)
    lift_height_m: float = bounded(0.10, gt=0.0, le=1.0)
    record_every_steps: int = bounded(10, ge=1, le=10000)
    """Physics steps per tick: controls are updated and the pose recorded once per tick."""
    fall_distance_m: float = bounded(0.03, gt=0.0, le=1.0)
    max_initial_penetration_m: float = bounded(0.001, ge=0.0, le=0.1)
    """Gripper/object penetration at placement above this is outcome `collision` (no simulation); the
    penetration bounds during a trial are the rules' (rules.max_penetration_m)."""
    disturb: bool = False
    """Under `paper`: the disturbance test after the hold (good and discovery trials only), pushing the object
    along ±x, ±y, ±z of g_ref in turn, each push from the state at the end of the hold; off by default, and it
    never changes a paper trial's outcome or score. Under `default` the pushes always run and count in the
    label (rules.push_max_drift_m / push_max_rotation_deg)."""
    disturb_force_mg: float = bounded(1.0, ge=0.0, le=1000.0)
    """Push force in units of the object's weight m·g (k in k·m·g), applied at its centre of mass."""
    disturb_duration_s: float = bounded(0.3, gt=0.0, le=10.0)
    """Duration of each of the six pushes; a push fails when the object moves more than fall_distance_m
    in the gripper (from its pose at the end of the hold)."""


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
    """auto | m | mm | cm."""
    density_kg_m3: float = bounded(1000.0, gt=0.0, le=100000.0)
    mass_kg: float | None = bounded(None, gt=0.0, le=1000.0)
    """Explicit mass; overrides the density when set."""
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

    num_samples: int = bounded(200, ge=1, le=1_000_000, flag="--samples")
    """Surface points sampled."""
    num_orientations: int = bounded(8, ge=1, le=360, flag="--orientations")
    """Hand rotations about the curvature axis over [-pi/2, pi/2)."""
    num_placements: int = bounded(5, ge=1, le=100, flag="--placements")
    """Lateral finger placements tried per orientation."""
    deepen_step_m: float = bounded(0.005, gt=0.0, le=0.1, flag="--deepen-step")
    friction_angle_deg: float = bounded(20.0, gt=0.0, lt=90.0, flag="--friction-angle")
    neighbour_radius_m: float = bounded(0.01, gt=0.0, le=1.0)
    max_candidates: int = bounded(1000, ge=1, le=MAX_CANDIDATES, flag="--num")
    duplicate_distance_m: float = bounded(0.003, ge=0.0, le=1.0)
    duplicate_angle_deg: float = bounded(10.0, ge=0.0, le=180.0)
    seed: int = bounded(0, ge=0, lt=ID_LIMIT, flag="--seed")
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
    # Corner-pinch rule (no field): each jaw needs 3 pad-contact points whose surface normals lie inside the
    # pair's friction cone, atan(√(μ_pad·μ_object)) about the closing axis (core/sim/contact.py).


@dataclass(frozen=True)
class RobustnessConfig(Checked):
    """Perturbed re-trials of each good/discovery grasp (label robustness; see core/run/robustness.py)."""

    SECTION: ClassVar[str] = "robustness"

    trials: int = bounded(0, ge=0, le=10000, flag="--robustness")
    """K re-trials per grasp; 0 = no robustness figures."""
    pose_noise_m: float = bounded(0.002, ge=0.0, le=0.1, flag="--pose-noise")
    """σ of the Gaussian gripper-pose translation error, per axis of g_ref."""
    pose_noise_deg: float = bounded(3.0, ge=0.0, le=180.0, flag="--pose-noise")
    """σ of the Gaussian gripper-pose rotation error (rotation vector about the TCP), per axis of g_ref."""
    param_noise_fraction: float = bounded(0.3, ge=0.0, lt=1.0, flag="--param-noise")
    """Friction and object mass are each scaled by a factor drawn uniformly from [1 - f, 1 + f]."""
    seed: int = bounded(0, ge=0, lt=ID_LIMIT, flag="--robustness-seed")
    """Each re-trial's noise comes from (seed, candidate id, trial index): independent of workers and order."""
    min_robustness: float = bounded(0.0, ge=0.0, le=1.0, flag="--min-robustness")
    """Grasps whose robustness is below this are left out of grasps.xml (they stay in candidates.jsonl)."""
    adaptive: bool = False
    """`--robustness auto`: re-trials of a grasp stop once the Wilson interval of its robustness lies wholly
    above or below `min_robustness`; `trials` is then the most re-trials a grasp gets (core/run/adaptive.py)."""
    batch_trials: int = bounded(4, ge=1, le=10000)
    """Adaptive: re-trials are run and judged in fixed batches of this many per grasp (scheduling-independent)."""
    confidence: float = bounded(0.95, gt=0.0, lt=1.0)
    """Adaptive: the confidence level of the Wilson score interval."""


@dataclass(frozen=True)
class AuditConfig(Checked):
    """The label audit of a run (core/evaluation/audit.py): `graspstudio audit`, `run` and `run --audit`."""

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
    """The whole configuration of a run."""

    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    trial: TrialConfig = field(default_factory=TrialConfig)
    score: ScoreConfig = field(default_factory=ScoreConfig)
    rules: RulesConfig = field(default_factory=RulesConfig)
    object: ObjectConfig = field(default_factory=ObjectConfig)
    sampler: SamplerConfig = field(default_factory=SamplerConfig)
    robustness: RobustnessConfig = field(default_factory=RobustnessConfig)
    audit: AuditConfig = field(default_factory=AuditConfig)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """Plain nested dict (what TOML and the grasp file carry)."""
        return dataclasses.asdict(self)

    def replace(self, **sections: Any) -> Config:
        """A copy with some sections replaced."""
        return dataclasses.replace(self, **sections)


def without_robustness(config: Config) -> dict[str, Any]:
    """The configuration that shapes a trial, as a plain dict: everything but the robustness and audit
    sections and trial.disturb (what the robustness stage may change in a finished run)."""
    data = config.to_dict()
    data.pop("robustness", None)
    data.pop("audit", None)
    data["trial"] = {k: v for k, v in data["trial"].items() if k != "disturb"}
    return data


def _coerce(value: Any, annotation: Any, where: str) -> Any:
    """Check a TOML/CLI value against a field annotation; ints are accepted for floats."""
    hints = typing.get_args(annotation) or (annotation,)
    if value is None and type(None) in hints:
        return None
    for hint in hints:
        if hint is float and isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        if hint is int and isinstance(value, int) and not isinstance(value, bool):
            return value
        if hint is bool and isinstance(value, bool):
            return value
        if hint is str and isinstance(value, str):
            return value
    names = " or ".join(getattr(h, "__name__", str(h)) for h in hints)
    raise ConfigError(f"{where} must be {names}, got {value!r}")


def _section_types() -> dict[str, type]:
    return {f.name: typing.get_type_hints(Config)[f.name] for f in dataclasses.fields(Config)}


def config_from_dict(data: dict[str, Any], *, base: Config | None = None, source: str = "config") -> Config:
    """A Config from a nested dict, unknown keys rejected, starting from `base` (default: defaults)."""
    config = base or Config()
    sections = _section_types()
    replaced: dict[str, Any] = {}
    for section_name, values in data.items():
        if section_name not in sections:
            raise ConfigError(f"{source}: unknown section [{section_name}] (known: {', '.join(sections)})")
        if not isinstance(values, dict):
            raise ConfigError(f"{source}: [{section_name}] must be a table")
        cls = sections[section_name]
        hints = {f.name: typing.get_type_hints(cls)[f.name] for f in dataclasses.fields(cls)}  # not ClassVars
        current = getattr(config, section_name)
        changes = {}
        for key, value in values.items():
            key = RENAMED_KEYS.get(f"{section_name}.{key}", f"{section_name}.{key}").split(".", 1)[1]
            if key not in hints:
                raise ConfigError(f"{source}: unknown key {section_name}.{key} (known: {', '.join(hints)})")
            changes[key] = _coerce(value, hints[key], f"{source}: {section_name}.{key}")
        try:
            replaced[section_name] = dataclasses.replace(current, **changes)
        except ConfigError as exc:  # the section's own checks (ranges, choices, phase order)
            raise ConfigError(f"{source}: {exc}") from None
    return config.replace(**replaced)


def apply_override(config: Config, item: str) -> Config:
    """Apply one `section.key=value` override; the value is parsed as a TOML value (bare words as strings)."""
    if "=" not in item or "." not in item.split("=", 1)[0]:
        raise ConfigError(f"override {item!r} must look like section.key=value")
    dotted, raw = item.split("=", 1)
    section, key = dotted.strip().split(".", 1)
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return config_from_dict({section: {key: value}}, base=config, source="--set")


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
