"""Frame pacing: a played trial's next frame goes out only when every open tab has drawn the last one.

A tab on a loaded machine (software WebGL on two busy cores) draws a few frames a second; if the server
streams 50 frames a second regardless, every batch is decoded, parked and applied, the page's main
thread falls behind, and a seek shows up seconds later. viser 1.1.1 has no frame acknowledgement, but
its client answers a localStorage read (`LocalStorageGetItemRequestMessage`) from the message drain at
the start of its render loop: a read queued in the same atomic batch as a frame is answered when the
page applies that frame, in the frame that draws it. That answer is the backpressure.

`FramePacer.submit(draw)` draws at once when no frame is in flight (and with no tab connected, always);
otherwise it keeps `draw` as the next frame, replacing any older one (the latest wins), and draws it
when the last tab has answered, or after `timeout_s` (a tab that stopped answering must not stall the
others). The reads alternate between two request ids, so the server's replay buffer keeps two of them
at most and a late answer to an older frame is not taken for the one in flight.
"""

from __future__ import annotations

import threading
import time
from typing import Callable

import viser
from viser import _messages

FRAME_KEY = "graspstudio-frame"
"""The localStorage key prefix the frame reads ask for (the key says which frame: `<prefix>-<label>`)."""
DEFAULT_TIMEOUT_S = 1.0


class FramePacer:
    """Sends frames no faster than the slowest open tab draws them (see the module docstring)."""

    def __init__(self, server: viser.ViserServer, *, timeout_s: float = DEFAULT_TIMEOUT_S) -> None:
        self.server = server
        self.timeout_s = float(timeout_s)
        self._lock = threading.Condition(threading.Lock())
        self._draw_lock = threading.Lock()
        self._waiting: set[int] = set()
        """Tabs that have not yet drawn the frame in flight."""
        self._sent_at = 0.0
        self._parity = 0
        self._pending: tuple[Callable[[], None], str] | None = None
        self._closed = False
        self.frames_sent = 0
        """Frames drawn (sent)."""
        self.frames_replaced = 0
        """Frames never sent: a newer one came while they waited."""
        self.acknowledged = 0
        """Answers received (one per tab and frame)."""
        # viser's handler registry: the one way to hear a tab's answer (its public get_item blocks per call).
        self._interface = server._websock_server
        self._interface.register_handler(_messages.LocalStorageGetItemResponseMessage, self._on_answer)
        self._thread = threading.Thread(target=self._run, name="studio-frame-pacer", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ state

    def _in_flight_locked(self) -> bool:
        if not self._waiting:
            return False
        self._waiting &= set(self.server.get_clients())  # a closed tab answers nothing
        return bool(self._waiting) and time.monotonic() - self._sent_at < self.timeout_s

    @property
    def in_flight(self) -> bool:
        """Whether a frame is out that some tab has not drawn yet."""
        with self._lock:
            return self._in_flight_locked()

    # ------------------------------------------------------------------ frames

    def submit(self, draw: Callable[[], None], *, label: str = "") -> bool:
        """Draw now (True) or, while a frame is in flight, keep `draw` as the next frame (False)."""
        with self._lock:
            if self._closed:
                return False
            if self._in_flight_locked():
                if self._pending is not None:
                    self.frames_replaced += 1
                self._pending = (draw, label)
                return False
            parity = self._mark_sent_locked()
        self._send(draw, label, parity)
        return True

    def flush(self) -> None:
        """Drop the frame that waits (a new trial, or none, replaces what it would show)."""
        with self._lock:
            self._pending = None

    def close(self) -> None:
        """Stop the pacer's thread and stop listening."""
        with self._lock:
            self._closed = True
            self._pending = None
            self._lock.notify_all()
        try:
            self._interface.unregister_handler(_messages.LocalStorageGetItemResponseMessage, self._on_answer)
        except (AssertionError, ValueError):
            pass

    def _mark_sent_locked(self) -> int:
        self._waiting = set(self.server.get_clients())
        self._sent_at = time.monotonic()
        self._parity ^= 1
        return self._parity

    def _send(self, draw: Callable[[], None], label: str, parity: int) -> None:
        with self._draw_lock, self.server.atomic():
            draw()
            self.frames_sent += 1
            if self.server.get_clients():
                self._interface.queue_message(
                    _messages.LocalStorageGetItemRequestMessage(
                        key=f"{FRAME_KEY}-{label or self.frames_sent}", request_uuid=f"{FRAME_KEY}-{parity}"
                    )
                )

    def _on_answer(self, client_id: int, message: _messages.LocalStorageGetItemResponseMessage) -> None:
        """A tab drew a frame (viser's event loop calls this: only bookkeeping here)."""
        if not message.request_uuid.startswith(FRAME_KEY):
            return
        with self._lock:
            if message.request_uuid != f"{FRAME_KEY}-{self._parity}":
                return  # a late answer to an older frame
            self.acknowledged += 1
            self._waiting.discard(client_id)
            if not self._waiting and self._pending is not None:
                self._lock.notify_all()

    def _run(self) -> None:
        while True:
            with self._lock:
                while not self._closed and (self._pending is None or self._in_flight_locked()):
                    wait = (
                        None
                        if self._pending is None
                        else max(0.005, self.timeout_s - (time.monotonic() - self._sent_at))
                    )
                    self._lock.wait(timeout=wait)
                if self._closed:
                    return
                assert self._pending is not None
                (draw, label), self._pending = self._pending, None
                parity = self._mark_sent_locked()
            try:
                self._send(draw, label, parity)
            except Exception:  # a frame that fails to draw must not end pacing for the rest
                pass
