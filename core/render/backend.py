"""The offscreen rendering backend (docs/design.md §12): choose `MUJOCO_GL` before mujoco is imported.

MuJoCo reads `MUJOCO_GL` once, when `mujoco` is imported, so the choice is made here, in the one
function `select_gl_backend`, which imports nothing heavy (no mujoco, no OpenGL):

- a `MUJOCO_GL` the user set is respected as it is;
- otherwise `egl` (Mesa's software EGL on a CPU machine), else `osmesa`, whichever has its libraries
  installed (a cheap `dlopen` check); with `probe=True` each candidate is first tried for real in a
  short subprocess (about 0.3 s), so that an EGL without a working driver falls back to OSMesa. The CLI
  probes only for commands that render (`command_renders`);
- when neither works, `MUJOCO_GL` is left unset (mujoco still imports and simulates) and
  `rendering_problem()` says, in one line, which Debian packages to install.

`core/__init__.py` calls `select_gl_backend()` (no probe), so every process that imports `core` before
`mujoco` (the CLI, worker processes, tests, the studio) renders with the same backend.
"""

from __future__ import annotations

import ctypes
import os
import subprocess
import sys
from typing import Sequence

from graspstudio.core.errors import GraspStudioError, one_line

BACKENDS = ("egl", "osmesa")
DEBIAN_PACKAGES = {"egl": ("libegl1", "libegl-mesa0", "libgl1-mesa-dri"), "osmesa": ("libosmesa6",)}
# Shared libraries each backend loads (any one of each group must be present).
_LIBRARIES = {
    "egl": (("libEGL.so.1", "libEGL.so"), ("libOpenGL.so.0", "libGL.so.1", "libOpenGL.so", "libGL.so")),
    "osmesa": (("libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so"),),
}
RENDERING_COMMANDS = ("record", "studio")
"""Commands that render offscreen (plus any command given `--record`)."""


class RenderError(GraspStudioError):
    """Offscreen rendering or video writing is not possible here (the message says what to install)."""


_PROBE_CODE = """
import mujoco
model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='0.1'/></worldbody></mujoco>")
renderer = mujoco.Renderer(model, 16, 16)
renderer.update_scene(mujoco.MjData(model))
assert renderer.render().shape == (16, 16, 3)
renderer.close()
"""

# What this process decided: the backend it set itself (None when the user chose, or none works),
# whether the decision was probed, and the one-line problem when no backend works.
_auto_backend: str | None = None
_probed = False
_problem: str | None = None
_probe_cache: dict[str, str | None] = {}
_user_choice_unusable = False


def install_hint() -> str:
    """Which Debian packages make offscreen rendering work."""
    return (
        f"install the Debian packages {' '.join(DEBIAN_PACKAGES['egl'])} (EGL) "
        f"or {' '.join(DEBIAN_PACKAGES['osmesa'])} (OSMesa), e.g. `sudo apt-get install {' '.join(DEBIAN_PACKAGES['egl'])}`"
    )


def libraries_present(backend: str) -> bool:
    """Whether the shared libraries `backend` needs can be loaded (a cheap dlopen, no GL context)."""
    for group in _LIBRARIES[backend]:
        for name in group:
            try:
                ctypes.CDLL(name)
                break
            except OSError:
                continue
        else:
            return False
    return True


def probe_backend(backend: str, *, timeout_s: float = 60.0) -> str | None:
    """Render one tiny frame with `MUJOCO_GL=backend` in a subprocess: None if it works, else why not."""
    if backend in _probe_cache:
        return _probe_cache[backend]
    env = dict(os.environ, MUJOCO_GL=backend)
    if env.get("PYOPENGL_PLATFORM", backend) != backend:
        env.pop("PYOPENGL_PLATFORM")
    try:
        proc = subprocess.run(
            [sys.executable, "-c", _PROBE_CODE], env=env, capture_output=True, check=False, text=True, timeout=timeout_s
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        reason: str | None = f"{type(exc).__name__}: {exc}"
    else:
        lines = [line.strip() for line in proc.stderr.splitlines() if line.strip()]
        reason = None if proc.returncode == 0 else (lines[-1] if lines else f"exit code {proc.returncode}")
    _probe_cache[backend] = reason
    return reason


def command_renders(argv: Sequence[str]) -> bool:
    """Whether a command line will render (a rendering command, or `--record`)."""
    args = list(argv)
    if args and args[0] in RENDERING_COMMANDS:
        return True
    if args[:2] == ["grippers", "check"]:  # its report has a rendered picture of the gripper
        return True
    return any(a == "--record" or a.startswith("--record=") for a in args)


def select_gl_backend(*, probe: bool = False) -> str | None:
    """Set `MUJOCO_GL` for this process (and its children) before mujoco is imported; return the backend.

    A user's own `MUJOCO_GL` is kept. Otherwise the first of egl, osmesa whose libraries load (and,
    with `probe`, which renders in a subprocess) is chosen. Once mujoco is imported nothing changes.
    """
    global _auto_backend, _probed, _problem, _user_choice_unusable
    current = os.environ.get("MUJOCO_GL", "").strip().lower() or None
    if "mujoco" in sys.modules or _user_choice_unusable:
        return current
    if current is not None and current != _auto_backend:
        if current in BACKENDS and not libraries_present(current):
            # mujoco's import would fail outright; keep it importable and say what is missing.
            os.environ.pop("MUJOCO_GL")
            _user_choice_unusable = True
            packages = " ".join(DEBIAN_PACKAGES[current])
            _problem = (
                f"MUJOCO_GL={current}, but its libraries are not installed: install the Debian packages {packages}"
            )
            return None
        return current  # the user's choice (or a parent process's)
    if current is not None and (_probed or not probe):
        return current  # already decided here, at least as carefully as asked
    platform = os.environ.get("PYOPENGL_PLATFORM", "").strip().lower()
    candidates = [platform] if platform in BACKENDS else list(BACKENDS)
    reasons: list[str] = []
    chosen = None
    for backend in candidates:
        if not libraries_present(backend):
            reasons.append(f"{backend}: libraries not found")
            continue
        if probe:
            reason = probe_backend(backend)
            if reason is not None:
                reasons.append(f"{backend}: {reason}")
                continue
        chosen = backend
        break
    _probed = _probed or probe
    if chosen is None:
        if _auto_backend is not None:
            os.environ.pop("MUJOCO_GL", None)
        _auto_backend = None
        _problem = f"offscreen rendering is not available ({'; '.join(reasons)}): {install_hint()}"
        return None
    os.environ["MUJOCO_GL"] = chosen
    _auto_backend = chosen
    _problem = None
    return chosen


def rendering_problem() -> str | None:
    """One line saying why this process cannot render, or None when a backend was found or chosen."""
    return _problem


def renderer_failure_message(exc: BaseException) -> str:
    """One line for a renderer that could not be created: the backend, MuJoCo's reason, what to install."""
    if _problem is not None:
        return _problem
    backend = os.environ.get("MUJOCO_GL") or "default (glfw, needs a display)"
    return f"cannot render offscreen with MUJOCO_GL={backend} ({one_line(exc)}): {install_hint()}"


def require_rendering() -> None:
    """Raise RenderError (one line: what to install) when this process has found no working backend."""
    if _problem is not None:
        raise RenderError(_problem)
