"""Ranking and filtering a run's grasps by load margin (`export --rank-by/--min-load-margin`, `evaluate`)."""

from __future__ import annotations

import yaml
from cli_helpers import assert_one_line_error, graspstudio
from helpers import bundled

from graspstudio.core.formats.grasp_file import read_grasps
from graspstudio.core.vocabulary import grasp_figure


def test_export_keeps_the_grasps_with_the_margin_asked_for_best_first(tmp_path):
    run = tmp_path / "run"
    # A 0.6 kg bar: its grasps hold 1-6 g, a spread of margins.
    proc = graspstudio(
        "run",
        bundled("bar"),
        "--num",
        "12",
        "--seed",
        "3",
        "--workers",
        "1",
        "--set",
        "object.mass_kg=0.6",
        "--out",
        run,
    )
    assert proc.returncode == 0, proc.stderr
    margins = {g.candidate_id: grasp_figure(g, "load_margin_g") for g in read_grasps(run / "grasps.xml").grasps}
    assert margins and all(m is not None for m in margins.values())
    threshold = sorted(margins.values())[len(margins) // 2]
    out = tmp_path / "grasps.yaml"
    proc = graspstudio(
        "export",
        run,
        "--format",
        "isaac_grasp",
        "--out",
        out,
        "--min-load-margin",
        str(threshold),
        "--rank-by",
        "margin",
    )
    assert proc.returncode == 0, proc.stderr
    exported = [int(name.split("_")[1]) for name in yaml.safe_load(out.read_text())["grasps"]]
    wanted = sorted((c for c, m in margins.items() if m >= threshold), key=lambda c: (-margins[c], c))
    assert exported == wanted


def test_evaluate_selects_grasps_of_a_run_folder_only(tmp_path):
    grasps = tmp_path / "g.xml"
    grasps.write_text("<grasps/>")
    assert_one_line_error(graspstudio("evaluate", grasps, "--min-load-margin", "2"), "run folder")
