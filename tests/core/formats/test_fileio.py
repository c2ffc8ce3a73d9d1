"""Atomic writes and crash-tolerant JSON Lines (core/fileio.py)."""

from __future__ import annotations

import json
import os

import pytest

from graspstudio.core.errors import InputError
from graspstudio.core.formats import fileio
from graspstudio.core.formats.fileio import (
    append_jsonl,
    atomic_write_bytes,
    atomic_write_text,
    read_jsonl,
    truncate_partial_jsonl,
    write_json,
)


def _one_line_error(exc: pytest.ExceptionInfo, path) -> str:
    text = str(exc.value)
    assert "\n" not in text
    assert str(path) in text
    return text


def test_atomic_write_text_and_bytes(tmp_path):
    target = tmp_path / "out.txt"
    atomic_write_text(target, "héllo\n")
    assert target.read_text(encoding="utf-8") == "héllo\n"
    atomic_write_bytes(target, b"\x00\x01")
    assert target.read_bytes() == b"\x00\x01"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]  # no temp file left


def test_atomic_write_respects_umask(tmp_path):
    target = tmp_path / "mode.txt"
    old = os.umask(0o022)
    try:
        atomic_write_text(target, "x")
    finally:
        os.umask(old)
    assert target.stat().st_mode & 0o777 == 0o644  # not mkstemp's 0o600


def test_failed_write_keeps_old_file_and_removes_temp(tmp_path, monkeypatch):
    target = tmp_path / "out.json"
    write_json(target, {"old": True})

    def broken_fsync(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(fileio.os, "fsync", broken_fsync)
    with pytest.raises(OSError):
        atomic_write_text(target, "new content that never lands")
    monkeypatch.undo()
    assert json.loads(target.read_text()) == {"old": True}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]


def test_write_json_serialiser_failure_leaves_target_untouched(tmp_path):
    target = tmp_path / "summary.json"
    with pytest.raises(TypeError):
        write_json(target, {"bad": object()})
    assert not target.exists()
    assert list(tmp_path.iterdir()) == []


def test_write_json_is_pretty(tmp_path):
    target = tmp_path / "s.json"
    write_json(target, {"a": [1, 2], "b": None})
    text = target.read_text()
    assert text.endswith("\n") and '\n  "a": [' in text
    assert json.loads(text) == {"a": [1, 2], "b": None}


def test_append_and_read_jsonl(tmp_path):
    path = tmp_path / "c.jsonl"
    for i in range(3):
        append_jsonl(path, {"id": i, "outcome": "good", "score": 0.5 + i / 10}, fsync=(i == 0))
    records = read_jsonl(path)
    assert [r["id"] for r in records] == [0, 1, 2]
    assert records.dropped == 0
    assert path.read_text().count("\n") == 3


def test_append_rejects_non_dict(tmp_path):
    with pytest.raises(TypeError):
        append_jsonl(tmp_path / "c.jsonl", [1, 2])  # type: ignore[arg-type]
    assert not (tmp_path / "c.jsonl").exists() or (tmp_path / "c.jsonl").read_bytes() == b""


def test_half_written_last_line_is_dropped(tmp_path):
    path = tmp_path / "c.jsonl"
    path.write_text('{"id": 0}\n{"id": 1}\n{"id": 2, "outc')
    records = read_jsonl(path)
    assert records == [{"id": 0}, {"id": 1}]
    assert records.dropped == 1
    with pytest.raises(InputError) as exc:
        read_jsonl(path, strict=True)
    assert "line 3" in _one_line_error(exc, path)


def test_unterminated_but_parseable_last_line_is_dropped(tmp_path):
    path = tmp_path / "c.jsonl"
    path.write_text('{"id": 0}\n{"id": 1}')
    records = read_jsonl(path)
    assert records == [{"id": 0}] and records.dropped == 1


def test_garbled_last_line_with_newline_is_dropped(tmp_path):
    path = tmp_path / "c.jsonl"
    path.write_bytes(b'{"id": 0}\n{"id": \xff\n\n')
    records = read_jsonl(path)
    assert records == [{"id": 0}] and records.dropped == 1


def test_malformed_middle_line_raises_with_line_number(tmp_path):
    path = tmp_path / "c.jsonl"
    path.write_text('{"id": 0}\n{"id": oops}\n{"id": 2}\n')
    with pytest.raises(InputError) as exc:
        read_jsonl(path)
    text = _one_line_error(exc, path)
    assert "line 2" in text and "not valid JSON" in text


def test_non_object_line_raises(tmp_path):
    path = tmp_path / "c.jsonl"
    path.write_text('{"id": 0}\n[1, 2]\n')
    with pytest.raises(InputError) as exc:
        read_jsonl(path)
    assert "line 2" in _one_line_error(exc, path)


def test_blank_lines_and_empty_file(tmp_path):
    path = tmp_path / "c.jsonl"
    path.write_text("")
    assert read_jsonl(path) == []
    path.write_text('{"id": 0}\n\n{"id": 1}\n')
    assert read_jsonl(path) == [{"id": 0}, {"id": 1}]


def test_missing_jsonl_file(tmp_path):
    path = tmp_path / "nope.jsonl"
    with pytest.raises(InputError) as exc:
        read_jsonl(path)
    assert "not found" in _one_line_error(exc, path)


def test_truncate_partial_then_resume(tmp_path):
    path = tmp_path / "c.jsonl"
    path.write_text('{"id": 0}\n{"id": 1}\n{"id": 2, "sc')
    with pytest.raises(InputError) as exc:
        append_jsonl(path, {"id": 3})  # appending onto a fragment would corrupt the file
    assert "truncate_partial_jsonl" in _one_line_error(exc, path)
    removed = truncate_partial_jsonl(path)
    assert removed == len('{"id": 2, "sc')
    assert path.read_text() == '{"id": 0}\n{"id": 1}\n'
    append_jsonl(path, {"id": 2})
    records = read_jsonl(path, strict=True)
    assert [r["id"] for r in records] == [0, 1, 2] and records.dropped == 0


def test_truncate_clean_file_is_a_no_op(tmp_path):
    path = tmp_path / "c.jsonl"
    path.write_text('{"id": 0}\n')
    assert truncate_partial_jsonl(path) == 0
    assert path.read_text() == '{"id": 0}\n'
    assert truncate_partial_jsonl(tmp_path / "missing.jsonl") == 0


def test_truncate_garbled_terminated_last_line(tmp_path):
    path = tmp_path / "c.jsonl"
    path.write_text('{"id": 0}\n{"id": 1,,}\n')
    assert truncate_partial_jsonl(path) == len('{"id": 1,,}\n')
    assert read_jsonl(path, strict=True) == [{"id": 0}]


def test_truncate_refuses_damage_in_the_middle(tmp_path):
    path = tmp_path / "c.jsonl"
    original = '{"id": 0}\nbroken\n{"id": 2}\n'
    path.write_text(original)
    with pytest.raises(InputError):
        truncate_partial_jsonl(path)
    assert path.read_text() == original
