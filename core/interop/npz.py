"""NumPy export of a run: every candidate of candidates.jsonl as arrays for learning pipelines (.npz)."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from graspstudio.core.formats.documents import number
from graspstudio.core.formats.fileio import atomic_write_bytes
from graspstudio.core.transforms import Pose, invert_transform
from graspstudio.core.vocabulary import DISTURB_DIRECTIONS, OUTCOMES, Outcome


def _pose_matrix(value: Any) -> np.ndarray:
    if not isinstance(value, dict):
        return np.full((4, 4), np.nan)
    return Pose.from_arrays(value["pos"], value["quat"]).matrix


def _float_or_nan(value: Any) -> float:
    parsed = number(value) if value is not None else None
    return np.nan if parsed is None else parsed


def wilson_interval(successes: np.ndarray, trials: np.ndarray, z: float = 1.96) -> tuple[np.ndarray, np.ndarray]:
    """95 % Wilson score interval of a binomial proportion, elementwise (NaN where trials == 0)."""
    n = np.asarray(trials, dtype=float)
    k = np.asarray(successes, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        p = k / n
        centre = (p + z * z / (2 * n)) / (1 + z * z / n)
        half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    low, high = np.where(n > 0, centre - half, np.nan), np.where(n > 0, centre + half, np.nan)
    return np.clip(low, 0.0, 1.0), np.clip(high, 0.0, 1.0)


def _robustness_arrays(records: Sequence[dict[str, Any]]) -> dict[str, np.ndarray]:
    n = len(records)
    robustness = np.array([_float_or_nan(r.get("robustness")) for r in records], dtype=float).reshape(n)
    trials = np.array([int(r.get("robustness_trials") or 0) for r in records], dtype=np.int64).reshape(n)
    low, high = wilson_interval(np.round(np.nan_to_num(robustness) * trials), trials)
    passed = np.array(
        [-1 if r.get("disturbance_passed") is None else int(bool(r["disturbance_passed"])) for r in records],
        dtype=np.int8,
    ).reshape(n)
    return {
        "robustness": robustness,
        "robustness_trials": trials,
        "robustness_low": low,
        "robustness_high": high,
        "load_test": passed,
        "load_test_failed": np.array(
            [" ".join(r.get("disturbance_failed") or ()) for r in records], dtype="U32"
        ).reshape(n),
        "load_margin_g": np.array([_float_or_nan(r.get("load_margin_g")) for r in records], dtype=float).reshape(n),
        "load_margin_by_direction_g": np.array(
            [
                [_float_or_nan((r.get("load_margin_by_direction_g") or {}).get(d)) for d in DISTURB_DIRECTIONS]
                for r in records
            ],
            dtype=float,
        ).reshape(n, len(DISTURB_DIRECTIONS)),
    }


def candidate_arrays(records: Sequence[dict[str, Any]]) -> dict[str, np.ndarray]:
    """NumPy arrays of candidates.jsonl records (see export_npz for the keys)."""
    n = len(records)
    gripper_T_object = np.array([_pose_matrix(r.get("gripper_T_object")) for r in records]).reshape(n, 4, 4)
    settled = np.array([_pose_matrix(r.get("settled_gripper_T_object")) for r in records]).reshape(n, 4, 4)
    outcomes = np.array([str(r.get("outcome", "")) for r in records], dtype="U16").reshape(n)
    names = np.array(OUTCOMES, dtype="U16")
    code = np.array([OUTCOMES.index(o) if o in OUTCOMES else -1 for o in outcomes], dtype=np.int8).reshape(n)
    settled_inv = np.full_like(settled, np.nan)
    have = ~np.isnan(settled[:, 0, 0]) if n else np.zeros(0, dtype=bool)
    if have.any():
        settled_inv[have] = invert_transform(settled[have])
    return {
        "ids": np.array([int(r["id"]) for r in records], dtype=np.int64).reshape(n),
        "object_T_gripper": invert_transform(gripper_T_object) if n else np.zeros((0, 4, 4)),
        "gripper_T_object": gripper_T_object,
        "outcome": outcomes,
        "outcome_code": code,
        "outcome_names": names,
        "success": outcomes == Outcome.GOOD,
        "score": np.array([_float_or_nan(r.get("score")) for r in records], dtype=float).reshape(n),
        "score_second_half": np.array(
            [_float_or_nan(r.get("score_second_half")) for r in records], dtype=float
        ).reshape(n),
        "mode": np.array([str(r.get("mode", "")) for r in records], dtype="U8").reshape(n),
        "opening_m": np.array([_float_or_nan(r.get("opening_m")) for r in records], dtype=float).reshape(n),
        "settled_object_T_gripper": settled_inv,
        **_robustness_arrays(records),
    }


NPZ_KEYS = {
    "ids": "(N,) int64 candidate ids",
    "object_T_gripper": "(N, 4, 4) float64 g_ref pose in the object frame (what a robot commands)",
    "gripper_T_object": "(N, 4, 4) float64 object pose in g_ref (the candidate as validated)",
    "outcome": "(N,) str outcome (good, discovery, bad, fall, no_contact, collision, unstable, squeezed_out)",
    "outcome_code": "(N,) int8 index of the outcome in outcome_names",
    "outcome_names": "(K,) str the outcome names, in report order",
    "success": "(N,) bool outcome == good (the binary label)",
    "score": "(N,) float64 trial score in [0, 1] (NaN where none)",
    "score_second_half": "(N,) float64 score of the second half of the records (NaN where none)",
    "mode": "(N,) str outer or inner",
    "opening_m": "(N,) float64 opening width at contact from the sampler (NaN where unknown)",
    "settled_object_T_gripper": "(N, 4, 4) float64 g_ref pose in the object frame at the end of the trial (NaN where none)",
    "robustness": "(N,) float64 fraction of the perturbed re-trials held (NaN where none were run)",
    "robustness_trials": "(N,) int64 number of re-trials K (0 where none)",
    "robustness_low": "(N,) float64 lower end of the 95 % Wilson interval of robustness (NaN where K = 0)",
    "robustness_high": "(N,) float64 upper end of that interval (NaN where K = 0)",
    "load_test": "(N,) int8 disturbance (load) test: 1 passed, 0 failed, -1 not run",
    "load_margin_g": "(N,) float64 load margin in g, the smallest over the six ramped pushes (NaN where none ran)",
    "load_margin_by_direction_g": "(N, 6) float64 each push direction's load margin (+x -x +y -y +z -z of g_ref)",
    "load_test_failed": "(N,) str the push directions that failed, space-separated (e.g. '+x -z')",
}
"""What export_npz writes (plus string scalars frame, units, quaternion_order, object_file, gripper)."""


def export_npz(path: str | Path, records: Sequence[dict[str, Any]], *, metadata: dict[str, str] | None = None) -> None:
    """Write every candidate as arrays for learning pipelines (np.load(path), no pickle needed); see NPZ_KEYS."""
    arrays = candidate_arrays(records)
    meta = {"frame": "g_ref", "units": "m", "quaternion_order": "wxyz", **(metadata or {})}
    for key, value in meta.items():
        arrays[key] = np.array(str(value))
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    atomic_write_bytes(path, buffer.getvalue())
