"""Object preparation: units, repair, mass properties, CoACD and its cache, clear errors, bundled objects."""

from __future__ import annotations

import dataclasses
import itertools
import math
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial import Delaunay

import graspstudio.core.geometry.mesh as mesh_loading
from graspstudio import assets
from graspstudio.core.config import ObjectConfig
from graspstudio.core.errors import ObjectError
from graspstudio.core.geometry import decomposition
from graspstudio.core.geometry.decomposition import decompose
from graspstudio.core.geometry.mesh import content_sha256, load_mesh
from graspstudio.core.geometry.objects import PreparedObject, prepare_object

ASSETS = Path(__file__).resolve().parents[3] / "assets" / "objects"
BUNDLED = list(assets.BUNDLED_OBJECTS)


def _write(mesh: trimesh.Trimesh, path: Path) -> Path:
    data = mesh.export(file_type=path.suffix.lstrip("."))
    path.write_bytes(data.encode() if isinstance(data, str) else data)
    return path


def _l_shape(scale: float = 0.001) -> trimesh.Trimesh:
    """A non-convex L of two 40x10x10 boxes (file units: mm when scale is 0.001... here metres)."""
    a = trimesh.creation.box(extents=np.array([40, 10, 10]) * scale)
    a.apply_translation(np.array([20, 5, 5]) * scale)
    b = trimesh.creation.box(extents=np.array([10, 10, 40]) * scale)
    b.apply_translation(np.array([5, 5, 20]) * scale)
    return trimesh.boolean.union([a, b], engine="manifold")


@pytest.fixture
def spy(monkeypatch):
    """Count calls of coacd.run_coacd (the attribute core.geometry.decomposition calls)."""
    calls = []
    original = decomposition.coacd.run_coacd

    def wrapped(*args, **kwargs):
        calls.append(kwargs)
        return original(*args, **kwargs)

    monkeypatch.setattr(decomposition.coacd, "run_coacd", wrapped)
    return calls


def _config(tmp_path: Path, **kw) -> ObjectConfig:
    return ObjectConfig(cache_dir=str(tmp_path / "cache"), **kw)


# --- mass, units -------------------------------------------------------------------------------------


def test_box_mass_from_density_in_mm(tmp_path, spy):
    path = _write(trimesh.creation.box(extents=[40, 40, 60]), tmp_path / "box.stl")  # millimetres
    obj = prepare_object(path, _config(tmp_path))
    assert isinstance(obj, PreparedObject)
    assert obj.mass_kg == pytest.approx(0.096, rel=0.01)
    assert obj.units == "mm" and obj.scale == 0.001
    assert obj.size_m == pytest.approx(0.06)
    assert any("auto chose mm" in line and "0.060 m" in line for line in obj.report)
    # Inertia of a solid box about its COM: m (b² + c²) / 12 on the diagonal.
    m = obj.mass_kg
    expected = np.diag([m * (0.04**2 + 0.06**2), m * (0.04**2 + 0.06**2), m * (0.04**2 + 0.04**2)]) / 12
    np.testing.assert_allclose(obj.inertia_kg_m2, expected, rtol=1e-6, atol=1e-12)
    # Convex: one part, CoACD never called.
    assert len(obj.parts) == 1 and spy == []
    v, f = obj.parts[0]
    assert v.dtype == np.float64 and f.dtype == np.int32 and v.shape[1] == 3 and f.shape[1] == 3
    assert any("convex" in line and "CoACD not needed" in line for line in obj.report)
    assert obj.sha256 == content_sha256(path) and len(obj.sha256) == 64
    assert obj.name == "box"


def test_explicit_mass_and_cad_frame_kept(tmp_path):
    box = trimesh.creation.box(extents=[0.04, 0.04, 0.06])
    box.apply_translation([0.1, 0.2, 0.3])  # off-origin CAD frame must survive (never re-centred)
    path = _write(box, tmp_path / "box.ply")
    obj = prepare_object(path, _config(tmp_path, mass_kg=0.5, friction=0.7))
    assert obj.mass_kg == pytest.approx(0.5)
    assert obj.units == "m"
    np.testing.assert_allclose(obj.com_m, [0.1, 0.2, 0.3], atol=1e-9)
    np.testing.assert_allclose(obj.inertia_kg_m2[0, 0], 0.5 * (0.04**2 + 0.06**2) / 12, rtol=1e-6)
    assert obj.friction == 0.7
    assert any("as given" in line for line in obj.report)


def test_a_given_centre_of_mass_is_kept_with_the_inertia_moved_to_it(tmp_path):
    box = trimesh.creation.box(extents=[0.02, 0.02, 0.10])
    path = _write(box, tmp_path / "handle.stl")
    uniform = prepare_object(path, _config(tmp_path, mass_kg=0.5))
    headed = prepare_object(path, _config(tmp_path, mass_kg=0.5, com_m=(0.0, 0.0, 0.04)))
    np.testing.assert_allclose(headed.com_m, [0.0, 0.0, 0.04], atol=1e-12)
    # Parallel axis: 0.5 kg · (40 mm)² more about x and y, nothing more about z.
    extra = np.diag(headed.inertia_kg_m2) - np.diag(uniform.inertia_kg_m2)
    np.testing.assert_allclose(extra, [0.5 * 0.04**2, 0.5 * 0.04**2, 0.0], atol=1e-12)
    assert any(line.startswith("centre of mass: (0.0, 0.0, 40.0) mm as given") for line in headed.report)


def test_a_centre_of_mass_outside_the_part_is_refused_naming_the_file(tmp_path):
    path = _write(trimesh.creation.box(extents=[0.02, 0.02, 0.10]), tmp_path / "handle.stl")
    with pytest.raises(ObjectError, match=r"handle\.stl.*object\.com_m \(0, 0, 80\) mm lies outside"):
        prepare_object(path, _config(tmp_path, com_m=(0.0, 0.0, 0.08)))


def test_explicit_units(tmp_path):
    path = _write(trimesh.creation.box(extents=[4, 4, 6]), tmp_path / "box.obj")
    mesh, scale, units, report = load_mesh(path, units="cm")
    assert (scale, units) == (0.01, "cm")
    assert np.max(mesh.extents) == pytest.approx(0.06)
    mesh, scale, units, report = load_mesh(path, units="mm")
    assert units == "mm" and np.max(mesh.extents) == pytest.approx(0.006)
    assert "units: mm as given" in report[0]


@pytest.mark.parametrize("units", ["mm", "cm"])
def test_a_step_files_own_units_decide_its_scale_and_others_are_refused(tmp_path, units):
    # Refused before the file is read: the CAD reader converts the file's units to metres already, and
    # scaling by mm again made a 60 mm part "0.06 mm across".
    path = tmp_path / "part.step"
    path.write_text("ISO-10303-21;\nEND-ISO-10303-21;\n")
    with pytest.raises(ObjectError, match=rf"units {units} do not apply to a \.step file: it carries its own"):
        load_mesh(path, units=units)


def test_glb_scene_is_concatenated(tmp_path):
    scene = trimesh.Scene()
    scene.add_geometry(trimesh.creation.box(extents=[0.02, 0.02, 0.02]))
    scene.add_geometry(
        trimesh.creation.box(extents=[0.02, 0.02, 0.02]),
        transform=trimesh.transformations.translation_matrix([0.05, 0, 0]),
    )
    path = tmp_path / "two.glb"
    path.write_bytes(scene.export(file_type="glb"))
    mesh, *_ = load_mesh(path)
    assert mesh.extents[0] == pytest.approx(0.07)


# --- repair ------------------------------------------------------------------------------------------


def test_repair_reports_and_fixes(tmp_path):
    box = trimesh.creation.box(extents=[0.03, 0.03, 0.03])
    faces = box.faces.copy()
    faces[0] = faces[0][::-1]  # one flipped triangle
    faces = np.vstack([faces, faces[3:4], [[0, 0, 1]]])  # a duplicate and a zero-area face
    path = tmp_path / "broken.obj"
    path.write_text(trimesh.Trimesh(box.vertices, faces, process=False).export(file_type="obj"))
    obj = prepare_object(path, _config(tmp_path))
    text = " ".join(obj.report)
    assert "removed 1 zero-area faces" in text and "duplicate faces" in text and "winding" in text
    assert obj.mesh.is_watertight and obj.mass_kg == pytest.approx(0.027, rel=1e-6)


def test_small_hole_filled_and_inside_out_fixed(tmp_path):
    box = trimesh.creation.box(extents=[0.03, 0.03, 0.03])
    holed = trimesh.Trimesh(box.vertices, box.faces[1:][:, ::-1], process=False)  # inside out, one triangle missing
    path = tmp_path / "holed.obj"
    path.write_text(holed.export(file_type="obj"))
    obj = prepare_object(path, _config(tmp_path))
    assert any("filled small holes with 1 faces" in line for line in obj.report)
    assert obj.mesh.is_watertight and obj.mesh.volume > 0
    assert obj.mass_kg == pytest.approx(0.027, rel=1e-6)


def test_open_shell_is_closed_for_its_mass(tmp_path):
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=0.02)
    # A sphere with a big cap removed: not fillable as a "small" hole; closed for the mass by a fan.
    keep = sphere.triangles_center[:, 2] < 0.012
    open_sphere = trimesh.Trimesh(sphere.vertices, sphere.faces[keep])
    assert not open_sphere.is_watertight
    path = _write(open_sphere, tmp_path / "open.stl")
    obj = prepare_object(path, _config(tmp_path))
    assert not obj.mesh.is_watertight  # collision and sampling keep the open mesh
    assert obj.mass_source == "repaired"
    assert any("repaired for the mass" in line for line in obj.report)
    # The cut sphere closed by its cap: below the whole sphere's volume, above the half's.
    full = sphere.volume * 1000
    assert 0.5 * full < obj.mass_kg < full
    # An open convex shell collides as its hull: one part, no (slow, unreliable) CoACD on an open mesh.
    assert len(obj.parts) == 1


def _open_top_cup(r_out=0.04, height=0.09, wall=0.003, floor=0.004, segments=48) -> trimesh.Trimesh:
    """A thin-walled mug without its rim faces: outer and inner walls and floors, open between them at the top."""
    angles = 2 * np.pi * np.arange(segments) / segments
    ring = np.column_stack([np.cos(angles), np.sin(angles)])
    r_in = r_out - wall
    rows = [
        np.column_stack([ring * r_out, np.zeros(segments)]),  # 0: outer bottom edge
        np.column_stack([ring * r_out, np.full(segments, height)]),  # 1: outer top
        np.column_stack([ring * r_in, np.full(segments, height)]),  # 2: inner top
        np.column_stack([ring * r_in, np.full(segments, floor)]),  # 3: inner floor edge
    ]
    vertices = np.vstack([*rows, [[0, 0, 0], [0, 0, floor]]])
    bottom_c, floor_c = 4 * segments, 4 * segments + 1
    faces = []
    for i in range(segments):
        j = (i + 1) % segments
        o0, o1, t0, t1 = i, j, segments + i, segments + j
        faces += [[o0, o1, t1], [o0, t1, t0]]  # outer wall, normals out
        a0, a1, f0, f1 = 2 * segments + i, 2 * segments + j, 3 * segments + i, 3 * segments + j
        faces += [[a0, a1, f1], [a0, f1, f0]]  # inner wall, normals toward the axis
        faces.append([bottom_c, o1, o0])  # bottom, normal down
        faces.append([floor_c, f0, f1])  # floor, normal up
    return trimesh.Trimesh(vertices, np.asarray(faces), process=False)


def test_open_top_cup_mass_is_its_shell_not_its_hull(tmp_path):
    cup = _open_top_cup()
    assert not cup.is_watertight
    shell = math.pi * (0.04**2 * 0.09 - 0.037**2 * 0.086)  # outer solid minus the cavity, m³
    hull = cup.convex_hull.volume
    path = _write(cup, tmp_path / "cup.stl")
    mesh, _ = mesh_loading.repair_mesh(mesh_loading.load_mesh(path)[0])
    mass, com, inertia, lines, source = mesh_loading.weigh(mesh, density_kg_m3=1000.0)
    assert source == "repaired" and "repaired" in lines[0]
    # A 48-gon is 0.29 % smaller than the circle; the hull would be 5.5 times the shell.
    assert mass == pytest.approx(shell * 1000, rel=0.01)
    assert mass < 0.25 * hull * 1000
    assert com[2] < 0.045  # the floor pulls the centre of mass below mid-height
    assert np.all(np.linalg.eigvalsh(inertia) > 0)


def _thick_cup(step_m: float = 0.005) -> trimesh.Trimesh:
    """A closed 60 x 60 mm cup, 48-sided: a 6 mm wall and a 10 mm floor round a 48 mm bore, revolved from its
    cross-section cut into steps of `step_m` (short faces: the voxeliser subdivides every face below its pitch,
    which for a face as long as the cup takes seconds)."""
    corners = np.array([(0.0, -0.03), (0.03, -0.03), (0.03, 0.03), (0.024, 0.03), (0.024, -0.02), (0.0, -0.02)])
    profile = []
    for a, b in itertools.pairwise(corners):
        steps = max(1, math.ceil(np.linalg.norm(b - a) / step_m))
        profile += [a + (b - a) * k / steps for k in range(steps)]
    return trimesh.creation.revolve(np.array([*profile, corners[-1]]), sections=48)


def test_voxelised_mass_of_a_thick_cup_is_near_its_volume():
    # The voxel fallback, checked on a closed thick cup (outer cylinder minus a bore) against its volume.
    cup = _thick_cup()
    assert cup.is_watertight and cup.volume == pytest.approx(math.pi * (0.03**2 * 0.06 - 0.024**2 * 0.05), rel=0.01)
    volume, com, inertia = mesh_loading.voxel_mass_properties(cup, 0.06 / mesh_loading.MASS_VOXELS_ACROSS)
    assert volume == pytest.approx(cup.volume, rel=0.1)
    assert com == pytest.approx(cup.center_mass, abs=1e-3)


# --- CoACD and the cache -------------------------------------------------------------------------------


def test_coacd_runs_once_then_cache_hit(tmp_path, spy):
    path = _write(_l_shape(), tmp_path / "ell.stl")
    first = prepare_object(path, _config(tmp_path))
    assert len(spy) == 1 and len(first.parts) >= 2
    assert any("CoACD ran" in line for line in first.report)
    second = prepare_object(path, _config(tmp_path))
    assert len(spy) == 1, "second run must come from the cache"
    assert any("cache hit" in line for line in second.report)
    assert len(second.parts) == len(first.parts)
    for (v1, f1), (v2, f2) in zip(first.parts, second.parts, strict=True):
        np.testing.assert_array_equal(v1, v2)
        np.testing.assert_array_equal(f1, f2)
    # Parts stay in the object's frame: together they span the mesh's bounds.
    allv = np.vstack([v for v, _ in first.parts])
    np.testing.assert_allclose(allv.min(0), first.mesh.bounds[0], atol=1e-4)
    np.testing.assert_allclose(allv.max(0), first.mesh.bounds[1], atol=1e-4)
    # A different parameter is a different cache entry.
    prepare_object(path, _config(tmp_path, coacd_threshold=0.1))
    assert len(spy) == 2
    assert not list((tmp_path / "cache").glob("*.tmp"))


def test_corrupt_cache_is_recomputed(tmp_path, spy):
    mesh = _l_shape()
    cache = tmp_path / "cache"
    parts, hit = decompose(mesh, threshold=0.05, max_parts=16, preprocess="auto", cache_dir=cache)
    assert not hit and len(spy) == 1
    (cache_file,) = cache.glob("*.npz")
    cache_file.write_bytes(b"not a zip file")
    parts2, hit = decompose(mesh, threshold=0.05, max_parts=16, preprocess="auto", cache_dir=cache)
    assert not hit and len(spy) == 2 and len(parts2) == len(parts)
    _, hit = decompose(mesh, threshold=0.05, max_parts=16, preprocess="auto", cache_dir=cache)
    assert hit and len(spy) == 2


def test_default_cache_dir_follows_xdg(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert decomposition.default_cache_dir() == tmp_path / "graspstudio" / "coacd"


# --- refusals: one line, with the path -----------------------------------------------------------------


def _assert_refused(path: Path, match: str, config: ObjectConfig | None = None) -> ObjectError:
    with pytest.raises(ObjectError) as info:
        prepare_object(path, config or ObjectConfig())
    message = str(info.value)
    assert str(path) in message and "\n" not in message, message
    assert match in message, message
    return info.value


def test_missing_file(tmp_path):
    _assert_refused(tmp_path / "nope.stl", "not found")


def test_empty_file(tmp_path):
    path = tmp_path / "empty.stl"
    path.write_bytes(b"")
    _assert_refused(path, "empty")


@pytest.mark.parametrize("suffix", [".stl", ".obj", ".ply", ".glb", ".off"])
def test_random_bytes(tmp_path, suffix):
    path = tmp_path / f"noise{suffix}"
    path.write_bytes(np.random.default_rng(1).bytes(3000))
    err = _assert_refused(path, "")
    assert "no triangle faces" in err.problem or "cannot read" in err.problem


def test_unsupported_extension(tmp_path):
    path = tmp_path / "part.dwg"
    path.write_bytes(b"abc")
    _assert_refused(path, "unsupported file type")


def test_step_without_cascadio(tmp_path, monkeypatch):
    path = tmp_path / "part.step"
    path.write_text("ISO-10303-21;\n")
    real = mesh_loading.importlib.util.find_spec
    monkeypatch.setattr(
        mesh_loading.importlib.util, "find_spec", lambda name, *a: None if name == "cascadio" else real(name, *a)
    )
    _assert_refused(path, "pip install cascadio")


def test_nan_vertices(tmp_path):
    path = tmp_path / "nan.obj"
    path.write_text("v 0 0 0\nv 0.01 0 0\nv 0 nan 0\nv 0 0 0.01\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n")
    _assert_refused(path, "NaN")


def test_too_large_after_scaling(tmp_path):
    path = _write(trimesh.creation.box(extents=[2.0, 0.5, 0.5]), tmp_path / "big.stl")
    err = _assert_refused(path, "larger than", ObjectConfig(units="m"))
    assert "2.000 m" in err.problem


def test_too_small_after_scaling(tmp_path):
    path = _write(trimesh.creation.box(extents=[1.0, 1.0, 1.0]), tmp_path / "tiny.stl")
    _assert_refused(path, "smaller than", ObjectConfig(units="mm"))


def test_zero_volume_plane(tmp_path):
    path = tmp_path / "plane.obj"
    path.write_text("v 0 0 0\nv 0.05 0 0\nv 0.05 0.05 0\nv 0 0.05 0\nf 1 2 3\nf 1 3 4\n")
    _assert_refused(path, "zero volume")


# --- bundled objects ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def bundled() -> dict[str, PreparedObject]:
    """Every bundled object as a run prepares it: the default cache, shared with the other tests (its key is
    the mesh, the CoACD parameters and version, so a hit is the decomposition CoACD gives)."""
    return {name: prepare_object(ASSETS / f"{name}.stl", ObjectConfig()) for name in BUNDLED}


@pytest.mark.parametrize("name", BUNDLED)
def test_bundled_object(bundled, name):
    obj = bundled[name]
    assert obj.units == "m"
    assert obj.mass_kg > 0 and obj.size_m <= 0.08 + 1e-6
    assert obj.mesh.is_watertight and len(obj.parts) >= 1
    assert np.all(np.linalg.eigvalsh(obj.inertia_kg_m2) > 0)
    np.testing.assert_allclose(obj.com_m, 0, atol=1e-6)  # the generator centres them on their COM


@pytest.mark.parametrize("name", ["ring", "hex_nut"])
def test_bundled_hole_is_open(bundled, name):
    obj = bundled[name]
    if name == "ring":
        expected = math.pi * (25**2 - 15**2) * 10 * 1e-9
        assert obj.mesh.volume == pytest.approx(expected, rel=0.03)
    # No collision part covers the axis: the fingers of an inner grasp fit in the hole.
    for v, _ in obj.parts:
        assert Delaunay(v).find_simplex(np.zeros((1, 3)))[0] < 0
    assert len(obj.parts) > 1


def test_bundled_l_bracket_hulls_within_1mm_and_reported(tmp_path):
    obj = prepare_object(ASSETS / "l_bracket.stl", _config(tmp_path))
    assert len(obj.parts) >= 2  # CoACD ran
    assert 0 < obj.hull_distance_m <= 0.001
    assert any("hulls reach at most" in line and "WARNING" not in line for line in obj.report)
    # The same parts against a bound they exceed: the preparation warns (cache hit, no second CoACD run).
    strict = prepare_object(ASSETS / "l_bracket.stl", _config(tmp_path, max_hull_distance_m=1e-5))
    assert strict.hull_distance_m == obj.hull_distance_m
    assert any("WARNING: above object.max_hull_distance_m" in line for line in strict.report)


def test_hull_distance_measures_a_hull_outside_the_mesh():
    # An L's own convex hull fills its inside corner with a face from (40, 10) to (10, 40) (x, z in mm).
    ell = _l_shape()
    hull = ell.convex_hull
    distance = decomposition.hull_distance_m(ell, ((np.asarray(hull.vertices), np.asarray(hull.faces)),))
    # Its point (25, 25) is 15 mm from both the top of the lower arm (z = 10) and the side of the upright
    # (x = 10); every other point of that face is nearer one of them.
    assert distance == pytest.approx(0.015, rel=0.01)


def test_pca_setting_is_part_of_the_cache_key(tmp_path, spy):
    path = _write(_l_shape(), tmp_path / "ell.stl")
    prepare_object(path, _config(tmp_path, coacd_pca=False))
    prepare_object(path, _config(tmp_path, coacd_pca=True))
    assert [call["pca"] for call in spy] == [False, True]  # the second is not served from the first's cache
    prepare_object(path, _config(tmp_path, coacd_pca=True))
    assert len(spy) == 2


def test_hulls_keep_32_vertices_unless_that_cuts_a_round_part_short(tmp_path):
    """A vertex limit applies where the cut hull stays within max_hull_distance_m of the mesh
    (a 15 mm cylinder: 0.29 mm short), and all vertices stay on a part where it would not (80 mm)."""
    small = _write(trimesh.creation.cylinder(radius=0.015, height=0.04, sections=128), tmp_path / "small.stl")
    large = _write(trimesh.creation.cylinder(radius=0.08, height=0.05, sections=128), tmp_path / "large.stl")
    config = ObjectConfig(units="m", cache_dir=str(tmp_path / "cache"), max_hull_vertices=32)
    ((vertices, _),) = prepare_object(small, config).parts
    assert len(vertices) == 32
    prepared = prepare_object(large, config)
    ((vertices, _),) = prepared.parts
    assert len(vertices) == 256
    assert any("all hull vertices kept: 32 would fall" in line for line in prepared.report)


def test_an_unset_vertex_limit_keeps_every_vertex(tmp_path):
    """Unset or 0, every hull vertex stays (32 changed the 2F-85's labels on the bundled cylinder); an
    explicit limit applies."""
    path = _write(trimesh.creation.cylinder(radius=0.015, height=0.04, sections=64), tmp_path / "can.stl")
    config = ObjectConfig(units="m", cache_dir=str(tmp_path / "cache"))
    assert config.max_hull_vertices is None

    def hull_vertices(object_config: ObjectConfig) -> int:
        ((vertices, _),) = prepare_object(path, object_config).parts
        return len(vertices)

    assert hull_vertices(config) == 128
    assert hull_vertices(dataclasses.replace(config, max_hull_vertices=32)) == 32
    assert hull_vertices(dataclasses.replace(config, max_hull_vertices=0)) == 128
