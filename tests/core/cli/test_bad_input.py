"""Bad input, command by command: one line on stderr naming the problem, exit 2, no traceback, and no
output created or changed (the whole workspace is snapshotted before and after each case).

The cases run in-process through `graspstudio.core.cli.main(argv)` (fast); a few run through the real
console script, including the read-only output folder, run as user `nobody` with setpriv (root may
write anywhere, so a chmod'ed folder proves nothing for root).
"""

from __future__ import annotations

import copy
import dataclasses
import errno
import hashlib
import json
import math
import os
import re
import shutil
import stat
import subprocess
import tempfile
from pathlib import Path

import pytest
import trimesh
from cli_helpers import GRASPSTUDIO, assert_one_line_error, graspstudio
from helpers import lock_held_by_another_process
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from graspstudio.core.cli import build_parser, main
from graspstudio.core.cli.common import config_from_args
from graspstudio.core.config import Config
from graspstudio.core.errors import GraspStudioError
from graspstudio.core.formats.candidates import read_candidates
from graspstudio.core.formats.tables import load_config
from graspstudio.core.grippers import load_gripper
from graspstudio.core.grippers.parallel_jaw import ParallelJawParams
from graspstudio.core.run.folder import RunFolder

pytestmark = pytest.mark.filterwarnings("ignore")

BOX = "box.stl"
GOOD_CANDIDATES = {
    "candidates": [
        {"id": 0, "mode": "outer", "gripper_T_object": {"pos": [0.0, 0.0, -0.015], "quat": [1.0, 0.0, 0.0, 0.0]}}
    ]
}


# A "billion laughs": nine levels of nine aliases each, 10⁹ nodes from a few hundred bytes.
ALIAS_BOMB = "a0: &a0 [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]\n" for i in range(1, 10)
)


def _candidate_file(entry_changes: dict | None = None, **top) -> str:
    entry = dict(GOOD_CANDIDATES["candidates"][0], **(entry_changes or {}))
    return json.dumps({"candidates": [entry], **top})


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    """Inputs of every kind, good and bad, and one finished run folder (`run/`)."""
    ws = tmp_path_factory.mktemp("bad_input")
    trimesh.creation.box(extents=[0.03, 0.02, 0.04]).export(ws / BOX)
    trimesh.creation.box(extents=[5000.0, 10.0, 10.0]).export(ws / "huge.stl")  # no reading fits 2 mm - 1 m
    trimesh.creation.box(extents=[0.03, 0.02, 0.05]).export(ws / "box2.stl")
    trimesh.creation.box(extents=[1e-5, 1e-5, 1e-5]).export(ws / "speck.stl")
    (ws / "empty.stl").write_bytes(b"")
    (ws / "garbage.stl").write_bytes(b"solid x\nfacet nonsense\nendsolid\n")
    (ws / "notes.txt").write_text("not a mesh\n")
    (ws / "a_dir").mkdir()
    (ws / "a_file").write_text("I am a file\n")
    files = {
        "cands.json": json.dumps(GOOD_CANDIDATES),
        "c_notjson.json": "{not json",
        "c_nolist.json": json.dumps({"candidates": 3}),
        "c_negid.json": _candidate_file({"id": -1}),
        "c_bigid.json": _candidate_file({"id": 2**63}),
        "c_mode.json": _candidate_file({"mode": "sideways"}),
        "c_quat.json": _candidate_file({"gripper_T_object": {"pos": [0, 0, 0], "quat": [2, 0, 0, 0]}}),
        "c_nanpos.json": _candidate_file({"gripper_T_object": {"pos": [0, 0, "x"], "quat": [1, 0, 0, 0]}}),
        "c_units.json": _candidate_file(units="mm"),
        "c_dup.json": json.dumps({"candidates": GOOD_CANDIDATES["candidates"] * 2}),
        "isaac_super.yaml": "format: isaac_grasp\nformat_version: 1.0\nobject_frame: o\ngripper_frame: g\ngrasps:\n"
        "  grasp_²:\n    confidence: 1.0\n    position: [0, 0, 0]\n    orientation: {w: 1.0, xyz: [0, 0, 0]}\n"
        "    cspace_position: {}\n",
        "isaac_bad.yaml": "format: isaac_grasp\nformat_version: 1.0\ngrasps: 7\n",
        "cfg_good.toml": "[trial]\nfall_distance_m = 0.02\n",
        "cfg_timestep0.toml": "[physics]\ntimestep_s = 0\n",
        "cfg_integrator.toml": "[physics]\nintegrator = 'bogus'\n",
        "cfg_cone.toml": "[physics]\ncone = 'round'\n",
        "cfg_impratio.toml": "[physics]\nimpratio = -10\n",
        "cfg_solver.toml": "[physics]\nsolver_iterations = 0\n",
        "cfg_phase.toml": "[trial]\nhold_end_s = 1.0\n",
        "cfg_record.toml": "[trial]\nrecord_every_steps = 0\n",
        "cfg_fall.toml": "[trial]\nfall_distance_m = 'far'\n",
        "cfg_tau.toml": "[score]\ntau_good = 2\n",
        "cfg_weight.toml": "[score]\nweight_translation = -0.5\n",
        "cfg_units.toml": "[object]\nunits = 'feet'\n",
        "cfg_density.toml": "[object]\ndensity_kg_m3 = 0\n",
        "cfg_mass.toml": "[object]\nmass_kg = 'heavy'\n",
        "cfg_friction.toml": "[object]\nfriction = -1\n",
        "cfg_sampler.toml": "[sampler]\nnum_samples = 0\n",
        "cfg_seed.toml": "[sampler]\nseed = -1\n",
        "cfg_robust.toml": "[robustness]\nparam_noise_fraction = 1.5\n",
        "cfg_section.toml": "[nope]\nx = 1\n",
        "cfg_key.toml": "[trial]\nfall_distance = 0.1\n",
        "cfg_syntax.toml": "[trial\n",
        "g_zero.toml": "type = 'parallel_jaw'\nmax_opening_m = 0\n",
        "g_nan.toml": "type = 'parallel_jaw'\ngrip_force_n = nan\n",
        "g_neg.toml": "type = 'parallel_jaw'\nfinger_length_m = -0.01\n",
        "g_unknown.toml": "type = 'parallel_jaw'\nfingers = 3\n",
        "g_type.toml": "type = 'vacuum'\n",
        "g_syntax.toml": "type = \n",
        "g_mjcf_missing.toml": "type = 'mjcf'\nmjcf = 'nowhere.xml'\n",
        "g_mjcf_bad.toml": "type = 'mjcf'\nmjcf = 'bad.xml'\n",
        "bad.xml": "<mujoco><worldbody><body name='x'></mujoco>",
        "m_nolist.toml": "title = 'no objects'\n",
        "m_nopath.toml": "[[objects]]\nunits = 'mm'\n",
        "m_key.toml": f"[[objects]]\npath = '{BOX}'\ncolour = 'red'\n",
        "m_mass.toml": f"[[objects]]\npath = '{BOX}'\nmass_kg = 'heavy'\n",
        "m_units.toml": f"[[objects]]\npath = '{BOX}'\nunits = 'feet'\n",
        "m_mode.toml": f"[[objects]]\npath = '{BOX}'\nmode = 'sideways'\n",
        "m_gripper.toml": f"[[objects]]\npath = '{BOX}'\ngrippers = 'no_such_gripper'\n",
        "m_grippers_type.toml": f"[[objects]]\npath = '{BOX}'\ngrippers = [1, 2]\n",
        "m_second_bad.toml": f"[[objects]]\npath = '{BOX}'\n[[objects]]\npath = 'garbage.stl'\n",
        "m_missing.toml": "[[objects]]\npath = 'nowhere.stl'\n",
        "m_syntax.toml": "[[objects]\n",
        "c_deep.json": '{"candidates": ' + "[" * 100_000 + "]" * 100_000 + "}",
        "c_far.json": _candidate_file({"gripper_T_object": {"pos": [1e300, 0, 0], "quat": [1, 0, 0, 0]}}),
        "isaac_bomb.yaml": ALIAS_BOMB,
        "c_digits.json": '{"candidates": [{"id": ' + "9" * 5000 + "}]}",
        "cfg_digits.toml": "[trial]\nfall_distance_m = " + "9" * 5000 + "\n",
        "g_light.toml": "type = 'parallel_jaw'\nfinger_mass_kg = 1e-12\n",
    }
    for name, text in files.items():
        (ws / name).write_text(text)
    batch_dir = ws / "meshes"
    batch_dir.mkdir()
    shutil.copy(ws / BOX, batch_dir / BOX)
    shutil.copy(ws / "garbage.stl", batch_dir / "garbage.stl")
    assert main(["run", str(ws / BOX), "--num", "4", "--workers", "1", "--out", str(ws / "run")]) == 0
    big = ws / "run_bigid"  # a hand-edited grasps.xml with an id no int64 holds
    shutil.copytree(ws / "run", big)
    xml = (big / "grasps.xml").read_text()
    assert ' id="0"' in xml
    (big / "grasps.xml").write_text(xml.replace(' id="0"', f' id="{2**63}"', 1))
    negative = ws / "run_negid"  # a hand-edited candidates.jsonl with a negative id
    shutil.copytree(ws / "run", negative)
    lines = (negative / "candidates.jsonl").read_text().splitlines(keepends=True)
    (negative / "candidates.jsonl").write_text(lines[0].replace('"id": 0', '"id": -1', 1) + "".join(lines[1:]))
    bad_score = ws / "run_badscore"  # a hand-edited candidates.jsonl with a score that is no number
    shutil.copytree(ws / "run", bad_score)
    record = json.loads(lines[0])
    record["score"] = "high"
    (bad_score / "candidates.jsonl").write_text(json.dumps(record) + "\n" + "".join(lines[1:]))
    nan_score = ws / "run_nanscore"  # a hand-edited candidates.jsonl with a NaN score (json writes NaN)
    shutil.copytree(ws / "run", nan_score)
    record["score"] = float("nan")
    (nan_score / "candidates.jsonl").write_text(json.dumps(record) + "\n" + "".join(lines[1:]))
    twice = ws / "run_dupline"  # a candidates.jsonl with one line twice
    shutil.copytree(ws / "run", twice)
    (twice / "candidates.jsonl").write_text(lines[0] + "".join(lines))
    return ws


def snapshot(root: Path) -> dict[str, str]:
    """Every path under `root` with its content hash (directories as 'dir')."""
    state = {}
    for path in sorted(root.rglob("*")):
        rel = str(path.relative_to(root))
        state[rel] = "dir" if path.is_dir() else hashlib.sha256(path.read_bytes()).hexdigest()
    return state


# (case id, argv with {ws} for the workspace, a fragment the one line must contain)
CASES = [
    # meshes
    ("mesh-missing", "run {ws}/nowhere.stl --out {ws}/new", "nowhere.stl: file not found"),
    ("mesh-dir", "run {ws}/a_dir --out {ws}/new", "is a directory"),
    ("mesh-empty", "run {ws}/empty.stl --out {ws}/new", "empty"),
    ("mesh-garbage", "run {ws}/garbage.stl --out {ws}/new", "garbage.stl"),
    ("mesh-type", "run {ws}/notes.txt --out {ws}/new", "unsupported file type"),
    ("mesh-huge-auto", "run {ws}/huge.stl --out {ws}/new", "no reading"),
    ("mesh-huge-m", "run {ws}/huge.stl --units m --out {ws}/new", "larger than"),
    ("mesh-speck", "run {ws}/speck.stl --units m --out {ws}/new", "smaller than"),
    ("validate-mesh-missing", "validate {ws}/nowhere.stl --candidates {ws}/cands.json --out {ws}/new", "not found"),
    ("sample-mesh-garbage", "sample {ws}/garbage.stl --out {ws}/new.json", "garbage.stl"),
    ("export-scene-mesh-dir", "export-scene {ws}/a_dir --out {ws}/new.xml", "is a directory"),
    # candidate files
    ("cand-missing", "validate {ws}/box.stl --candidates {ws}/nowhere.json --out {ws}/new", "not found"),
    ("cand-dir", "validate {ws}/box.stl --candidates {ws}/a_dir --out {ws}/new", "a_dir"),
    ("cand-notjson", "validate {ws}/box.stl --candidates {ws}/c_notjson.json --out {ws}/new", "not valid JSON"),
    ("cand-nolist", "validate {ws}/box.stl --candidates {ws}/c_nolist.json --out {ws}/new", "must be a list"),
    ("cand-negid", "validate {ws}/box.stl --candidates {ws}/c_negid.json --out {ws}/new", "[0, 2**63)"),
    ("cand-bigid", "validate {ws}/box.stl --candidates {ws}/c_bigid.json --out {ws}/new", "[0, 2**63)"),
    ("cand-mode", "validate {ws}/box.stl --candidates {ws}/c_mode.json --out {ws}/new", "'mode'"),
    ("cand-quat", "validate {ws}/box.stl --candidates {ws}/c_quat.json --out {ws}/new", "unit quaternion"),
    ("cand-pos", "validate {ws}/box.stl --candidates {ws}/c_nanpos.json --out {ws}/new", "pos"),
    ("cand-units", "validate {ws}/box.stl --candidates {ws}/c_units.json --out {ws}/new", "units"),
    ("cand-dup", "validate {ws}/box.stl --candidates {ws}/c_dup.json --out {ws}/new", "duplicate id"),
    ("isaac-frame", "validate {ws}/box.stl --candidates {ws}/isaac_super.yaml --out {ws}/new", "gripper_frame 'g'"),
    ("set-classvar", "run --set trial.SECTION=x --out {ws}/new", "unknown key trial.SECTION"),
    ("isaac-bad", "validate {ws}/box.stl --candidates {ws}/isaac_bad.yaml --out {ws}/new", "isaac_bad.yaml"),
    ("cand-format", "validate {ws}/box.stl --candidates {ws}/cands.json --candidates-format nope", "invalid choice"),
    # config files and overrides, every section
    ("cfg-missing", "run --config {ws}/nowhere.toml --out {ws}/new", "config file not found"),
    ("cfg-dir", "run --config {ws}/a_dir --out {ws}/new", "is a directory"),
    ("cfg-syntax", "run --config {ws}/cfg_syntax.toml --out {ws}/new", "not valid TOML"),
    ("cfg-section", "run --config {ws}/cfg_section.toml --out {ws}/new", "unknown section"),
    ("cfg-key", "run --config {ws}/cfg_key.toml --out {ws}/new", "unknown key trial.fall_distance"),
    ("physics-timestep0", "run --config {ws}/cfg_timestep0.toml --out {ws}/new", "physics.timestep_s = 0"),
    ("physics-timestep-nan", "run --set physics.timestep_s=nan --out {ws}/new", "physics.timestep_s = nan"),
    ("physics-timestep-huge", "run --set physics.timestep_s=5 --out {ws}/new", "(0, 0.01]"),
    ("physics-integrator", "run --config {ws}/cfg_integrator.toml --out {ws}/new", "one of euler"),
    ("physics-cone", "run --config {ws}/cfg_cone.toml --out {ws}/new", "physics.cone"),
    ("physics-impratio", "run --config {ws}/cfg_impratio.toml --out {ws}/new", "physics.impratio = -10"),
    ("physics-solver", "run --config {ws}/cfg_solver.toml --out {ws}/new", "physics.solver_iterations = 0"),
    ("trial-phase-order", "run --config {ws}/cfg_phase.toml --out {ws}/new", "trial.hold_end_s (1.0)"),
    ("trial-record", "run --config {ws}/cfg_record.toml --out {ws}/new", "trial.record_every_steps = 0"),
    ("trial-type", "run --config {ws}/cfg_fall.toml --out {ws}/new", "must be float"),
    ("trial-lift", "run --set trial.lift_height_m=-1 --out {ws}/new", "trial.lift_height_m"),
    ("score-tau", "run --config {ws}/cfg_tau.toml --out {ws}/new", "score.tau_good = 2.0"),
    ("score-weight", "run --config {ws}/cfg_weight.toml --out {ws}/new", "score.weight_translation"),
    ("object-units", "run --config {ws}/cfg_units.toml --out {ws}/new", "object.units"),
    ("object-density", "run --config {ws}/cfg_density.toml --out {ws}/new", "object.density_kg_m3"),
    ("object-mass", "run --config {ws}/cfg_mass.toml --out {ws}/new", "object.mass_kg"),
    ("object-friction", "run --config {ws}/cfg_friction.toml --out {ws}/new", "object.friction"),
    ("sampler-samples", "run --config {ws}/cfg_sampler.toml --out {ws}/new", "sampler.num_samples"),
    ("sampler-seed", "run --config {ws}/cfg_seed.toml --out {ws}/new", "sampler.seed"),
    ("robustness-noise", "run --config {ws}/cfg_robust.toml --out {ws}/new", "robustness.param_noise_fraction"),
    ("override-form", "run --set fall_distance_m=0.1 --out {ws}/new", "section.key=value"),
    # CLI flags
    ("flag-seed", "run --seed -1 --out {ws}/new", "--seed"),
    ("flag-num", "run --num 0 --out {ws}/new", "--num"),
    ("flag-workers-0", "run --workers 0 --out {ws}/new", "--workers = 0"),
    ("flag-workers-huge", "run --workers 100000 --out {ws}/new", "--workers = 100000"),
    ("flag-workers-type", "run --workers many --out {ws}/new", "invalid int value"),
    ("flag-resume-overwrite", "run --resume --overwrite --out {ws}/new", "exclude each other"),
    ("flag-robustness", "robustness {ws}/run --robustness 0", "--robustness"),
    ("flag-param-noise", "run --robustness 2 --param-noise 2 --out {ws}/new", "--param-noise"),
    ("flag-unknown", "run --frobnicate --out {ws}/new", "unrecognized arguments"),
    ("studio-port", "studio --port 0", "--port"),
    # grippers: TOML and MJCF
    ("gripper-unknown", "run --gripper no_such_gripper --out {ws}/new", "unknown gripper"),
    ("gripper-missing", "run --gripper {ws}/nowhere.toml --out {ws}/new", "gripper file not found"),
    ("gripper-zero", "run --gripper {ws}/g_zero.toml --out {ws}/new", "max_opening_m = 0.0"),
    ("gripper-nan", "run --gripper {ws}/g_nan.toml --out {ws}/new", "grip_force_n = nan"),
    ("gripper-negative", "run --gripper {ws}/g_neg.toml --out {ws}/new", "finger_length_m"),
    ("gripper-param", "run --gripper {ws}/g_unknown.toml --out {ws}/new", "unknown gripper parameter"),
    ("gripper-type", "run --gripper {ws}/g_type.toml --out {ws}/new", "unknown gripper type"),
    ("gripper-syntax", "run --gripper {ws}/g_syntax.toml --out {ws}/new", "not valid TOML"),
    ("gripper-mjcf-missing", "run --gripper {ws}/g_mjcf_missing.toml --out {ws}/new", "g_mjcf_missing.toml"),
    ("gripper-mjcf-bad", "run --gripper {ws}/g_mjcf_bad.toml --out {ws}/new", "g_mjcf_bad.toml"),
    (
        "validate-gripper",
        "validate {ws}/box.stl --candidates {ws}/cands.json --gripper {ws}/g_zero.toml",
        "max_opening",
    ),
    # batch manifests
    ("batch-missing", "batch {ws}/nowhere.toml --out {ws}/newroot", "not found"),
    ("batch-syntax", "batch {ws}/m_syntax.toml --out {ws}/newroot", "not valid TOML"),
    ("batch-nolist", "batch {ws}/m_nolist.toml --out {ws}/newroot", "[[objects]]"),
    ("batch-nopath", "batch {ws}/m_nopath.toml --out {ws}/newroot", "needs a path"),
    ("batch-key", "batch {ws}/m_key.toml --out {ws}/newroot", "unknown key(s) colour"),
    ("batch-mass", "batch {ws}/m_mass.toml --out {ws}/newroot", "object.mass_kg"),
    ("batch-units", "batch {ws}/m_units.toml --out {ws}/newroot", "object.units"),
    ("batch-mode", "batch {ws}/m_mode.toml --out {ws}/newroot", "mode = 'sideways'"),
    ("batch-gripper-string", "batch {ws}/m_gripper.toml --out {ws}/newroot", "unknown gripper 'no_such_gripper'"),
    ("batch-grippers-type", "batch {ws}/m_grippers_type.toml --out {ws}/newroot", "grippers = [1, 2]"),
    ("batch-second-mesh-bad", "batch {ws}/m_second_bad.toml --out {ws}/newroot", "garbage.stl"),
    ("batch-mesh-missing", "batch {ws}/m_missing.toml --out {ws}/newroot", "nowhere.stl"),
    ("batch-dir-bad-mesh", "batch {ws}/meshes --out {ws}/newroot", "garbage.stl"),
    ("batch-existing-run", "batch {ws}/meshes --out {ws}", "garbage.stl"),
    # output paths
    ("out-existing-file", "run --out {ws}/a_file", "exists and is not a folder"),
    ("out-under-file", "run --out {ws}/a_file/run", "is a file"),
    ("out-existing-run", "run {ws}/box.stl --out {ws}/run", "already holds a run"),
    ("validate-out-existing-run", "validate {ws}/box.stl --candidates {ws}/cands.json --out {ws}/run", "already holds"),
    ("validate-out-file", "validate {ws}/box.stl --candidates {ws}/cands.json --out {ws}/a_file", "not a folder"),
    ("sample-out-dir", "sample {ws}/box.stl --out {ws}/a_dir", "a_dir"),
    ("sample-out-under-file", "sample {ws}/box.stl --out {ws}/a_file/c.json", "a_file"),
    ("export-out-dir", "export {ws}/run --format npz --out {ws}/a_dir", "a_dir"),
    ("export-scene-out-under-file", "export-scene {ws}/box.stl --out {ws}/a_file/s.xml", "a_file"),
    ("record-out-dir", "record {ws}/run --candidate 0 --out {ws}/a_dir", "a_dir"),
    # run folders read by other commands
    ("robustness-not-run", "robustness {ws}/a_dir", "not a run folder"),
    ("export-not-run", "export {ws}/a_dir --format npz --out {ws}/new.npz", "a_dir"),
    ("evaluate-not-run", "evaluate {ws}/a_dir --out {ws}/new", "a_dir"),
    ("export-bigid", "export {ws}/run_bigid --format npz --out {ws}/new.npz", "2**63"),
    ("robustness-negid", "robustness {ws}/run_negid --robustness 1 --workers 1", "2**63"),
    ("record-candidate", "record {ws}/run --candidate 999 --out {ws}/new.mp4", "999"),
    ("bench-repeats", "bench --repeats 0 --out {ws}/new", "--repeats must be at least 1"),
    ("resume-other-object", "run {ws}/box2.stl --resume --out {ws}/run", "different object"),
    (
        "resume-other-config",
        "run {ws}/box.stl --num 4 --set trial.fall_distance_m=0.02 --resume --out {ws}/run",
        "different config",
    ),
    # huge and deep values: one line each, never an internal error
    ("set-400-digits", "run --set trial.fall_distance_m=" + "9" * 400 + " --out {ws}/new", "(400 digits)"),
    ("set-too-long", "run --set sampler.seed=" + "1" * 10_001 + " --out {ws}/new", "characters, more than"),
    ("set-deep-list", "run --set trial.fall_distance_m=" + "[" * 3000 + "]" * 3000 + " --out {ws}/new", "too deep"),
    ("set-beyond-float", "run --set trial.fall_distance_m=1e400 --out {ws}/new", "fall_distance_m = inf"),
    ("cand-deep", "validate {ws}/box.stl --candidates {ws}/c_deep.json --out {ws}/new", "nested more than 64"),
    ("cand-5000-digits", "validate {ws}/box.stl --candidates {ws}/c_digits.json --out {ws}/new", "more digits"),
    ("cfg-5000-digits", "run --config {ws}/cfg_digits.toml --out {ws}/new", "more digits"),
    ("cand-far", "validate {ws}/box.stl --candidates {ws}/c_far.json --out {ws}/new", "m from the gripper"),
    ("isaac-alias-bomb", "validate {ws}/box.stl --candidates {ws}/isaac_bomb.yaml --out {ws}/new", "expand to more"),
    ("gripper-featherweight-finger", "run --gripper {ws}/g_light.toml --out {ws}/new", "finger_mass_kg"),
    ("resume-score-not-a-number", "run {ws}/box.stl --num 4 --resume --out {ws}/run_badscore", "'score' must be"),
    ("export-nan-score", "export {ws}/run_nanscore --format npz --out {ws}/new.npz", "'score' must be a finite"),
    ("robustness-line-twice", "robustness {ws}/run_dupline --robustness 1 --workers 1", "appears twice"),
    ("export-scale-nan", "export {ws}/run --format graspgen --object-scale nan --out {ws}/new.yaml", "--object-scale"),
    ("export-scale-zero", "export {ws}/run --format acronym --object-scale 0 --out {ws}/new.h5", "--object-scale"),
    # settings valid alone, broken together: refused before anything runs
    ("physics-timestep-tiny", "run --set physics.timestep_s=1e-9 --out {ws}/new", "physics steps, more than"),
    (
        "trial-record-audit",
        "run --set physics.timestep_s=1e-5 --set trial.record_every_steps=6000 --out {ws}/new",
        "the label audit re-runs trials",
    ),
    # outputs aimed at a run folder's own files
    ("export-out-onto-run", "export {ws}/run --format npz --out {ws}/run/grasps.xml", "is a file of the run folder"),
    ("sample-out-onto-run", "sample {ws}/box.stl --out {ws}/run/candidates.json", "is a file of the run folder"),
    ("export-scene-out-onto-run", "export-scene {ws}/box.stl --out {ws}/run/run.json", "is a file of the run folder"),
    ("record-out-into-run", "record {ws}/run --candidate 0 --out {ws}/run/object/c.mp4", "is a file of the run folder"),
    ("studio-host-unresolvable", "studio --host 999.1.1.1", "does not resolve"),
]


@pytest.mark.parametrize("case_id, argv, fragment", CASES, ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_exit_2_and_changes_nothing(workspace, capsys, case_id, argv, fragment):
    before = snapshot(workspace)
    capsys.readouterr()
    code = main(argv.format(ws=workspace).split())
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2, (case_id, code, err)
    assert len(lines) == 1 and lines[0].startswith("graspstudio: error: "), err
    assert "Traceback" not in err and "internal error" not in err
    assert fragment in lines[0], (fragment, lines[0])
    assert snapshot(workspace) == before


def test_the_table_covers_every_command_and_at_least_60_cases():
    commands = {argv.split()[0] for _, argv, _ in CASES}
    assert {
        "run",
        "validate",
        "sample",
        "batch",
        "robustness",
        "export",
        "export-scene",
        "evaluate",
        "record",
    } <= commands
    assert len(CASES) >= 60


def test_a_full_disk_is_one_line_and_leaves_no_folder(workspace, capsys, monkeypatch):
    """ENOSPC when the run folder is made (simulated in-process: no small filesystem can be mounted here)."""
    from graspstudio.core.run import claim

    real_open = os.open

    def full_disk(path, *args, **kwargs):
        if str(path).endswith(claim.LOCK_FILE):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        return real_open(path, *args, **kwargs)

    monkeypatch.setattr(claim.os, "open", full_disk)
    before = snapshot(workspace)
    capsys.readouterr()
    code = main(["run", str(workspace / BOX), "--num", "2", "--workers", "1", "--out", str(workspace / "full" / "run")])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and "No space left on device" in err, err
    assert snapshot(workspace) == before


@pytest.mark.parametrize(
    "args, fragment",
    [
        (("run", "--set", "physics.timestep_s=0"), "physics.timestep_s"),
        (("batch", "{ws}/m_gripper.toml"), "no_such_gripper"),
        (("validate", "{ws}/box.stl", "--candidates", "{ws}/c_negid.json"), "2**63"),
    ],
)
def test_the_console_script_gives_the_same_one_line(workspace, args, fragment):
    before = snapshot(workspace)
    proc = graspstudio(*(a.format(ws=workspace) for a in args), "--out", workspace / "new", cwd=workspace)
    assert_one_line_error(proc, fragment)
    assert snapshot(workspace) == before


@pytest.mark.skipif(shutil.which("setpriv") is None or os.geteuid() != 0, reason="needs root and setpriv")
def test_a_read_only_output_folder_is_one_line(workspace):
    """Run as `nobody` (root may write anywhere) into a folder nobody may write to."""
    place = Path(tempfile.mkdtemp(prefix="gs-ro-", dir="/tmp"))
    try:
        mesh = place / BOX
        shutil.copy(workspace / BOX, mesh)
        read_only = place / "read_only"
        read_only.mkdir()
        for p in (place, read_only):
            p.chmod(stat.S_IRWXU | stat.S_IRGRP | stat.S_IXGRP | stat.S_IROTH | stat.S_IXOTH)  # 755, owned by root
        mesh.chmod(0o644)
        env = dict(os.environ, HOME=str(place), XDG_CACHE_HOME=str(place / "cache"))
        before = snapshot(place)
        proc = subprocess.run(
            [
                "setpriv",
                "--reuid=65534",
                "--regid=65534",
                "--clear-groups",
                GRASPSTUDIO,
                "run",
                str(mesh),
                "--num",
                "2",
                "--workers",
                "1",
                "--out",
                str(read_only / "run"),
            ],
            capture_output=True,
            text=True,
            env=env,
            cwd=place,
            timeout=300,
            check=False,
        )
        assert_one_line_error(proc, "Permission denied")
        assert snapshot(place) == before
    finally:
        shutil.rmtree(place, ignore_errors=True)


def test_an_isaac_grasp_name_with_a_superscript_digit_is_numbered_not_a_crash(tmp_path):
    """`grasp_²`: "²".isdigit() is True but int("²") fails; such a name is not a number: it gets the id after
    the largest `grasp_<n>` (which keeps its candidate id), like any other name."""
    from graspstudio.core.interop.readers import read_candidate_file

    path = tmp_path / "g.yaml"
    path.write_text(
        "format: isaac_grasp\nformat_version: 1.0\nobject_frame: o\ngripper_frame: g_ref\ngrasps:\n"
        "  grasp_²:\n    confidence: 1.0\n    position: [0, 0, 0]\n    orientation: {w: 1.0, xyz: [0, 0, 0]}\n"
        "  grasp_7:\n    confidence: 1.0\n    position: [0, 0, 0.01]\n    orientation: {w: 1.0, xyz: [0, 0, 0]}\n"
    )
    assert [c.id for c in read_candidate_file(path)] == [8, 7]


@pytest.mark.parametrize(
    "module, limit, value, argv, fragment",
    [
        ("graspstudio.core.geometry.mesh", "MAX_FACES", 10, "run {ws}/box.stl --out {ws}/new", "12 faces, more than"),
        (
            "graspstudio.core.interop.readers",
            "MAX_CANDIDATE_FILE_BYTES",
            10,
            "validate {ws}/box.stl --candidates {ws}/cands.json --out {ws}/new",
            "MB limit",
        ),
        (
            "graspstudio.core.interop.readers",
            "MAX_CANDIDATES",
            0,
            "validate {ws}/box.stl --candidates {ws}/cands.json --out {ws}/new",
            "more than the limit of 0",
        ),
    ],
)
def test_large_inputs_are_refused_with_a_clear_line(
    workspace, capsys, monkeypatch, module, limit, value, argv, fragment
):
    """The limits (1,000,000 faces, 256 MB and 1,000,000 candidates) lowered so that small files cross them."""
    import importlib

    monkeypatch.setattr(importlib.import_module(module), limit, value)
    before = snapshot(workspace)
    capsys.readouterr()
    assert main(argv.format(ws=workspace).split()) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and fragment in err[0], err
    assert snapshot(workspace) == before


# -- special files, links, locks and crashes: each case in a folder of its own (a FIFO or a link in the shared
# workspace would block or follow its snapshot)


def _one_line(err: str, *fragments: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("graspstudio: error: "), err
    assert "Traceback" not in err and "internal error" not in err
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    return lines[0]


@pytest.mark.timeout(120)  # a FIFO read the ordinary way blocks for ever: the timeout is the failure
def test_a_config_that_is_a_fifo_is_one_line_not_a_hang(tmp_path, capsys):
    fifo = tmp_path / "config.toml"
    os.mkfifo(fifo)
    assert main(["run", "--config", str(fifo), "--out", str(tmp_path / "new")]) == 2
    _one_line(capsys.readouterr().err, "config.toml", "is a FIFO")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["config.toml"]


@pytest.mark.timeout(120)  # /dev/zero read whole fills the memory
def test_a_candidate_file_that_is_a_device_is_one_line(workspace, tmp_path, capsys):
    argv = ["validate", str(workspace / BOX), "--candidates", "/dev/zero", "--out", str(tmp_path / "new")]
    assert main(argv) == 2
    _one_line(capsys.readouterr().err, "/dev/zero", "is a device")
    assert not (tmp_path / "new").exists()


def _copy_run(workspace: Path, tmp_path: Path) -> Path:
    run = tmp_path / "run"
    shutil.copytree(workspace / "run", run)
    return run


def test_a_resume_through_a_symlinked_journal_is_refused_and_the_linked_file_is_left_alone(workspace, tmp_path, capsys):
    run = _copy_run(workspace, tmp_path)
    outside = tmp_path / "elsewhere.jsonl"
    outside.write_text((run / "candidates.jsonl").read_text().splitlines(keepends=True)[0])  # one result: unfinished
    (run / "candidates.jsonl").unlink()
    (run / "candidates.jsonl").symlink_to(outside)
    before = outside.read_bytes()
    assert main(["run", str(workspace / BOX), "--num", "4", "--workers", "1", "--resume", "--out", str(run)]) == 2
    _one_line(capsys.readouterr().err, "candidates.jsonl", "symbolic link")
    assert outside.read_bytes() == before


def test_a_dangling_run_lock_link_is_refused_and_its_target_is_not_made(workspace, tmp_path, capsys):
    run = _copy_run(workspace, tmp_path)
    target = tmp_path / "made_through_the_link"
    (run / "run.lock").unlink()
    (run / "run.lock").symlink_to(target)
    assert main(["run", str(workspace / BOX), "--num", "4", "--workers", "1", "--resume", "--out", str(run)]) == 2
    _one_line(capsys.readouterr().err, "run.lock", "symbolic link")
    assert not os.path.lexists(target)


@pytest.fixture
def held_run(workspace, tmp_path, request):
    """A copy of the finished run whose lock another process holds (request.param: 'shared' or 'exclusive')."""
    with lock_held_by_another_process(_copy_run(workspace, tmp_path), shared=request.param == "shared") as run:
        yield run


@pytest.mark.parametrize("held_run", ["exclusive"], indirect=True)
@pytest.mark.parametrize(
    "argv",
    [
        "audit {run} --sample 1 --workers 1",  # writes the run's audit
        "robustness {run} --robustness 1 --workers 1",  # rewrites the run's files
        "export {run} --format npz --out {tmp}/grasps.npz",  # reads them
    ],
    ids=["audit", "robustness", "export"],
)
def test_no_command_reads_or_writes_a_run_folder_beside_a_running_run(held_run, tmp_path, capsys, argv):
    before = snapshot(held_run)
    assert main(argv.format(run=held_run, tmp=tmp_path).split()) == 2
    _one_line(capsys.readouterr().err, "another graspstudio process")
    assert snapshot(held_run) == before
    assert not (tmp_path / "grasps.npz").exists()


@pytest.mark.parametrize("held_run", ["shared"], indirect=True)
def test_two_readers_share_a_run_folder_but_a_writer_waits_for_them(held_run, tmp_path, capsys):
    assert main(["export", str(held_run), "--format", "npz", "--out", str(tmp_path / "grasps.npz")]) == 0
    assert (tmp_path / "grasps.npz").is_file()
    capsys.readouterr()
    assert main(["audit", str(held_run), "--sample", "1", "--workers", "1"]) == 2
    _one_line(capsys.readouterr().err, "another graspstudio process is using")


def test_a_mesh_replaced_while_run_reads_it_gives_the_hash_and_copy_of_the_bytes_read(workspace, tmp_path, monkeypatch):
    """A CAD tool re-exports the mesh just after `run` read it: everything after that (the hash, the
    preparation, the folder's copy the workers read) is of the bytes read, never of the new file."""
    from graspstudio.core.run import mesh_input

    mesh = tmp_path / BOX
    shutil.copy(workspace / BOX, mesh)
    original = mesh.read_bytes()
    real_read = mesh_input.read_input

    def read_then_reexport(path, **kwargs):
        data = real_read(path, **kwargs)
        shutil.copy(workspace / "box2.stl", path)  # 5 cm tall instead of 4
        return data

    monkeypatch.setattr(mesh_input, "read_input", read_then_reexport)
    assert main(["run", str(mesh), "--num", "2", "--workers", "1", "--out", str(tmp_path / "run")]) == 0
    run = tmp_path / "run"
    info = json.loads((run / "run.json").read_text())
    assert info["object_sha256"] == hashlib.sha256(original).hexdigest()
    assert (run / "object" / BOX).read_bytes() == original
    assert info["object"]["mass_kg"] == pytest.approx(0.03 * 0.02 * 0.04 * 1000)  # the box read, not box2


class _Killed(BaseException):
    """The process dies here (a BaseException: no handler of graspstudio's takes it for an error)."""


def _result_files(run: Path) -> dict[str, object]:
    """What a run folder says, less what differs between two runs of one job (times, paths)."""
    records = [json.loads(line) for line in (run / "candidates.jsonl").read_text().splitlines()]
    summary = json.loads((run / "summary.json").read_text())
    return {
        "records": sorted(({k: v for k, v in r.items() if k != "wall_time_s"} for r in records), key=str),
        "grasps.xml": re.sub(r'created="[^"]*"', "", (run / "grasps.xml").read_text()),
        "summary keys": sorted(summary),
        "sampler_rejections": summary["sampler_rejections"],
        "counts": {k: summary[k] for k in summary if k.startswith("n_")},
    }


def test_a_run_killed_between_any_two_file_writes_resumes_to_the_uninterrupted_result(workspace, tmp_path, monkeypatch):
    """Every atomic replacement and every journal line is a file write; the run is killed before each in
    turn (in-process: the write does not happen, nothing after it runs) and resumed with --resume."""
    from graspstudio.core.formats import fileio

    real_replace, real_append = fileio._atomic_replace, fileio.JsonlAppender.append
    writes = {"done": 0, "kill_at": None}

    def counted(real):
        def write(*args, **kwargs):
            if writes["done"] == writes["kill_at"]:
                raise _Killed
            writes["done"] += 1
            return real(*args, **kwargs)

        return write

    monkeypatch.setattr(fileio, "_atomic_replace", counted(real_replace))
    monkeypatch.setattr(fileio.JsonlAppender, "append", counted(real_append))
    argv = ["run", str(workspace / BOX), "--num", "2", "--workers", "1", "--out"]
    assert main([*argv, str(tmp_path / "whole")]) == 0
    expected, total = _result_files(tmp_path / "whole"), writes["done"]
    assert total >= 8  # the mesh's copy, candidates.json, the journal, run.json, its lines, grasps, summary, audit
    for kill_at in range(total):
        run = tmp_path / f"killed_{kill_at}"
        writes.update(done=0, kill_at=kill_at)
        with pytest.raises(_Killed):
            main([*argv, str(run)])
        writes["kill_at"] = None
        assert main([*argv, str(run), "--resume"]) == 0, f"killed before write {kill_at}"
        assert _result_files(run) == expected, f"killed before write {kill_at}"


# -- the fuzzer: whatever a user writes, a one-line refusal (exit 2, nothing written) or success, never a
# traceback. Each test runs FUZZ_EXAMPLES generated cases (fixed seed: the same cases in every run).

FUZZ_EXAMPLES = 150
FUZZ = settings(
    max_examples=FUZZ_EXAMPLES,
    deadline=None,
    derandomize=True,
    database=None,  # nothing written into the working folder
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow, HealthCheck.data_too_large],
)
NUMBERS = st.one_of(
    st.integers(),
    st.integers(min_value=-(10**400), max_value=10**400),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1e-300, 1e300, 2**63, -(2**63), 1e-12]),
)
JSON_VALUES = st.recursive(
    st.none() | st.booleans() | NUMBERS | st.text(max_size=12),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4),
    max_leaves=10,
)
DEEP = st.integers(min_value=1, max_value=5000).map(lambda depth: "[" * depth + "]" * depth)
CONFIG_KEYS = [f"{section}.{key}" for section, table in Config().to_dict().items() for key in table]


def _refused_in_one_line_or_accepted(call) -> bool:
    """True when `call()` succeeded, False when it was refused with one GraspStudioError line; anything else
    (another exception, a message of several lines) fails the test."""
    try:
        call()
    except GraspStudioError as exc:
        line = f"graspstudio: error: {exc}"
        assert "\n" not in line and "Traceback" not in line, line
        return False
    return True


@FUZZ
@given(
    key=st.sampled_from(CONFIG_KEYS) | st.text(max_size=30),
    value=st.one_of(
        JSON_VALUES.map(json.dumps),  # mostly valid TOML: numbers, strings, lists (null, NaN: words)
        st.text(max_size=40),
        DEEP,
        st.integers(min_value=300, max_value=5000).map(lambda digits: "9" * digits),
    ),
)
def test_fuzzed_set_overrides_are_refused_in_one_line_or_accepted(key, value):
    parser = build_parser()
    try:
        args = parser.parse_args(["run", "--set", f"{key}={value}"])
    except SystemExit as exc:  # argparse's own one line (an item that looks like an option)
        assert exc.code == 2
        return
    _refused_in_one_line_or_accepted(lambda: config_from_args(args))


@FUZZ
@given(
    text=st.text(max_size=200)
    | st.lists(st.sampled_from(CONFIG_KEYS), max_size=4).map(
        lambda keys: "".join(
            f"[{k.split('.')[0]}]\n{k.split('.')[1]} = {v}\n" for k, v in zip(keys, "1x[", strict=False)
        )
    )
)
def test_fuzzed_config_files_are_refused_in_one_line_or_accepted(tmp_path, text):
    path = tmp_path / "config.toml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    _refused_in_one_line_or_accepted(lambda: load_config(path))


@st.composite
def _mutated(draw, records: list[dict]) -> list[dict]:
    """The records with up to three changes: a key set to any JSON value or deleted, a pose number changed,
    a record listed twice."""
    records = copy.deepcopy(records)
    for _ in range(draw(st.integers(min_value=0, max_value=3))):
        record = records[draw(st.integers(min_value=0, max_value=len(records) - 1))]
        change = draw(st.sampled_from(["set", "delete", "pose", "twice"]))
        key = draw(st.sampled_from(sorted(record)))
        if change == "set":
            record[key] = draw(JSON_VALUES)
        elif change == "delete":
            del record[key]
        elif change == "pose" and isinstance(record.get("gripper_T_object"), dict):
            part = draw(st.sampled_from(["pos", "quat"]))
            values = record["gripper_T_object"].get(part)
            if isinstance(values, list) and values:
                values[draw(st.integers(min_value=0, max_value=len(values) - 1))] = draw(NUMBERS)
        else:
            records.append(record)
    return records


@pytest.fixture(scope="module")
def run_records(workspace) -> list[dict]:
    return [json.loads(line) for line in (workspace / "run" / "candidates.jsonl").read_text().splitlines()]


@FUZZ
@given(data=st.data())
def test_a_fuzzed_candidates_jsonl_is_refused_in_one_line_or_read(workspace, run_records, tmp_path, data):
    records = data.draw(_mutated(run_records))
    text = "".join(json.dumps(r) + "\n" for r in records).encode()
    cut = data.draw(st.none() | st.integers(min_value=0, max_value=len(text)))
    journal = text[:cut] + data.draw(st.binary(max_size=8)) if cut is not None else text
    (tmp_path / "candidates.jsonl").write_bytes(journal)
    _refused_in_one_line_or_accepted(lambda: RunFolder(tmp_path).read_records())


@pytest.fixture(scope="module")
def fuzzed_run(workspace, tmp_path_factory) -> Path:
    """A copy of the finished run whose candidates.jsonl each example rewrites."""
    run = tmp_path_factory.mktemp("fuzzed") / "run"
    shutil.copytree(workspace / "run", run)
    return run


@settings(FUZZ, max_examples=FUZZ_EXAMPLES // 3)  # through the whole command: slower
@given(data=st.data())
def test_export_of_a_run_with_a_fuzzed_journal_is_exit_2_in_one_line_writing_nothing_or_exit_0(
    fuzzed_run, run_records, tmp_path, capsys, data
):
    records = data.draw(_mutated(run_records))
    (fuzzed_run / "candidates.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    out = tmp_path / "grasps.npz"
    out.unlink(missing_ok=True)  # an earlier example's
    capsys.readouterr()
    code = main(["export", str(fuzzed_run), "--format", "npz", "--out", str(out)])
    err = capsys.readouterr().err
    assert code in (0, 2), err
    if code == 2:
        _one_line(err)
        assert not out.exists(), err


@FUZZ
@given(data=st.data())
def test_a_fuzzed_candidate_file_is_refused_in_one_line_or_read(tmp_path, data):
    entry = copy.deepcopy(GOOD_CANDIDATES["candidates"][0])
    document: dict = {"candidates": [entry]}
    for _ in range(data.draw(st.integers(min_value=1, max_value=3))):
        where = data.draw(st.sampled_from(["top", "entry", "pose"]))
        if where == "top":
            document[data.draw(st.sampled_from(["candidates", "frame", "units", "extra"]))] = data.draw(JSON_VALUES)
        elif where == "entry":
            entry[data.draw(st.sampled_from([*sorted(entry), "extra"]))] = data.draw(JSON_VALUES)
        elif isinstance(entry.get("gripper_T_object"), dict):
            entry["gripper_T_object"][data.draw(st.sampled_from(["pos", "quat"]))] = data.draw(
                st.lists(NUMBERS, min_size=2, max_size=5)
            )
    path = tmp_path / "candidates.json"
    path.write_text(json.dumps(document))
    _refused_in_one_line_or_accepted(lambda: read_candidates(path))


GRIPPER_KEYS = [f.name for f in dataclasses.fields(ParallelJawParams)]


@FUZZ
@given(values=st.dictionaries(st.sampled_from(GRIPPER_KEYS), NUMBERS | st.text(max_size=8), min_size=1, max_size=3))
def test_a_fuzzed_gripper_description_is_refused_in_one_line_or_built(tmp_path, values):
    lines = ["type = 'parallel_jaw'"]
    for key, value in values.items():
        if isinstance(value, float) and not math.isfinite(value):
            value = "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
        lines.append(f"{key} = {json.dumps(value) if isinstance(value, str) else value}")
    path = tmp_path / "gripper.toml"
    path.write_text("\n".join(lines) + "\n")
    _refused_in_one_line_or_accepted(lambda: load_gripper(str(path)))


def test_a_folder_that_merely_holds_a_grasps_xml_is_no_run_folder_and_gets_no_lock(workspace, tmp_path):
    shutil.copy(workspace / "run" / "grasps.xml", tmp_path / "grasps.xml")
    assert (
        main(["export", str(tmp_path / "grasps.xml"), "--format", "isaac_grasp", "--out", str(tmp_path / "g.yaml")])
        == 0
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.yaml", "grasps.xml"]
