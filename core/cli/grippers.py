"""`graspstudio grippers`: the known grippers, where they come from, their opening, whether usable offline;
`graspstudio grippers check G`: whether a gripper is fit for labelling (core/run/gripper_check.py)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from graspstudio.core.cli.common import add_config_arguments, config_from_args
from graspstudio.core.cli.run_folders import RunFolders
from graspstudio.core.errors import GripperError
from graspstudio.core.grippers import gripper_source, known_grippers, load_gripper


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `grippers` command."""
    parser = subparsers.add_parser(
        "grippers",
        help="list the known grippers (source, opening range, available offline now)",
        description="List the grippers --gripper NAME accepts: where each comes from (embedded, MuJoCo Menagerie), "
        "its opening range, and whether it can be used offline right now. Nothing is downloaded: a Menagerie "
        "gripper that is not on disk yet (MENAGERIE_ROOT or the mujoco_menagerie cache) shows 'no'. "
        'A gripper of your own is given as --gripper FILE.toml (type = "parallel_jaw", "mjcf" or "urdf").',
    )
    parser.add_argument("--json", action="store_true", help="print the list as JSON")
    parser.set_defaults(handler=run)
    actions = parser.add_subparsers(dest="action", metavar="{check}")
    check = actions.add_parser(
        "check",
        help="measure a gripper and say whether it is fit for labelling",
        description="Opening range, closing time, squeeze force on a 30 mm reference cube, the heaviest reference "
        "cube held at the default friction, pad penetration, g_ref against the closed fingertips, and a picture "
        "of the gripper with g_ref, the closing axis and the pad region; writes report.md, check.json and "
        "gripper.png. Exit code 0 when fit for labelling, 1 when not.",
    )
    check.add_argument("gripper", metavar="G", help="gripper name or a gripper .toml file")
    check.add_argument("--out", metavar="DIR", help="folder for the report (default: out/gripper_check/NAME)")
    check.add_argument("--no-picture", action="store_true", help="skip the rendered picture")
    add_config_arguments(check)
    check.set_defaults(handler=run_check, run_folders=RunFolders(outputs=("out",)))


def gripper_rows() -> list[dict[str, Any]]:
    """One row per known gripper: name, source, offline, where, opening (m, None when unknown), description."""
    rows = []
    for name, description in known_grippers().items():
        source, available, where = gripper_source(name)
        row: dict[str, Any] = {
            "name": name,
            "source": source,
            "offline": available,
            "where": where,
            "min_opening_m": None,
            "max_opening_m": None,
            "description": description,
        }
        if available:
            try:
                gripper = load_gripper(name)
                row["max_opening_m"] = float(gripper.finger_geometry.max_opening_m)
                row["min_opening_m"] = 0.0
            except GripperError as exc:
                row["offline"] = False
                row["where"] = f"error: {exc}"
        rows.append(row)
    return rows


def run(args: argparse.Namespace) -> int:
    """Print the table (or JSON)."""
    rows = gripper_rows()
    if args.json:
        print(json.dumps({"grippers": rows}, indent=2))
        return 0
    table = [("name", "source", "opening", "offline", "description", "where")]
    for row in rows:
        opening = (
            "?"
            if row["max_opening_m"] is None
            else f"{row['min_opening_m'] * 1e3:.0f}-{row['max_opening_m'] * 1e3:.1f} mm"
        )
        table.append(
            (row["name"], row["source"], opening, "yes" if row["offline"] else "no", row["description"], row["where"])
        )
    widths = [max(len(r[i]) for r in table) for i in range(len(table[0]) - 1)]
    for r in table:
        print("  ".join(f"{cell:<{w}}" for cell, w in zip(r, widths, strict=False)) + "  " + r[-1])
    print(
        'also: --gripper FILE.toml (type = "parallel_jaw" with its parameters, type = "mjcf" for your own MJCF, type = "urdf" for a URDF)'
    )
    return 0


def run_check(args: argparse.Namespace) -> int:
    """Check one gripper, write the report, print the verdict (exit 1 when not fit)."""
    from graspstudio.core.render.gripper_picture import render_gripper_picture
    from graspstudio.core.run.gripper_check import check_gripper, report_markdown, write_check_report

    config = config_from_args(args)
    gripper = load_gripper(args.gripper)
    result, scene = check_gripper(gripper, config=config, keep_scene=True)
    out = Path(args.out) if args.out else Path("out") / "gripper_check" / gripper.name
    if not args.no_picture:
        result.picture = render_gripper_picture(scene, out / "gripper.png").name
    md_path, json_path = write_check_report(result, out)
    print(report_markdown(result).split("\n\n| measure")[0].replace("**", ""))
    print(f"wrote {md_path} and {json_path}" + (f" and {out / result.picture}" if result.picture else ""))
    return 0 if result.fit else 1
