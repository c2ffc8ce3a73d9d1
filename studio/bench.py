"""Benchmarks of the studio (for `graspstudio bench` and the README's committed numbers).

- `bench_playback`: a full trial played in real time through the playback panel of a running studio
  (poses streamed to the viser server, which serialises them for its clients): real-time factor and
  pose updates per second.
- `bench_markers`: 10,000 candidates loaded into the candidates panel (arrays + one batched mesh
  message) and re-filtered, in server time.

Both start a studio on a free 127.0.0.1 port with no browser attached, and stop it.
"""

from __future__ import annotations

import socket
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from graspstudio.core.formats.candidates import Candidate
from graspstudio.core.geometry.transforms import Pose, quat_from_axis_angle
from graspstudio.studio.markers import Filter


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _studio(out_root: Path):
    from graspstudio.studio.app import Studio, default_object

    return Studio(source=default_object(), port=_free_port(), out_root=out_root, workers=1)


def _centred_bar_grasp(cid: int = 0, yaw_deg: float = 0.0) -> Candidate:
    """The bundled bar held across its 20 mm width at mid-height (a full-length trial)."""
    quat = quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), np.radians(90.0 + yaw_deg))
    return Candidate(id=cid, mode="outer", gripper_T_object=Pose.from_arrays([0.0, 0.0, -0.015], quat))


def bench_playback(*, speed: float = 1.0, repeats: int = 1) -> dict[str, Any]:
    """Play the centred bar grasp (2.7 s of simulated time) `repeats` times; the worst real-time factor
    (farthest from 1.0) and the lowest update rate, plus whether the result matched the batch."""
    from graspstudio.core.sim.trial import run_trial

    with tempfile.TemporaryDirectory() as tmp:
        studio = _studio(Path(tmp))
        try:
            candidate = _centred_bar_grasp()
            studio.candidates.set_candidates([candidate])
            studio.candidates.select_row(0)
            studio.playback.speed.value = speed
            factors, rates, same = [], [], True
            for _ in range(repeats):
                player = studio.playback.load_selected(autoplay=True)
                assert player is not None
                player.wait_done(timeout=60.0 / speed)
                time.sleep(0.05)
                factors.append(player.stats.real_time_factor)
                rates.append(player.stats.updates_per_s)
                batch = run_trial(studio.session.scene, candidate)
                same = same and player.result is not None and player.result.outcome == batch.outcome \
                    and player.result.score == batch.score
            worst = max(factors, key=lambda f: abs(f - 1.0))
            return {
                "speed": speed,
                "sim_s": float(player.stats.sim_s),
                "real_time_factor": float(worst),
                "updates_per_s": float(min(rates)),
                "matches_batch": bool(same),
            }
        finally:
            studio.stop()


def bench_markers(count: int = 10_000, *, seed: int = 0) -> dict[str, Any]:
    """Load `count` random candidates into the candidates panel, then re-filter them twice (a third
    shown, then all): server time of each step (building arrays, instance arrays and the batched-mesh
    message; candidate objects are made beforehand)."""
    rng = np.random.default_rng(seed)
    positions = rng.normal(scale=0.03, size=(count, 3))
    quats = rng.normal(size=(count, 4))
    candidates = [
        Candidate(id=i, mode="outer" if i % 4 else "inner", gripper_T_object=Pose.from_arrays(p, q),
                  opening_m=float(0.01 + 0.06 * (i % 7) / 6))
        for i, (p, q) in enumerate(zip(positions, quats))
    ]
    with tempfile.TemporaryDirectory() as tmp:
        studio = _studio(Path(tmp))
        try:
            panel = studio.candidates
            begin = time.perf_counter()
            panel.set_candidates(candidates)
            load_s = time.perf_counter() - begin
            begin = time.perf_counter()
            panel.apply_filter(Filter(mode="outer", min_score=0.0))
            filter_s = time.perf_counter() - begin
            shown = len(panel.rows)
            begin = time.perf_counter()
            panel.apply_filter(Filter())
            unfilter_s = time.perf_counter() - begin
            return {"candidates": count, "load_s": load_s, "filter_s": filter_s, "shown_after_filter": shown,
                    "unfilter_s": unfilter_s}
        finally:
            studio.stop()


def run_benchmarks(quick: bool = False) -> dict[str, Any]:
    """Both benchmarks as one JSON-able dict: the `graspstudio.benchmarks` entry point that
    `graspstudio bench` runs (`quick` plays the trial once instead of three times)."""
    try:
        import viser  # noqa: F401
    except ImportError:
        return {"skipped": 'viser is not installed (pip install "graspstudio[studio]")'}
    return {"playback": bench_playback(repeats=1 if quick else 3), "markers": bench_markers()}


if __name__ == "__main__":
    import json

    print(json.dumps(run_benchmarks(), indent=2))
