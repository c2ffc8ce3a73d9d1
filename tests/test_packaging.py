"""The wheel as a user gets it: built, installed into a fresh venv, run from outside the checkout.

The wheel itself is installed with `--no-deps`; its dependencies come from the test environment's
site-packages through a `.pth` file, so the test needs no network and checks exactly what the wheel
ships (package data, entry points, the one top-level import name).
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import sysconfig
import time
import urllib.request
import venv
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(REPO)],
        check=True,
        capture_output=True,
        text=True,
    )
    (path,) = out.glob("graspstudio-*.whl")
    return path


@pytest.fixture(scope="module")
def installed(wheel: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh venv holding the wheel; returns its bin folder."""
    root = tmp_path_factory.mktemp("venv")
    venv.create(root, with_pip=False)
    site = next((root / "lib").glob("python*/site-packages"))
    (site / "_test_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    python = root / "bin" / "python"
    subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "-q", str(wheel)],
        check=True,
        capture_output=True,
        text=True,
    )
    return root / "bin"


def test_wheel_installs_only_the_graspstudio_name_with_its_data(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    top = {n.split("/")[0] for n in names}
    assert top == {"graspstudio", next(t for t in top if t.endswith(".dist-info"))}
    assert "graspstudio/assets/objects/bar.stl" in names
    assert "graspstudio/core/formats/schemas/grasps.xsd" in names
    assert "graspstudio/core/py.typed" in names and "graspstudio/studio/py.typed" in names
    assert not any(n.startswith("graspstudio/__init__") for n in names)  # a namespace: no other package is shadowed


def test_installed_wheel_runs_the_bundled_default_outside_the_checkout(installed, tmp_path):
    env = {**os.environ, "PYTHONPATH": ""}
    run = subprocess.run(
        [str(installed / "graspstudio"), "run", "--num", "20", "--workers", "1", "--out", "run"],
        check=False,
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "run" / "grasps.xml").stat().st_size > 0
    located = subprocess.run(
        [
            str(installed / "python"),
            "-c",
            "import graspstudio.core, graspstudio.assets as a; print(graspstudio.core.__file__, a.object_path())",
        ],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert str(REPO) not in located and "site-packages" in located


def test_installed_wheel_serves_the_studio(installed, tmp_path):
    port = _free_port()
    env = {**os.environ, "PYTHONPATH": ""}
    studio = subprocess.Popen(
        [str(installed / "graspstudio"), "studio", "--port", str(port)],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        page = b""
        for _ in range(240):  # generous: a loaded CI machine starts it slowly; no time is asserted
            if studio.poll() is not None:
                break
            try:
                page = urllib.request.urlopen(f"http://127.0.0.1:{port}", timeout=5).read()
                break
            except OSError:
                time.sleep(0.5)
        assert studio.poll() is None, studio.stdout.read() if studio.stdout else ""
        assert b"<html" in page.lower() or b"<!doctype html" in page.lower()
    finally:
        studio.terminate()
        studio.wait(timeout=30)
