"""Who may drive the studio: websocket handshakes from another site's page, or without the token, are refused;
uploads are limited as they arrive (declared size, part size, the bytes so far, one per tab), before viser
keeps their bytes. What a connected client's messages may change is studio/messages.py's.

viser 1.1.1 has no public hook on the websocket handshake (its `process_request` is a closure inside
`WebsockServer._background_worker`, and `on_client_connect` runs only after the connection is open,
when frames the page already sent would still be handled). So this module wraps the one public
function viser calls, `websockets.asyncio.server.serve`, adding a `process_request` in front of
viser's own. The wrapper acts only on ports a studio has registered (`guard_port`); every other
server in the process is left as it was. A refused handshake gets HTTP 403 and never reaches viser.

The rules for a registered port:
- without a token, the Host header must name the studio (127.0.0.1, localhost, ::1, or the --host it
  was started with): a DNS-rebinding page at evil.example:8080 resolved to 127.0.0.1 is refused;
- a browser's Origin header must be this very server (scheme://Host): a page on another site that
  opens ws://127.0.0.1:8080 is refused (clients without an Origin, such as scripts, are not pages);
- with a token (--host not local), the websocket path must be /<token> and pages are served under
  /<token>/ (viser's client derives the websocket URL from the page URL without its query string).
"""

from __future__ import annotations

import dataclasses
import http
import threading
from dataclasses import dataclass
from typing import Callable
from urllib.parse import urlsplit

import viser
import websockets.asyncio.server as _ws_server
from viser import _messages

LOCAL_NAMES = ("127.0.0.1", "localhost", "::1")


@dataclass(frozen=True)
class Policy:
    """Who may open a websocket to one studio port."""

    hosts: frozenset[str] | None
    """Host names the Host header may carry (None: any, when a token guards a non-local studio)."""
    token: str | None = None

    def refusal(self, path: str, headers) -> str | None:
        """Why a websocket handshake is refused, or None."""
        hosts, origins = headers.get_all("Host"), headers.get_all("Origin")
        if len(hosts) != 1 or len(origins) > 1:
            return "one Host and at most one Origin header are allowed"
        host_header = hosts[0]
        host = urlsplit(f"//{host_header}").hostname or ""
        if self.hosts is not None and host not in self.hosts:
            return f"host {host_header!r} is not this studio"
        origin = origins[0] if origins else None
        if origin is not None:
            parts = urlsplit(origin)
            if parts.scheme not in ("http", "https") or parts.netloc.lower() != host_header.lower():
                return f"origin {origin!r} is not this studio"
        if self.token is not None and path.split("?", 1)[0].rstrip("/") != f"/{self.token}":
            return "missing or wrong token"
        return None


_POLICIES: dict[int, Policy] = {}
_LOCK = threading.Lock()
_ORIGINAL_SERVE = _ws_server.serve


def guard_port(port: int, *, host: str, token: str | None) -> None:
    """Apply the studio's rules to the websocket server on `port` (install the wrapper once)."""
    # A token-guarded studio is reached by whatever name or address the network gives it.
    hosts = None if token is not None else frozenset((*LOCAL_NAMES, host.strip("[]")))
    with _LOCK:
        _POLICIES[port] = Policy(hosts=hosts, token=token)
        if _ws_server.serve is _ORIGINAL_SERVE:
            _ws_server.serve = _guarded_serve


def release_port(port: int) -> None:
    """Forget a stopped studio's rules."""
    with _LOCK:
        _POLICIES.pop(port, None)


def _guarded_serve(handler, *args, **kwargs):
    """`websockets.asyncio.server.serve` with the studio's check before the caller's process_request."""
    inner = kwargs.get("process_request")

    def process_request(connection, request):
        policy = _POLICIES.get(connection.local_address[1])
        if policy is not None:
            is_websocket = request.headers.get("Upgrade", "").lower() == "websocket"
            if is_websocket:
                reason = policy.refusal(request.path, request.headers)
                if reason is not None:
                    return connection.respond(http.HTTPStatus.FORBIDDEN, f"graspstudio: refused: {reason}\n")
            elif policy.token is not None:
                prefix = f"/{policy.token}"
                if request.path == prefix or request.path.startswith(prefix + "/"):
                    request = dataclasses.replace(request, path=request.path[len(prefix) :] or "/")
                elif request.path in ("/", "/index.html"):
                    return connection.respond(http.HTTPStatus.FORBIDDEN, "graspstudio: open the URL with the token\n")
        return inner(connection, request) if inner is not None else None

    kwargs["process_request"] = process_request
    return _ORIGINAL_SERVE(handler, *args, **kwargs)


MAX_PART_BYTES = 1 << 20
"""The largest part of an upload (viser's browser client sends 512 KiB parts)."""
MAX_UPLOADS_AT_ONCE = 4
"""Uploads in flight over all tabs, each at most the limit (one per tab)."""


def limit_uploads(server, *, max_bytes: Callable[[], int], refused: Callable[[int, str, int], None]) -> None:
    """Limit uploads as they arrive, before viser keeps any of their bytes.

    A start is refused when its declared size is over `max_bytes()`, when its part count cannot make that size
    (at least a byte, at most MAX_PART_BYTES each), when the tab already has an upload in flight, when
    MAX_UPLOADS_AT_ONCE are in flight, or when it names no upload button. A part is dropped when it belongs to
    another tab's upload or names another control, and the whole upload is dropped (its buffer freed) when a
    part is larger than MAX_PART_BYTES or the parts so far exceed the declared size: viser itself compares the
    sizes only once every part has arrived, and keeps them all until then.

    viser buffers an upload's parts only for transfers its start handler registered, so both handlers are
    wrapped (viser's own `_handle_file_transfer_part` ignores unknown transfers).
    `refused(client_id, filename, size_bytes)` is told, to say so to that tab."""
    interface = server._websock_server  # viser's handler registry (register_handler is its public method)
    gui = server.gui
    states = gui._current_file_upload_states
    original_start, original_part = gui._handle_file_transfer_start, gui._handle_file_transfer_part
    owners: dict[str, tuple[int, str]] = {}
    """transfer -> (client, upload button) of every upload this guard let start."""

    def in_flight(client_id: int | None = None) -> list[str]:
        for transfer in [t for t in owners if t not in states]:  # finished or dropped
            del owners[transfer]
        return [t for t, (owner, _) in owners.items() if client_id is None or owner == client_id]

    def start(client_id, message: _messages.FileTransferStartUpload) -> None:
        size, parts = message.size_bytes, message.part_count
        handle = gui._gui_input_handle_from_uuid.get(message.source_component_uuid)
        if not isinstance(handle, viser.GuiUploadButtonHandle):
            return  # an upload into a control that takes none
        if (
            size > max_bytes()
            or (size == 0) != (parts == 0)
            or parts > size
            or parts * MAX_PART_BYTES < size
            or in_flight(client_id)
            or len(in_flight()) >= MAX_UPLOADS_AT_ONCE
        ):
            refused(client_id, message.filename, size)
            return
        original_start(client_id, message)
        if message.transfer_uuid in states:
            owners[message.transfer_uuid] = (client_id, message.source_component_uuid)

    def part(client_id, message: _messages.FileTransferPart) -> None:
        state = states.get(message.transfer_uuid)
        if state is None:
            return
        if owners.get(message.transfer_uuid) != (client_id, message.source_component_uuid):
            return  # another tab's upload, or another control
        content = message.content
        if len(content) > MAX_PART_BYTES or state["transferred_bytes"] + len(content) > state["total_bytes"]:
            states.pop(message.transfer_uuid, None)  # every part kept so far goes with it
            refused(client_id, state["filename"], state["total_bytes"])
            return
        original_part(client_id, message)

    interface.unregister_handler(_messages.FileTransferStartUpload, original_start)
    interface.register_handler(_messages.FileTransferStartUpload, start)
    interface.unregister_handler(_messages.FileTransferPart, original_part)
    interface.register_handler(_messages.FileTransferPart, part)
