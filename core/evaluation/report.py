"""The reports of an evaluation: report.md + evaluation.json for one source, comparison.md + .json for several.

Both are markdown with tables and the PNG plots of plots.py beside them; the JSON is `Evaluation.to_dict`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np

from graspstudio.core.evaluation import plots as eval_plots
from graspstudio.core.evaluation.agreement import Agreement, agreement_lines
from graspstudio.core.evaluation.centering import centering_parts
from graspstudio.core.evaluation.evaluate import Evaluation
from graspstudio.core.formats.fileio import atomic_write_text, write_json
from graspstudio.core.geometry.similarity import GraspPoses
from graspstudio.core.transforms import Pose
from graspstudio.core.vocabulary import GRASP_OUTCOMES

REPORT_MD = "report.md"
EVALUATION_JSON = "evaluation.json"
COMPARISON_MD = "comparison.md"
COMPARISON_JSON = "comparison.json"
DEFAULT_EVALUATION_DIR = "evaluation"
PLOTS = {
    "scores": "scores.png",
    "outcomes": "outcomes.png",
    "centering": "centering.png",
    "similarity": "similarity.png",
    "grasps": "grasps.png",
    "margins": "margins.png",
}


def _fmt(value: float | None, spec: str = ".4f", unit: str = "") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value:{spec}}{unit}"


def summary_rows(e: Evaluation) -> list[tuple[str, str]]:
    """The headline numbers of an evaluation, as (label, value) rows."""
    c = {**e.centering.stats(), **e.centering_stats_parts()}
    rows = [
        ("candidates", str(e.candidates)),
        ("validated (good)", str(e.validated)),
        ("discovered", str(e.discovered)),
        ("stored grasps", str(e.grasp_count)),
        ("wall time (sample + validate)", _fmt(e.wall_s, ".2f", " s")),
        ("time per candidate", _fmt(e.time_per_candidate_s, ".4f", " s")),
        ("time per validated grasp", _fmt(e.time_per_validated_grasp_s, ".4f", " s")),
        ("time per stored grasp", _fmt(e.time_per_grasp_s, ".4f", " s")),
        ("centering mean (distance to the closing line)", _fmt(c["mean_mm"], ".2f", " mm")),
        ("centering median", _fmt(c["median_mm"], ".2f", " mm")),
        ("centering mean / size", _fmt(c["mean_relative"], ".3f")),
        (
            "  lateral offset mean / median",
            f"{_fmt(c['lateral_mean_mm'], '.2f')} / {_fmt(c['lateral_median_mm'], '.2f')} mm",
        ),
        (
            "  depth behind the fingertips mean / median",
            f"{_fmt(c['depth_mean_mm'], '.2f')} / {_fmt(c['depth_median_mm'], '.2f')} mm",
        ),
    ]
    if e.similarity is not None:
        rows += [
            ("ground-truth grasps", str(e.truth_count)),
            ("coverage", _fmt(e.similarity.coverage, ".3f")),
            ("precision", _fmt(e.similarity.precision, ".3f")),
        ]
    return rows


def _centering_series(e: Evaluation) -> tuple[str, np.ndarray, np.ndarray, np.ndarray]:
    parts = e.centering_parts or centering_parts(e.source.grasps, e.object.com_m)
    return e.source.name, e.centering.distances_mm, parts.lateral_m * 1000.0, parts.depth_m * 1000.0


def _grasps_to_draw(e: Evaluation) -> tuple[GraspPoses, list[str], str]:
    """A run's every candidate (commanded pose) with its outcome; a grasp file's stored grasps with their kind."""
    records = [r for r in e.source.records if isinstance(r.get("gripper_T_object"), dict) and "outcome" in r]
    if records:
        poses = [
            Pose.from_arrays(r["gripper_T_object"]["pos"], r["gripper_T_object"]["quat"]).inverse() for r in records
        ]
        return (
            GraspPoses.from_poses(poses, [int(r["id"]) for r in records]),
            [str(r["outcome"]) for r in records],
            "candidate",
        )
    return e.source.grasps, list(e.source.grasp_kinds), "grasp"


def _md_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines


def write_report(e: Evaluation, out_dir: str | Path, *, render: bool = True) -> Path:
    """Write report.md, evaluation.json and the PNG plots into out_dir; returns the report's path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plots: list[tuple[str, str]] = []
    eval_plots.plot_scores(out / PLOTS["scores"], [(e.source.name, e.scores)])
    plots.append(("Score distribution (every candidate with a score)", PLOTS["scores"]))
    eval_plots.plot_outcomes(out / PLOTS["outcomes"], [(e.source.name, e.counts)])
    plots.append(("Outcomes", PLOTS["outcomes"]))
    eval_plots.plot_centering(out / PLOTS["centering"], [_centering_series(e)])
    plots.append(("Centering: the distance to the closing line, and its lateral and depth parts", PLOTS["centering"]))
    grasps_held = [r for r in e.source.records if r.get("outcome") in GRASP_OUTCOMES]
    margins = np.array([np.nan if r.get("load_margin_g") is None else r["load_margin_g"] for r in grasps_held])
    robustness = np.array([np.nan if r.get("robustness") is None else r["robustness"] for r in grasps_held])
    cap = float(np.nanmax(margins)) if np.isfinite(margins).any() else 1.0
    eval_plots.plot_margins(out / PLOTS["margins"], margins, robustness, cap_g=cap)
    plots.append(
        ("Load margin and robustness of the grasps (rank and filter with --rank-by, --min-*)", PLOTS["margins"])
    )
    if e.similarity is not None:
        eval_plots.plot_similarity(
            out / PLOTS["similarity"], [(e.source.name, e.similarity.best_for_truth, e.similarity.best_for_system)]
        )
        plots.append(("Similarity to the ground truth", PLOTS["similarity"]))
    if render:
        grasps, labels, what = _grasps_to_draw(e)
        eval_plots.plot_grasps(
            out / PLOTS["grasps"], e.object.mesh, e.object.com_m, grasps, labels, title=e.source.name
        )
        plots.append(
            (
                f"The part with each {what}'s two contact points, coloured by {'outcome' if what == 'candidate' else 'kind'}, "
                "and the approach directions on a sphere",
                PLOTS["grasps"],
            )
        )

    lines = [f"# Evaluation: {e.source.name}", ""]
    lines.append(f"- source: `{e.source.path}` ({e.source.kind})")
    lines.append(
        f"- object: `{e.object.path}` (found by {e.object.found_by}; units {e.object.units}; size "
        f"{e.object.size_m * 1000:.1f} mm; centre of mass [{', '.join(f'{v * 1000:.2f}' for v in e.object.com_m)}] mm)"
    )
    if e.ground_truth is not None:
        lines.append(f"- ground truth: `{e.ground_truth}` ({e.truth_count} grasps)")
    for w in e.warnings:
        lines.append(f"- warning: {w}")
    lines += ["", "## Summary", ""]
    lines += _md_table(("quantity", "value"), summary_rows(e))
    lines += ["", "## Outcomes", ""]
    total = sum(e.counts.values())
    lines += _md_table(
        ("outcome", "count", "share"),
        [(k, str(v), _fmt(v / total if total else None, ".1%")) for k, v in e.counts.items()],
    )
    c = {**e.centering.stats(), **e.centering_stats_parts()}
    lines += [
        "",
        "## Centering",
        "",
        "The paper's figure (design §10): the distance from the object's centre of mass to each stored grasp's "
        "closing line (through the TCP along the closing axis), in mm and relative to the object's size (largest "
        "bounding-box extent). It is √(lateral² + depth²) with the centre of mass in the grasp's frame: the "
        "**lateral offset** across the finger width (off the middle of the pads) and the **depth** along the "
        "approach behind the fingertips (a deep grasp of a long part has depth but no offset).",
        "",
    ]
    lines += _md_table(
        (
            "grasps",
            "mean mm",
            "median mm",
            "p90 mm",
            "max mm",
            "mean / size",
            "median / size",
            "lateral mean / median mm",
            "depth mean / median mm",
        ),
        [
            (
                str(c["count"]),
                _fmt(c["mean_mm"], ".2f"),
                _fmt(c["median_mm"], ".2f"),
                _fmt(c["p90_mm"], ".2f"),
                _fmt(c["max_mm"], ".2f"),
                _fmt(c["mean_relative"], ".3f"),
                _fmt(c["median_relative"], ".3f"),
                f"{_fmt(c['lateral_mean_mm'], '.2f')} / {_fmt(c['lateral_median_mm'], '.2f')}",
                f"{_fmt(c['depth_mean_mm'], '.2f')} / {_fmt(c['depth_median_mm'], '.2f')}",
            )
        ],
    )
    if e.similarity is not None:
        s = e.similarity
        lines += [
            "",
            "## Similarity to the ground truth",
            "",
            "S = 0.7·(1 − min(d, 8 cm)/8 cm) + 0.3·⟨q_a, q_b⟩² on the gripper poses in the object frame"
            + (", the better of a grasp and its 180° twin about the approach axis" if s.symmetric else "")
            + ". Coverage: mean over ground-truth grasps of the best S among ours; precision: mean over our "
            "grasps of the best S among the ground truth.",
            "",
        ]
        lines += _md_table(
            ("coverage", "precision", "ground-truth grasps", "our grasps"),
            [(_fmt(s.coverage, ".3f"), _fmt(s.precision, ".3f"), str(e.truth_count), str(e.grasp_count))],
        )
        lines += ["", "Best-matching pairs (per ground-truth grasp):", ""]
        lines += _md_table(
            ("ground-truth id", "our grasp id", "S", "distance mm", "angle deg"),
            [
                (
                    str(m.truth_id),
                    "-" if m.system_id is None else str(m.system_id),
                    f"{m.similarity:.3f}",
                    _fmt(None if m.distance_m is None else m.distance_m * 1000, ".1f"),
                    _fmt(None if m.angle_rad is None else math.degrees(m.angle_rad), ".1f"),
                )
                for m in s.matches
            ],
        )
    lines += ["", "## Plots", ""]
    for caption, file in plots:
        lines += [f"### {caption}", "", f"![{caption}]({file})", ""]
    report = out / REPORT_MD
    atomic_write_text(report, "\n".join(lines).rstrip() + "\n")
    write_json(out / EVALUATION_JSON, e.to_dict())
    return report


def comparison_rows(evaluations: Sequence[Evaluation]) -> tuple[list[str], list[list[str]]]:
    """The side-by-side table (header, rows), one row per system, like the paper's."""
    header = [
        "system",
        "grasps",
        "candidates",
        "wall s",
        "s / grasp",
        "s / candidate",
        "coverage",
        "precision",
        "centering mean mm",
        "centering median mm",
        "centering / size",
        "lateral mean mm",
        "depth mean mm",
    ]
    rows = []
    for e in evaluations:
        c = {**e.centering.stats(), **e.centering_stats_parts()}
        rows.append(
            [
                e.source.name,
                str(e.grasp_count),
                str(e.candidates),
                _fmt(e.wall_s, ".2f"),
                _fmt(e.time_per_validated_grasp_s, ".4f"),
                _fmt(e.time_per_candidate_s, ".4f"),
                _fmt(None if e.similarity is None else e.similarity.coverage, ".3f"),
                _fmt(None if e.similarity is None else e.similarity.precision, ".3f"),
                _fmt(c["mean_mm"], ".2f"),
                _fmt(c["median_mm"], ".2f"),
                _fmt(c["mean_relative"], ".3f"),
                _fmt(c["lateral_mean_mm"], ".2f"),
                _fmt(c["depth_mean_mm"], ".2f"),
            ]
        )
    return header, rows


def write_comparison(
    evaluations: Sequence[Evaluation], out_dir: str | Path, *, agreements: Sequence[Agreement] = ()
) -> Path:
    """Write comparison.md, comparison.json and the overlaid plots (and the label agreement of labelled
    grasp files with runs, when there is any); returns the markdown's path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    header, rows = comparison_rows(evaluations)
    lines = ["# Comparison", ""]
    for e in evaluations:
        lines.append(f"- {e.source.name}: `{e.source.path}` ({e.source.kind})")
    truths = {str(e.ground_truth) for e in evaluations if e.ground_truth is not None}
    if truths:
        lines.append(f"- ground truth: `{truths.pop()}` ({evaluations[0].truth_count} grasps)")
    lines.append(f"- object: `{evaluations[0].object.path}` (size {evaluations[0].object.size_m * 1000:.1f} mm)")
    for e in evaluations:
        for w in e.warnings:
            lines.append(f"- warning ({e.source.name}): {w}")
    lines += [
        "",
        "s / grasp = (sampling + validation) wall time / validated grasps (for another system's file, the "
        "wall time it reported, e.g. MGG's runtime, / the grasps it passed).",
        "",
    ]
    lines += _md_table(header, rows)
    if agreements:
        lines += ["", "## Label agreement", "", *agreement_lines(agreements)]
    names = [e.source.name for e in evaluations]
    eval_plots.plot_scores(out / PLOTS["scores"], [(n, e.scores) for n, e in zip(names, evaluations, strict=True)])
    eval_plots.plot_outcomes(out / PLOTS["outcomes"], [(n, e.counts) for n, e in zip(names, evaluations, strict=True)])
    eval_plots.plot_centering(out / PLOTS["centering"], [_centering_series(e) for e in evaluations])
    plots = [("Scores", PLOTS["scores"]), ("Outcomes", PLOTS["outcomes"]), ("Centering", PLOTS["centering"])]
    with_truth = [(n, e) for n, e in zip(names, evaluations, strict=True) if e.similarity is not None]
    if with_truth:
        eval_plots.plot_similarity(
            out / PLOTS["similarity"],
            [(n, e.similarity.best_for_truth, e.similarity.best_for_system) for n, e in with_truth],
        )
        plots.append(("Similarity to the ground truth", PLOTS["similarity"]))
    lines += ["", "## Plots", ""]
    for caption, file in plots:
        lines += [f"### {caption}", "", f"![{caption}]({file})", ""]
    report = out / COMPARISON_MD
    atomic_write_text(report, "\n".join(lines).rstrip() + "\n")
    write_json(
        out / COMPARISON_JSON,
        {"systems": [e.to_dict() for e in evaluations], "agreement": [a.to_dict() for a in agreements]},
    )
    return report
