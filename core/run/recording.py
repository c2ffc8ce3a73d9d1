"""MP4 debug recordings of trials (docs/design.md §8 HST, §12), headless on CPU.

A recording replays one trial through the engine's single stepping function (`start_trial`, then
`step_trial` tick by tick) and renders the state between ticks (`renderer.py`), so the recorded result
is exactly `run_trial`'s. There is no second physics loop: rendering only reads `MjData`.

Frame timing: frame k shows the trial at the tick nearest k / fps (ticks are 20 ms), from the placement
(frame 0) to the end of the trial, so a trial of T seconds has floor(T × fps) + 1 frames (a full 2.7 s
trial at 30 fps: 82); the last frame of a full trial shows its end and outcome. A trial that ends early
(fall, no_contact, collision, unstable) gets a short tail (`tail_s`) of its final state. The frames are
written as H.264 (`video.py`).
"""

from __future__ import annotations

import math
import re
import statistics
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Sequence

import mujoco
import numpy as np

from graspstudio import assets
from graspstudio.core.config import Config
from graspstudio.core.geometry.objects import prepare_object
from graspstudio.core.grippers import ParallelJawGripper
from graspstudio.core.render.options import RecordOptions
from graspstudio.core.render.renderer import TrialRenderer
from graspstudio.core.render.video import write_mp4
from graspstudio.core.run.executors import Executor, SceneSpec
from graspstudio.core.sim.label import label_candidate, revalidate
from graspstudio.core.sim.scene import Scene, build_scene
from graspstudio.core.sim.state import TrialState
from graspstudio.core.sim.timeline import force_scale_m_per_n, record_timeline
from graspstudio.core.sim.trial import start_trial, step_trial, trial_result
from graspstudio.core.transforms import Pose, quat_from_axis_angle
from graspstudio.core.vocabulary import Candidate, Mode, Outcome, TrialResult

DEFAULT_RECORDINGS_DIR = Path("recordings")
RECORD_WHICH = ("all", "failures")
"""`validate --record`: every trial, or only those whose outcome is not `good`."""


@dataclass(frozen=True)
class Recording:
    """A written recording and the trial it shows."""

    path: Path
    result: TrialResult
    frames: int
    fps: int
    wall_s: float
    """Wall time of the whole recording: renderer, trial, rendering, encoding."""


def default_recording_name(object_name: str, gripper_name: str, candidate_id: int, outcome: str) -> str:
    """`<object>__<gripper>__c<id>__<outcome>.mp4` (file-name-safe)."""

    def safe(text: str) -> str:
        return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("._") or "x"

    return f"{safe(object_name)}__{safe(Path(gripper_name).stem)}__c{candidate_id}__{safe(outcome)}.mp4"


def trial_frames(
    state: TrialState, renderer: TrialRenderer, options: RecordOptions | None = None
) -> Iterator[np.ndarray]:
    """Step the trial with `step_trial` and yield a frame at each frame time (the tick nearest k / fps).

    Ends with the trial; a trial that ended early gets `tail_s` more frames of its final state.
    """
    options = options or renderer.options
    tick_s, end_tick = state.schedule.tick_s, state.schedule.disturb_end  # = hold_end without the disturbance test
    last_k = math.floor(end_tick * tick_s * options.fps + 1e-9)
    for k in range(last_k + 1):
        # The tick nearest the frame time; the last frame shows the end of the trial (and its outcome).
        target_tick = end_tick if k == last_k else int(round(k / options.fps / tick_s))
        while state.tick < target_tick and not state.done:
            step_trial(state)
        if state.tick < target_tick and k > math.floor(state.time_s * options.fps + 1e-9):
            break  # the trial ended early, before this frame's time
        yield renderer.render(state)
    if state.tick < end_tick:  # early exit: show the final state a moment longer
        final = renderer.render(state)
        for _ in range(int(round(options.tail_s * options.fps))):
            yield final


def record_trial(
    scene: Scene,
    candidate: Candidate,
    out: str | Path | None = None,
    options: RecordOptions | None = None,
    *,
    out_dir: str | Path = DEFAULT_RECORDINGS_DIR,
    renderer: TrialRenderer | None = None,
    data: mujoco.MjData | None = None,
    title: str = "",
) -> Recording:
    """Run one trial through `start_trial`/`step_trial`, rendering it to an MP4; return the recording.

    `out` is the MP4 path; by default `out_dir/<object>__<gripper>__c<id>__<outcome>.mp4`. A
    `renderer` (reused across trials) is used as given, else one is created here and closed.
    """
    begin = time.perf_counter()
    own = renderer is None
    renderer = renderer if renderer is not None else TrialRenderer(scene, options)
    options = renderer.options
    try:
        force_m_per_n, force_reference_n = None, 0.0
        if options.contacts:  # the studio's arrow scale: the trial's largest contact force about the part's width
            timeline = record_timeline(scene, candidate)
            force_m_per_n, force_reference_n = force_scale_m_per_n(timeline, scene.object.size_m)
        state = start_trial(scene, candidate, data=data)
        renderer.start(state, title=title, force_m_per_n=force_m_per_n, force_reference_n=force_reference_n)
        if out is not None:
            path, count = write_mp4(out, trial_frames(state, renderer, options), fps=options.fps, crf=options.crf)
        else:
            folder = Path(out_dir)
            name = lambda outcome: (
                folder
                / default_recording_name(  # noqa: E731
                    scene.object.name, scene.gripper.name, candidate.id, outcome
                )
            )
            path, count = write_mp4(
                name("recording"),
                trial_frames(state, renderer, options),
                fps=options.fps,
                crf=options.crf,
                rename=lambda: name(state.outcome or "unfinished"),
            )
    finally:
        if own:
            renderer.close()
    return Recording(
        path=path, result=trial_result(state), frames=count, fps=options.fps, wall_s=time.perf_counter() - begin
    )


def same_result(a: TrialResult, b: TrialResult) -> bool:
    """Whether two results of one candidate agree in everything but wall time."""
    strip = lambda r: {k: v for k, v in r.to_dict().items() if k != "wall_time_s"}  # noqa: E731
    return strip(a) == strip(b)


class RecordingExecutor(Executor):
    """HST with recordings: trials run one after the other in this process, each (`which="all"`) or
    each non-good one (`which="failures"`) written to an MP4 in `out_dir`.

    With "failures" a trial runs first without rendering; when it is not good the same candidate is
    recorded (the trial is deterministic: the recording's result is the one reported). One renderer
    serves every recording and is closed at the end.
    """

    def __init__(
        self,
        scene: Scene | None = None,
        *,
        which: str = "all",
        out_dir: str | Path = DEFAULT_RECORDINGS_DIR,
        options: RecordOptions | None = None,
    ) -> None:
        if which not in RECORD_WHICH:
            raise ValueError(f"which must be one of {RECORD_WHICH}, got {which!r}")
        self._scene = scene
        self.which = which
        self.out_dir = Path(out_dir)
        self.options = options or RecordOptions()
        self.recordings: list[Recording] = []
        self.mismatches: list[int] = []
        """Candidates whose recorded result differed from the unrendered run (should never happen)."""
        self._renderer: TrialRenderer | None = None

    def start_renderer(self) -> None:
        """Create the renderer now, in the calling thread (it must be the one that runs the trials), so
        that a machine that cannot render says so before any work is done. Needs the scene."""
        if self._renderer is None and self._scene is not None:
            self._renderer = TrialRenderer(self._scene, self.options)

    def run(self, spec: SceneSpec, candidates: Sequence[Candidate]) -> Iterator[TrialResult]:
        """Run (and record) the trials in this process, yielding each result."""
        scene = self._scene if self._scene is not None else spec.build()
        data = scene.new_data()
        try:
            for candidate in candidates:
                plain = None
                if self.which == "failures":
                    plain = label_candidate(scene, candidate, data=data)
                    if plain.outcome == Outcome.GOOD:
                        yield plain
                        continue
                if self._renderer is None:
                    self._renderer = TrialRenderer(scene, self.options)
                recording = record_trial(scene, candidate, renderer=self._renderer, data=data, out_dir=self.out_dir)
                self.recordings.append(recording)
                # Under the default protocol a discovery is labelled only after its settled pose re-ran
                # (label.py); the re-run is not recorded.
                labelled = revalidate(scene, candidate, recording.result, data=data)
                if plain is not None and not same_result(plain, labelled):
                    self.mismatches.append(candidate.id)
                yield labelled
        finally:
            self.close()

    def close(self) -> None:
        """Free the renderer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def bench_recording(
    *, repeats: int = 3, options: RecordOptions | None = None, out_dir: str | Path | None = None
) -> float:
    """Median wall time (s) of recording one full trial (with its pushes) to MP4 (default 30 fps, 640x480).

    The trial is the bundled bar grasped in the centre (outcome good, so it runs to the end of the
    hold). The scene is built first and not timed; each timed recording creates and closes its own
    renderer, steps the trial, renders, encodes and writes the file.
    """
    bar = assets.object_path("bar")
    config = Config()
    scene = build_scene(prepare_object(bar, config.object), ParallelJawGripper(), config)
    quat = quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), math.radians(90.0))
    candidate = Candidate(id=0, mode=Mode.OUTER, gripper_T_object=Pose.from_arrays([0.0, 0.0, -0.015], quat))
    times = []
    with tempfile.TemporaryDirectory(dir=out_dir) as folder:
        for i in range(max(1, repeats)):
            recording = record_trial(scene, candidate, Path(folder) / f"bench_{i}.mp4", options)
            if recording.result.outcome != Outcome.GOOD:
                raise RuntimeError(f"benchmark trial was {recording.result.outcome}, expected good")
            times.append(recording.wall_s)
    return statistics.median(times)
