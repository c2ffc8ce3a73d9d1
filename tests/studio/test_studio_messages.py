"""Every message a client sends is checked before viser applies it (studio/messages.py), fuzzed: whatever a
client sends, a control holds only a value it could hold, no update sets anything but a value, and the
studio keeps serving every tab."""

from __future__ import annotations

import socket

import msgspec
import pytest
import viser
import websockets.sync.client
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from studio_fixtures import make_studio, wait_for
from viser import _messages

from graspstudio.studio.messages import pose_problem

FUZZ = settings(
    max_examples=150,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
NUMBERS = st.one_of(
    st.integers(),
    st.integers(min_value=-(10**40), max_value=10**40),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([1e300, -1e300, 2**63, 0.5]),
)
VALUES = st.recursive(
    st.none() | st.booleans() | NUMBERS | st.text(max_size=10) | st.binary(max_size=10),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=3),
    max_leaves=8,
)


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    studio = make_studio(tmp_path_factory.mktemp("out"))
    yield studio
    studio.stop()


@FUZZ
@given(value=VALUES)
def test_a_fuzzed_value_for_a_number_field_is_refused_unless_the_field_could_hold_it(studio, value):
    field = studio.sources.num_samples
    problem = studio.messages.problem(0, _messages.GuiUpdateMessage(field._impl.uuid, {"value": value}))
    if problem is None:
        assert isinstance(value, (int, float)) and not isinstance(value, bool)
        assert float(value).is_integer() and field.min <= value <= field.max


@FUZZ
@given(updates=st.dictionaries(st.text(max_size=12), VALUES, max_size=3))
def test_a_fuzzed_update_sets_nothing_but_a_value(studio, updates):
    button = studio.authoring.truth.save_button
    problem = studio.messages.problem(0, _messages.GuiUpdateMessage(button._impl.uuid, updates))
    if problem is None:
        assert updates == {"value": True}


@FUZZ
@given(value=VALUES | st.sampled_from(["Play", "+1 ▶", "Reset view"]))
def test_a_button_group_takes_the_label_of_one_of_its_buttons_and_nothing_else(studio, value):
    group = studio.candidates.picker.view_buttons
    problem = studio.messages.problem(0, _messages.GuiUpdateMessage(group._impl.uuid, {"value": value}))
    assert (problem is None) == (value in group._impl.props.options), (value, problem)


@FUZZ
@given(wxyz=st.lists(NUMBERS, max_size=5), position=st.lists(NUMBERS, max_size=4))
def test_a_fuzzed_gizmo_pose_is_refused_unless_it_is_a_sane_pose(wxyz, position):
    if pose_problem(wxyz, position) is None:
        assert len(wxyz) == 4 and len(position) == 3
        assert all(abs(v) < 1e15 for v in [*wxyz, *position])


def test_a_client_sending_fuzzed_messages_leaves_every_tab_served_and_every_field_in_bounds(studio):
    port, sources = studio.port, studio.sources
    fields = [sources.num_samples, sources.seed]
    sock = socket.create_connection(("127.0.0.1", port), timeout=10)
    with websockets.sync.client.connect(
        f"ws://127.0.0.1:{port}", sock=sock, subprotocols=[f"viser-v{viser.__version__}"], open_timeout=10
    ) as script:

        @settings(FUZZ, max_examples=60)
        @given(which=st.sampled_from(fields), updates=st.dictionaries(st.sampled_from(["value", "min", "max"]), VALUES))
        def send(which, updates):
            message = _messages.GuiUpdateMessage(which._impl.uuid, updates)
            try:
                payload = msgspec.msgpack.encode(message.as_serializable_dict())
            except (OverflowError, TypeError):  # msgpack holds no such number: no client can send it
                return
            script.send(payload)

        send()
        script.send(
            msgspec.msgpack.encode(
                _messages.GuiUpdateMessage(fields[0]._impl.uuid, {"value": 7}).as_serializable_dict()
            )
        )
        wait_for(lambda: sources.num_samples.value == 7, timeout=10)  # every earlier message was handled
    for field in fields:
        assert field.min <= field._impl.value <= field.max
        assert (field.min, field.max) == (field._impl.props.min, field._impl.props.max)
    sock = socket.create_connection(("127.0.0.1", port), timeout=10)
    with websockets.sync.client.connect(
        f"ws://127.0.0.1:{port}", sock=sock, subprotocols=[f"viser-v{viser.__version__}"], open_timeout=10
    ) as tab:
        assert tab.recv(timeout=10)
