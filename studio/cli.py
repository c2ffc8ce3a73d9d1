"""`graspstudio studio [OBJECT | RUN_DIR]`: the browser studio, registered through the entry-point group
`graspstudio.commands` (core's CLI never imports the studio)."""

from __future__ import annotations

import argparse
import signal
import socket
import sys
import time
from pathlib import Path

from graspstudio.core.cli.common import add_config_arguments, add_gripper_argument, config_from_args
from graspstudio.core.cli.config_options import add_field_options
from graspstudio.core.errors import ConfigError, InputError
from graspstudio.studio.serving import DEFAULT_HOST, DEFAULT_MAX_UPLOAD_BYTES, DEFAULT_PORT, LOCAL_HOSTS


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `studio` and `share` commands."""
    register_share(subparsers)
    parser = subparsers.add_parser(
        "studio",
        help="open the browser studio: watch trials in real time, inspect candidates, author ground truth",
        description="Serve the browser studio (viser) on 127.0.0.1 and print its URL: candidates coloured by "
        "outcome (generate, load, filter, select, validate all), the selected trial played in real time, "
        "manual ground-truth authoring with a gizmo, MP4 recording. OBJECT is a mesh file (default: the "
        "bundled bar); RUN_DIR is a run folder (with run.json) to open with its candidates and results.",
    )
    parser.add_argument(
        "source",
        nargs="?",
        default=None,
        metavar="OBJECT | RUN_DIR",
        help="mesh file or run folder (default: the bundled bar.stl)",
    )
    add_field_options(parser, ["object.units"])
    add_gripper_argument(parser)
    parser.add_argument(
        "--host",
        default=DEFAULT_HOST,
        help=f"address to bind (default: {DEFAULT_HOST}); any other address serves the studio to the network, "
        "behind a token printed in its URL",
    )
    parser.add_argument(
        "--port",
        type=int,
        default=DEFAULT_PORT,
        help=f"port (default: {DEFAULT_PORT}; the next free one is used when it is busy)",
    )
    parser.add_argument(
        "--out",
        metavar="DIR",
        default=None,
        help="output root for run folders (default: out/, or the RUN_DIR's parent)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        metavar="N",
        default=None,
        help="worker processes for Validate all (default: all cores; 1 = in the studio process)",
    )
    parser.add_argument(
        "--max-upload-mb",
        type=float,
        metavar="MB",
        default=DEFAULT_MAX_UPLOAD_BYTES / 2**20,
        help=f"largest mesh the browser may upload, in MiB (default: {DEFAULT_MAX_UPLOAD_BYTES / 2**20:.0f})",
    )
    add_config_arguments(parser)
    parser.set_defaults(handler=run)


def check_host(host: str) -> None:
    """--host must resolve to an address of this machine that a server can bind (one ConfigError line otherwise:
    viser binds in a thread of its own, and a host it cannot bind would leave a studio that never serves)."""
    try:
        addresses = socket.getaddrinfo(host.strip("[]"), None, type=socket.SOCK_STREAM)
    except (socket.gaierror, UnicodeError) as exc:
        reason = exc.strerror if isinstance(exc, socket.gaierror) else "not a host name"
        raise ConfigError(f"--host {host!r} does not resolve ({reason})") from None
    problem = "no address"
    for family, kind, _, _, address in addresses:
        try:
            with socket.socket(family, kind) as probe:
                probe.bind((address[0], 0))
            return
        except OSError as exc:
            problem = exc.strerror or str(exc)
    raise ConfigError(f"--host {host!r} is not an address of this machine ({problem})")


def run(args: argparse.Namespace) -> int:
    """Start the studio and serve until interrupted."""
    from graspstudio.studio.app import Studio  # lazy: viser is slow to import; other commands never need it

    if not 0 < args.port < 65536:
        raise ConfigError(f"--port must be 1..65535, got {args.port}")
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers must be at least 1, got {args.workers}")
    if not args.max_upload_mb > 0:
        raise ConfigError(f"--max-upload-mb must be positive, got {args.max_upload_mb}")
    check_host(args.host)
    config = config_from_args(args)
    if args.source is not None and not Path(args.source).exists():
        raise InputError("no such mesh file or run folder", path=args.source)
    if args.host not in LOCAL_HOSTS:
        print(
            f"graspstudio: warning: serving on {args.host}: the studio has no authentication; anyone who can "
            "reach this address can use it and write into its run folders",
            file=sys.stderr,
        )
    studio = Studio(
        source=args.source,
        gripper=args.gripper,
        config=config,
        host=args.host,
        port=args.port,
        out_root=args.out,
        workers=args.workers,
        max_upload_bytes=int(args.max_upload_mb * 2**20),
    )
    _stop_on_signals()
    # Ctrl+C at any moment from here on (the URL may be read before this process reaches its sleep) stops it.
    try:
        session = studio.session
        print(
            f"graspstudio studio: {session.prepared.name} with {session.gripper.name}, run folder {session.folder.path}"
        )
        print(f"open {studio.url} in a browser (Ctrl+C to stop)", flush=True)
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        _stop_within(studio, STOP_TIMEOUT_S)
    return 0


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def _stop_on_signals() -> None:
    """SIGINT and SIGTERM stop the studio cleanly, whatever this process inherited: a process started with
    SIGINT ignored (a background job of a script, a worker of a test runner) would otherwise never stop on
    Ctrl+C or `kill -INT`, and SIGTERM would skip the stop."""
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, _interrupt)


STOP_TIMEOUT_S = 30.0
"""How long Ctrl+C waits for the studio's orderly stop (playback threads, the server) before it exits anyway."""


def _stop_within(studio: object, timeout_s: float) -> None:
    """Stop the studio on a thread of its own; when that has not finished within `timeout_s` (a thread stuck),
    print every thread's stack and one line, and exit with status 1 at once (a stuck thread would hold the
    interpreter's own exit; nothing is half-written: every file the studio writes is written atomically)."""
    import faulthandler
    import os
    import threading

    finished = threading.Event()

    def stop() -> None:
        try:
            studio.stop()
        finally:
            finished.set()

    threading.Thread(target=stop, name="studio-stop", daemon=True).start()
    if finished.wait(timeout_s):
        return
    faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
    print(f"graspstudio: error: the studio did not stop within {timeout_s:g} s (its threads above)", file=sys.stderr)
    sys.stderr.flush()
    os._exit(1)


def register_share(subparsers: argparse._SubParsersAction) -> None:
    """Add the `share` command: a candidate's trial as the studio's shared page, from the command line."""
    parser = subparsers.add_parser(
        "share",
        help="write a candidate's trial as a self-contained page (for reports and bug trackers)",
        description="Play candidate ID of the run folder RUN_DIR once (the batch's own stepping, re-validated as "
        "the batch labels it) and write the studio's share folder to DIR: index.html (the verdict, the phases, "
        "plots and the player), trial.html (viser's static client with the trial embedded; it opens from "
        "file:// with no server), verdict.txt, trial.json and timeline.npz.",
    )
    parser.add_argument("run", metavar="RUN_DIR", help="a run folder (with run.json)")
    parser.add_argument("--candidate", type=int, required=True, metavar="ID", help="the candidate's id")
    parser.add_argument("--out", required=True, metavar="DIR", help="the folder to write (replaced if it exists)")
    parser.add_argument(
        "--view",
        choices=("world", "gripper"),
        default="world",
        help="world: the scene as simulated, gravity down (default); gripper: the gripper held still",
    )
    parser.set_defaults(handler=run_share)


def run_share(args: argparse.Namespace) -> int:
    """Write the share folder of one candidate's trial."""
    from graspstudio.core.sim.explain import explain
    from graspstudio.core.sim.timeline import record_timeline
    from graspstudio.studio.session import Session, is_run_folder
    from graspstudio.studio.share import export_trial  # lazy: viser is slow to import

    if not Path(args.run).is_dir() or not is_run_folder(args.run):
        raise InputError("not a run folder (no run.json)", path=args.run)
    session = Session.for_run(args.run)
    candidate = next((c for c in session.candidates if c.id == args.candidate), None)
    if candidate is None:
        raise InputError(f"no candidate with id {args.candidate} in the run folder", path=args.run)
    timeline = record_timeline(session.scene, candidate, label=True)
    verdict = explain(timeline.labelled_result, session.scene.config, timeline)
    folder = export_trial(timeline, session.scene, session.prepared.mesh, verdict, args.out, view=args.view)
    print(f"graspstudio share: candidate {candidate.id} ({timeline.labelled_result.outcome}) written to {folder}")
    return 0
