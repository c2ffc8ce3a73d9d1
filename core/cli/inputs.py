"""Command-line options for commands that read grasp files: the format and the base-to-TCP transform."""

from __future__ import annotations

import argparse
from pathlib import Path

from graspstudio.core.formats.candidates import check_reach
from graspstudio.core.formats.fileio import check_input_file
from graspstudio.core.interop.imported import BASE_TO_TCP
from graspstudio.core.interop.readers import FORMATS, read_candidate_file
from graspstudio.core.vocabulary import Candidate


def add_import_arguments(parser: argparse.ArgumentParser, *, format_option: str | None = "--candidates-format") -> None:
    """--candidates-format (when format_option is given) and --base-to-tcp, for commands that read grasp files."""
    if format_option:
        parser.add_argument(
            format_option,
            choices=FORMATS,
            default="auto",
            help="format of the grasp file: candidates (graspstudio JSON), grasps_xml, isaac_grasp (YAML v1.0), "
            "mgg (MultiGripperGrasp JSON), acronym (HDF5), graspgen (JSON); default auto: from the suffix and the "
            "content",
        )
    parser.add_argument(
        "--base-to-tcp",
        metavar="X,Y,Z[,QW,QX,QY,QZ]",
        default=None,
        help="pose of graspstudio's g_ref (TCP between the closed fingertips, +z approach, +x closing) in the "
        "gripper frame an isaac_grasp/MGG file's poses are about (metres, wxyz); default: from the file's "
        f"gripper name ({', '.join(k for k in BASE_TO_TCP if k != 'g_ref')}) or g_ref",
    )


def candidates_from_args(path: str | Path, args: argparse.Namespace) -> list[Candidate]:
    """read_candidate_file with the --candidates-format and --base-to-tcp options of `args`: a regular file
    (no FIFO or device, whatever reader its format has), every candidate within reach of the gripper."""
    check_input_file(path, expected="a grasp file")
    candidates = read_candidate_file(
        path,
        format=getattr(args, "candidates_format", "auto") or "auto",
        base_to_tcp=getattr(args, "base_to_tcp", None),
    )
    return [check_reach(c, where=f"candidate {c.id}", path=path) for c in candidates]
