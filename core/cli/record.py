"""`graspstudio record (RUN_DIR | OBJECT) --candidate ID`: replay one trial and write it as an MP4.

The trial runs through the engine's single stepping function and is rendered offscreen between ticks
(core.run.recording), so the video shows exactly the trial that validation computed.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from graspstudio.core.cli.common import add_config_arguments, config_from_args
from graspstudio.core.cli.config_options import add_field_options
from graspstudio.core.cli.inputs import add_import_arguments, candidates_from_args
from graspstudio.core.cli.run_folders import RunFolders
from graspstudio.core.errors import ConfigError, InputError
from graspstudio.core.geometry.objects import prepare_object
from graspstudio.core.grippers import DEFAULT_GRIPPER, known_grippers, load_gripper
from graspstudio.core.render.backend import require_rendering
from graspstudio.core.render.options import RecordOptions
from graspstudio.core.run.folder import RunFolder
from graspstudio.core.run.recording import DEFAULT_RECORDINGS_DIR, record_trial, same_result
from graspstudio.core.sim.scene import build_scene
from graspstudio.core.vocabulary import Candidate, TrialResult


def parse_size(text: str) -> tuple[int, int]:
    """'640x480' -> (640, 480)."""
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must look like 640x480, got {text!r}") from None
    return width, height


def add_recording_arguments(parser: argparse.ArgumentParser) -> None:
    """--fps, --size, --contacts, --side-view, --track, --shadows, --no-overlay."""
    parser.add_argument("--fps", type=int, default=30, help="frames per second (default: 30)")
    parser.add_argument(
        "--size", type=parse_size, default=(640, 480), metavar="WxH", help="video size in pixels (default: 640x480)"
    )
    parser.add_argument("--contacts", action="store_true", help="show contact points and contact forces")
    parser.add_argument(
        "--side-view", action="store_true", help="add a second view along the closing axis (each view half as wide)"
    )
    parser.add_argument(
        "--track", action="store_true", help="camera follows the gripper (default: fixed, framing the whole lift)"
    )
    parser.add_argument("--shadows", action="store_true", help="render shadows (several times slower on a CPU)")
    parser.add_argument(
        "--no-overlay", action="store_true", help="leave out the text overlay (phase, time, score, outcome)"
    )


def record_options_from_args(args: argparse.Namespace) -> RecordOptions:
    """RecordOptions from the recording arguments (ConfigError for impossible values)."""
    width, height = args.size
    try:
        return RecordOptions(
            fps=args.fps,
            width=width,
            height=height,
            contacts=args.contacts,
            side_view=args.side_view,
            track=args.track,
            shadows=args.shadows,
            overlay=not args.no_overlay,
        )
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `record` command."""
    parser = subparsers.add_parser(
        "record",
        help="replay one trial and write an MP4 (headless, CPU rendering)",
        description="Replay one candidate's trial through the validation engine and render it offscreen to an "
        "H.264 MP4 (phase, time, running score and outcome overlaid). From a run folder the object, gripper, "
        "configuration and candidate come from the folder; from a mesh file give --candidates.",
    )
    parser.add_argument(
        "source", metavar="RUN_DIR|OBJECT", help="a run folder (out/<object>__<gripper>/) or a mesh file"
    )
    parser.add_argument("--candidate", required=True, type=int, metavar="ID", help="id of the candidate to record")
    parser.add_argument(
        "--candidates",
        metavar="FILE",
        help="candidate file (required with OBJECT; with RUN_DIR the folder's candidates.jsonl is used)",
    )
    add_import_arguments(parser)
    parser.add_argument(
        "--gripper",
        default=None,
        metavar="G",
        help=f"gripper name ({', '.join(known_grippers())}) or .toml file (default: the run's, else {DEFAULT_GRIPPER})",
    )
    add_field_options(parser, ["object.units"], inherited="the run's")
    add_config_arguments(parser)
    add_recording_arguments(parser)
    parser.add_argument(
        "--out",
        metavar="FILE.mp4",
        help=f"MP4 to write (default: {DEFAULT_RECORDINGS_DIR}/<object>__<gripper>__c<ID>__<outcome>.mp4)",
    )
    parser.set_defaults(
        handler=run,
        run_folders=RunFolders(
            reads=("source", "candidates"), outputs=(lambda args: args.out or DEFAULT_RECORDINGS_DIR,)
        ),
    )


def _from_run_folder(folder: RunFolder, candidate_id: int) -> tuple[Candidate | None, TrialResult | None]:
    """The candidate (and the run's result for it) from candidates.jsonl, else candidates.json."""
    for record in folder.read_records():
        if record.candidate.id == candidate_id:
            return record.candidate, record.result
    if folder.candidates_json.exists():
        for candidate in folder.read_candidates():
            if candidate.id == candidate_id:
                return candidate, None
    return None, None


def run(args: argparse.Namespace) -> int:
    """Check the inputs and the renderer, replay the trial, write the MP4."""
    options = record_options_from_args(args)
    source = Path(args.source)
    stored: TrialResult | None = None
    candidate: Candidate | None = None
    if source.is_dir():
        folder = RunFolder(source)
        spec = folder.read_spec()
        object_path = Path(spec.object_path)
        if not object_path.is_absolute():
            object_path = source / object_path
        if not object_path.exists():
            raise InputError(
                f"run.json names the object {spec.object_path!r}, which does not exist; record from the mesh instead: "
                f"graspstudio record OBJECT --candidates FILE --candidate {args.candidate}",
                path=source,
            )
        config = config_from_args(args, base=spec.config)
        gripper_name = args.gripper or spec.gripper
        if args.candidates:
            candidates = candidates_from_args(args.candidates, args)
        else:
            candidate, stored = _from_run_folder(folder, args.candidate)
            if candidate is None:
                raise InputError(f"no candidate with id {args.candidate} in this run folder", path=source)
            candidates = [candidate]
    else:
        if not args.candidates:
            raise InputError("recording from a mesh needs --candidates FILE (or give a run folder)", path=source)
        object_path = source
        config = config_from_args(args)
        gripper_name = args.gripper or DEFAULT_GRIPPER
        candidates = candidates_from_args(args.candidates, args)
    if candidate is None:
        by_id = {c.id: c for c in candidates}
        if args.candidate not in by_id:
            raise InputError(f"no candidate with id {args.candidate}", path=args.candidates)
        candidate = by_id[args.candidate]
    if stored is not None and args.gripper and args.gripper != spec.gripper:
        stored = None  # another gripper than the run's: nothing to compare with
    require_rendering()
    gripper = load_gripper(gripper_name)
    prepared = prepare_object(object_path, config.object)
    for line in prepared.report:
        print(f"  {line}")
    scene = build_scene(prepared, gripper, config)
    recording = record_trial(scene, candidate, args.out, options)
    result = recording.result
    print(
        f"recorded candidate {candidate.id} ({candidate.mode}): {result.outcome}, score {result.score:.3f}, "
        f"{result.end_time_s:.2f} s of trial in {recording.frames} frames at {options.fps} fps "
        f"({options.width}x{options.height}), {recording.wall_s:.2f} s with MUJOCO_GL={os.environ.get('MUJOCO_GL', 'unset')}"
    )
    if stored is not None:
        if same_result(stored, result):
            print(f"same outcome and score as in the run folder ({stored.outcome}, {stored.score:.3f})")
        else:
            print(
                f"note: the run folder has {stored.outcome} (score {stored.score:.3f}) for this candidate; "
                "the configuration, the mesh or the software changed since that run"
            )
    check_video(Path(recording.path), frames=recording.frames)
    print(f"wrote {recording.path}")
    return 0


def check_video(path: Path, *, frames: int) -> None:
    """Read the MP4 just written back: it must open and hold `frames` frames, the first one readable (a full
    disk or a killed encoder leaves a file that will not play). A bad one is removed; one InputError line."""
    import cv2  # lazy, like the renderer: only recording needs it

    capture = cv2.VideoCapture(str(path))
    try:
        readable = capture.isOpened() and capture.read()[0]
        count = int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) if readable else 0
    finally:
        capture.release()
    if readable and count == frames:
        return
    path.unlink(missing_ok=True)
    found = f"{count} of its {frames} frames" if readable else "no frame"
    raise InputError(f"the MP4 written cannot be played back ({found} read; a full disk?): removed it", path=path)
