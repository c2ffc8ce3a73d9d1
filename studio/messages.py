"""Every message a studio client sends is checked before viser applies it: its fields against their declared
types, a control's new value against that control's type and bounds, a gizmo's pose against sane numbers.

viser 1.1.1 applies a client's `GuiUpdateMessage` as it comes (`GuiApi._handle_gui_updates` sets every
property the message names, then broadcasts it to every other tab), and clamps a number field only when the
value is read: one client could store 10³⁰⁰ in an integer field (from then on no tab could be sent the state:
each is dropped with code 1011), enable a disabled button, or name `update_cb` and empty a button's callbacks
for every tab. The browser client only ever sends `{"value": v}` for an input, so that is all that is let
through, and only a value the control itself could hold. viser dispatches every incoming message through one
method of its websocket server (`WebsockMessageHandler._handle_incoming_message`, and the same method of each
client's connection for client-scoped handles): `guard_messages` puts the check in front of both. A refused
message is dropped (the studio keeps serving every tab) and the sender's control is set back to the value the
server holds. Uploads (file-transfer messages) are limited by studio/guard.py's `limit_uploads`.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
import types
import typing
from typing import Any, Callable

import viser
from viser import _messages

from graspstudio.core.formats.candidates import MAX_CANDIDATE_DISTANCE_M

logger = logging.getLogger(__name__)

MAX_NUMBER = 1e15
"""The largest magnitude any number from a client may have (a camera's far plane is a few kilometres)."""
MAX_TEXT_CHARS = 100_000
"""The longest text a client may send (a file name, a filter, a note)."""
_EDITABLE = (viser.GuiInputHandle, viser.GuiButtonHandle, viser.GuiButtonGroupHandle, viser.GuiDropdownHandle)
"""The inputs a client sets by an update; the others (an upload button, whose file arrives as a transfer, a
progress bar) only the server sets."""


@dataclasses.dataclass
class MessageGuard:
    """The check in front of a viser server's message dispatch (see the module docstring)."""

    server: viser.ViserServer
    refused: list[tuple[str, str]] = dataclasses.field(default_factory=list)
    """(message type, why) of every message refused so far, newest last (at most 100 kept)."""

    def problem(self, client_id: int, message: _messages.Message) -> str | None:
        """Why `message` from client `client_id` must not be applied, or None."""
        problem = _fields_problem(message)
        if problem is None and isinstance(message, _messages.GuiUpdateMessage):
            problem = self._update_problem(client_id, message)
        if problem is None and isinstance(message, _messages.TransformControlsUpdateMessage):
            problem = pose_problem(message.wxyz, message.position)
        return problem

    def install(self) -> MessageGuard:
        """Put the check in front of the server's dispatch and every client connection's."""
        interface = self.server._websock_server  # viser's websocket server: one dispatch for every message
        interface._handle_incoming_message = self._checked(interface._handle_incoming_message, report=True)
        interface.on_client_connect(self._guard_connection)
        return self

    def _guard_connection(self, connection: Any) -> None:
        # Client-scoped handles are served by the connection's own dispatch, run for the same message.
        connection._handle_incoming_message = self._checked(connection._handle_incoming_message, report=False)

    def _checked(self, dispatch: Callable[..., Any], *, report: bool) -> Callable[..., Any]:
        async def checked(client_id: int, message: _messages.Message) -> None:
            problem = self.problem(client_id, message)
            if problem is None:
                await dispatch(client_id, message)
            elif report:
                self._refuse(client_id, message, problem)

        return checked

    def _refuse(self, client_id: int, message: _messages.Message, problem: str) -> None:
        logger.info("refused a %s from client %s: %s", type(message).__name__, client_id, problem)
        self.refused.append((type(message).__name__, problem))
        del self.refused[:-100]
        if isinstance(message, _messages.GuiUpdateMessage):
            self._resync(client_id, message.uuid)

    def _handle(self, client_id: int, uuid: Any) -> Any:
        """The input `uuid` names: a server-level one, else one of this client's own."""
        if not isinstance(uuid, str):
            return None
        handle = self.server.gui._gui_input_handle_from_uuid.get(uuid)
        if handle is None:
            client = self.server._connected_clients.get(client_id)
            if client is not None:
                handle = client.gui._gui_input_handle_from_uuid.get(uuid)
        return handle

    def _update_problem(self, client_id: int, message: _messages.GuiUpdateMessage) -> str | None:
        updates = message.updates
        if not isinstance(updates, dict) or set(updates) != {"value"}:
            names = ", ".join(map(str, updates)) if isinstance(updates, dict) else type(updates).__name__
            return f"an update may set only a control's value, not {names}"
        handle = self._handle(client_id, message.uuid)
        if handle is None:
            return None  # no such input: viser ignores it
        state = handle._impl
        if not isinstance(handle, _EDITABLE):
            return f"{type(handle).__name__} is not set by an update"
        if getattr(state.props, "disabled", False) or state.removed:
            return "the control is disabled"
        return value_problem(updates["value"], state)

    def _resync(self, client_id: int, uuid: str) -> None:
        """Set the sender's control back to the value the server holds (its tab shows what is stored)."""
        handle = self._handle(client_id, uuid)
        client = self.server._connected_clients.get(client_id)
        if handle is None or client is None or handle._impl.is_button or not isinstance(handle, _EDITABLE):
            return
        client._websock_connection.queue_message(_messages.GuiUpdateMessage(uuid, {"value": handle._impl.value}))


def guard_messages(server: viser.ViserServer) -> MessageGuard:
    """Check every message a client sends to `server` before viser applies it (see the module docstring)."""
    return MessageGuard(server).install()


# ------------------------------------------------------------------------------------------ values


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def number_problem(value: Any, *, low: Any = None, high: Any = None, integer: bool = False) -> str | None:
    """Why `value` is no number in [low, high] (an integer when `integer`), or None."""
    if not _is_number(value):
        return f"{type(value).__name__} is not a number"
    if not math.isfinite(value) or abs(value) > MAX_NUMBER:
        return f"{value!r} is not a finite number of sane size"
    if integer and float(value) != int(value):
        return f"{value!r} is not an integer"
    if low is not None and value < low:
        return f"{value!r} is below the control's minimum {low!r}"
    if high is not None and value > high:
        return f"{value!r} is above the control's maximum {high!r}"
    return None


def value_problem(value: Any, state: Any) -> str | None:
    """Why a client's `value` is not one the input (its viser handle state) can hold, or None."""
    current, props = state.value, state.props
    options = getattr(props, "options", None)
    if state.is_button:  # a button sends true; a button group, the label of the button pressed
        if options is not None:
            return None if isinstance(value, str) and value in options else "not one of the button group's buttons"
        return None if value is True else "a button press must send true"
    if options is not None:
        return None if isinstance(value, str) and value in options else "not one of the control's options"
    if isinstance(current, bool):
        return None if isinstance(value, bool) else f"{type(value).__name__} is not true or false"
    if isinstance(current, str):
        if not isinstance(value, str):
            return f"{type(value).__name__} is not text"
        return None if len(value) <= MAX_TEXT_CHARS else f"text of {len(value):,} characters"
    if _is_number(current):
        return number_problem(
            value, low=getattr(props, "min", None), high=getattr(props, "max", None), integer=isinstance(current, int)
        )
    if isinstance(current, tuple):
        return _tuple_problem(value, current, props)
    return f"a {type(current).__name__} control is not set by an update"


def _tuple_problem(value: Any, current: tuple, props: Any) -> str | None:
    if not isinstance(value, (list, tuple)) or len(value) != len(current):
        return f"not {len(current)} values"
    low, high = getattr(props, "min", None), getattr(props, "max", None)
    colour = isinstance(props, (_messages.GuiRgbProps, _messages.GuiRgbaProps))
    for index, item in enumerate(value):
        problem = number_problem(
            item,
            low=0 if colour else (low[index] if isinstance(low, tuple) else low),
            high=255 if colour else (high[index] if isinstance(high, tuple) else high),
            integer=bool(current) and isinstance(current[index], int),
        )
        if problem is not None:
            return f"value {index}: {problem}"
    return None


def pose_problem(wxyz: Any, position: Any) -> str | None:
    """Why a gizmo pose from a client is no pose of the object frame (a unit-ish quaternion, a position within
    MAX_CANDIDATE_DISTANCE_M), or None."""
    if not isinstance(wxyz, (list, tuple)) or len(wxyz) != 4 or any(number_problem(v) for v in wxyz):
        return "wxyz must be 4 finite numbers"
    if not isinstance(position, (list, tuple)) or len(position) != 3 or any(number_problem(v) for v in position):
        return "position must be 3 finite numbers"
    if not 0.5 <= math.sqrt(sum(v * v for v in wxyz)) <= 2.0:
        return "wxyz is not a rotation (its norm is far from 1)"
    if math.hypot(*position) > MAX_CANDIDATE_DISTANCE_M:
        return f"position is more than {MAX_CANDIDATE_DISTANCE_M:g} m away"
    return None


# ------------------------------------------------------------------------------------------ field types


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    try:
        return typing.get_type_hints(cls)
    except Exception:  # a hint viser's own code cannot resolve here: that field is not checked
        return {}


def _fields_problem(message: Any) -> str | None:
    """The first field of a message whose value is not of its declared type, or None."""
    if not dataclasses.is_dataclass(message):
        return None
    hints = _hints(type(message))
    for field in dataclasses.fields(message):
        hint = hints.get(field.name)
        if hint is not None:
            problem = type_problem(getattr(message, field.name, None), hint)
            if problem is not None:
                return f"{field.name}: {problem}"
    return None


def type_problem(value: Any, hint: Any, depth: int = 0) -> str | None:
    """Why `value` (as msgpack decoded it) does not fit the type `hint`, or None; numbers must be finite and of
    sane size, text of sane length. Hints it does not know are not checked."""
    if depth > 8:
        return "nested too deep"
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is Any or hint is object:
        return None
    if origin in (typing.Union, types.UnionType):
        problems = [type_problem(value, option, depth + 1) for option in args]
        return None if None in problems else next(p for p in problems if p)
    if hint is type(None):
        return None if value is None else "must be null"
    if origin is typing.Literal:
        return None if value in args else f"{_short(value)} is not one of {', '.join(map(repr, args))}"
    if hint is bool:
        return None if isinstance(value, bool) else "must be true or false"
    if hint is float:
        return number_problem(value)
    if hint is int:
        return number_problem(value, integer=True)
    if hint is str:
        if not isinstance(value, str):
            return "must be text"
        return None if len(value) <= MAX_TEXT_CHARS else f"text of {len(value):,} characters"
    if hint is bytes:
        return None if isinstance(value, bytes) else "must be bytes"
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            return "must be a list"
        element_hints = [args[0]] * len(value) if len(args) == 2 and args[1] is Ellipsis else list(args)
        if len(element_hints) != len(value):
            return f"must hold {len(element_hints)} values"
        for item, item_hint in zip(value, element_hints, strict=True):
            problem = type_problem(item, item_hint, depth + 1)
            if problem is not None:
                return problem
        return None
    if origin is dict:
        return None if isinstance(value, dict) and all(isinstance(k, str) for k in value) else "must be a mapping"
    return None


def _short(value: Any) -> str:
    text = repr(value) if not isinstance(value, (bytes, bytearray)) else f"{len(value)} bytes"
    return text if len(text) <= 40 else text[:37] + "..."
