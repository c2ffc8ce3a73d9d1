"""`graspstudio grippers`: the known grippers, where they come from, their opening, whether usable offline."""

from __future__ import annotations

import argparse
import json
from typing import Any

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
