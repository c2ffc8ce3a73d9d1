"""No web page can drive the studio: foreign Origins, rebinding Hosts and token-less clients are refused
at the websocket handshake; uploads are refused by their declared size before any byte is kept, and a
refused re-upload changes nothing; ground truth never lands on the run's own outputs."""

from __future__ import annotations

import hashlib
import socket
import time
import urllib.error
import urllib.request
import uuid
from pathlib import Path

import msgspec
import pytest
import viser
import websockets.exceptions
import websockets.sync.client
from helpers import bundled
from studio_fixtures import make_studio, small_candidates, wait_for
from viser import _messages

from graspstudio.core.errors import InputError, ObjectError
from graspstudio.core.run.pipeline import validate_into_folder

SUBPROTOCOL = f"viser-v{viser.__version__}"


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    studio = make_studio(tmp_path_factory.mktemp("out"))
    yield studio
    studio.stop()


def _connect(port: int, *, origin: str | None, host: str | None = None, path: str = ""):
    """A websocket to the studio on 127.0.0.1 (with `host`, the URI names that host: its Host header)."""
    sock = socket.create_connection(("127.0.0.1", port), timeout=10)
    return websockets.sync.client.connect(
        f"ws://{host or f'127.0.0.1:{port}'}{path}",
        sock=sock,
        origin=origin,
        subprotocols=[SUBPROTOCOL],
        open_timeout=10,
    )


def test_a_page_on_another_site_cannot_open_the_websocket(studio):
    port = studio.port
    with pytest.raises(websockets.exceptions.InvalidStatus) as refused:
        _connect(port, origin="http://evil.example")
    assert refused.value.response.status_code == 403
    assert b"origin" in refused.value.response.body
    # DNS rebinding: evil.example resolved to 127.0.0.1, the page's own origin matches its Host.
    with pytest.raises(websockets.exceptions.InvalidStatus):
        _connect(port, origin=f"http://evil.example:{port}", host=f"evil.example:{port}")
    with _connect(port, origin=f"http://127.0.0.1:{port}") as own:  # the studio's own page
        assert own.recv(timeout=10)  # the scene arrives
    with _connect(port, origin=f"http://localhost:{port}", host=f"localhost:{port}") as own:
        assert own.recv(timeout=10)
    with _connect(port, origin=None):  # a script, not a page
        pass


def test_a_studio_with_a_token_refuses_clients_without_it(tmp_path):
    studio = make_studio(tmp_path, token="s3cret-token")
    try:
        port = studio.port
        assert studio.url.endswith("/s3cret-token/")
        with pytest.raises(websockets.exceptions.InvalidStatus):
            _connect(port, origin=f"http://127.0.0.1:{port}")
        with _connect(port, origin=f"http://127.0.0.1:{port}", path="/s3cret-token") as ws:
            ws.recv(timeout=10)
        with pytest.raises(urllib.error.HTTPError) as page:
            urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10)
        assert page.value.code == 403
        assert urllib.request.urlopen(studio.url, timeout=10).status == 200
    finally:
        studio.stop()


def test_a_60_mb_upload_is_refused_before_its_bytes_are_kept(studio):
    port = studio.port
    panel = studio.sources
    states = studio.server.gui._current_file_upload_states
    transfer = str(uuid.uuid4())
    start = _messages.FileTransferStartUpload(
        source_component_uuid=panel.upload._impl.uuid,
        transfer_uuid=transfer,
        filename="huge.stl",
        mime_type="model/stl",
        part_count=60,
        size_bytes=60 * 10**6,
    )
    part = _messages.FileTransferPart(
        source_component_uuid=panel.upload._impl.uuid, transfer_uuid=transfer, part_index=0, content=b"x" * 10**6
    )
    refused_before = len(panel.refused_uploads)
    with _connect(port, origin=f"http://127.0.0.1:{port}") as ws:
        ws.send(msgspec.msgpack.encode(start.as_serializable_dict()))
        wait_for(lambda: len(panel.refused_uploads) > refused_before, timeout=10)
        ws.send(msgspec.msgpack.encode(part.as_serializable_dict()))
        time.sleep(0.3)
        assert transfer not in states  # no buffer was ever opened for it: its parts are dropped on arrival
    assert panel.refused_uploads[-1] == ("huge.stl", 60 * 10**6)
    assert not panel.upload.disabled


def _tree(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() for p in root.rglob("*") if p.is_file()
    }


def test_a_refused_re_upload_leaves_the_runs_mesh_and_results_byte_identical(tmp_path):
    studio = make_studio(tmp_path)
    try:
        session = studio.sources.accept_upload("part.stl", bundled("bar").read_bytes())
        validate_into_folder(
            spec=session.spec, prepared=session.prepared, candidates=small_candidates()[:2], folder=session.folder
        )
        before = _tree(session.folder.path)
        assert "candidates.jsonl" in before and "part.stl" in before
        with pytest.raises(ObjectError):
            studio.sources.accept_upload("part.stl", b"solid broken\nfacet normal\nendsolid\n")
        with pytest.raises(InputError):
            studio.sources.accept_upload("part.stl", b"")
        assert _tree(session.folder.path) == before
        assert studio.session is session
    finally:
        studio.stop()


def test_ground_truth_is_never_saved_over_a_run_output_and_asks_before_overwriting(studio):
    panel = studio.authoring
    for name in ("grasps.xml", "GRASPS.XML", "summary.json", "run.json", "candidates.json"):
        panel.truth.file_name.value = name
        with pytest.raises(InputError):
            panel.save()
    panel.truth.file_name.value = "truth_once.xml"
    path = panel.save()
    first = path.read_bytes()
    with pytest.raises(InputError, match="press Save again"):
        panel.save()
    assert path.read_bytes() == first
    assert panel.save() == path  # the second press overwrites


def test_number_inputs_are_bounded_on_the_server(studio):
    sources = studio.sources
    sources.num_samples.value = 10**12  # what a hostile client can send for a number field
    sources.seed.value = -5
    config = sources.sampler_config()
    assert config.num_samples == sources.num_samples.max and config.seed == 0
    sources.num_samples.value = 30
    sources.seed.value = 0


def test_the_studios_generate_on_a_half_finished_run_then_cli_resume_is_refused(tmp_path):
    from cli_helpers import assert_one_line_error, graspstudio
    from studio_fixtures import free_port

    from graspstudio.studio.app import Studio

    out = tmp_path / "bar__parallel_jaw"
    assert graspstudio("run", bundled("bar"), "--num", "12", "--workers", "1", "--out", out).returncode == 0
    lines = (out / "candidates.jsonl").read_text().splitlines(keepends=True)
    (out / "candidates.jsonl").write_text("".join(lines[:6]))  # killed half way
    (out / "summary.json").unlink()
    studio = Studio(source=out, port=free_port(), out_root=tmp_path, workers=1)
    try:
        studio.sources.seed.value = 5
        studio.sources.max_candidates.value = 12
        assert studio.sources.generate() > 0  # new candidates.json, same ids, other poses
    finally:
        studio.stop()
    before = _tree(out)
    proc = graspstudio("run", bundled("bar"), "--num", "12", "--workers", "1", "--resume", "--out", out)
    assert_one_line_error(proc, "cannot resume: candidates.jsonl line")
    assert _tree(out) == before


def _send(ws, message: _messages.Message) -> None:
    ws.send(msgspec.msgpack.encode(message.as_serializable_dict()))


def test_a_number_field_set_to_1e300_by_a_script_is_refused_and_every_tab_is_still_served(studio):
    """A script (no Origin) sends a value no number field holds: it is refused before viser stores it (viser
    would keep it, and every tab would then be dropped when sent the state), and new tabs still get the scene."""
    port, field = studio.port, studio.sources.num_samples
    before, refused = field.value, len(studio.messages.refused)
    with _connect(port, origin=None) as script:
        _send(script, _messages.GuiUpdateMessage(field._impl.uuid, {"value": 1e300}))
        wait_for(lambda: len(studio.messages.refused) > refused, timeout=10)
    assert field.value == before and field._impl.value == before
    assert "number" in studio.messages.refused[-1][1]
    with _connect(port, origin=f"http://127.0.0.1:{port}") as tab:
        assert tab.recv(timeout=10)


def test_a_client_cannot_empty_the_save_buttons_callbacks_or_enable_a_disabled_button(studio):
    truth = studio.authoring.truth
    callbacks = list(truth.save_button._impl.update_cb)
    refused = len(studio.messages.refused)
    assert callbacks and truth.undo_button.disabled
    with _connect(studio.port, origin=None) as script:
        _send(script, _messages.GuiUpdateMessage(truth.save_button._impl.uuid, {"update_cb": []}))
        _send(script, _messages.GuiUpdateMessage(truth.undo_button._impl.uuid, {"disabled": False}))
        _send(script, _messages.GuiUpdateMessage(truth.undo_button._impl.uuid, {"value": True}))  # a press
        wait_for(lambda: len(studio.messages.refused) >= refused + 3, timeout=10)
    assert truth.save_button._impl.update_cb == callbacks
    assert truth.undo_button.disabled


def test_an_upload_that_sends_more_than_it_declared_is_dropped_as_its_parts_arrive(studio):
    """Declared at 10 bytes, sent as a 2 MB part: the transfer and its buffer go at that part, not once every
    part has arrived (viser compares the sizes only then, keeping every part until then)."""
    panel = studio.sources
    states = studio.server.gui._current_file_upload_states
    transfer = str(uuid.uuid4())
    upload = panel.upload._impl.uuid
    start = _messages.FileTransferStartUpload(
        source_component_uuid=upload,
        transfer_uuid=transfer,
        filename="small.stl",
        mime_type="model/stl",
        part_count=1,
        size_bytes=10,
    )
    part = _messages.FileTransferPart(
        source_component_uuid=upload, transfer_uuid=transfer, part_index=0, content=b"x" * (2 << 20)
    )
    refused = len(panel.refused_uploads)
    with _connect(studio.port, origin=f"http://127.0.0.1:{studio.port}") as ws:
        _send(ws, start)
        wait_for(lambda: transfer in states, timeout=10)  # a 10-byte upload may start
        _send(ws, part)
        wait_for(lambda: len(panel.refused_uploads) > refused, timeout=10)
        assert transfer not in states
    assert panel.refused_uploads[-1] == ("small.stl", 10)
