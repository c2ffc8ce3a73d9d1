"""Where the studio serves by default: host, port, upload limit and the hosts that count as this machine.

A module of its own, without viser: every `graspstudio` command imports the studio's command (cli.py), which
must not pay for importing viser, and the studio itself (app.py) reads the same values.
"""

from __future__ import annotations

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8080
DEFAULT_MAX_UPLOAD_BYTES = 50 * 1024 * 1024
LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")
"""Hosts that serve this machine only (anything else is a network address, and the studio says so)."""
