"""Unlit markers: instances of one mesh drawn in exactly their sRGB colour, whatever the lighting.

viser 1.1.1 draws batched meshes with lit materials only ("standard", "toon3", "toon5"), and its
viewer tone-maps every material with ACES filmic (react-three-fiber's default): a lit orange marker
shades from mustard to brown, and even an unlit one comes out yellower than the legend. A glTF
material with `KHR_materials_unlit` is loaded by the viewer as an unlit `MeshBasicMaterial`; its
colour factor here is the linear colour that ACES filmic and the sRGB encoding map back onto the
wanted sRGB colour, so every pixel of the marker is the legend's colour.

Batched GLBs carry no per-instance colours, so `UnlitBatches` draws one batched GLB per colour (and per
opacity: emphasised instances have their own) and reads back (and reports clicks) in the caller's
instance order, like one batched mesh.
"""

from __future__ import annotations

import dataclasses
import json
import struct
from functools import partial
from typing import Callable

import numpy as np
import viser

# three.js's ACESFilmicToneMapping (r186, the viewer's renderer), rows of its column-major mat3s.
_ACES_IN = np.array([[0.59719, 0.35458, 0.04823], [0.07600, 0.90834, 0.01566], [0.02840, 0.13383, 0.83777]])
_ACES_OUT = np.array([[1.60475, -0.53108, -0.07367], [-0.10208, 1.10813, -0.00605], [-0.00327, -0.07276, 1.07602]])
_ACES_EXPOSURE_SCALE = 1.0 / 0.6
"""three.js multiplies by toneMappingExposure / 0.6 before the fit (the viewer's exposure is 1)."""

Rgb = tuple[int, int, int]
Layer = tuple[Rgb, bool]
"""A batch's colour and whether it draws emphasised instances."""


def _srgb_to_linear(rgb: np.ndarray) -> np.ndarray:
    c = np.asarray(rgb, dtype=float) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def viewer_tone_map(linear: np.ndarray) -> np.ndarray:
    """The sRGB colour (0-255 floats) the viewer shows for an unlit material of linear colour `linear`."""
    v = _ACES_IN @ (np.asarray(linear, dtype=float) * _ACES_EXPOSURE_SCALE)
    fit = (v * (v + 0.0245786) - 0.000090537) / (v * (0.983729 * v + 0.4329510) + 0.238081)
    c = np.clip(_ACES_OUT @ fit, 0.0, 1.0)
    return 255.0 * np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)


def unlit_colour_factor(rgb: Rgb) -> np.ndarray:
    """The linear colour factor that the viewer renders as sRGB `rgb` (`viewer_tone_map` inverted).

    Components may fall slightly below 0 (a saturated orange needs a touch of negative blue before
    ACES's channel mixing); three.js uses the factor as is."""
    y = np.linalg.solve(_ACES_OUT, _srgb_to_linear(rgb))
    y = np.minimum(y, 1.0)  # the fit tends to 1 / 0.983729: brighter targets are out of reach
    # The fit (v^2 + 0.0245786 v - 0.000090537) / (0.983729 v^2 + 0.4329510 v + 0.238081) = y, for v.
    a, b, c = 1.0 - 0.983729 * y, 0.0245786 - 0.4329510 * y, -(0.000090537 + 0.238081 * y)
    v = (-b + np.sqrt(b * b - 4.0 * a * c)) / (2.0 * a)
    return np.linalg.solve(_ACES_IN, v) / _ACES_EXPOSURE_SCALE


def unlit_glb(vertices: np.ndarray, faces: np.ndarray, *, rgb: Rgb, opacity: float = 1.0) -> bytes:
    """A binary glTF of one triangle mesh with an unlit material that the viewer shows as sRGB `rgb`
    (blended at `opacity` when below 1)."""
    positions = np.ascontiguousarray(vertices, dtype="<f4")
    indices = np.ascontiguousarray(faces, dtype="<u4").reshape(-1)
    index_bytes, position_bytes = indices.tobytes(), positions.tobytes()
    material: dict = {
        "pbrMetallicRoughness": {
            "baseColorFactor": [*(float(x) for x in unlit_colour_factor(rgb)), float(opacity)],
            "metallicFactor": 0.0,
        },
        "extensions": {"KHR_materials_unlit": {}},
    }
    if opacity < 1.0:
        material["alphaMode"] = "BLEND"
    gltf = {
        "asset": {"version": "2.0", "generator": "graspstudio"},
        "extensionsUsed": ["KHR_materials_unlit"],
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 1}, "indices": 0, "material": 0, "mode": 4}]}],
        "materials": [material],
        "buffers": [{"byteLength": len(index_bytes) + len(position_bytes)}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": len(index_bytes), "target": 34963},
            {"buffer": 0, "byteOffset": len(index_bytes), "byteLength": len(position_bytes), "target": 34962},
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5125, "count": int(indices.size), "type": "SCALAR"},
            {
                "bufferView": 1,
                "componentType": 5126,
                "count": int(len(positions)),
                "type": "VEC3",
                "min": positions.min(axis=0).tolist(),
                "max": positions.max(axis=0).tolist(),
            },
        ],
    }
    header = json.dumps(gltf, separators=(",", ":")).encode()
    header += b" " * (-len(header) % 4)  # chunks are 4-byte aligned (JSON padded with spaces)
    body = index_bytes + position_bytes  # both 4-byte multiples
    chunks = struct.pack("<II", len(header), 0x4E4F534A) + header + struct.pack("<II", len(body), 0x004E4942) + body
    return struct.pack("<III", 0x46546C67, 2, 12 + len(chunks)) + chunks


class UnlitBatches:
    """Instances of one mesh drawn unlit under `name`, one batched GLB per colour; read back, and
    clicked, in the caller's instance order (as one batched mesh would be).

    Instances are drawn at `opacity`, emphasised ones at `emphasis_opacity`: opaque, those are drawn in
    the viewer's opaque pass, before every translucent marker, so they show through the others."""

    def __init__(
        self,
        server: viser.ViserServer,
        name: str,
        *,
        vertices: np.ndarray,
        faces: np.ndarray,
        opacity: float = 1.0,
        emphasis_opacity: float = 1.0,
        visible: bool = True,
    ) -> None:
        self._server, self._name = server, name
        self._vertices, self._faces = np.asarray(vertices), np.asarray(faces)
        self._opacity, self._emphasis_opacity, self._visible = float(opacity), float(emphasis_opacity), bool(visible)
        self._glbs: dict[tuple[Rgb, float], bytes] = {}
        self._layers: dict[Layer, tuple[viser.BatchedGlbHandle, np.ndarray]] = {}
        """(colour, emphasised) -> (its batched GLB, the caller's instance indices it draws)."""
        self._click: Callable[[viser.SceneNodePointerEvent], None] | None = None
        self.batched_positions = np.zeros((0, 3), dtype=np.float32)
        self.batched_wxyzs = np.zeros((0, 4), dtype=np.float32)
        self.batched_scales = np.zeros((0, 3), dtype=np.float32)
        self.batched_colors = np.zeros((0, 3), dtype=np.uint8)
        self.emphasised = np.zeros(0, dtype=bool)
        """Which instances are drawn at `emphasis_opacity`."""

    def set_instances(
        self,
        *,
        positions: np.ndarray,
        wxyzs: np.ndarray,
        scales: np.ndarray,
        colours: np.ndarray,
        emphasised: np.ndarray | None = None,
    ) -> None:
        """Draw these instances (`emphasised`: which are drawn at `emphasis_opacity`; default none); only the
        batches whose instances changed are sent."""
        self.batched_positions = np.asarray(positions, dtype=np.float32)
        self.batched_wxyzs = np.asarray(wxyzs, dtype=np.float32)
        self.batched_scales = np.asarray(scales, dtype=np.float32)
        self._draw(np.asarray(colours, dtype=np.uint8), self._emphasis(emphasised), moved=True)

    def set_colours(self, colours: np.ndarray, emphasised: np.ndarray | None = None) -> None:
        """Recolour the instances (same order): instances move between the colours' batches."""
        self._draw(np.asarray(colours, dtype=np.uint8), self._emphasis(emphasised), moved=False)

    def _emphasis(self, emphasised: np.ndarray | None) -> np.ndarray:
        if emphasised is None:
            return np.zeros(len(self.batched_positions), dtype=bool)
        return np.asarray(emphasised, dtype=bool).reshape(-1)

    def _draw(self, colours: np.ndarray, emphasised: np.ndarray, *, moved: bool) -> None:
        assert colours.shape == (len(self.batched_positions), 3), colours.shape
        assert emphasised.shape == (len(self.batched_positions),), emphasised.shape
        self.batched_colors, self.emphasised = colours, emphasised
        groups: dict[Layer, np.ndarray] = {}
        if len(colours):
            keys = np.column_stack([colours.astype(np.int16), emphasised.astype(np.int16)])
            unique, inverse = np.unique(keys, axis=0, return_inverse=True)
            inverse = np.asarray(inverse).reshape(-1)
            order = np.argsort(inverse, kind="stable")
            bounds = np.searchsorted(inverse[order], np.arange(len(unique) + 1))
            for k, key in enumerate(unique):
                groups[(tuple(int(c) for c in key[:3]), bool(key[3]))] = order[bounds[k] : bounds[k + 1]]
        with self._server.atomic():  # a batch's positions, orientations and scales arrive together
            for key in [k for k in self._layers if k not in groups]:
                self._layers.pop(key)[0].remove()
            for key, instances in groups.items():
                layer = self._layers.get(key)
                if layer is not None and not moved and np.array_equal(layer[1], instances):
                    continue
                if layer is None:
                    colour, emphasis = key
                    handle = self._server.scene.add_batched_glb(
                        f"{self._name}/{'%02x%02x%02x' % colour}{'_emphasised' if emphasis else ''}",
                        glb_data=self._glb(key),
                        batched_wxyzs=self.batched_wxyzs[instances],
                        batched_positions=self.batched_positions[instances],
                        batched_scales=self.batched_scales[instances],
                        lod="off",
                        cast_shadow=False,
                        receive_shadow=False,
                        visible=self._visible,
                    )
                    handle.on_click(partial(self._clicked, key))
                else:
                    handle = layer[0]
                    handle.batched_positions = self.batched_positions[instances]
                    handle.batched_wxyzs = self.batched_wxyzs[instances]
                    handle.batched_scales = self.batched_scales[instances]
                self._layers[key] = (handle, instances)

    def _glb(self, layer: Layer) -> bytes:
        colour, emphasis = layer
        opacity = self._emphasis_opacity if emphasis else self._opacity
        if (colour, opacity) not in self._glbs:
            self._glbs[(colour, opacity)] = unlit_glb(self._vertices, self._faces, rgb=colour, opacity=opacity)
        return self._glbs[(colour, opacity)]

    def draws(self, vertices: np.ndarray, faces: np.ndarray) -> bool:
        """Whether these batches draw this mesh."""
        return np.array_equal(vertices, self._vertices) and np.array_equal(faces, self._faces)

    @property
    def opacity(self) -> float:
        """The material opacity of the instances not emphasised (1: opaque)."""
        return self._opacity

    @opacity.setter
    def opacity(self, value: float) -> None:
        if float(value) != self._opacity:
            self._opacity = float(value)
            self._reload(emphasised=False)

    @property
    def emphasis_opacity(self) -> float:
        """The material opacity of the emphasised instances."""
        return self._emphasis_opacity

    @emphasis_opacity.setter
    def emphasis_opacity(self, value: float) -> None:
        if float(value) != self._emphasis_opacity:
            self._emphasis_opacity = float(value)
            self._reload(emphasised=True)

    def _reload(self, *, emphasised: bool) -> None:
        for key, (handle, _) in self._layers.items():
            if key[1] == emphasised:
                handle.glb_data = self._glb(key)

    @property
    def visible(self) -> bool:
        """Whether the markers are drawn."""
        return self._visible

    @visible.setter
    def visible(self, value: bool) -> None:
        self._visible = bool(value)
        for handle, _ in self._layers.values():
            if handle.visible != self._visible:
                handle.visible = self._visible

    @property
    def layer_handles(self) -> dict[Layer, viser.BatchedGlbHandle]:
        """The batched GLB drawing each (colour, emphasised)."""
        return {key: handle for key, (handle, _) in self._layers.items()}

    def on_click(self, func: Callable[[viser.SceneNodePointerEvent], None]) -> None:
        """Call `func` on a click on an instance, with `instance_index` in the caller's order."""
        self._click = func

    def _clicked(self, key: Layer, event: viser.SceneNodePointerEvent) -> None:
        layer, func = self._layers.get(key), self._click
        if func is None or layer is None or event.instance_index is None:
            return
        instances = layer[1]
        if 0 <= event.instance_index < len(instances):
            func(dataclasses.replace(event, instance_index=int(instances[event.instance_index])))

    def remove(self) -> None:
        """Remove every batch from the scene."""
        for handle, _ in self._layers.values():
            handle.remove()
        self._layers.clear()
