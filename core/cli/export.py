"""`graspstudio export RUN_DIR --format isaac_grasp|npz --out FILE`: grasps for other tools and learning pipelines."""

from __future__ import annotations

import argparse
from pathlib import Path

from graspstudio.core.errors import InputError
from graspstudio.core.formats.grasp_file import KINDS, read_grasps
from graspstudio.core.formats.isaac_grasp import OPENING_JOINT, write_isaac_grasp
from graspstudio.core.formats.npz import export_npz, read_run_records
from graspstudio.core.grippers import load_gripper

EXPORT_FORMATS = ("isaac_grasp", "npz")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `export` command."""
    parser = subparsers.add_parser(
        "export",
        help="export a run's grasps as isaac_grasp YAML, or every candidate as NumPy arrays (.npz)",
        description="isaac_grasp: the grasps of grasps.xml as Isaac Sim grasp-editor YAML v1.0 (gripper pose "
        "g_ref in the object frame, confidence = score, cspace_position {finger_opening_m: opening}). npz: every "
        "candidate of candidates.jsonl as arrays (object_T_gripper 4x4, outcome labels, scores) for learning.",
    )
    parser.add_argument("source", metavar="RUN_DIR", help="run folder (or, for isaac_grasp, a grasps.xml file)")
    parser.add_argument("--format", required=True, choices=EXPORT_FORMATS, help="what to write")
    parser.add_argument("--out", required=True, metavar="FILE", help="file to write (.yaml or .npz)")
    parser.add_argument(
        "--kinds",
        default=",".join(KINDS),
        metavar="K,...",
        help=f"isaac_grasp: which grasp kinds to export (default: {','.join(KINDS)})",
    )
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
    parser.set_defaults(handler=run)


def _max_opening(gripper_name: str) -> float | None:
    """The gripper's maximum opening (m), or None when the gripper cannot be loaded."""
    try:
        return float(load_gripper(gripper_name).finger_geometry.max_opening_m)
    except Exception:  # an unknown or unavailable gripper only costs the pregrasp opening
        return None


def run(args: argparse.Namespace) -> int:
    """Write the export."""
    source = Path(args.source)
    out = Path(args.out)
    if args.format == "npz":
        if not source.is_dir():
            raise InputError("npz export needs a run folder (it reads candidates.jsonl)", path=source)
        records = read_run_records(source / "candidates.jsonl")
        metadata = {}
        if (source / "grasps.xml").exists():
            grasp_set = read_grasps(source / "grasps.xml")
            metadata = {"object_file": grasp_set.object_file, "gripper": grasp_set.gripper}
        out.parent.mkdir(parents=True, exist_ok=True)
        export_npz(out, records, metadata=metadata)
        print(f"wrote {out}: {len(records)} candidates")
        return 0
    grasps_xml = source / "grasps.xml" if source.is_dir() else source
    grasp_set = read_grasps(grasps_xml)
    kinds = [k.strip() for k in args.kinds.split(",") if k.strip()]
    unknown = sorted(set(kinds) - set(KINDS))
    if unknown:
        raise InputError(f"--kinds: unknown kind(s) {', '.join(unknown)} (known: {', '.join(KINDS)})")
    grasps = [g for g in grasp_set.grasps if g.kind in kinds]
    pregrasp = args.pregrasp_opening if args.pregrasp_opening is not None else _max_opening(grasp_set.gripper)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_isaac_grasp(out, grasps, object_frame=args.object_frame or grasp_set.object_file, pregrasp_opening_m=pregrasp)
    print(f"wrote {out}: {len(grasps)} grasps (isaac_grasp 1.0, gripper_frame g_ref)")
    return 0
