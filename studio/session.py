"""What the studio is working on: one object, one gripper, its compiled scene, its run folder and its
candidates (with whatever results are known). No viser here: a session can be built and tested alone.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from graspstudio.core.config import Config
from graspstudio.core.errors import InputError
from graspstudio.core.geometry.objects import PreparedObject, prepare_object
from graspstudio.core.grippers import Gripper, load_gripper
from graspstudio.core.run.claim import RunLock, lock_run_folder
from graspstudio.core.run.executors import SceneSpec
from graspstudio.core.run.folder import RunFolder, default_run_dir
from graspstudio.core.sampling.explain import SamplerReport
from graspstudio.core.sim.scene import Scene, build_scene
from graspstudio.core.vocabulary import Candidate, TrialResult


@dataclass(eq=False)
class Session:
    """One object + gripper: the scene the trials run in and the run folder the studio writes to."""

    spec: SceneSpec
    prepared: PreparedObject
    gripper: Gripper
    scene: Scene
    folder: RunFolder
    candidates: list[Candidate]
    results: list[TrialResult]
    sampler_report: SamplerReport | None = None
    """What the sampling of these candidates said (the run's, or the studio's last Generate); None: not known."""

    @staticmethod
    def for_object(
        object_path: str | Path,
        *,
        gripper: str,
        config: Config | None = None,
        out_root: str | Path = "out",
        run_dir: str | Path | None = None,
    ) -> "Session":
        """A session on a mesh file; the run folder is `run_dir` or `<out_root>/<object>__<gripper>/`.

        Candidates and results already in that run folder are loaded.
        """
        config = config or Config()
        object_path = Path(object_path).resolve()
        prepared = prepare_object(object_path, config.object)
        gripper_model = load_gripper(gripper)
        folder = RunFolder(
            Path(run_dir) if run_dir is not None else default_run_dir(prepared.name, gripper_model.name, out_root)
        )
        spec = SceneSpec(object_path=str(object_path), gripper=gripper, config=config)
        session = Session(
            spec=spec,
            prepared=prepared,
            gripper=gripper_model,
            scene=build_scene(prepared, gripper_model, config),
            folder=folder,
            candidates=[],
            results=[],
        )
        with session.reading():
            session.candidates, session.results = load_run_candidates(folder)
            session.sampler_report = load_sampler_report(folder)
        return session

    @staticmethod
    def for_run(run_dir: str | Path) -> "Session":
        """A session on an existing run folder (its run.json names the object, gripper and config)."""
        folder = RunFolder(Path(run_dir))
        with lock_run_folder(folder.path, shared=True):  # refused while a CLI command writes in it
            spec = folder.read_spec()
        if not Path(spec.object_path).exists():
            raise InputError(f"the run's object file {spec.object_path} no longer exists", path=folder.run_json)
        return Session.for_object(spec.object_path, gripper=spec.gripper, config=spec.config, run_dir=folder.path)

    def reading(self) -> RunLock:
        """The run folder's lock held shared, as every reader holds it: refused while a CLI command writes in it."""
        return lock_run_folder(self.folder.path, shared=True)

    def writing(self) -> RunLock:
        """The run folder's lock held exclusive, as every writer holds it: refused while another process uses it."""
        return lock_run_folder(self.folder.path)

    def save_candidates(self, candidates: list[Candidate]) -> None:
        """Make `candidates` the session's set (results forgotten) and keep them in the run folder."""
        with self.writing():
            self.folder.write_candidates(candidates)  # the run folder's candidates.json
        self.candidates, self.results = list(candidates), []


def is_run_folder(path: str | Path) -> bool:
    """A folder with a run.json."""
    return RunFolder(Path(path)).is_run()


def load_run_candidates(folder: RunFolder) -> tuple[list[Candidate], list[TrialResult]]:
    """The candidates of a run folder and their results: candidates.jsonl (validated ones, with results)
    plus the studio's candidates.json (candidates not validated yet)."""
    candidates: dict[int, Candidate] = {}
    results: list[TrialResult] = []
    if folder.candidates_json.is_file():
        for candidate in folder.read_candidates():
            candidates[candidate.id] = candidate
    for record in folder.read_records():
        candidates.setdefault(record.candidate.id, record.candidate)
        results.append(record.result)
    return sorted(candidates.values(), key=lambda c: c.id), results


def load_sampler_report(folder: RunFolder) -> SamplerReport | None:
    """The sampler's report kept in a run folder's run.json (None: no run.json, or a run given its candidates)."""
    if not folder.is_run():
        return None
    sampling = folder.read_info().sampling
    if sampling is None or sampling.report is None:
        return None
    try:
        return SamplerReport.from_dict(sampling.report)
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise InputError(f"run.json's sampling report is malformed: {exc}", path=folder.run_json) from None


def load_robustness(folder: RunFolder) -> dict[int, float]:
    """Robustness figures in a run folder's candidates.jsonl (written by `graspstudio robustness` / `run --robustness`)."""
    return {int(r["id"]): float(r["robustness"]) for r in folder.read_record_dicts() if r.get("robustness") is not None}


def find_run_folders(root: str | Path) -> list[Path]:
    """Run folders (with a run.json) directly under `root`, sorted by name."""
    root = Path(root)
    if not root.is_dir():
        return []
    return sorted(p for p in root.iterdir() if p.is_dir() and is_run_folder(p))
