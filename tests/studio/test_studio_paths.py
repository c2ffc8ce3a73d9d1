"""graspstudio.studio.paths: names from the browser cannot escape the run folder."""

from __future__ import annotations

import pytest

from graspstudio.core.errors import InputError
from graspstudio.studio.paths import check_file_name, inside, sanitize_file_name


@pytest.mark.parametrize(
    "name",
    [
        "../x.xml",
        "a/b.xml",
        "/etc/passwd",
        "..",
        ".",
        ".hidden.xml",
        "",
        "x\\y.xml",
        "a\x00.xml",
        "-rf.xml",
        "sp ace.xml",
        "x" * 200 + ".xml",
    ],
)
def test_unsafe_names_are_refused(name, tmp_path):
    with pytest.raises(InputError):
        inside(tmp_path, name, suffixes=(".xml",))


def test_safe_names_land_inside(tmp_path):
    assert inside(tmp_path, "ground_truth.xml", suffixes=(".xml",)) == (tmp_path / "ground_truth.xml").resolve()
    assert check_file_name(" v2-final.XML ", suffixes=(".xml",)) == "v2-final.XML"
    with pytest.raises(InputError, match="must end with"):
        inside(tmp_path, "grasps.txt", suffixes=(".xml",))


def test_a_symlink_out_of_the_folder_is_refused(tmp_path):
    outside = tmp_path / "outside"
    outside.mkdir()
    run = tmp_path / "run"
    run.mkdir()
    (run / "link.xml").symlink_to(outside / "target.xml")
    with pytest.raises(InputError, match="outside"):
        inside(run, "link.xml")


def test_upload_names_are_sanitized():
    assert sanitize_file_name("../../etc/evil part.stl") == "evil_part.stl"
    assert sanitize_file_name("C:\\Users\\me\\bracket.STEP") == "bracket.STEP"
    assert sanitize_file_name("...") == "upload"
    assert sanitize_file_name("") == "upload"
