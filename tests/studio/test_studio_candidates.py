"""The candidates panel, driven in-process through its viser handles (values set from Python run the
callbacks; a button's callbacks run when its value is set to True)."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest
import trimesh

pytest.importorskip("viser", reason="the studio extra (viser) is not installed")

from helpers import bar_candidate, bundled
from studio_fixtures import SMALL_SET_OUTCOMES, FakeClickEvent, make_studio, small_candidates, wait_for

from graspstudio.core.errors import InputError, ObjectError
from graspstudio.core.formats.grasp_file import read_grasps
from graspstudio.studio.markers import COLOURS


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    studio = make_studio(tmp_path_factory.mktemp("out"))
    yield studio
    studio.stop()


def test_markers_are_one_batched_mesh_coloured_grey(studio):
    panel = studio.candidates
    panel.set_candidates(small_candidates())
    assert panel.markers.batches is not None and len(panel.markers.rows) == 6
    assert np.array_equal(panel.markers.batches.batched_colors, np.tile(COLOURS["not_validated"], (6, 1)))
    expected = np.array([c.object_T_gripper.pos for c in panel.set.candidates])
    assert np.allclose(panel.markers.batches.batched_positions, expected, atol=1e-6)
    assert "6 candidates" in panel.markers.status.content


def test_validate_all_recolours_and_matches_the_run(studio):
    panel = studio.candidates
    panel.set_candidates(small_candidates())
    panel.validation.validate_button.value = True  # the button's click callback
    wait_for(lambda: panel.validation.last_report is not None and not panel.validation.validating, timeout=60)
    outcomes = [r.outcome for r in panel.set.results]
    assert outcomes == SMALL_SET_OUTCOMES
    summary = json.loads(studio.session.folder.summary_json.read_text())
    assert panel.set.outcome_counts() == summary["outcomes"]
    assert tuple(panel.markers.batches.batched_colors[0]) == COLOURS["good"]
    assert tuple(panel.markers.batches.batched_colors[2]) == COLOURS["collision"]
    assert len(read_grasps(studio.session.folder.grasps_xml).grasps) == 3  # 2 good, 1 discovery
    assert "good 2" in panel.markers.status.content and not panel.validation.progress.visible


def test_filters_from_the_gui(studio):
    panel = studio.candidates
    if panel.validation.last_report is None:
        test_validate_all_recolours_and_matches_the_run(studio)
    panel.markers.outcome_boxes["good"].value = False
    shown = [panel.set.results[r].outcome for r in panel.markers.rows]
    assert shown == ["bad", "collision", "no_contact", "discovery"]
    assert len(panel.markers.batches.batched_positions) == 4
    panel.markers.outcome_boxes["good"].value = True
    panel.markers.min_score.value = 0.9
    expected = [i for i, r in enumerate(panel.set.results) if r.score >= 0.9]
    assert [int(r) for r in panel.markers.rows] == expected and 0 in expected and not {2, 3} & set(expected)
    panel.markers.min_score.value = 0.0
    panel.markers.mode_filter.value = "inner"
    assert len(panel.markers.rows) == 0 and panel.markers.batches is None and panel.picker.index_slider.disabled
    panel.markers.mode_filter.value = "all"
    assert len(panel.markers.rows) == 6


def _glb_opacity(glb: bytes) -> float:
    """The material opacity of a marker GLB (its JSON chunk's base colour alpha)."""
    (length,) = struct.unpack_from("<I", glb, 12)
    material = json.loads(glb[20 : 20 + length])["materials"][0]
    return material["pbrMetallicRoughness"]["baseColorFactor"][3]


def test_failures_are_drawn_opaque_apart_from_the_translucent_rest(studio):
    from graspstudio.studio.panels.candidates import DEFAULT_FAILURE_OPACITY, DEFAULT_OPACITY

    panel = studio.candidates
    if panel.validation.last_report is None:
        test_validate_all_recolours_and_matches_the_run(studio)
    markers = panel.markers
    failed = panel.set.failed(markers.drawn)
    assert failed.any() and not failed.all()  # bad, collision, no_contact beside good and discovery
    assert np.array_equal(markers.batches.emphasised, failed)
    opacities = {key: _glb_opacity(handle.glb_data) for key, handle in markers.batches.layer_handles.items()}
    assert {o for (_, emphasised), o in opacities.items() if emphasised} == {DEFAULT_FAILURE_OPACITY}
    translucent = [o for (_, emphasised), o in opacities.items() if not emphasised]
    assert translucent and all(o == pytest.approx(DEFAULT_OPACITY) for o in translucent)
    markers.failure_opacity.value = 0.6
    try:
        for (_, emphasised), handle in markers.batches.layer_handles.items():
            assert _glb_opacity(handle.glb_data) == pytest.approx(0.6 if emphasised else DEFAULT_OPACITY)
    finally:
        markers.failure_opacity.value = DEFAULT_FAILURE_OPACITY


def test_select_by_slider_and_by_marker_click(studio):
    panel = studio.candidates
    panel.markers.outcome_boxes["good"].value = False  # shown: rows 1, 2, 3
    try:
        panel.picker.index_slider.value = 1
        assert panel.picker.selected_row == 2 and studio.selection.candidate.id == 2
        assert "Candidate 2" in panel.picker.details.content
        panel.markers.on_marker_click(FakeClickEvent(instance_index=2))  # instance 2 of the shown markers
        assert (
            panel.picker.selected_row == 3
            and panel.picker.index_slider.value == 2
            and studio.selection.candidate_id == 3
        )
        assert np.allclose(panel.markers.selected_frame.position, panel.set.positions[3])
        panel.markers.on_marker_click(FakeClickEvent(instance_index=None))  # not a marker instance: ignored
        assert panel.picker.selected_row == 3
    finally:
        panel.markers.outcome_boxes["good"].value = True
    if panel.set.results[3] is not None:
        assert "no_contact" in panel.picker.details.content and "reason" in panel.picker.details.content


def test_generate_with_gui_parameters(studio):
    sources, panel = studio.sources, studio.candidates
    sources.num_samples.value = 30
    sources.max_candidates.value = 7
    sources.seed.value = 3
    n = sources.generate()
    assert (
        0 < n <= 7 and len(panel.set) == n and panel.picker.selected_row is None and studio.selection.candidate is None
    )
    assert (studio.session.folder.path / "candidates.json").is_file()
    assert panel.counts()["not_validated"] == n
    # What the sampling said stays on the panel: n of the 7 asked for is not thin, so no headline.
    assert sources.sampling.visible and sources.sampling.content.startswith(f"**Sampling: {n} candidates**")
    assert "coverage" in sources.sampling.content and "rejected hand poses by rule" in sources.sampling.content
    assert studio.session.sampler_report.candidates == n


def test_a_thin_sampling_says_why_on_the_panel_until_the_next(studio):
    sources = studio.sources
    sources.mode.value = "inner"  # the bar has no hole for the fingers to open in: an empty result
    try:
        assert sources.generate() == 0
        report = studio.session.sampler_report
        assert report.thin and report.candidates == 0
        text = sources.sampling.content
        assert text.startswith(f"**Sampling: {report.headline}**") and "to try: --mode outer or both" in text
        sources.mode.value = "outer"
        assert sources.generate() > 0 and not studio.session.sampler_report.thin
        assert report.headline not in sources.sampling.content
    finally:
        sources.mode.value = "outer"


def test_upload_limits_and_bad_meshes(studio, tmp_path):
    panel = studio.sources
    limit = studio.context.max_upload_bytes
    try:
        studio.context.max_upload_bytes = 1000
        with pytest.raises(InputError, match="upload limit"):
            panel.accept_upload("big.stl", b"x" * 1001)
    finally:
        studio.context.max_upload_bytes = limit
    with pytest.raises(InputError, match="not a mesh file"):
        panel.accept_upload("notes.txt", b"hello")
    with pytest.raises(ObjectError):
        panel.accept_upload("../../garbage.stl", b"solid nothing\nendsolid\n")
    assert not (studio.out_root / "garbage__parallel_jaw" / "garbage.stl").exists()
    # "../../" must not have escaped the studio's output root (other tests' folders are not looked at)
    escaped = [studio.out_root / "garbage.stl", studio.out_root.parent / "garbage.stl"]
    assert not any(p.exists() for p in escaped) and not list(studio.out_root.rglob("garbage.stl"))


def test_upload_of_a_good_mesh_switches_the_session(tmp_path):
    studio = make_studio(tmp_path)
    try:
        session = studio.sources.accept_upload("my cylinder.stl", bundled("cylinder").read_bytes())
        assert studio.session is session and session.prepared.name == "my_cylinder"
        assert session.folder.path == tmp_path / "my_cylinder__parallel_jaw"
        assert (session.folder.path / "my_cylinder.stl").is_file()
        assert len(studio.candidates.set) == 0
        studio.sources.refresh_run_folders()
        assert "my_cylinder__parallel_jaw" not in studio.sources.run_folders.options  # no run.json yet
    finally:
        studio.stop()


def test_draw_modes_opacity_size_and_the_id_field(studio):
    from graspstudio.studio.panels.candidates import DEFAULT_OPACITY, SHOW_ALL, SHOW_NEAREST, SHOW_SELECTED

    panel = studio.candidates
    panel.set_candidates(small_candidates())
    assert panel.markers.batches.opacity == pytest.approx(DEFAULT_OPACITY)
    panel.picker.id_field.value = 5
    panel.picker.id_field.value = 3  # as typed in the browser (only a change runs the callback)
    assert panel.picker.selected_row == panel.set.row_of_id[3] and studio.selection.candidate_id == 3
    assert panel.picker.index_slider.value == 3 and panel.picker.details.content.startswith("**Candidate 3**")
    panel.markers.show_mode.value = SHOW_SELECTED
    assert list(panel.markers.drawn) == [3] and len(panel.markers.batches.batched_positions) == 1
    assert panel.select_instance(0) == 3  # instance 0 is now the selected candidate
    panel.markers.nearest.value = 2
    panel.markers.show_mode.value = SHOW_NEAREST
    assert len(panel.markers.drawn) == 3 and 3 in panel.markers.drawn
    panel.markers.show_mode.value = SHOW_ALL
    panel.markers.opacity.value = 0.7
    assert panel.markers.batches.opacity == pytest.approx(0.7)
    before = panel.markers.batches.batched_scales.copy()
    panel.markers.size.value = 2.0
    assert np.allclose(panel.markers.batches.batched_scales, 2.0 * before)
    panel.markers.size.value = 1.0
    panel.markers.opacity.value = DEFAULT_OPACITY


def test_a_loaded_trial_hides_the_markers_under_a_banner_and_authoring_hides_them(studio):
    panel = studio.candidates
    panel.set_candidates(small_candidates())
    panel.select_row(1)
    studio.playback.load_selected()
    assert not panel.markers.batches.visible  # hidden, not dimmed: no cloud over the trial
    assert not panel.markers.selected_frame.visible and not panel.markers.selected_handle.visible
    assert panel.banner.visible and "candidate 1" in panel.banner.content and panel.back_button.visible
    panel.back_button.value = True  # "Back to candidates"
    wait_for(lambda: studio.playback.candidate is None, timeout=10)
    assert not panel.banner.visible and panel.markers.batches.visible
    assert panel.markers.batches.opacity == pytest.approx(panel.markers.opacity.value)
    studio.authoring.show.value = True
    assert not panel.markers.batches.visible  # out of the way while authoring
    studio.authoring.show.value = False
    assert panel.markers.batches.visible


def test_similarity_colouring_and_coverage_against_the_ground_truth(studio):
    panel = studio.candidates
    panel.set_candidates(small_candidates())
    panel.set_ground_truth([panel.set.candidates[0].object_T_gripper])
    assert panel.set.similarity[0] == pytest.approx(1.0)
    assert np.all(panel.set.similarity[1:] < 1.0)
    panel.markers.colour_by.value = "similarity"
    colours = panel.markers.batches.batched_colors
    assert tuple(colours[0]) == COLOURS["good"]  # S = 1: green end of the scale
    assert "vs ground truth" in panel.markers.status.content  # coverage/precision, over validated good/discovery only
    assert panel.truth.comparison.matrix.shape == (1, 0)
    panel.markers.colour_by.value = "outcome"
    panel.set_ground_truth([])
    assert panel.truth.comparison is None and np.all(np.isnan(panel.set.similarity))


def test_focus_frames_the_selected_grasp_from_outside_the_object_across_its_jaws():
    from graspstudio.studio.panels.candidates_selection import grasp_view

    bar = trimesh.load(bundled("bar"))
    for pos, yaw in (([0.0, 0.0, -0.015], 0.0), ([0.02, 0.003, -0.01], 35.0), ([-0.025, 0.0, -0.005], -60.0)):
        grasp = bar_candidate(pos, yaw_deg=yaw)
        position, look_at = grasp_view(grasp.object_T_gripper, bar.bounds)
        assert np.allclose(look_at, grasp.object_T_gripper.pos)  # at the TCP
        centre, radius = bar.bounds.mean(axis=0), 0.5 * np.linalg.norm(bar.bounds[1] - bar.bounds[0])
        assert np.linalg.norm(position - centre) >= radius  # outside the bar's bounding sphere: never inside it
        assert not bar.contains([position])[0]
        sight = (position - look_at) / np.linalg.norm(position - look_at)
        axes = grasp.object_T_gripper.matrix[:3, :3]
        assert abs(sight @ axes[:, 0]) < 1e-9  # across the closing axis: the gap between the jaws in view
        assert sight @ axes[:, 2] < 0  # from the hand's side, not from beyond the fingertips
