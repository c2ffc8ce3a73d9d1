"""Generate the bundled test objects into assets/objects/ as binary STL, in metres.

Run `python assets/make_objects.py`. The output is deterministic (same bytes on every run), so the
files can live in git and their sha256 stays stable for the decomposition cache.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import trimesh

MM = 0.001
SEGMENTS = 64  # enough that round holes stay round for inner grasps
OUT_DIR = Path(__file__).resolve().parent / "objects"


def _box(size_mm: tuple[float, float, float], centre_mm: tuple[float, float, float] = (0, 0, 0)) -> trimesh.Trimesh:
    box = trimesh.creation.box(extents=np.asarray(size_mm) * MM)
    box.apply_translation(np.asarray(centre_mm) * MM)
    return box


def _cylinder(diameter_mm: float, height_mm: float, sections: int = SEGMENTS) -> trimesh.Trimesh:
    return trimesh.creation.cylinder(radius=diameter_mm / 2 * MM, height=height_mm * MM, sections=sections)


def _centre_on_com(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    # Put the centre of mass at the origin, so the object frame is a natural grasp reference.
    mesh.apply_translation(-mesh.center_mass)
    # Round away float noise so the STL bytes do not depend on summation order.
    mesh.vertices = np.round(mesh.vertices, 9)
    return mesh


def bar() -> trimesh.Trimesh:
    """Box 60 x 20 x 20 mm, long axis along x: the outer-grasp reference."""
    return _centre_on_com(_box((60, 20, 20)))


def cylinder() -> trimesh.Trimesh:
    """Cylinder diameter 30 mm, height 70 mm, axis z."""
    return _centre_on_com(_cylinder(30, 70))


def ring() -> trimesh.Trimesh:
    """Ring outer diameter 50 mm, inner 30 mm, 10 mm thick, axis z: the inner-grasp reference."""
    outer = _cylinder(50, 10)
    hole = _cylinder(30, 12)  # taller than the ring so no coplanar faces reach the boolean
    return _centre_on_com(trimesh.boolean.difference([outer, hole], engine="manifold"))


def l_bracket() -> trimesh.Trimesh:
    """L-bracket: two 60 x 30 x 6 mm plates at 90 degrees, sharing the corner edge (along y)."""
    base = _box((60, 30, 6), (30, 15, 3))  # x 0..60, z 0..6
    wall = _box((6, 30, 60), (3, 15, 30))  # x 0..6, z 0..60
    return _centre_on_com(trimesh.boolean.union([base, wall], engine="manifold"))


def hex_nut() -> trimesh.Trimesh:
    """Hex prism 40 mm across flats, 16 mm thick, with an 18 mm through hole along z: outer and inner grasps."""
    across_corners = 40 / math.cos(math.radians(30))
    prism = _cylinder(across_corners, 16, sections=6)  # corners on the x axis, flats facing +-y
    hole = _cylinder(18, 18)
    return _centre_on_com(trimesh.boolean.difference([prism, hole], engine="manifold"))


OBJECTS = {
    "bar": bar,
    "cylinder": cylinder,
    "ring": ring,
    "l_bracket": l_bracket,
    "hex_nut": hex_nut,
}


def main() -> None:
    """Write every bundled object and print its size and volume."""
    OUT_DIR.mkdir(parents=True, exist_ok=True)
    for name, make in OBJECTS.items():
        mesh = make()
        assert mesh.is_watertight and mesh.volume > 0, name
        path = OUT_DIR / f"{name}.stl"
        path.write_bytes(mesh.export(file_type="stl"))  # binary STL, metres
        ext = mesh.extents / MM
        print(f"{path.name}: {ext[0]:.1f} x {ext[1]:.1f} x {ext[2]:.1f} mm, volume {mesh.volume / MM**3:.0f} mm^3")


if __name__ == "__main__":
    main()
