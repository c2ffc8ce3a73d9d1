"""The shared trial page's scene data (decoded from trial.html as viser's static client reads it): the
force arrows start on their contacts at every tick, and the recording carries its own camera framing."""

from __future__ import annotations

import base64
import re

import numpy as np
import pytest

pytest.importorskip("viser", reason="the studio extra (viser) is not installed")
import msgspec  # viser's own dependencies: its recording format
import zstandard
from studio_fixtures import small_candidates

from graspstudio.core.sim.timeline import record_timeline
from graspstudio.core.transforms import quat_to_matrix
from graspstudio.studio.share import record_scene_html


def page_messages(page: str) -> list[tuple[float, dict]]:
    """The recording inlined in a static viser page: (time, message) with every binary array resolved
    (viser's hybrid format: msgpack with placeholders, then the arrays, all zstd-compressed)."""
    b64 = re.search(r'__VISER_EMBED_DATA__="([^"]+)"', page).group(1)
    raw = base64.b64decode(b64)
    inner = zstandard.ZstdDecompressor().decompress(raw[8:], max_output_size=int.from_bytes(raw[:8], "little"))
    length = int.from_bytes(inner[:8], "little")
    meta = msgspec.msgpack.decode(inner[8 : 8 + length])
    buffers, offset = [], 8 + length
    for size in meta["binaryBufferLengths"]:
        offset += (8 - offset % 8) % 8
        buffers.append(inner[offset : offset + size])
        offset += size

    def resolve(value):
        if isinstance(value, dict) and "__binary_index" in value and "dtype" in value:
            return np.frombuffer(buffers[value["__binary_index"]], dtype=np.dtype(value["dtype"]))
        if isinstance(value, dict):
            return {k: resolve(v) for k, v in value.items()}
        if isinstance(value, list):
            return [resolve(v) for v in value]
        return value

    return [(float(t), resolve(m)) for t, m in meta["messages"]]


class Replay:
    """The scene a static client holds after applying the recording's messages up to some time."""

    def __init__(self, messages: list[tuple[float, dict]]) -> None:
        self.messages = messages

    def at(self, time_s: float) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        """(node name -> its 4x4 pose in its parent, node name -> its props) after the messages up to
        `time_s`."""
        poses: dict[str, np.ndarray] = {}
        props: dict[str, dict] = {}
        for t, m in self.messages:
            if t > time_s + 1e-9:
                break
            kind, name = m["type"], m.get("name")
            if kind.endswith("Message") and "props" in m and name is not None:
                props[name] = dict(m["props"])
                poses.setdefault(name, np.eye(4))
            elif kind == "SceneNodeUpdateMessage":
                props.setdefault(name, {}).update(m["updates"])
            elif kind == "SetPositionMessage" and name:
                poses.setdefault(name, np.eye(4))[:3, 3] = m["position"]
            elif kind == "SetOrientationMessage" and name:
                poses.setdefault(name, np.eye(4))[:3, :3] = quat_to_matrix(np.asarray(m["wxyz"], float))
        return poses, props


def in_frame_of(poses: dict[str, np.ndarray], name: str, root: str) -> np.ndarray:
    """The pose of node `name` in the frame of its ancestor `root` (composing the path's nodes)."""
    out = np.eye(4)
    parts = name.split("/")
    for k in range(len(parts), 0, -1):
        node = "/".join(parts[:k])
        if node == root:
            return out
        out = poses.get(node, np.eye(4)) @ out
    raise AssertionError(f"{root} is not an ancestor of {name}")


@pytest.fixture(scope="module")
def recorded(bar_scene, bar_object):
    timeline = record_timeline(bar_scene, small_candidates()[0])  # good: a firm grasp, lifted and pushed
    page, camera = record_scene_html(timeline, bar_scene, bar_object.mesh)
    return timeline, page_messages(page), camera


def test_every_force_arrow_in_the_shared_page_starts_on_its_contact_at_three_ticks(recorded):
    timeline, messages, _ = recorded
    replay = Replay(messages)
    lift = next(band for band in timeline.phase_bands() if band[0] == "lift")
    hold = next(band for band in timeline.phase_bands() if band[0] == "hold")
    push = next(band for band in timeline.phase_bands() if band[0].startswith("disturb"))
    for tick in ((lift[1] + lift[2]) // 2, hold[2], (push[1] + push[2]) // 2):
        rows = timeline.contacts(tick)
        contacts = timeline.contact_pos[rows]
        assert len(contacts) > 0
        # Messages of tick k are recorded before the k-th sleep of one tick.
        poses, props = replay.at(tick * timeline.tick_s)
        arrows = [name for name in props if name.endswith("/forces")]
        assert len(arrows) == 1, arrows
        name = arrows[0]
        points = np.asarray(props[name]["points"], float).reshape(-1, 2, 3)
        assert len(points) == len(contacts)
        # The arrows' node in the frame of the trial's root (/sim), where the timeline's world lies.
        root_T_arrows = in_frame_of(poses, name, "/sim")
        starts = points[:, 0] @ root_T_arrows[:3, :3].T + root_T_arrows[:3, 3]
        assert np.max(np.linalg.norm(starts - contacts, axis=1)) < 1e-3, tick


def test_the_shared_page_frames_its_own_camera_on_the_trial(recorded):
    """Opened on its own (no camera in the URL), the static client takes the recording's initial camera."""
    _, messages, camera = recorded
    initial = {m["type"]: m for _, m in messages if m.get("initial")}
    assert np.allclose(initial["SetCameraPositionMessage"]["position"], camera["position"])
    assert np.allclose(initial["SetCameraLookAtMessage"]["look_at"], camera["look_at"])
    # Close to the part (a few times its size), not viser's default 3 m out.
    distance = np.linalg.norm(np.subtract(camera["position"], camera["look_at"]))
    assert distance < 1.0
