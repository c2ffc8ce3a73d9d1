"""Configuration: frozen dataclasses with defaults, loadable from TOML, overridable as `section.field=value`.

Units are in the field names (`_m`, `_s`, `_kg`, `_rad`, ...). The numbers are graspstudio's own
choices (the paper's are not published); each one is backed by a physics test.
"""

from __future__ import annotations

import dataclasses
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from graspstudio.core.errors import ConfigError


@dataclass(frozen=True)
class PhysicsConfig:
    """MuJoCo solver options of the trial scene."""

    timestep_s: float = 0.002
    integrator: str = "implicitfast"
    cone: str = "elliptic"
    impratio: float | None = None
    """Ratio of friction to normal constraint impedance (elliptic cones); None = the protocol's default:
    100 under `default` (harder friction: MuJoCo's soft friction otherwise creeps, a ring held at its rim
    turns 6-11° in the hold under a torque of 3 % of its torsional capacity), 10 under `paper`."""
    noslip_iterations: int = 0
    solver_iterations: int = 50
    """Upper bound on constraint-solver iterations per step (MuJoCo's default is 100)."""


@dataclass(frozen=True)
class TrialConfig:
    """Phase schedule and pass/fail checks of one trial (docs/design.md §5)."""

    protocol: str = "default"
    """default | paper. `paper` reproduces PBSS-GPD as graspstudio ran it before protocol presets
    (condim 3, contact friction max(pad, object), the score of §6 alone, pushes optional and never in
    the label). `default` is the credible protocol: the pair friction rule, torsional friction, pushes
    in the label and the outcome rules v2 of core/sim/rules.py ([rules]). docs/design.md §5-§6."""
    close_end_s: float = 0.5
    settle_end_s: float = 0.7
    lift_end_s: float = 1.7
    hold_end_s: float = 2.7
    lift_height_m: float = 0.10
    record_every_steps: int = 10
    """Physics steps per tick: controls are updated and the pose recorded once per tick."""
    fall_distance_m: float = 0.03
    max_penetration_m: float = 0.001
    """Initial gripper/object penetration above this is outcome `collision` (no simulation)."""
    disturb: bool = False
    """Disturbance test after the hold (good and discovery trials only): push the object along ±x, ±y, ±z
    of g_ref in turn, each push from the state at the end of the hold. Off by default; it never changes
    a trial's outcome or score (those are computed over close -> end of hold)."""
    disturb_force_mg: float = 1.0
    """Push force in units of the object's weight m·g (k in k·m·g), applied at its centre of mass."""
    disturb_duration_s: float = 0.3
    """Duration of each of the six pushes; a push fails when the object moves more than fall_distance_m
    in the gripper (from its pose at the end of the hold)."""


@dataclass(frozen=True)
class ScoreConfig:
    """Score of the recorded object motion in the gripper frame, and the outcome thresholds (docs/design.md §6)."""

    v_max_m_s: float = 0.01
    omega_max_rad_s: float = 0.2
    weight_translation: float = 0.5
    """w_t; the rotation weight is 1 - w_t."""
    tau_good: float = 0.8
    tau_discovery: float = 0.9


@dataclass(frozen=True)
class RulesConfig:
    """Outcome rules v2 of the `default` protocol (core/sim/rules.py; docs/design.md §6). Unused by `paper`."""

    max_rotation_deg: float = 5.0
    """`good`: total rotation of the object in the gripper from two-finger contact to the end of the hold."""
    max_slip_m: float = 0.003
    """`good`: centre-of-mass displacement in the gripper over the same span."""
    rest_window_s: float = 0.2
    """At rest at the end of the hold: mean speeds over this last stretch of the hold..."""
    rest_speed_m_s: float = 0.001
    rest_angular_speed_rad_s: float = 0.02
    min_pad_margin_m: float = 0.0015
    """Force-weighted contact centroid at least this far inside each pad's edges (end of the hold)."""
    push_max_drift_m: float = 0.005
    """A push (trial.disturb_force_mg · m·g, trial.disturb_duration_s) fails above this drift..."""
    push_max_rotation_deg: float = 10.0
    """...or above this rotation of the object in the gripper."""
    fall_contact_loss_s: float = 0.1
    """`fall`: at the end of the lift or in the hold, the object has touched at most one finger this long..."""
    min_lift_fraction: float = 0.5
    """...or has risen less than this fraction of trial.lift_height_m by the end of the lift..."""
    runaway_drift_m: float = 0.08
    """...or has moved more than max(this, the object's size) in the gripper (early exit)."""
    max_penetration_m: float = 0.003
    """`unstable`: gripper/object penetration above this at any tick..."""
    sustained_penetration_m: float = 0.001
    """...or above this for `sustained_penetration_s` in a row."""
    sustained_penetration_s: float = 0.1


@dataclass(frozen=True)
class ObjectConfig:
    """Object preparation: units, physical properties, convex decomposition (docs/design.md §4)."""

    units: str = "auto"
    """auto | m | mm | cm."""
    density_kg_m3: float = 1000.0
    mass_kg: float | None = None
    """Explicit mass; overrides the density when set."""
    friction: float = 0.5
    """Sliding friction coefficient of the object's surface (0.5: a rigid plastic or metal part). Under the
    `default` protocol the contact uses sqrt(pad · object) (core/sim/contact.py); under `paper` MuJoCo's
    larger-of-the-two rule, so against the 1.0 pad any value up to 1.0 gives 1.0, as before presets."""
    coacd_threshold: float = 0.03
    """CoACD concavity threshold; 0.03 (with PCA) keeps the bundled objects' hulls within 0.7 mm of the mesh."""
    coacd_max_parts: int = 16
    coacd_preprocess: str = "auto"
    """auto | on | off (CoACD's manifold preprocessing)."""
    coacd_pca: bool = True
    """Align the mesh to its principal axes before cutting (CoACD's pca): cuts follow an L-bracket's plates."""
    max_hull_distance_m: float = 0.001
    """Preparation warns when a collision part reaches farther than this outside the mesh surface."""
    cache_dir: str = ""
    """Decomposition cache; empty means $XDG_CACHE_HOME/graspstudio (or ~/.cache/graspstudio)."""


@dataclass(frozen=True)
class SamplerConfig:
    """GPD-style candidate sampler (docs/design.md §7)."""

    num_samples: int = 200
    """Surface points sampled."""
    num_orientations: int = 8
    """Hand rotations about the curvature axis over [-pi/2, pi/2)."""
    num_placements: int = 5
    """Lateral finger placements tried per orientation."""
    deepen_step_m: float = 0.005
    friction_angle_deg: float = 20.0
    neighbour_radius_m: float = 0.01
    max_candidates: int = 1000
    duplicate_distance_m: float = 0.003
    duplicate_angle_deg: float = 10.0
    seed: int = 0
    cloud_spacing_m: float = 0.002
    """Mean spacing of the reference surface points (KD-tree) for local frames and the finger/palm
    collision checks: their number follows the object's area (1,000 to 20,000 points)."""
    clearance_m: float = 0.001
    """Free margin kept around the fingers and the palm (the trial flags > 1 mm initial penetration)."""
    min_bite_m: float = 0.01
    """Min-bite rule: each jaw's pad contact (the points within contact_band_m of its extreme material; outer:
    the part, inner: the wall) must reach at least this far behind the fingertips. 10 mm is 22 % of the
    default 45 mm finger (pad) length: the contact stays on the pad after the outcome rules' few mm of
    slip, a 2 mm pose error and the 1.5 mm pad-edge margin, with the 5 mm deepening step rounding down."""
    contact_band_m: float = 0.001
    """Points within this distance of a jaw's extreme material are the ones its pad touches (the trial's
    1 mm penetration bound); the min-bite and corner-pinch rules look only at them."""
    antipodal_band_m: float = 0.003
    """Points within this distance of a jaw's extreme contact count as that jaw's contacts."""
    max_contact_angle_deg: float = 40.0
    """Each jaw needs a contact whose surface normal is within this angle of the closing axis (no edge pinches)."""
    # Corner-pinch rule (no field): each jaw needs 3 pad-contact points whose surface normals lie inside the
    # pair's friction cone, atan(√(μ_pad·μ_object)) about the closing axis (core/sim/contact.py).


@dataclass(frozen=True)
class RobustnessConfig:
    """Perturbed re-trials of each good/discovery grasp (label robustness; see core/run/robustness.py)."""

    trials: int = 0
    """K re-trials per grasp; 0 = no robustness figures."""
    pose_noise_m: float = 0.002
    """σ of the Gaussian gripper-pose translation error, per axis of g_ref."""
    pose_noise_deg: float = 3.0
    """σ of the Gaussian gripper-pose rotation error (rotation vector about the TCP), per axis of g_ref."""
    param_noise_fraction: float = 0.3
    """Friction and object mass are each scaled by a factor drawn uniformly from [1 - f, 1 + f]."""
    seed: int = 0
    """Each re-trial's noise comes from (seed, candidate id, trial index): independent of workers and order."""
    min_robustness: float = 0.0
    """Grasps whose robustness is below this are left out of grasps.xml (they stay in candidates.jsonl)."""


@dataclass(frozen=True)
class AuditConfig:
    """The label audit of a run (core/evaluation/audit.py): `graspstudio audit`, `run` and `run --audit`."""

    sample: int = 50
    """Candidates re-run at half the timestep and perturbed by `graspstudio audit` and `run --audit`."""
    run_sample: int = 10
    """The same for a plain `run`, at most 10 % of its candidates (its summary.json always carries an audit;
    kept small so runs stay fast)."""
    seed: int = 0
    """Seed of the sample and of the perturbations."""
    grip_force_n: float = 20.0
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
        hints = typing.get_type_hints(cls)
        current = getattr(config, section_name)
        changes = {}
        for key, value in values.items():
            if key not in hints:
                raise ConfigError(f"{source}: unknown key {section_name}.{key} (known: {', '.join(hints)})")
            changes[key] = _coerce(value, hints[key], f"{source}: {section_name}.{key}")
        replaced[section_name] = dataclasses.replace(current, **changes)
    return config.replace(**replaced)


def load_config(
    path: str | Path | None = None, overrides: list[str] | None = None, *, base: Config | None = None
) -> Config:
    """`base` (default: the defaults), then the TOML file at `path` (if any), then `section.key=value` overrides."""
    config = base or Config()
    if path is not None:
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except FileNotFoundError:
            raise ConfigError("config file not found", path=path) from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise ConfigError(f"not valid TOML ({exc})", path=path) from None
        config = config_from_dict(data, base=config, source=str(path))
    for item in overrides or []:
        config = apply_override(config, item)
    return config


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
