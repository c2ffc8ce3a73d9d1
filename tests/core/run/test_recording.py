"""MP4 recordings of trials (docs/design.md §8, §12): read every video back and check what it shows."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys

import imageio.v2 as imageio
import numpy as np
import pytest
from helpers import bar_candidate

from graspstudio.core.config import Config, TrialConfig
from graspstudio.core.grippers import ParallelJawGripper
from graspstudio.core.render.backend import command_renders
from graspstudio.core.render.options import RecordOptions
from graspstudio.core.render.overlay import overlay_layout
from graspstudio.core.render.video import write_mp4
from graspstudio.core.run.executors import SceneSpec, SerialExecutor
from graspstudio.core.run.folder import RunFolder
from graspstudio.core.run.pipeline import validate_into_folder
from graspstudio.core.run.recording import (
    RecordingExecutor,
    bench_recording,
    default_recording_name,
    record_trial,
    same_result,
)
from graspstudio.core.sim.scene import build_scene
from graspstudio.core.sim.trial import run_trial

CENTRED = bar_candidate([0.0, 0.0, -0.015], id=0)
TILTED_25 = bar_candidate([0.0, 0.0, -0.015], yaw_deg=25.0, id=1)
NOTHING_BETWEEN = bar_candidate([0.0, 0.0, 0.05], id=2)
FPS = 30
TAIL_FRAMES = round(RecordOptions().tail_s * FPS)


def read_video(path):
    """(frames, metadata) of an MP4."""
    reader = imageio.get_reader(str(path))
    try:
        return [frame for frame in reader], reader.get_meta_data()
    finally:
        reader.close()


def object_pixels(frame: np.ndarray, band: int) -> np.ndarray:
    """(row, column) of the blue object's pixels below the overlay band."""
    rgb = frame[band:].astype(int)
    mask = (rgb[..., 2] > 120) & (rgb[..., 2] > rgb[..., 0] + 60)
    rows, cols = np.nonzero(mask)
    return np.stack([rows + band, cols], axis=1)


@pytest.fixture(scope="module")
def bar_scene(paper_bar_scene):
    # The recorder under the paper protocol: videos end at the end of the hold (2.7 s). Under the
    # default protocol they also show the six pushes (tests/core/cli/test_record.py).
    return paper_bar_scene


@pytest.fixture(scope="module")
def heavy_bar_scene(bar_object):
    # 5 kg against 2 x 20 N of grip at friction 1: it slides out once gravity comes on (test_trial).
    heavy = dataclasses.replace(
        bar_object, mass_kg=5.0, inertia_kg_m2=bar_object.inertia_kg_m2 * (5.0 / bar_object.mass_kg)
    )
    return build_scene(heavy, ParallelJawGripper(), Config().replace(trial=TrialConfig(protocol="paper")))


def test_good_trial_video_lasts_the_trial_and_shows_the_lift(bar_scene, tmp_path):
    out = tmp_path / "good.mp4"
    recording = record_trial(bar_scene, CENTRED, out)
    assert recording.path == out and out.exists()
    assert not [p for p in tmp_path.iterdir() if p != out]  # no temp file left behind
    frames, meta = read_video(out)
    assert meta["codec"] == "h264" and meta["pix_fmt"].startswith("yuv420p")
    assert meta["size"] == (640, 480) and meta["fps"] == FPS
    duration = bar_scene.config.trial.hold_end_s
    assert abs(len(frames) - duration * FPS) <= 1
    assert len(frames) == recording.frames
    for frame in (frames[0], frames[len(frames) // 2], frames[-1]):
        assert frame.shape == (480, 640, 3)
        assert frame.std() > 20.0  # not blank
    # The object rises: its pixels in the last frame sit well above those of the first (10 cm of lift).
    band = overlay_layout(480)[2]
    first, last = object_pixels(frames[0], band), object_pixels(frames[-1], band)
    assert len(first) > 200 and len(last) > 200
    assert first[:, 0].mean() - last[:, 0].mean() > 50
    # Where the object was, the two frames differ.
    rows = slice(first[:, 0].min(), first[:, 0].max() + 1)
    cols = slice(first[:, 1].min(), first[:, 1].max() + 1)
    assert np.abs(frames[0][rows, cols].astype(int) - frames[-1][rows, cols].astype(int)).mean() > 30


def test_recorded_trial_has_exactly_the_unrecorded_result(bar_scene, heavy_bar_scene, tmp_path):
    for scene, candidate in ((bar_scene, CENTRED), (heavy_bar_scene, CENTRED)):
        recording = record_trial(scene, candidate, tmp_path / "r.mp4", RecordOptions(width=160, height=120, fps=10))
        plain = run_trial(scene, candidate)
        assert same_result(recording.result, plain), (recording.result, plain)


def test_fall_video_ends_at_the_early_exit_plus_a_short_tail(heavy_bar_scene, tmp_path):
    recording = record_trial(heavy_bar_scene, CENTRED, out_dir=tmp_path)
    result = recording.result
    assert result.outcome == "fall", result.reason
    assert result.end_time_s < heavy_bar_scene.config.trial.hold_end_s
    assert recording.path == tmp_path / "bar__parallel_jaw__c0__fall.mp4"
    frames, _ = read_video(recording.path)
    assert abs(len(frames) - (result.end_time_s * FPS + TAIL_FRAMES)) <= 1
    assert len(frames) < heavy_bar_scene.config.trial.hold_end_s * FPS
    # The tail holds the final state (encoding noise aside).
    tail = np.array(frames[-TAIL_FRAMES:], dtype=float)
    assert np.abs(tail - tail[-1]).mean() < 2.0
    assert frames[-1].std() > 20.0


def test_no_contact_and_collision_videos_are_short(bar_scene, tmp_path):
    recording = record_trial(bar_scene, NOTHING_BETWEEN, out_dir=tmp_path, options=RecordOptions(width=320, height=240))
    assert recording.result.outcome == "no_contact"
    assert recording.frames == round(bar_scene.config.trial.close_end_s * FPS) + 1 + TAIL_FRAMES
    through_finger = bar_candidate([0.0425, 0.0, -0.015], id=7)
    recording = record_trial(bar_scene, through_finger, out_dir=tmp_path, options=RecordOptions(width=320, height=240))
    assert recording.result.outcome == "collision"
    assert recording.frames == 1 + TAIL_FRAMES
    assert recording.path.name == "bar__parallel_jaw__c7__collision.mp4"


def test_side_view_contacts_and_size_options(bar_scene, tmp_path):
    options = RecordOptions(width=320, height=160, fps=10, side_view=True, contacts=True, track=True)
    recording = record_trial(bar_scene, CENTRED, tmp_path / "side.mp4", options)
    frames, meta = read_video(recording.path)
    assert meta["size"] == (320, 160)
    assert len(frames) == 28  # 2.7 s at 10 fps, both ends
    left, right = frames[10][:, :160], frames[10][:, 160:]
    assert left.std() > 15 and right.std() > 15
    assert np.abs(left.astype(int) - right.astype(int)).mean() > 5  # two different views
    with pytest.raises(ValueError, match="even"):
        RecordOptions(width=641, height=480)
    with pytest.raises(ValueError, match="multiple of 4"):
        RecordOptions(width=642, height=480, side_view=True)


def test_contact_force_arrows_are_drawn_at_the_studios_scale_not_metres_long(bar_scene):
    import mujoco

    from graspstudio.core.render.renderer import TrialRenderer
    from graspstudio.core.sim.timeline import force_scale_m_per_n, record_timeline
    from graspstudio.core.sim.trial import start_trial, step_trial

    timeline = record_timeline(bar_scene, CENTRED)
    m_per_n, reference_n = force_scale_m_per_n(timeline, bar_scene.object.size_m)
    renderer = TrialRenderer(bar_scene, RecordOptions(width=320, height=240, contacts=True))
    try:
        state = start_trial(bar_scene, CENTRED)
        renderer.start(state, force_m_per_n=m_per_n, force_reference_n=reference_n)
        assert renderer.title.endswith(f"arrows {1e3 * reference_n * m_per_n:.0f} mm = {reference_n:g} N")
        for _ in range(int(1.5 / bar_scene.config.physics.timestep_s)):  # into the hold: both pads pressing
            step_trial(state)
        renderer.render(state)
        scene = renderer._renderer.scene
        kinds = (mujoco.mjtGeom.mjGEOM_ARROW, mujoco.mjtGeom.mjGEOM_ARROW1, mujoco.mjtGeom.mjGEOM_ARROW2)
        arrows = [scene.geoms[i] for i in range(scene.ngeom) if scene.geoms[i].type in kinds]
        lengths = np.array([float(g.size[2]) for g in arrows])
        assert len(lengths) >= 2  # an arrow per finger contact at least
        # The largest contact force of the trial is drawn about as long as the part is wide, never metres.
        assert lengths.max() <= 1.05 * bar_scene.object.size_m
        assert lengths.max() >= 0.1 * bar_scene.object.size_m
    finally:
        renderer.close()


def test_write_mp4_leaves_no_half_written_file(tmp_path):
    def frames():
        for i in range(5):
            yield np.full((64, 64, 3), i * 40, dtype=np.uint8)
        raise RuntimeError("renderer died")

    out = tmp_path / "broken.mp4"
    with pytest.raises(RuntimeError, match="renderer died"):
        write_mp4(out, frames(), fps=10)
    assert list(tmp_path.iterdir()) == []
    path, count = write_mp4(out, (np.full((64, 64, 3), 90, dtype=np.uint8) for _ in range(4)), fps=10)
    assert path == out and count == 4 and len(read_video(out)[0]) == 4


def test_recording_executor_records_the_failures_only_and_matches_plain_validation(bar_scene, bar_object, tmp_path):
    candidates = [CENTRED, TILTED_25, NOTHING_BETWEEN]
    spec = SceneSpec(object_path=str(bar_object.source_path), gripper="parallel_jaw", config=bar_scene.config)
    options = RecordOptions(width=320, height=240)
    executor = RecordingExecutor(bar_scene, which="failures", out_dir=tmp_path / "recs", options=options)
    recorded = validate_into_folder(
        spec=spec, prepared=bar_object, candidates=candidates, folder=RunFolder(tmp_path / "a"), executor=executor
    )
    plain = validate_into_folder(
        spec=spec,
        prepared=bar_object,
        candidates=candidates,
        folder=RunFolder(tmp_path / "b"),
        executor=SerialExecutor(bar_scene),
    )
    assert [r.outcome for r in plain.results] == ["good", "discovery", "no_contact"]
    assert all(same_result(a, b) for a, b in zip(recorded.results, plain.results, strict=True))
    assert executor.mismatches == []
    names = sorted(p.name for p in (tmp_path / "recs").iterdir())
    assert names == ["bar__parallel_jaw__c1__discovery.mp4", "bar__parallel_jaw__c2__no_contact.mp4"]
    assert executor._renderer is None  # closed at the end of the run


def test_default_names_are_file_safe():
    assert default_recording_name("my part", "grippers/jaw.toml", 3, "good") == "my_part__jaw__c3__good.mp4"


def test_recording_benchmark_returns_a_time(tmp_path):
    # The 3 s target is checked by `graspstudio bench`, not here: this only checks the benchmark runs.
    seconds = bench_recording(repeats=1, out_dir=tmp_path)
    assert seconds > 0.0


def test_which_commands_render():
    assert command_renders(["record", "run", "--candidate", "1"])
    assert command_renders(["validate", "x.stl", "--record", "all"])
    assert command_renders(["validate", "x.stl", "--record=failures"])
    assert not command_renders(["validate", "x.stl", "--record-dir", "d"])
    assert not command_renders(["run", "x.stl"])


def _python(code: str, **env: str) -> subprocess.CompletedProcess:
    environment = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    environment.update(env)
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, check=False, text=True, env=environment, timeout=120
    )


def test_gl_backend_defaults_to_egl_and_respects_the_users_choice():
    code = "import os, sys, graspstudio.core; print(os.environ.get('MUJOCO_GL'), 'mujoco' in sys.modules)"
    assert _python(code).stdout.split() == ["egl", "False"]  # chosen, and mujoco not imported for it
    assert _python(code, MUJOCO_GL="glfw").stdout.split() == ["glfw", "False"]


def test_no_gl_backend_gives_one_line_naming_the_debian_packages():
    code = (
        "import os, graspstudio.core.render.backend as r\n"
        "r.libraries_present = lambda backend: False\n"
        "print(r.select_gl_backend(probe=True), os.environ.get('MUJOCO_GL'))\n"
        "print(r.rendering_problem())\n"
        "import mujoco\n"  # still importable: simulation works without rendering
    )
    proc = _python(code)
    assert proc.returncode == 0, proc.stderr
    first, problem = proc.stdout.strip().splitlines()
    assert first == "None None"
    for package in ("libegl1", "libegl-mesa0", "libgl1-mesa-dri", "libosmesa6"):
        assert package in problem


def test_probe_falls_back_to_osmesa_when_egl_does_not_render():
    code = (
        "import os, graspstudio.core.render.backend as r\n"
        "r.libraries_present = lambda backend: True\n"
        "r.probe_backend = lambda backend: 'no EGL device' if backend == 'egl' else None\n"
        "print(r.select_gl_backend(probe=True), os.environ.get('MUJOCO_GL'), r.rendering_problem())\n"
    )
    proc = _python(code)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["osmesa", "osmesa", "None"]
