"""`graspstudio grippers check`: is a gripper fit for labelling? Measured in the trial's own physics.

On a reference part (a cube of `reference_size_m`, centred between the pads) and the empty hand:

- opening range: the sampler's finger geometry (from the compiled pads for MJCF/URDF grippers);
- closing time: the empty hand's step response from open to 95 % of its pad-gap travel (the model's
  speed, not the real gripper's), which must fit in the trial's close phase;
- squeeze force per finger: the normal contact forces (`mj_contactForce`) of each finger on the reference
  part during the trial's settle phase (fingers fully commanded closed, the part floating);
- pad penetration: the deepest gripper/part contact over the settle, lift and hold;
- the heaviest reference box held: trials (the one stepping function) with masses up a ladder until the
  outcome is not "good" ("discovery" means the box slipped, so it counts as not held);
- g_ref against the closed empty fingertips in the assembled scene (the calibration's fingertip rule).

The verdict is "fit for labelling" when every rule in `CheckRules` holds, else the failing rules' reasons.
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import trimesh

from graspstudio.core.config import Config, ObjectConfig
from graspstudio.core.formats.fileio import atomic_write_text
from graspstudio.core.geometry.objects import prepare_object
from graspstudio.core.grippers.base import CTRL_CLOSED, Gripper
from graspstudio.core.grippers.calibration import PadBox, fingertip
from graspstudio.core.sim.scene import PARKED_POS, Scene, build_scene
from graspstudio.core.sim.state import max_penetration_m
from graspstudio.core.sim.trial import start_trial, step_trial, trial_result
from graspstudio.core.transforms import Pose
from graspstudio.core.vocabulary import Candidate, Mode, Outcome, Phase

MASS_LADDER_KG = (0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0)
VERDICT_FIT = "fit for labelling"


@dataclass(frozen=True)
class CheckRules:
    """What "fit for labelling" requires (SI units)."""

    reference_size_m: float = 0.03
    """Edge of the reference cube; the opening must be larger."""
    reference_mass_kg: float = 0.2
    """Mass of the reference cube of the squeeze and penetration measurements."""
    min_held_mass_kg: float = 0.5
    """The heaviest box held must weigh at least this (the parts to label, with a margin)."""
    max_pad_penetration_m: float = 0.0005
    max_gref_offset_m: float = 0.001
    """g_ref to the midpoint of the closed empty fingertips."""


@dataclass
class CheckResult:
    """The figures of a gripper check and its verdict."""

    gripper: str
    opening_m: float
    finger_length_m: float
    finger_width_m: float
    closing_time_s: float | None
    closed_gap_m: float
    squeeze_n: tuple[float, float]
    """Mean normal force of the (right, left) finger on the reference part while closed."""
    contact_friction: float
    pad_penetration_m: float
    heaviest_held_kg: float
    first_not_held: str
    gref_offset_m: float
    reference_outcome: str
    rules: CheckRules = field(default_factory=CheckRules)
    failures: list[str] = field(default_factory=list)
    picture: str | None = None

    @property
    def fit(self) -> bool:
        """Every rule holds."""
        return not self.failures

    @property
    def verdict(self) -> str:
        """ "fit for labelling", or "not fit for labelling: <reasons>"."""
        return VERDICT_FIT if self.fit else "not fit for labelling: " + "; ".join(self.failures)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready figures (SI units), rules and verdict."""
        out = asdict(self)
        out["squeeze_n"] = list(self.squeeze_n)
        out["fit"] = self.fit
        out["verdict"] = self.verdict
        return out


def check_gripper(
    gripper: Gripper, *, config: Config | None = None, rules: CheckRules | None = None, keep_scene: bool = False
) -> CheckResult | tuple[CheckResult, Scene]:
    """Measure `gripper` (see the module docstring) and judge it against `rules`; with `keep_scene`, also
    return the reference scene (for the picture)."""
    config = config or Config()
    rules = rules or CheckRules()
    fingers = gripper.finger_geometry
    with tempfile.TemporaryDirectory(prefix="graspstudio-check-") as folder:
        cube = Path(folder) / "reference_cube.stl"
        trimesh.creation.box(extents=[rules.reference_size_m] * 3).export(cube)
        base = ObjectConfig(**{**asdict(config.object), "mass_kg": rules.reference_mass_kg, "cache_dir": folder})

        def scene_for(mass_kg: float) -> Scene:
            obj = prepare_object(cube, ObjectConfig(**{**asdict(base), "mass_kg": mass_kg}))
            return build_scene(obj, gripper, config)

        scene = scene_for(rules.reference_mass_kg)
        # Centred between the pads along the approach (a short pad grips the cube's middle band).
        depth = -0.5 * min(fingers.finger_length_m, rules.reference_size_m)
        candidate = Candidate(id=0, mode=Mode.OUTER, gripper_T_object=Pose.from_arrays([0, 0, depth], [1, 0, 0, 0]))
        squeeze, friction, penetration, outcome = _squeeze(scene, candidate)
        closing_time, closed_gap = _closing(scene)
        offset = _gref_offset(scene)
        held, first_not_held = 0.0, ""
        for mass in MASS_LADDER_KG:
            result = trial_result(_run(scene_for(mass), candidate))
            if result.outcome != Outcome.GOOD:
                first_not_held = f"{mass:g} kg: {result.outcome} ({result.reason})"
                break
            held = mass
    out = CheckResult(
        gripper=gripper.name,
        opening_m=float(fingers.max_opening_m),
        finger_length_m=float(fingers.finger_length_m),
        finger_width_m=float(fingers.finger_width_m),
        closing_time_s=closing_time,
        closed_gap_m=closed_gap,
        squeeze_n=squeeze,
        contact_friction=friction,
        pad_penetration_m=penetration,
        heaviest_held_kg=held,
        first_not_held=first_not_held,
        gref_offset_m=offset,
        reference_outcome=outcome,
        rules=rules,
    )
    out.failures = _judge(out, config, gravity_m_s2=float(np.linalg.norm(scene.model.opt.gravity)))
    return (out, scene) if keep_scene else out


def _judge(r: CheckResult, config: Config, *, gravity_m_s2: float) -> list[str]:
    rules, failures, g = r.rules, [], gravity_m_s2
    if r.opening_m <= rules.reference_size_m:
        failures.append(
            f"opening {r.opening_m * 1e3:.1f} mm does not clear the {rules.reference_size_m * 1e3:.0f} mm reference"
        )
    close_s = config.trial.close_end_s
    if r.closing_time_s is None or r.closing_time_s > close_s:
        took = "does not close" if r.closing_time_s is None else f"takes {r.closing_time_s:.2f} s to close"
        failures.append(f"the empty hand {took} (the trial's close phase is {close_s:.2f} s)")
    if r.heaviest_held_kg < rules.min_held_mass_kg:
        weakest = min(r.squeeze_n)
        holds = 2.0 * r.contact_friction * weakest / g
        needed = rules.min_held_mass_kg * g / (2.0 * r.contact_friction)
        held = "holds no reference box" if r.heaviest_held_kg == 0 else f"holds at most {r.heaviest_held_kg:g} kg"
        failures.append(
            f"{held} (needs {rules.min_held_mass_kg:g} kg; {r.first_not_held}): squeeze {weakest:.2f} N per finger, "
            f"which at friction {r.contact_friction:.2f} bears at most {holds:.2f} kg even at rest "
            f"({needed:.2f} N per finger for {rules.min_held_mass_kg:g} kg)"
        )
    if r.pad_penetration_m > rules.max_pad_penetration_m:
        failures.append(
            f"pads sink {r.pad_penetration_m * 1e3:.2f} mm into the part (at most {rules.max_pad_penetration_m * 1e3:.1f} mm):"
            " stiffer pad contacts (pad_contact.solref) or a weaker squeeze"
        )
    if r.gref_offset_m > rules.max_gref_offset_m:
        failures.append(
            f"g_ref is {r.gref_offset_m * 1e3:.2f} mm from the closed fingertips (at most {rules.max_gref_offset_m * 1e3:.1f} mm)"
        )
    return failures


def _run(scene: Scene, candidate: Candidate, watch=None):
    """A trial through the one stepping function; `watch(state)` is called between ticks."""
    state = start_trial(scene, candidate, disturb=False)
    while not state.done:
        step_trial(state)
        if watch is not None:
            watch(state)
    return state


def _squeeze(scene: Scene, candidate: Candidate) -> tuple[tuple[float, float], float, float, str]:
    """((right, left) mean normal force in the settle phase, mean contact friction, deepest penetration, outcome)."""
    model = scene.model
    sides = [_subtree_geoms(model, model.body(name).id) for name in scene.gripper.finger_bodies]
    forces: list[tuple[float, float]] = []
    frictions: list[float] = []
    deepest = [0.0]
    f6 = np.zeros(6)

    def watch(state) -> None:
        data = state.data
        if state.phase in (Phase.SETTLE, Phase.LIFT, Phase.HOLD):
            deepest[0] = max(deepest[0], max_penetration_m(scene, data))
        if state.phase != Phase.SETTLE:
            return
        per_side = [0.0, 0.0]
        for k in range(data.ncon):
            contact = data.contact[k]
            g1, g2 = int(contact.geom[0]), int(contact.geom[1])
            if scene.geom_is_object[g1] == scene.geom_is_object[g2]:
                continue
            other = g2 if scene.geom_is_object[g1] else g1
            for i, geoms in enumerate(sides):
                if other in geoms:
                    mujoco.mj_contactForce(model, data, k, f6)
                    per_side[i] += float(f6[0])  # row 0 of the contact frame is the normal
                    frictions.append(float(contact.friction[0]))
        forces.append((per_side[0], per_side[1]))

    state = _run(scene, candidate, watch)
    mean = np.mean(forces, axis=0) if forces else np.zeros(2)
    friction = float(np.mean(frictions)) if frictions else float(scene.config.object.friction)
    return (float(mean[0]), float(mean[1])), friction, deepest[0], str(state.outcome)


def _closing(scene: Scene) -> tuple[float | None, float]:
    """(time to 95 % of the pad-gap travel after a step to closed, closed gap): the empty hand alone,
    measured like `settle_empty_gripper` (no trial: there is no part)."""
    model, data = scene.model, scene.new_data()
    pads = [_pad_geoms(scene, side) for side in ("right", "left")]
    data.qpos[scene.gripper_qpos] = scene.qpos_open
    data.qpos[scene.object_qpos] = [*PARKED_POS, 1.0, 0.0, 0.0, 0.0]
    data.xfrc_applied[scene.object_body, 2] = scene.object_weight_n
    mujoco.mj_forward(model, data)
    open_gap = _gap(scene, data, pads)
    data.qpos[scene.gripper_qpos] = scene.qpos_closed
    mujoco.mj_forward(model, data)
    closed_gap = _gap(scene, data, pads)
    data.qpos[scene.gripper_qpos] = scene.qpos_open
    data.qvel[:] = 0.0
    data.ctrl[scene.finger_actuator] = CTRL_CLOSED
    mujoco.mj_forward(model, data)
    for _ in range(int(round(2.0 / model.opt.timestep))):
        mujoco.mj_step(model, data)
        mujoco.mj_kinematics(model, data)
        if open_gap - _gap(scene, data, pads) >= 0.95 * (open_gap - closed_gap):
            return float(data.time), closed_gap
    return None, closed_gap


def _gref_offset(scene: Scene) -> float:
    """Distance of g_ref from the midpoint of the closed empty fingertips, in the assembled scene."""
    data = scene.new_data()
    data.qpos[scene.gripper_qpos] = scene.qpos_closed
    data.qpos[scene.object_qpos] = [*PARKED_POS, 1.0, 0.0, 0.0, 0.0]
    mujoco.mj_kinematics(scene.model, data)
    world_T_gref = np.eye(4)
    world_T_gref[:3, :3] = data.xmat[scene.g_ref_body].reshape(3, 3)
    world_T_gref[:3, 3] = data.xpos[scene.g_ref_body]
    tips = []
    for side, inward in (("right", -1.0), ("left", 1.0)):
        boxes = [_box_in_gref(scene, data, g, world_T_gref) for g in _pad_geoms(scene, side)]
        tips.append(fingertip(boxes, np.eye(3), inward=inward))
    return float(np.linalg.norm(0.5 * (tips[0] + tips[1])))


def _box_in_gref(scene: Scene, data: mujoco.MjData, geom: int, world_T_gref: np.ndarray) -> PadBox:
    rotation = data.geom_xmat[geom].reshape(3, 3)
    aabb = scene.model.geom_aabb[geom]
    centre = data.geom_xpos[geom] + rotation @ aabb[:3]
    R = world_T_gref[:3, :3]
    return PadBox(
        centre=R.T @ (centre - world_T_gref[:3, 3]), axes=R.T @ rotation, half=np.array(aabb[3:], dtype=float)
    )


def _gap(scene: Scene, data: mujoco.MjData, pads: list[list[int]]) -> float:
    """Distance between the pads' inner faces along the closing axis (negative when they overlap)."""
    R, p = data.xmat[scene.g_ref_body].reshape(3, 3), data.xpos[scene.g_ref_body]
    xs = []
    for geoms in pads:
        corners = []
        for g in geoms:
            box = _box_in_gref(scene, data, g, np.block([[R, p[:, None]], [np.zeros((1, 3)), np.ones((1, 1))]]))
            corners.append(box.corners)
        xs.append(np.concatenate(corners)[:, 0])
    return float(xs[0].min() - xs[1].max())


def _pad_geoms(scene: Scene, side: str) -> list[int]:
    """The pad geoms of a side: the adapter's named pads (MJCF/URDF), else the finger body's collision geoms."""
    model = scene.model
    names = getattr(scene.gripper, "pad_geom_names", None)
    if names is not None:
        return [model.geom(n).id for n in names(side)]
    body = scene.gripper.finger_bodies[0 if side == "right" else 1]
    return _subtree_geoms(model, model.body(body).id)


def _subtree_geoms(model: mujoco.MjModel, root: int) -> list[int]:
    def under(body: int) -> bool:
        while body > 0:
            if body == root:
                return True
            body = int(model.body_parentid[body])
        return False

    return [
        g
        for g in range(model.ngeom)
        if under(int(model.geom_bodyid[g])) and (model.geom_contype[g] or model.geom_conaffinity[g])
    ]


def write_check_report(result: CheckResult, folder: Path) -> tuple[Path, Path]:
    """`report.md` and `check.json` in `folder` (each replaced atomically)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    json_path, md_path = folder / "check.json", folder / "report.md"
    atomic_write_text(json_path, json.dumps(result.to_dict(), indent=2) + "\n")
    atomic_write_text(md_path, report_markdown(result))
    return md_path, json_path


def report_markdown(r: CheckResult) -> str:
    """The check as a short Markdown report: the verdict first, then the figures and the rules."""
    rules = r.rules
    closing = "does not close" if r.closing_time_s is None else f"{r.closing_time_s:.3f} s"
    rows = [
        ("opening range", f"0 - {r.opening_m * 1e3:.1f} mm", f"> {rules.reference_size_m * 1e3:.0f} mm"),
        ("pads (length x width)", f"{r.finger_length_m * 1e3:.1f} x {r.finger_width_m * 1e3:.1f} mm", ""),
        ("closing time (empty, step to closed, 95 %)", closing, "<= trial close phase"),
        ("closed gap between the pads (empty)", f"{r.closed_gap_m * 1e3:.2f} mm", ""),
        (
            f"squeeze per finger on the {rules.reference_size_m * 1e3:.0f} mm cube (right / left)",
            f"{r.squeeze_n[0]:.2f} / {r.squeeze_n[1]:.2f} N",
            "",
        ),
        ("contact friction (pad and part mixed)", f"{r.contact_friction:.2f}", ""),
        (
            "heaviest reference cube held (outcome good)",
            f"{r.heaviest_held_kg:g} kg",
            f">= {rules.min_held_mass_kg:g} kg",
        ),
        ("first cube not held", r.first_not_held or "none up to 20 kg", ""),
        (
            "pad penetration (deepest)",
            f"{r.pad_penetration_m * 1e3:.3f} mm",
            f"<= {rules.max_pad_penetration_m * 1e3:.1f} mm",
        ),
        ("g_ref to closed fingertips", f"{r.gref_offset_m * 1e3:.3f} mm", f"<= {rules.max_gref_offset_m * 1e3:.1f} mm"),
    ]
    lines = [
        f"# Gripper check: {r.gripper}",
        "",
        f"**Verdict: {r.verdict}**",
        "",
        "| measure | value | rule |",
        "|---|---|---|",
        *(f"| {a} | {b} | {c} |" for a, b, c in rows),
        "",
        "Measured in the trial's own physics (default config): the squeeze in the settle phase of a trial on a "
        f"{rules.reference_mass_kg:g} kg reference cube centred between the pads, the heaviest cube by trials with "
        f"masses {', '.join(f'{m:g}' for m in MASS_LADDER_KG)} kg. Closing times are the model's, not the real gripper's.",
    ]
    if r.picture:
        lines += ["", f"![{r.gripper}: g_ref, closing axis and pad region]({r.picture})"]
    return "\n".join(lines) + "\n"


__all__ = ["VERDICT_FIT", "CheckResult", "CheckRules", "check_gripper", "report_markdown", "write_check_report"]
