"""`graspstudio record` and `graspstudio validate --record` (the real console script)."""

from __future__ import annotations

import imageio.v2 as imageio
import pytest
from cli_helpers import assert_one_line_error, graspstudio
from helpers import bar_candidate, bundled

from graspstudio.core.formats.candidates import write_candidates
from graspstudio.core.formats.fileio import read_jsonl


@pytest.fixture()
def candidates_file(tmp_path):
    path = tmp_path / "candidates.json"
    write_candidates(path, [bar_candidate([0.0, 0.0, -0.015], id=0), bar_candidate([0.0, 0.0, 0.05], id=1)])
    return path


def frame_count(path) -> int:
    reader = imageio.get_reader(str(path))
    try:
        return sum(1 for _ in reader)
    finally:
        reader.close()


def test_validate_records_failures_then_record_replays_a_run_folder_candidate(tmp_path, candidates_file):
    run, recs = tmp_path / "run", tmp_path / "recs"
    proc = graspstudio(
        "validate",
        bundled("bar"),
        "--candidates",
        candidates_file,
        "--out",
        run,
        "--record",
        "failures",
        "--record-dir",
        recs,
    )
    assert proc.returncode == 0, proc.stderr
    assert [r["outcome"] for r in read_jsonl(run / "candidates.jsonl")] == ["good", "no_contact"]
    assert [p.name for p in recs.iterdir()] == ["bar__parallel_jaw__c1__no_contact.mp4"]
    assert "recordings: 1 MP4s (failures)" in proc.stdout

    out = tmp_path / "videos" / "good.mp4"
    proc = graspstudio("record", run, "--candidate", "0", "--out", out, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "same outcome and score as in the run folder (good" in proc.stdout
    # 4.5 s at 30 frames a second, both ends: the hold (2.7 s) and the default protocol's six 0.3 s pushes.
    assert out.exists() and frame_count(out) == 136
    assert not (tmp_path / "recordings").exists()


def test_record_from_a_mesh_writes_to_recordings_named_after_the_outcome(tmp_path, candidates_file):
    proc = graspstudio(
        "record", bundled("bar"), "--candidates", candidates_file, "--candidate", "1", "--size", "320x240", cwd=tmp_path
    )
    assert proc.returncode == 0, proc.stderr
    path = tmp_path / "recordings" / "bar__parallel_jaw__c1__no_contact.mp4"
    assert path.exists(), proc.stdout
    assert imageio.get_reader(str(path)).get_meta_data()["size"] == (320, 240)
    assert "no_contact" in proc.stdout


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["--candidate", "0"], "needs --candidates"),
        (["--candidate", "99", "--candidates", "{candidates}"], "no candidate with id 99"),
        (["--candidate", "0", "--candidates", "{candidates}", "--size", "641x480"], "even"),
    ],
)
def test_bad_record_arguments_give_one_line_errors(tmp_path, candidates_file, args, fragment):
    args = [a.replace("{candidates}", str(candidates_file)) for a in args]
    proc = graspstudio("record", bundled("bar"), *args, cwd=tmp_path)
    assert_one_line_error(proc, fragment)
    assert not (tmp_path / "recordings").exists()


def test_without_a_gl_backend_record_says_which_debian_packages_to_install(tmp_path, candidates_file):
    # Pretend no GL library loads (sitecustomize runs in the CLI process before its main).
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(
        "import graspstudio.core.render.backend\ngraspstudio.core.render.backend.libraries_present = lambda backend: False\n"
    )
    import os
    import subprocess

    from cli_helpers import GRASPSTUDIO

    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    env["PYTHONPATH"] = str(site)
    proc = subprocess.run(
        [GRASPSTUDIO, "record", str(bundled("bar")), "--candidates", str(candidates_file), "--candidate", "0"],
        capture_output=True,
        check=False,
        text=True,
        cwd=tmp_path,
        env=env,
        timeout=120,
    )
    assert_one_line_error(proc, "libegl1 libegl-mesa0 libgl1-mesa-dri", "libosmesa6")
    assert not (tmp_path / "recordings").exists()
    # Commands that do not render still work.
    out = tmp_path / "run"
    proc = subprocess.run(
        [GRASPSTUDIO, "validate", str(bundled("bar")), "--candidates", str(candidates_file), "--out", str(out)],
        capture_output=True,
        check=False,
        text=True,
        cwd=tmp_path,
        env=env,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr


def test_record_falls_back_to_osmesa_when_egl_cannot_render(tmp_path, candidates_file):
    from graspstudio.core.render.backend import libraries_present

    if not libraries_present("osmesa"):
        pytest.skip("libosmesa6 is not installed (make test installs it)")
    import os
    import subprocess

    from cli_helpers import GRASPSTUDIO

    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    env["MUJOCO_EGL_DEVICE_ID"] = "99"  # no such EGL device: EGL fails to create a context
    out = tmp_path / "osmesa.mp4"
    proc = subprocess.run(
        [
            GRASPSTUDIO,
            "record",
            str(bundled("bar")),
            "--candidates",
            str(candidates_file),
            "--candidate",
            "1",
            "--size",
            "160x120",
            "--out",
            str(out),
        ],
        capture_output=True,
        check=False,
        text=True,
        cwd=tmp_path,
        env=env,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert "MUJOCO_GL=osmesa" in proc.stdout and out.exists()


def test_help_explains_every_option():
    import argparse

    from graspstudio.core.cli import build_parser

    proc = graspstudio("record", "--help")
    assert proc.returncode == 0
    (commands,) = [a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    record = commands.choices["record"]
    options = [o for action in record._actions if action.help != argparse.SUPPRESS for o in action.option_strings]
    assert {"--candidate", "--candidates", "--gripper", "--size", "--contacts", "--side-view", "--out"} <= set(options)
    for option in options:  # every option the command has is in its help, with a line of its own
        assert option in proc.stdout
    assert all(action.help for action in record._actions if action.option_strings)
    proc = graspstudio("validate", "--help")
    assert "--record" in proc.stdout and "--record-dir" in proc.stdout


def test_an_mp4_that_does_not_play_back_whole_is_removed_with_one_line(tmp_path):
    """What a full disk or a killed encoder leaves: no frame, or fewer frames than were written."""
    import numpy as np

    from graspstudio.core.cli.record import check_video
    from graspstudio.core.errors import InputError

    video = tmp_path / "c.mp4"
    imageio.mimwrite(video, [np.full((32, 32, 3), 40 * i, dtype=np.uint8) for i in range(3)], fps=10)
    check_video(video, frames=3)  # whole: kept
    with pytest.raises(InputError, match="3 of its 5 frames"):
        check_video(video, frames=5)
    assert not video.exists()
    video.write_bytes(b"\x00" * 1000)
    with pytest.raises(InputError, match="no frame"):
        check_video(video, frames=3)
    assert not video.exists()
