"""`graspstudio export RUN_DIR --format isaac_grasp|npz|acronym|graspgen --out FILE`: grasps for other tools and
learning pipelines (every format names grasps by candidate id)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from graspstudio.core.cli.common import add_selection_arguments
from graspstudio.core.cli.run_folders import RunFolders
from graspstudio.core.errors import ConfigError, InputError
from graspstudio.core.formats.grasp_file import read_grasps
from graspstudio.core.grippers import load_gripper
from graspstudio.core.interop.isaac_grasp import OPENING_JOINT, write_isaac_grasp
from graspstudio.core.interop.npz import export_npz
from graspstudio.core.run.folder import RunFolder, RunInfo
from graspstudio.core.vocabulary import GRASP_KINDS, GRASP_OUTCOMES, select_grasps

EXPORT_FORMATS = ("isaac_grasp", "npz", "acronym", "graspgen")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `export` command."""
    parser = subparsers.add_parser(
        "export",
        help="export a run's grasps as isaac_grasp YAML, or every candidate as NumPy arrays (.npz), an ACRONYM "
        "HDF5 file (.h5) or a GraspGen JSON",
        description="isaac_grasp: the grasps of grasps.xml as Isaac Sim grasp-editor YAML v1.0 (gripper pose "
        "g_ref in the object frame, confidence = score, cspace_position {finger_opening_m: opening}, named "
        "grasp_<candidate id>). npz: every candidate of candidates.jsonl as arrays (object_T_gripper 4x4, "
        "outcome labels, scores, robustness with its 95%% interval, the load test) for learning. acronym: every "
        "candidate as ACRONYM HDF5 (grasps/transforms, grasps/qualities/flex/object_in_gripper = good or "
        "discovery, object/file, object/scale; the Panda hand's poses in ACRONYM's Franka frame, other grippers' "
        "in g_ref, stated in grasps.attrs). graspgen: the same as GraspGen's per-object JSON (poses of the "
        "gripper's base link).",
    )
    parser.add_argument("source", metavar="RUN_DIR", help="run folder (or, for isaac_grasp, a grasps.xml file)")
    parser.add_argument("--format", required=True, choices=EXPORT_FORMATS, help="what to write")
    parser.add_argument("--out", required=True, metavar="FILE", help="file to write (.yaml or .npz)")
    parser.add_argument(
        "--kinds",
        default=",".join(GRASP_KINDS),
        metavar="K,...",
        help=f"isaac_grasp: which grasp kinds to export (default: {','.join(GRASP_KINDS)})",
    )
    add_selection_arguments(parser)
    parser.add_argument(
        "--object-frame",
        default=None,
        metavar="NAME",
        help="isaac_grasp: object_frame value (default: the object file name)",
    )
    parser.add_argument(
        "--pregrasp-opening",
        type=float,
        default=None,
        metavar="M",
        help=f"isaac_grasp: pregrasp_cspace_position {OPENING_JOINT} in metres (default: the "
        "gripper's maximum opening, when the run's gripper can be loaded)",
    )
    parser.add_argument(
        "--object-file",
        default=None,
        metavar="NAME",
        help="acronym/graspgen: object/file value (default: the object file name of the run)",
    )
    parser.add_argument(
        "--object-scale",
        type=float,
        default=None,
        metavar="S",
        help="acronym/graspgen: object/scale, mesh units to metres (default: the scale the run used)",
    )
    parser.set_defaults(handler=run, run_folders=RunFolders(reads=("source",), outputs=("out",)))


def _object_scale(source: Path, run_info: RunInfo | None) -> float:
    """The mesh-units-to-metres scale the run used (from its config's units, or the mesh itself)."""
    from graspstudio.core.geometry.mesh import load_mesh

    units = run_info.config.object.units if run_info is not None else "auto"
    fixed = {"m": 1.0, "cm": 0.01, "mm": 0.001}
    if units in fixed:
        return fixed[units]
    if run_info is None or not (source / run_info.object_path).exists():
        raise InputError("cannot tell the object's scale (its mesh is gone): pass --object-scale", path=source)
    scale = float(load_mesh(source / run_info.object_path, units)[1])
    if not (math.isfinite(scale) and scale > 0):
        raise InputError(f"the run's mesh gives no usable scale ({scale!r}): pass --object-scale", path=source)
    return scale


def _run_records(source: Path, what: str) -> tuple[RunFolder, list[dict]]:
    """The run folder and its candidates.jsonl lines (the dataset exports carry every key of a line)."""
    if not source.is_dir():
        raise InputError(f"{what} export needs a run folder (it reads candidates.jsonl)", path=source)
    folder = RunFolder(source)
    if not folder.candidates_jsonl.exists():
        raise InputError("no candidates.jsonl (not a run folder?)", path=source)
    return folder, folder.read_record_dicts()


def _export_dataset(args: argparse.Namespace, source: Path, out: Path) -> int:
    from graspstudio.core.interop.acronym import write_acronym
    from graspstudio.core.interop.graspgen import write_graspgen

    folder, records = _run_records(source, args.format)
    run_info = folder.read_info() if folder.is_run() else None
    gripper = run_info.gripper if run_info is not None else folder.read_grasps().gripper
    object_file = (
        args.object_file
        or Path(run_info.object_path if run_info is not None else folder.read_grasps().object_file).name
    )
    scale = args.object_scale if args.object_scale is not None else _object_scale(source, run_info)
    write = write_acronym if args.format == "acronym" else write_graspgen
    out.parent.mkdir(parents=True, exist_ok=True)
    frame = write(out, records, gripper=gripper, object_file=object_file, object_scale=scale)
    held = sum(r.get("outcome") in GRASP_OUTCOMES for r in records)
    print(f"wrote {out}: {len(records)} candidates ({held} held), {args.format}, poses about the frame {frame.name}")
    return 0


def _max_opening(gripper_name: str) -> float | None:
    """The gripper's maximum opening (m), or None when the gripper cannot be loaded."""
    try:
        return float(load_gripper(gripper_name).finger_geometry.max_opening_m)
    except Exception:  # an unknown or unavailable gripper only costs the pregrasp opening
        return None


def _check_numbers(args: argparse.Namespace) -> None:
    """--object-scale must be a finite number > 0, --pregrasp-opening finite and >= 0 (one line otherwise)."""
    if args.object_scale is not None and not (math.isfinite(args.object_scale) and args.object_scale > 0):
        raise ConfigError(f"--object-scale = {args.object_scale!r} must be a finite number > 0 (mesh units to metres)")
    opening = args.pregrasp_opening
    if opening is not None and not (math.isfinite(opening) and 0 <= opening <= 10):
        raise ConfigError(f"--pregrasp-opening = {opening!r} must be a finite number of metres in [0, 10]")


def run(args: argparse.Namespace) -> int:
    """Write the export."""
    _check_numbers(args)
    source = Path(args.source)
    out = Path(args.out)
    if args.format in ("acronym", "graspgen"):
        return _export_dataset(args, source, out)
    if args.format == "npz":
        folder, records = _run_records(source, "npz")
        metadata = {}
        if folder.grasps_xml.exists():
            grasp_set = folder.read_grasps()
            metadata = {"object_file": grasp_set.object_file, "gripper": grasp_set.gripper}
        out.parent.mkdir(parents=True, exist_ok=True)
        export_npz(out, records, metadata=metadata)
        print(f"wrote {out}: {len(records)} candidates")
        return 0
    grasp_set = RunFolder(source).read_grasps() if source.is_dir() else read_grasps(source)
    kinds = [k.strip() for k in args.kinds.split(",") if k.strip()]
    unknown = sorted(set(kinds) - set(GRASP_KINDS))
    if unknown:
        raise InputError(f"--kinds: unknown kind(s) {', '.join(unknown)} (known: {', '.join(GRASP_KINDS)})")
    grasps = select_grasps(
        [g for g in grasp_set.grasps if g.kind in kinds],
        min_load_margin_g=args.min_load_margin,
        min_robustness=args.min_robustness,
        rank_by=args.rank_by,
    )
    pregrasp = args.pregrasp_opening if args.pregrasp_opening is not None else _max_opening(grasp_set.gripper)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_isaac_grasp(out, grasps, object_frame=args.object_frame or grasp_set.object_file, pregrasp_opening_m=pregrasp)
    print(f"wrote {out}: {len(grasps)} grasps (isaac_grasp 1.0, gripper_frame g_ref)")
    return 0
