"""Run the real `graspstudio` console script as a user would."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

GRASPSTUDIO = str(Path(sys.executable).with_name("graspstudio"))


def graspstudio(*args: str, cwd: Path | None = None, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run `graspstudio ARGS...` and capture its output."""
    return subprocess.run(
        [GRASPSTUDIO, *map(str, args)], check=False, capture_output=True, text=True, cwd=cwd, timeout=timeout
    )


def assert_one_line_error(proc: subprocess.CompletedProcess, *fragments: str) -> None:
    """Exit code 2, one line on stderr naming the fragments, no traceback."""
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
