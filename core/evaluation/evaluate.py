"""Evaluation of a run (DESIGN §10): outcomes, time per grasp, centering, similarity to ground truth.

A *source* is a run folder (grasps.xml, with candidates.jsonl, summary.json and run.json when present)
or a grasp file of another system (isaac_grasp YAML, MultiGripperGrasp JSON, grasps.xml), read through
core.interop. Its grasps are the stored ones: for a run folder, every grasp of grasps.xml (validated and
discovered); for a file, every entry the file does not mark as failed.

Centering needs the object's centre of mass, hence the object mesh. It is found, in this order:
1. the `object_path` argument (`--object PATH`);
2. `object_path` in the run folder's run.json (relative paths are taken from the run folder);
3. otherwise an InputError that says to pass --object.
The mesh is loaded, scaled (units from the run's config unless given) and repaired exactly as the run
prepared it (no collision decomposition is needed), so the centre of mass is the one the trials used.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from graspstudio.core.errors import InputError
from graspstudio.core.formats.fileio import atomic_write_text, read_jsonl, write_json
from graspstudio.core.formats.grasp_file import read_grasps
from graspstudio.core.formats.interop import ImportedGrasps, read_grasp_source
from graspstudio.core.geometry.similarity import Centering, GraspPoses, SetSimilarity, centering, compare_sets
from graspstudio.core.geometry.transforms import Pose
from graspstudio.core.vocabulary import OUTCOMES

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
}


# ----------------------------------------------------------------------------------------- sources


@dataclass(eq=False)
class Source:
    """The grasps of one system on one object, with whatever run data came with them."""

    name: str
    path: Path
    kind: str
    """"run" (a graspstudio run folder) or the format of a grasp file (isaac_grasp, mgg, grasps_xml, ...)."""
    grasps: GraspPoses
    """Stored grasps, object_T_gripper."""
    openings_m: np.ndarray
    """(n,) opening per grasp, NaN where unknown."""
    grasp_kinds: tuple[str, ...]
    records: list[dict[str, Any]] = field(default_factory=list)
    """candidates.jsonl records (empty for grasp files)."""
    summary: dict[str, Any] | None = None
    run_info: dict[str, Any] | None = None
    object_file: str = ""
    object_sha256: str = ""
    units: str | None = None
    """The object units the run used (from its config), when known."""
    entries: int = 0
    """Entries in a grasp file (all of them, failed ones too)."""
    labels: dict[str, int] = field(default_factory=dict)
    """Counts of a grasp file's own labels (passed/failed/unlabelled)."""
    wall_time_s: float | None = None
    """Wall time the other system reported (MGG `runtime`), for grasp files."""


def _grasp_poses_from_candidates(candidates: Sequence[Any]) -> tuple[GraspPoses, np.ndarray]:
    poses = [c.gripper_T_object.inverse() for c in candidates]
    openings = np.array([np.nan if c.opening_m is None else c.opening_m for c in candidates], dtype=float)
    return GraspPoses.from_poses(poses, [c.id for c in candidates]), openings


def load_source(path: str | Path, *, name: str | None = None, base_to_tcp: Pose | str | None = None) -> Source:
    """A run folder or a grasp file as a Source (InputError/GraspFileError on any problem)."""
    path = Path(path)
    if path.is_dir():
        return _load_run_folder(path, name)
    if not path.exists():
        raise InputError("no such run folder or grasp file", path=path)
    imported = read_grasp_source(path, base_to_tcp=base_to_tcp)
    return _source_from_file(imported, name or path.stem)


def _load_run_folder(path: Path, name: str | None) -> Source:
    grasps_xml = path / "grasps.xml"
    if not grasps_xml.exists():
        raise InputError("not a run folder (no grasps.xml)", path=path)
    grasp_set = read_grasps(grasps_xml)
    records: list[dict[str, Any]] = []
    if (path / "candidates.jsonl").exists():
        records = list(read_jsonl(path / "candidates.jsonl"))
    summary = _read_json_object(path / "summary.json")
    run_info = _read_json_object(path / "run.json")
    poses = [g.object_T_gripper for g in grasp_set.grasps]
    openings = np.array([np.nan if g.opening_m is None else g.opening_m for g in grasp_set.grasps], dtype=float)
    units = None
    for config in ((run_info or {}).get("config"), grasp_set.config):
        if isinstance(config, dict) and isinstance(config.get("object"), dict) and config["object"].get("units"):
            units = str(config["object"]["units"])
            break
    return Source(
        name=name or path.resolve().name,
        path=path,
        kind="run",
        grasps=GraspPoses.from_poses(poses, [g.id for g in grasp_set.grasps]),
        openings_m=openings,
        grasp_kinds=tuple(g.kind for g in grasp_set.grasps),
        records=records,
        summary=summary,
        run_info=run_info,
        object_file=grasp_set.object_file,
        object_sha256=grasp_set.object_sha256,
        units=units,
        entries=len(records),
    )


def _source_from_file(imported: ImportedGrasps, name: str) -> Source:
    accepted = imported.accepted()
    poses, openings = _grasp_poses_from_candidates(accepted)
    labels = Counter(
        "unlabelled" if ok is None else ("passed" if ok else "failed") for ok in imported.succeeded
    )
    return Source(
        name=name,
        path=imported.path,
        kind=imported.format,
        grasps=poses,
        openings_m=openings,
        grasp_kinds=tuple("validated" if imported.format != "grasps_xml" else c.source.split(":")[-1] for c in accepted),
        object_file=imported.object_name,
        entries=len(imported.candidates),
        labels=dict(labels),
        wall_time_s=imported.wall_time_s,
    )


def _read_json_object(path: Path) -> dict[str, Any] | None:
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"cannot read as JSON ({' '.join(str(exc).split())})", path=path) from None
    if not isinstance(data, dict):
        raise InputError("top level must be a JSON object", path=path)
    return data


# ----------------------------------------------------------------------------------------- object


@dataclass(frozen=True, eq=False)
class ObjectInfo:
    """The object as the run saw it: mesh in metres (its own CAD frame), centre of mass, size."""

    path: Path
    found_by: str
    """How the mesh was found: "--object" or "run.json"."""
    mesh: Any
    com_m: np.ndarray
    size_m: float
    sha256: str
    units: str


def find_object(source: Source, object_path: str | Path | None) -> tuple[Path, str]:
    """The mesh of a source: --object, then run.json's object_path, else an InputError saying what to do."""
    if object_path is not None:
        return Path(object_path), "--object"
    info = source.run_info or {}
    named = info.get("object_path") or (info.get("object") if isinstance(info.get("object"), str) else None)
    if named:
        candidate = Path(named)
        if not candidate.is_absolute():
            candidate = source.path / candidate
        if candidate.exists():
            return candidate, "run.json"
        raise InputError(f"run.json names the object {named!r}, which does not exist; pass --object PATH",
                         path=source.path)
    made = "the run was made from" if source.kind == "run" else "the file's object is"
    hint = f" ({made} {source.object_file!r})" if source.object_file else ""
    where = "no run.json in the run folder" if source.kind == "run" else f"the {source.kind} file does not name its mesh"
    raise InputError(f"cannot find the object mesh for centering: {where}; pass --object PATH{hint}", path=source.path)


def load_object_info(path: str | Path, *, units: str | None = None, found_by: str = "--object") -> ObjectInfo:
    """Load, scale and repair the mesh as the run did, and compute its centre of mass (ObjectError if unusable)."""
    from graspstudio.core.geometry.objects import content_sha256, load_mesh, mass_properties, repair_mesh

    path = Path(path)
    mesh, _, chosen, _ = load_mesh(path, units or "auto")
    mesh, _ = repair_mesh(mesh, path=path)
    _, com, _, _ = mass_properties(mesh, path=path)
    return ObjectInfo(path=path, found_by=found_by, mesh=mesh, com_m=np.asarray(com, dtype=float),
                      size_m=float(np.max(mesh.extents)), sha256=content_sha256(path), units=chosen)


# ----------------------------------------------------------------------------------------- evaluation


@dataclass(eq=False)
class Evaluation:
    """Everything `graspstudio evaluate` reports about one source."""

    source: Source
    object: ObjectInfo
    counts: dict[str, int]
    candidates: int
    validated: int
    discovered: int
    wall_s: float | None
    """Sampling + validation wall time (what time per grasp divides)."""
    time_per_candidate_s: float | None
    time_per_validated_grasp_s: float | None
    time_per_grasp_s: float | None
    """Wall time per stored grasp (validated + discovered)."""
    scores: np.ndarray
    centering: Centering
    similarity: SetSimilarity | None = None
    ground_truth: Path | None = None
    truth_count: int = 0
    warnings: list[str] = field(default_factory=list)

    @property
    def grasp_count(self) -> int:
        return len(self.source.grasps)

    def to_dict(self) -> dict[str, Any]:
        """JSON form (evaluation.json)."""
        sim = None
        if self.similarity is not None:
            s = self.similarity
            sim = {
                "ground_truth": str(self.ground_truth),
                "truth_grasps": self.truth_count,
                "system_grasps": self.grasp_count,
                "symmetric": s.symmetric,
                "coverage": s.coverage,
                "precision": s.precision,
                "best_matches": [
                    {"truth_id": m.truth_id, "system_id": m.system_id, "similarity": m.similarity,
                     "distance_m": m.distance_m, "angle_deg": None if m.angle_rad is None else math.degrees(m.angle_rad)}
                    for m in s.matches
                ],
            }
        return {
            "name": self.source.name,
            "source": str(self.source.path),
            "kind": self.source.kind,
            "object": {"path": str(self.object.path), "found_by": self.object.found_by, "units": self.object.units,
                       "size_m": self.object.size_m, "com_m": [float(v) for v in self.object.com_m],
                       "sha256": self.object.sha256},
            "counts": self.counts,
            "candidates": self.candidates,
            "validated": self.validated,
            "discovered": self.discovered,
            "grasps": self.grasp_count,
            "wall_s": self.wall_s,
            "time_per_candidate_s": self.time_per_candidate_s,
            "time_per_validated_grasp_s": self.time_per_validated_grasp_s,
            "time_per_grasp_s": self.time_per_grasp_s,
            "centering": self.centering.stats(),
            "similarity": sim,
            "warnings": self.warnings,
        }


def _div(a: float | None, b: int) -> float | None:
    return a / b if a is not None and b else None


def load_ground_truth(path: str | Path, *, base_to_tcp: Pose | str | None = None) -> GraspPoses:
    """Ground-truth grasps (object_T_gripper) from any supported grasp file (grasps.xml with kind manual, ...)."""
    imported = read_grasp_source(path, base_to_tcp=base_to_tcp)
    poses, _ = _grasp_poses_from_candidates(imported.accepted())
    if len(poses) == 0:
        raise InputError("the ground truth has no grasps", path=path)
    return poses


def evaluate_source(
    source: Source,
    obj: ObjectInfo,
    *,
    truth: GraspPoses | None = None,
    ground_truth: str | Path | None = None,
    symmetric: bool = True,
) -> Evaluation:
    """Evaluate a loaded source against an object (and ground truth, when given)."""
    warnings: list[str] = []
    if source.object_sha256 and source.object_sha256 != obj.sha256:
        warnings.append(f"{obj.path} is not the file the run was made from (sha256 differs from grasps.xml's): "
                        "centering may be wrong")
    if source.kind == "run":
        counts = Counter(str(r.get("outcome")) for r in source.records)
        if not counts and source.summary:
            counts = Counter({k: int(v) for k, v in (source.summary.get("outcomes") or {}).items() if v})
        
        counts_d = {o: counts.get(o, 0) for o in OUTCOMES}
        counts_d.update({k: v for k, v in counts.items() if k not in OUTCOMES})
        candidates = len(source.records) or int((source.summary or {}).get("candidates") or 0)
        validated = counts_d.get("good", 0)
        discovered = counts_d.get("discovery", 0)
        summary = source.summary or {}
        stages = summary.get("stage_wall_s") or {}
        wall = None
        if "sample" in stages or "validate" in stages:
            wall = float(stages.get("sample", 0.0)) + float(stages.get("validate", 0.0))
        per_candidate = summary.get("time_per_candidate_s", _div(wall, candidates))
        per_validated = summary.get("time_per_validated_grasp_s", _div(wall, validated))
        scores = np.array([r["score"] for r in source.records if isinstance(r.get("score"), (int, float))], dtype=float)
        if not source.records:
            warnings.append("no candidates.jsonl: no score distribution")
    else:
        counts_d = dict(source.labels)
        candidates = source.entries
        validated = len(source.grasps)
        discovered = 0
        wall = source.wall_time_s
        per_candidate = _div(wall, candidates)
        per_validated = _div(wall, validated)
        scores = np.zeros(0)
    evaluation = Evaluation(
        source=source,
        object=obj,
        counts=counts_d,
        candidates=candidates,
        validated=validated,
        discovered=discovered,
        wall_s=wall,
        time_per_candidate_s=per_candidate,
        time_per_validated_grasp_s=per_validated,
        time_per_grasp_s=_div(wall, len(source.grasps)),
        scores=scores,
        centering=centering(source.grasps, obj.com_m, obj.size_m),
        warnings=warnings,
    )
    if truth is not None:
        evaluation.similarity = compare_sets(truth, source.grasps, symmetric=symmetric)
        evaluation.ground_truth = None if ground_truth is None else Path(ground_truth)
        evaluation.truth_count = len(truth)
    return evaluation


def evaluate(
    path: str | Path,
    *,
    ground_truth: str | Path | None = None,
    object_path: str | Path | None = None,
    units: str | None = None,
    symmetric: bool = True,
    base_to_tcp: Pose | str | None = None,
    name: str | None = None,
) -> Evaluation:
    """Load a run folder (or grasp file), find its object, and evaluate it."""
    source = load_source(path, name=name, base_to_tcp=base_to_tcp)
    truth = None if ground_truth is None else load_ground_truth(ground_truth, base_to_tcp=base_to_tcp)
    mesh_path, found_by = find_object(source, object_path)
    obj = load_object_info(mesh_path, units=units or source.units, found_by=found_by)
    return evaluate_source(source, obj, truth=truth, ground_truth=ground_truth, symmetric=symmetric)


def compare(
    paths: Sequence[str | Path],
    *,
    ground_truth: str | Path | None = None,
    object_path: str | Path | None = None,
    units: str | None = None,
    symmetric: bool = True,
    base_to_tcp: Pose | str | None = None,
    names: Sequence[str] | None = None,
) -> list[Evaluation]:
    """Evaluate several sources on the same object against the same ground truth."""
    if names is not None and len(names) != len(paths):
        raise InputError(f"--names gives {len(names)} names for {len(paths)} runs")
    truth = None if ground_truth is None else load_ground_truth(ground_truth, base_to_tcp=base_to_tcp)
    sources = [load_source(p, name=None if names is None else names[i], base_to_tcp=base_to_tcp)
               for i, p in enumerate(paths)]
    _unique_names(sources)
    objects: dict[tuple[str, str | None], ObjectInfo] = {}
    evaluations = []
    for source in sources:
        mesh_path, found_by = find_object(source, object_path)
        key = (str(Path(mesh_path).resolve()), units or source.units)
        if key not in objects:
            objects[key] = load_object_info(mesh_path, units=units or source.units, found_by=found_by)
        evaluations.append(evaluate_source(source, objects[key], truth=truth, ground_truth=ground_truth,
                                           symmetric=symmetric))
    return evaluations


def _unique_names(sources: Sequence[Source]) -> None:
    seen: Counter[str] = Counter()
    for s in sources:
        seen[s.name] += 1
        if seen[s.name] > 1:
            s.name = f"{s.name} ({seen[s.name]})"


# ----------------------------------------------------------------------------------------- reports


def _fmt(value: float | None, spec: str = ".4f", unit: str = "") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value:{spec}}{unit}"


def summary_rows(e: Evaluation) -> list[tuple[str, str]]:
    """The headline numbers of an evaluation, as (label, value) rows."""
    c = e.centering.stats()
    rows = [
        ("candidates", str(e.candidates)),
        ("validated (good)", str(e.validated)),
        ("discovered", str(e.discovered)),
        ("stored grasps", str(e.grasp_count)),
        ("wall time (sample + validate)", _fmt(e.wall_s, ".2f", " s")),
        ("time per candidate", _fmt(e.time_per_candidate_s, ".4f", " s")),
        ("time per validated grasp", _fmt(e.time_per_validated_grasp_s, ".4f", " s")),
        ("time per stored grasp", _fmt(e.time_per_grasp_s, ".4f", " s")),
        ("centering mean", _fmt(c["mean_mm"], ".2f", " mm")),
        ("centering median", _fmt(c["median_mm"], ".2f", " mm")),
        ("centering mean / size", _fmt(c["mean_relative"], ".3f")),
    ]
    if e.similarity is not None:
        rows += [
            ("ground-truth grasps", str(e.truth_count)),
            ("coverage", _fmt(e.similarity.coverage, ".3f")),
            ("precision", _fmt(e.similarity.precision, ".3f")),
        ]
    return rows


def _md_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines


def write_report(e: Evaluation, out_dir: str | Path, *, render: bool = True) -> Path:
    """Write report.md, evaluation.json and the PNG plots into out_dir; returns the report's path."""
    from graspstudio.core.evaluation import plots as eval_plots

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plots: list[tuple[str, str]] = []
    eval_plots.plot_scores(out / PLOTS["scores"], [(e.source.name, e.scores)])
    plots.append(("Score distribution (every candidate with a score)", PLOTS["scores"]))
    eval_plots.plot_outcomes(out / PLOTS["outcomes"], [(e.source.name, e.counts)])
    plots.append(("Outcomes", PLOTS["outcomes"]))
    eval_plots.plot_centering(out / PLOTS["centering"], [(e.source.name, e.centering.distances_mm)])
    plots.append(("Centering: distance from the centre of mass to each grasp's closing line", PLOTS["centering"]))
    if e.similarity is not None:
        eval_plots.plot_similarity(out / PLOTS["similarity"],
                                   [(e.source.name, e.similarity.best_for_truth, e.similarity.best_for_system)])
        plots.append(("Similarity to the ground truth", PLOTS["similarity"]))
    if render:
        eval_plots.plot_grasps(out / PLOTS["grasps"], e.object.mesh, e.object.com_m, e.source.grasps,
                               e.source.openings_m, e.source.grasp_kinds, title=e.source.name)
        plots.append(("The object with its grasps (closing line and fingers; the red dot is the centre of mass)",
                      PLOTS["grasps"]))

    lines = [f"# Evaluation: {e.source.name}", ""]
    lines.append(f"- source: `{e.source.path}` ({e.source.kind})")
    lines.append(f"- object: `{e.object.path}` (found by {e.object.found_by}; units {e.object.units}; size "
                 f"{e.object.size_m * 1000:.1f} mm; centre of mass [{', '.join(f'{v * 1000:.2f}' for v in e.object.com_m)}] mm)")
    if e.ground_truth is not None:
        lines.append(f"- ground truth: `{e.ground_truth}` ({e.truth_count} grasps)")
    for w in e.warnings:
        lines.append(f"- warning: {w}")
    lines += ["", "## Summary", ""]
    lines += _md_table(("quantity", "value"), summary_rows(e))
    lines += ["", "## Outcomes", ""]
    total = sum(e.counts.values())
    lines += _md_table(("outcome", "count", "share"),
                       [(k, str(v), _fmt(v / total if total else None, ".1%")) for k, v in e.counts.items()])
    c = e.centering.stats()
    lines += ["", "## Centering", "",
              "Distance from the object's centre of mass to each stored grasp's closing line (through the TCP "
              "along the closing axis), in mm and relative to the object's size (largest bounding-box extent).", ""]
    lines += _md_table(
        ("grasps", "mean mm", "median mm", "p90 mm", "max mm", "mean / size", "median / size"),
        [(str(c["count"]), _fmt(c["mean_mm"], ".2f"), _fmt(c["median_mm"], ".2f"), _fmt(c["p90_mm"], ".2f"),
          _fmt(c["max_mm"], ".2f"), _fmt(c["mean_relative"], ".3f"), _fmt(c["median_relative"], ".3f"))],
    )
    if e.similarity is not None:
        s = e.similarity
        lines += ["", "## Similarity to the ground truth", "",
                  "S = 0.7·(1 − min(d, 8 cm)/8 cm) + 0.3·⟨q_a, q_b⟩² on the gripper poses in the object frame"
                  + (", the better of a grasp and its 180° twin about the approach axis" if s.symmetric else "")
                  + ". Coverage: mean over ground-truth grasps of the best S among ours; precision: mean over our "
                  "grasps of the best S among the ground truth.", ""]
        lines += _md_table(("coverage", "precision", "ground-truth grasps", "our grasps"),
                           [(_fmt(s.coverage, ".3f"), _fmt(s.precision, ".3f"), str(e.truth_count), str(e.grasp_count))])
        lines += ["", "Best-matching pairs (per ground-truth grasp):", ""]
        lines += _md_table(
            ("ground-truth id", "our grasp id", "S", "distance mm", "angle deg"),
            [(str(m.truth_id), "-" if m.system_id is None else str(m.system_id), f"{m.similarity:.3f}",
              _fmt(None if m.distance_m is None else m.distance_m * 1000, ".1f"),
              _fmt(None if m.angle_rad is None else math.degrees(m.angle_rad), ".1f")) for m in s.matches],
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
    header = ["system", "grasps", "candidates", "wall s", "s / grasp", "s / candidate", "coverage", "precision",
              "centering mean mm", "centering median mm", "centering / size"]
    rows = []
    for e in evaluations:
        c = e.centering.stats()
        rows.append([
            e.source.name, str(e.grasp_count), str(e.candidates), _fmt(e.wall_s, ".2f"),
            _fmt(e.time_per_validated_grasp_s, ".4f"), _fmt(e.time_per_candidate_s, ".4f"),
            _fmt(None if e.similarity is None else e.similarity.coverage, ".3f"),
            _fmt(None if e.similarity is None else e.similarity.precision, ".3f"),
            _fmt(c["mean_mm"], ".2f"), _fmt(c["median_mm"], ".2f"), _fmt(c["mean_relative"], ".3f"),
        ])
    return header, rows


def write_comparison(evaluations: Sequence[Evaluation], out_dir: str | Path) -> Path:
    """Write comparison.md, comparison.json and the overlaid plots; returns the markdown's path."""
    from graspstudio.core.evaluation import plots as eval_plots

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
    lines += ["", "s / grasp = (sampling + validation) wall time / validated grasps (for another system's file, the "
              "wall time it reported, e.g. MGG's runtime, / the grasps it passed).", ""]
    lines += _md_table(header, rows)
    names = [e.source.name for e in evaluations]
    eval_plots.plot_scores(out / PLOTS["scores"], [(n, e.scores) for n, e in zip(names, evaluations)])
    eval_plots.plot_outcomes(out / PLOTS["outcomes"], [(n, e.counts) for n, e in zip(names, evaluations)])
    eval_plots.plot_centering(out / PLOTS["centering"],
                              [(n, e.centering.distances_mm) for n, e in zip(names, evaluations)])
    plots = [("Scores", PLOTS["scores"]), ("Outcomes", PLOTS["outcomes"]), ("Centering", PLOTS["centering"])]
    with_truth = [(n, e) for n, e in zip(names, evaluations) if e.similarity is not None]
    if with_truth:
        eval_plots.plot_similarity(out / PLOTS["similarity"], [(n, e.similarity.best_for_truth,
                                                                 e.similarity.best_for_system) for n, e in with_truth])
        plots.append(("Similarity to the ground truth", PLOTS["similarity"]))
    lines += ["", "## Plots", ""]
    for caption, file in plots:
        lines += [f"### {caption}", "", f"![{caption}]({file})", ""]
    report = out / COMPARISON_MD
    atomic_write_text(report, "\n".join(lines).rstrip() + "\n")
    write_json(out / COMPARISON_JSON, {"systems": [e.to_dict() for e in evaluations]})
    return report
