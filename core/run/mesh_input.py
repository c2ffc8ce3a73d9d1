"""The mesh a run is made from, read once: its bytes are taken from the user's file a single time, and the
hash, the preparation and the run folder's own copy (which the workers read) all come from those bytes.

Read twice, a mesh that a CAD tool re-exports while a run reads it would give labels of one file under the
hash of another. Preparation reads a file, so it reads a private copy of the bytes (under the same name:
the name is the object's); errors name the user's file.
"""

from __future__ import annotations

import dataclasses
import hashlib
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from graspstudio.core.config import ObjectConfig
from graspstudio.core.errors import GraspStudioError, ObjectError
from graspstudio.core.formats.fileio import read_input
from graspstudio.core.geometry.objects import PreparedObject, prepare_object

MAX_MESH_BYTES = 1 << 30
"""The largest mesh file read (1 GiB: a million-face ASCII STL is about 300 MB)."""


@dataclass(frozen=True)
class MeshInput:
    """A mesh file's bytes, read once, and where they came from."""

    path: Path
    """The user's file (named in messages, never read again)."""
    data: bytes = field(repr=False)

    @staticmethod
    def read(path: str | Path) -> MeshInput:
        """The bytes of the mesh at `path` (a one-line ObjectError when it is missing, no regular file, too large)."""
        path = Path(path)
        return MeshInput(path, read_input(path, expected="a mesh file", error=ObjectError, max_bytes=MAX_MESH_BYTES))

    @property
    def name(self) -> str:
        """The file's name (the object's name is its stem)."""
        return self.path.name

    @property
    def sha256(self) -> str:
        """Hex sha256 of the bytes."""
        return hashlib.sha256(self.data).hexdigest()

    def prepare(self, config: ObjectConfig | None = None) -> PreparedObject:
        """Prepare the object from these bytes (core/geometry/objects.py), as if from the user's file."""
        with tempfile.TemporaryDirectory(prefix="graspstudio-mesh-") as private:
            copy = Path(private) / self.name
            copy.write_bytes(self.data)
            try:
                prepared = prepare_object(copy, config)
            except GraspStudioError as exc:
                if exc.path != copy:
                    raise
                raise type(exc)(exc.problem.replace(str(copy), str(self.path)), path=self.path) from None
        report = tuple(line.replace(str(copy), str(self.path)) for line in prepared.report)
        return dataclasses.replace(prepared, source_path=self.path.resolve(), report=report)
