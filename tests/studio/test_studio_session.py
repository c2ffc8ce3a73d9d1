"""graspstudio.studio.session: a mesh or a run folder becomes a session; candidates and results are reloaded."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("viser", reason="the studio extra (viser) is not installed")

from helpers import bundled, lock_held_by_another_process
from studio_fixtures import small_candidates

from graspstudio.core.config import SamplerConfig
from graspstudio.core.errors import InputError
from graspstudio.core.run.claim import RunFolderError
from graspstudio.core.run.executors import SerialExecutor
from graspstudio.core.run.folder import Sampling
from graspstudio.core.run.pipeline import validate_into_folder
from graspstudio.core.sampling.sampler import sample_candidates
from graspstudio.studio.app import open_session
from graspstudio.studio.session import Session, find_run_folders, load_run_candidates


def test_a_mesh_session_and_its_run_folder(tmp_path):
    session = Session.for_object(bundled("bar"), gripper="parallel_jaw", out_root=tmp_path)
    assert session.folder.path == tmp_path / "bar__parallel_jaw"
    assert session.candidates == [] and session.results == []
    candidates = small_candidates()
    session.save_candidates(candidates)
    assert session.folder.candidates_json.is_file()
    again, results = load_run_candidates(session.folder)
    assert [c.id for c in again] == [c.id for c in candidates] and results == []


def test_a_run_folder_reopens_with_its_results(tmp_path):
    session = Session.for_object(bundled("bar"), gripper="parallel_jaw", out_root=tmp_path)
    candidates = small_candidates()
    session.save_candidates(candidates + [])
    validate_into_folder(
        spec=session.spec,
        prepared=session.prepared,
        candidates=candidates[:4],
        folder=session.folder,
        executor=SerialExecutor(session.scene),
    )
    reopened = open_session(session.folder.path)
    assert [c.id for c in reopened.candidates] == [c.id for c in candidates]  # 4 validated + 2 not yet
    assert sorted(r.candidate_id for r in reopened.results) == [0, 1, 2, 3]
    assert reopened.spec.object_path == session.spec.object_path
    assert find_run_folders(tmp_path) == [session.folder.path]


def test_bad_sources_are_one_line_errors(tmp_path):
    with pytest.raises(InputError, match="not a run folder"):
        open_session(tmp_path)
    run = tmp_path / "broken"
    run.mkdir()
    (run / "run.json").write_text(
        json.dumps({"object_path": str(tmp_path / "gone.stl"), "gripper": "parallel_jaw", "config": {}})
    )
    with pytest.raises(InputError, match="no longer exists"):
        open_session(run)


def test_the_studio_reads_beside_readers_but_neither_reads_nor_writes_beside_a_writer(tmp_path):
    session = Session.for_object(bundled("bar"), gripper="parallel_jaw", out_root=tmp_path)
    session.save_candidates(small_candidates()[:2])
    session.folder.write_info(session.spec, session.prepared)  # its run.json, as a run writes it
    saved = session.folder.candidates_json.read_bytes()
    with lock_held_by_another_process(session.folder.path, shared=False):  # a CLI run working in the folder
        with pytest.raises(RunFolderError, match="another graspstudio process is writing"):
            Session.for_run(session.folder.path)
        with pytest.raises(RunFolderError, match="another graspstudio process is using"):
            session.save_candidates(small_candidates())
    with lock_held_by_another_process(session.folder.path, shared=True):  # an export reading it
        reopened = Session.for_run(session.folder.path)
        assert [c.id for c in reopened.candidates] == [c.id for c in small_candidates()[:2]]
        with pytest.raises(RunFolderError, match="another graspstudio process is using"):
            reopened.save_candidates(small_candidates())
    assert session.folder.candidates_json.read_bytes() == saved
    session.save_candidates(small_candidates())  # alone again: the studio writes
    assert len(load_run_candidates(session.folder)[0]) == len(small_candidates())


def test_a_run_folders_sampler_report_comes_back_with_its_session_and_a_malformed_one_is_one_line(tmp_path):
    session = Session.for_object(bundled("bar"), gripper="parallel_jaw", out_root=tmp_path)
    result = sample_candidates(
        session.prepared, session.gripper.finger_geometry, SamplerConfig(num_samples=3, max_rounds=1)
    )
    assert result.report.thin  # three samples: a thin result, with its headline, misses and advice
    session.save_candidates(list(result.candidates))
    report = result.report.to_dict()
    sampling = Sampling(mode="outer", rejections=dict(result.stats), report=report)
    session.folder.write_info(session.spec, session.prepared, sampling=sampling)
    assert Session.for_run(session.folder.path).sampler_report == result.report
    report["stopped"] = "bored"
    session.folder.write_info(session.spec, session.prepared, sampling=sampling)
    with pytest.raises(InputError, match="sampling report is malformed") as refused:
        Session.for_run(session.folder.path)
    assert "run.json" in str(refused.value) and "\n" not in str(refused.value)
