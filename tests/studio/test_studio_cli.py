"""`graspstudio studio`: registered through the entry-point group, prints the URL, serves, stops cleanly."""

from __future__ import annotations

import pytest

pytest.importorskip("viser", reason="the studio extra (viser) is not installed")

import signal
import subprocess
import sys
import time
import urllib.request

from cli_helpers import GRASPSTUDIO, assert_one_line_error, graspstudio
from helpers import bundled
from studio_fixtures import free_port, small_candidates, wait_for

# A whole studio process starts and stops (seconds quiet, minutes beside a full suite on a loaded machine): the
# ini's limit, not the fast tier's.
STUDIO_PROCESS_TIMEOUT = pytest.mark.timeout(600)


def _start(*args: str, cwd) -> subprocess.Popen:
    return subprocess.Popen(
        [GRASPSTUDIO, "studio", *args], cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def _read_url(proc: subprocess.Popen, timeout: float = 300.0) -> str:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        if line.startswith("open http"):
            return line.split()[1]
    proc.kill()
    raise AssertionError(f"no URL printed; stderr: {proc.stderr.read()}")


def test_help_lists_the_studio():
    proc = graspstudio("--help")
    assert proc.returncode == 0 and "studio" in proc.stdout
    proc = graspstudio("studio", "--help")
    words = " ".join(proc.stdout.split())  # argparse wraps the help to the terminal's width
    assert proc.returncode == 0 and "--host" in words and "behind a token printed in its URL" in words


@STUDIO_PROCESS_TIMEOUT
def test_serves_on_localhost_and_stops_on_ctrl_c(tmp_path):
    port = free_port()
    proc = _start(
        str(bundled("bar")), "--port", str(port), "--out", str(tmp_path / "out"), "--workers", "1", cwd=tmp_path
    )
    try:
        url = _read_url(proc)
        assert url == f"http://127.0.0.1:{port}"
        assert b"<html" in urllib.request.urlopen(url, timeout=10).read().lower()
    finally:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=240)  # a hang guard: shutting down is slow on a loaded machine
    assert proc.returncode == 0, err
    assert "Traceback" not in err and "warning" not in err


@STUDIO_PROCESS_TIMEOUT
def test_another_host_warns_about_no_authentication(tmp_path):
    proc = _start(
        str(bundled("bar")), "--host", "0.0.0.0", "--port", str(free_port()), "--out", str(tmp_path), cwd=tmp_path
    )
    try:
        url = _read_url(proc)
        assert url.startswith("http://localhost:")
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=240)
    assert "no authentication" in err


@STUDIO_PROCESS_TIMEOUT
@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGTERM], ids=["sigint", "sigterm"])
def test_a_studio_started_with_sigint_ignored_still_stops_cleanly_on_sigint_and_sigterm(tmp_path, stop):
    # A background job of a script, or a test runner's worker, hands its children SIGINT ignored.
    ignoring = (
        "import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_IGN); os.execv(sys.argv[1], sys.argv[1:])"
    )
    args = [GRASPSTUDIO, "studio", str(bundled("bar")), "--port", str(free_port()), "--out", str(tmp_path / "out")]
    proc = subprocess.Popen(
        [sys.executable, "-c", ignoring, *args], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        _read_url(proc)
    finally:
        proc.send_signal(stop)
        _, err = proc.communicate(timeout=240)  # a hang guard
    assert proc.returncode == 0, err
    assert "Traceback" not in err and "did not stop" not in err


def test_a_stop_that_hangs_is_cut_short_with_the_threads_stacks_and_status_1():
    script = (
        "import time\n"
        "from graspstudio.studio.cli import _stop_within\n"
        "class Stuck:\n"
        "    def stop(self):\n"
        "        time.sleep(600)\n"
        "_stop_within(Stuck(), 0.5)\n"
        "print('not reached')\n"
    )
    proc = subprocess.run(  # a hang guard: the stuck thread is never awaited
        [sys.executable, "-c", script], check=False, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 1 and "not reached" not in proc.stdout
    assert "most recent call first" in proc.stderr and "in stop" in proc.stderr  # where it was stuck
    assert proc.stderr.strip().splitlines()[-1] == (
        "graspstudio: error: the studio did not stop within 0.5 s (its threads above)"
    )


def test_bad_arguments_are_one_line_errors(tmp_path):
    assert_one_line_error(graspstudio("studio", str(tmp_path / "missing.stl"), cwd=tmp_path), "missing.stl")
    assert_one_line_error(graspstudio("studio", str(tmp_path), cwd=tmp_path), "not a run folder")
    assert_one_line_error(graspstudio("studio", "--port", "0", cwd=tmp_path), "--port")


def _run_folder(tmp_path):
    """A run folder on the bundled bar with the small candidate set (not validated yet)."""
    from graspstudio.studio.session import Session

    session = Session.for_object(bundled("bar"), gripper="parallel_jaw", out_root=tmp_path / "out")
    session.save_candidates(small_candidates()[:2])
    session.folder.write_info(session.spec, session.prepared)  # its run.json, as a run writes it
    return session.folder.path


def test_share_writes_a_candidates_page_that_opens_from_file_and_draws(tmp_path, browser):
    import io

    import imageio.v3 as iio

    run = _run_folder(tmp_path)
    proc = graspstudio("share", str(run), "--candidate", "1", "--out", str(tmp_path / "page"), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    page_dir = tmp_path / "page"
    assert {"index.html", "trial.html", "verdict.txt", "trial.json", "timeline.npz"} <= {
        p.name for p in page_dir.iterdir()
    }
    # Candidate 1 is the bar's end in the pads: bad on pad engagement, as the batch labels it.
    assert (page_dir / "verdict.txt").read_text(encoding="utf-8").startswith("bad: contact too close to the pad edge")
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    try:
        page.goto((page_dir / "trial.html").as_uri())
        page.locator("canvas").first.wait_for(timeout=60_000)

        def coloured() -> float:
            pixels = iio.imread(io.BytesIO(page.screenshot(timeout=120_000))).astype(float)[:740, 320:, :3]
            return float((pixels.max(axis=-1) - pixels.min(axis=-1) > 40).mean())

        wait_for(lambda: coloured() > 5e-4, timeout=90, interval=2.0)  # the part and the fingers, drawn
    finally:
        page.close()


def test_share_bad_arguments_are_one_line_errors_and_write_nothing(tmp_path):
    run = _run_folder(tmp_path)
    out = tmp_path / "page"
    assert_one_line_error(graspstudio("share", str(run), "--candidate", "99", "--out", str(out)), "no candidate")
    assert_one_line_error(graspstudio("share", str(tmp_path), "--candidate", "0", "--out", str(out)), "not a run")
    assert not out.exists()
