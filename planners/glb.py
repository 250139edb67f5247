"""Small GLB files for a browser viewer: quantized positions, 16-bit indices, one shared buffer.

`quantized_glb` writes coloured triangle meshes as a GLB whose positions are 16-bit integers on
a POSITION_STEP_M grid and whose normals are 8-bit (the KHR_mesh_quantization extension; one
node scale and translation turn positions back into metres), with 16-bit indices where they
fit: 12 bytes a vertex and 6 a face, against 24 and 12 for trimesh's float32 export. three.js's
GLTFLoader reads the extension without any decoder to download (Draco and meshopt need one).

The normals are the area-weighted average of the faces sharing each vertex, which is what
viser's GLB loader computes again for every mesh it loads; they cannot be left out to save
their 4 bytes, though: GLTFLoader gives a mesh without normals a flat-shaded material, and it
stays faceted after viser adds the normals. Where the surface should look sharp, the vertices
are split instead (planners/meshes.py).

`external_buffer` moves the binary data of several GLBs into one buffer that the GLBs then
reference by URI: the small JSON-only GLBs can travel inside scene messages while the browser
fetches (and caches) the geometry once over HTTP.

trimesh, which loads and decimates the meshes, exports float32 only; pygltflib and gltflib would
give the JSON structure but none of the packing, so the writer is these few functions.
"""

from __future__ import annotations

import json
import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

# 0.1 mm: far below a pixel of the study camera (about 1.5 mm at 1 m) and below the
# decimation's own error (several mm); a mesh wider than 65534 steps gets a coarser grid.
POSITION_STEP_M = 1e-4
QUANTIZED_LIMIT = 32767  # int16 range used, symmetric around the mesh's centre
QUANTIZATION_EXTENSION = "KHR_mesh_quantization"
GENERATOR = "legible-study planners.glb"

GLB_MAGIC = b"glTF"
GLB_VERSION = 2
CHUNK_JSON = b"JSON"
CHUNK_BIN = b"BIN\x00"
BUFFER_ALIGNMENT = 8  # each GLB's data starts 8-byte aligned in a shared buffer
MAX_UINT16_VERTICES = 65535  # 65535 itself is the primitive-restart value, kept out

# glTF enums
SHORT = 5122
FLOAT = 5126
UNSIGNED_SHORT = 5123
UNSIGNED_INT = 5125
TRIANGLES = 4
ARRAY_BUFFER = 34962
ELEMENT_ARRAY_BUFFER = 34963
POSITION_STRIDE = 8  # VEC3 of int16 (6 bytes) padded to 4-byte alignment, as glTF requires
NORMAL_STRIDE = 4  # VEC3 of int8 (3 bytes), padded likewise
BYTE = 5120
NORMAL_SCALE = 127  # normalized int8: -127..127 is -1..1


@dataclass(frozen=True, eq=False)
class Primitive:
    """One coloured triangle mesh: vertices (N, 3) metres, faces (M, 3) vertex indices."""

    vertices: np.ndarray  # Shape: (N, 3)
    faces: np.ndarray  # Shape: (M, 3)
    rgba: tuple[int, int, int, int]  # 0-255
    roughness: float
    metallic: float = 0.0


def quantized_glb(primitives: Sequence[Primitive], *, step: float = POSITION_STEP_M) -> bytes:
    """A GLB of `primitives` (one node, one mesh, one primitive each), positions on a `step` grid.

    All primitives share one grid, so vertices that coincide across them (colour seams) still
    coincide after quantization. The grid gets coarser than `step` only for meshes wider than
    2 * QUANTIZED_LIMIT steps.
    """
    if not primitives:
        raise ValueError("a GLB needs at least one primitive")
    if not (isinstance(step, float | int) and math.isfinite(step) and step > 0):
        raise ValueError(f"step must be a positive number of metres, got {step!r}")
    for primitive in primitives:
        _check_primitive(primitive)

    points = np.vstack([np.asarray(p.vertices, np.float64) for p in primitives])
    low, high = points.min(axis=0), points.max(axis=0)
    centre = (low + high) / 2.0
    step = max(float(step), float((high - low).max()) / (2 * QUANTIZED_LIMIT))

    body = bytearray()
    accessors: list[dict] = []
    views: list[dict] = []
    materials: list[dict] = []
    material_index: dict[tuple, int] = {}
    gltf_primitives = []
    for primitive in primitives:
        quantized, faces = _on_grid(primitive, centre, step)
        if len(faces) == 0:
            continue
        padded = np.zeros((len(quantized), 4), np.int16)
        padded[:, :3] = quantized.astype(np.int16)
        position = _add_view(body, views, padded.tobytes(), ARRAY_BUFFER, POSITION_STRIDE)
        accessors.append(
            {
                "bufferView": position,
                "componentType": SHORT,
                "count": len(quantized),
                "type": "VEC3",
                "min": quantized.min(axis=0).astype(int).tolist(),
                "max": quantized.max(axis=0).astype(int).tolist(),
            }
        )
        packed = np.zeros((len(quantized), 4), np.int8)
        packed[:, :3] = np.round(vertex_normals(quantized, faces) * NORMAL_SCALE)
        normal = _add_view(body, views, packed.tobytes(), ARRAY_BUFFER, NORMAL_STRIDE)
        accessors.append(
            {
                "bufferView": normal,
                "componentType": BYTE,
                "normalized": True,
                "count": len(quantized),
                "type": "VEC3",
            }
        )
        wide = len(quantized) >= MAX_UINT16_VERTICES
        indices = faces.astype(np.uint32 if wide else np.uint16).ravel()
        index_view = _add_view(body, views, indices.tobytes(), ELEMENT_ARRAY_BUFFER, None)
        accessors.append(
            {
                "bufferView": index_view,
                "componentType": UNSIGNED_INT if wide else UNSIGNED_SHORT,
                "count": len(indices),
                "type": "SCALAR",
                "min": [int(indices.min())],
                "max": [int(indices.max())],
            }
        )
        key = (tuple(primitive.rgba), float(primitive.roughness), float(primitive.metallic))
        if key not in material_index:
            material_index[key] = len(materials)
            materials.append(_material(*key))
        gltf_primitives.append(
            {
                "attributes": {"POSITION": len(accessors) - 3, "NORMAL": len(accessors) - 2},
                "indices": len(accessors) - 1,
                "material": material_index[key],
                "mode": TRIANGLES,
            }
        )
    if not gltf_primitives:
        raise ValueError("every face is smaller than the grid: nothing left to draw")
    gltf = {
        "asset": {"version": "2.0", "generator": GENERATOR},
        "extensionsUsed": [QUANTIZATION_EXTENSION],
        "extensionsRequired": [QUANTIZATION_EXTENSION],
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "translation": centre.tolist(), "scale": [step, step, step]}],
        "meshes": [{"primitives": gltf_primitives}],
        "materials": materials,
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": len(body)}],
    }
    return _glb(gltf, bytes(body))


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit normals: the area-weighted sum of the faces sharing each vertex, as three.js's
    computeVertexNormals has it ((0, 0, 1) for a vertex of no face). Shapes: (N, 3), (M, 3) ->
    (N, 3)."""
    vertices = np.asarray(vertices, np.float64)
    corners = vertices[np.asarray(faces)]
    cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    sums = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(sums, np.asarray(faces)[:, k], cross)
    length = np.linalg.norm(sums, axis=1)
    normals = np.tile([0.0, 0.0, 1.0], (len(vertices), 1))
    np.divide(sums, length[:, None], out=normals, where=length[:, None] > 0)
    return normals


def read_primitives(glb: bytes) -> list[Primitive]:
    """The primitives of a GLB written by `quantized_glb`, positions back in metres."""
    gltf, data = read_glb(glb)
    if data is None or gltf.get("extensionsRequired") != [QUANTIZATION_EXTENSION]:
        raise ValueError("not a GLB written by quantized_glb")
    (node,) = gltf["nodes"]
    centre = np.asarray(node["translation"], np.float64)
    scale = np.asarray(node["scale"], np.float64)
    accessors, views = gltf["accessors"], gltf["bufferViews"]

    def array(index: int, dtype: type, width: int) -> np.ndarray:
        accessor = accessors[index]
        view = views[accessor["bufferView"]]
        stride = view.get("byteStride", np.dtype(dtype).itemsize * width)
        raw = np.frombuffer(data, np.uint8, view["byteLength"], view["byteOffset"])
        rows = raw[: accessor["count"] * stride].reshape(accessor["count"], stride)
        return rows[:, : np.dtype(dtype).itemsize * width].copy().view(dtype)

    primitives = []
    for primitive in gltf["meshes"][node["mesh"]]["primitives"]:
        positions = array(primitive["attributes"]["POSITION"], np.int16, 3)
        index_type = accessors[primitive["indices"]]["componentType"]
        indices = array(
            primitive["indices"], np.uint32 if index_type == UNSIGNED_INT else np.uint16, 1
        )
        pbr = gltf["materials"][primitive["material"]]["pbrMetallicRoughness"]
        r, g, b, a = (int(round(c * 255)) for c in pbr["baseColorFactor"])
        primitives.append(
            Primitive(
                vertices=positions.astype(np.float64) * scale + centre,
                faces=indices.reshape(-1, 3).astype(np.int64),
                rgba=(r, g, b, a),
                roughness=float(pbr["roughnessFactor"]),
                metallic=float(pbr["metallicFactor"]),
            )
        )
    return primitives


def merged_glb(
    parts: Sequence[tuple[bytes, np.ndarray]], *, step: float = POSITION_STEP_M
) -> bytes:
    """One GLB of several `quantized_glb` GLBs, each moved by its 4x4 transform. Shape: (4, 4).

    Primitives of equal material become one primitive (one draw call in the viewer).
    """
    if not parts:
        raise ValueError("nothing to merge")
    by_material: dict[tuple, list[Primitive]] = {}
    for data, transform in parts:
        transform = np.asarray(transform, np.float64)
        if transform.shape != (4, 4) or not np.isfinite(transform).all():
            raise ValueError(f"transforms must be finite 4x4 matrices, got shape {transform.shape}")
        for primitive in read_primitives(data):
            moved = primitive.vertices @ transform[:3, :3].T + transform[:3, 3]
            faces = primitive.faces
            if np.linalg.det(transform[:3, :3]) < 0:  # mirrored: keep faces outward
                faces = faces[:, ::-1]
            key = (primitive.rgba, primitive.roughness, primitive.metallic)
            by_material.setdefault(key, []).append(
                Primitive(moved, faces, primitive.rgba, primitive.roughness, primitive.metallic)
            )
    combined = []
    for (rgba, roughness, metallic), group in by_material.items():
        offsets = np.cumsum([0] + [len(p.vertices) for p in group[:-1]])
        combined.append(
            Primitive(
                vertices=np.vstack([p.vertices for p in group]),
                faces=np.vstack([p.faces + o for p, o in zip(group, offsets, strict=True)]),
                rgba=rgba,
                roughness=roughness,
                metallic=metallic,
            )
        )
    return quantized_glb(combined, step=step)


def counts(glb: bytes) -> tuple[int, int]:
    """(vertices, faces) of a GLB, read from its JSON: POSITION counts and indices / 3."""
    gltf, _ = read_glb(glb)
    accessors = gltf.get("accessors", [])
    vertices = faces = 0
    for mesh in gltf.get("meshes", []):
        for primitive in mesh["primitives"]:
            n_vertices = accessors[primitive["attributes"]["POSITION"]]["count"]
            vertices += n_vertices
            if "indices" in primitive:
                faces += accessors[primitive["indices"]]["count"] // 3
            else:
                faces += n_vertices // 3
    return vertices, faces


def read_glb(glb: bytes) -> tuple[dict, bytes | None]:
    """A GLB's JSON (parsed) and its binary chunk (None when it has none)."""
    if len(glb) < 20:
        raise ValueError("not a GLB: too short")
    magic, version, length = struct.unpack_from("<4sII", glb, 0)
    if magic != GLB_MAGIC or version != GLB_VERSION or length != len(glb):
        raise ValueError("not a GLB 2.0 blob (bad header)")
    json_length, json_type = struct.unpack_from("<I4s", glb, 12)
    if json_type != CHUNK_JSON or 20 + json_length > len(glb):
        raise ValueError("not a GLB: the first chunk must be JSON")
    gltf = json.loads(glb[20 : 20 + json_length])
    offset = 20 + json_length
    if offset >= len(glb):
        return gltf, None
    bin_length, bin_type = struct.unpack_from("<I4s", glb, offset)
    if bin_type != CHUNK_BIN or offset + 8 + bin_length > len(glb):
        raise ValueError("not a GLB: the second chunk must be BIN")
    return gltf, glb[offset + 8 : offset + 8 + bin_length]


def without_normal_data(glb: bytes) -> bytes:
    """The GLB with its NORMAL attributes kept but their data left out (zeros, 32-bit floats).

    For a viewer that computes every mesh's normals itself, as viser does: three.js's
    GLTFLoader shades a mesh without a NORMAL attribute flat, so the attribute must be there,
    and in floats, which three.js's computeVertexNormals accumulates into (8-bit normals
    saturate); its values would be overwritten. An accessor without a bufferView is zeros
    (glTF 2.0, 3.6.2.3), so this costs no bytes. Not for other viewers: they would shade with
    zero normals.
    """
    gltf, data = read_glb(glb)
    if data is None:
        raise ValueError("the GLB keeps its data elsewhere")
    normals = {
        primitive["attributes"]["NORMAL"]
        for mesh in gltf.get("meshes", [])
        for primitive in mesh["primitives"]
        if "NORMAL" in primitive["attributes"]
    }
    for index in normals:
        accessor = gltf["accessors"][index]
        if "sparse" in accessor:
            raise ValueError("sparse NORMAL accessors are not supported")
        accessor.pop("bufferView", None)
        accessor.pop("byteOffset", None)
        accessor.pop("normalized", None)
        accessor["componentType"] = FLOAT
    used = sorted({a["bufferView"] for a in gltf["accessors"] if "bufferView" in a})
    body = bytearray()
    renumber: dict[int, int] = {}
    views: list[dict] = []
    for old_index in used:
        view = dict(gltf["bufferViews"][old_index])
        start = view.get("byteOffset", 0)
        chunk = data[start : start + view["byteLength"]]
        body.extend(b"\0" * (-len(body) % 4))
        view["byteOffset"] = len(body)
        body.extend(chunk)
        renumber[old_index] = len(views)
        views.append(view)
    for accessor in gltf["accessors"]:
        if "bufferView" in accessor:
            accessor["bufferView"] = renumber[accessor["bufferView"]]
    gltf["bufferViews"] = views
    gltf["buffers"] = [{"byteLength": len(body)}]
    return _glb(gltf, bytes(body))


def external_buffer(glbs: Sequence[bytes], uri: str) -> tuple[tuple[bytes, ...], bytes]:
    """Move the binary chunks of `glbs` into one buffer that every GLB references at `uri`.

    Returns (JSON-only GLBs, in the order given; the shared buffer). Identical GLBs share one
    copy of their data. Every GLB must keep its data in its own binary chunk (buffer 0, no URI).
    """
    if not uri or any(c.isspace() for c in uri):
        raise ValueError(f"uri must be a non-empty URI without spaces, got {uri!r}")
    shared = bytearray()
    placed: dict[bytes, tuple[dict, int]] = {}  # GLB bytes -> (its JSON, offset of its data)
    order = []
    for glb in glbs:
        if glb not in placed:
            gltf, data = read_glb(glb)
            buffers = gltf.get("buffers", [])
            if len(buffers) != 1 or "uri" in buffers[0] or data is None:
                raise ValueError("each GLB must have exactly one buffer, stored in the GLB")
            shared.extend(b"\0" * (-len(shared) % BUFFER_ALIGNMENT))
            placed[glb] = (gltf, len(shared))
            shared.extend(data[: buffers[0]["byteLength"]])
        order.append(glb)
    stubs: dict[bytes, bytes] = {}
    for glb, (gltf, offset) in placed.items():
        gltf = json.loads(json.dumps(gltf))  # a copy: the caller's bytes stay as they are
        gltf["buffers"] = [{"uri": uri, "byteLength": len(shared)}]
        for view in gltf.get("bufferViews", []):
            view["byteOffset"] = view.get("byteOffset", 0) + offset
        stubs[glb] = _glb(gltf, None)
    return tuple(stubs[glb] for glb in order), bytes(shared)


def _on_grid(
    primitive: Primitive, centre: np.ndarray, step: float
) -> tuple[np.ndarray, np.ndarray]:
    """Grid coordinates (int64, (N', 3)) and faces ((M', 3)) without the faces the grid flattened.

    Faces whose corners land on one point or one line have no area left: they are dropped, and
    so are the vertices no face uses any more.
    """
    quantized = np.round((np.asarray(primitive.vertices, np.float64) - centre) / step).astype(
        np.int64
    )
    faces = np.asarray(primitive.faces, np.int64)
    corners = quantized[faces]
    area = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    faces = faces[np.any(area != 0, axis=1)]
    used, compact = np.unique(faces, return_inverse=True)
    return quantized[used], compact.reshape(faces.shape)


def _check_primitive(primitive: Primitive) -> None:
    vertices = np.asarray(primitive.vertices)
    faces = np.asarray(primitive.faces)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or len(vertices) == 0:
        raise ValueError(f"vertices must have shape (N, 3) with N > 0, got {vertices.shape}")
    if not np.isfinite(vertices).all():
        raise ValueError("vertices must be finite")
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
        raise ValueError(f"faces must have shape (M, 3) with M > 0, got {faces.shape}")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise ValueError("faces index vertices that do not exist")
    if len(primitive.rgba) != 4 or not all(0 <= c <= 255 for c in primitive.rgba):
        raise ValueError(f"rgba must be four values in 0-255, got {primitive.rgba!r}")


def _material(rgba: tuple[int, ...], roughness: float, metallic: float) -> dict:
    material: dict = {
        "pbrMetallicRoughness": {
            "baseColorFactor": [c / 255.0 for c in rgba],
            "metallicFactor": metallic,
            "roughnessFactor": roughness,
        }
    }
    if rgba[3] < 255:
        material["alphaMode"] = "BLEND"
    return material


def _add_view(
    body: bytearray, views: list[dict], data: bytes, target: int, stride: int | None
) -> int:
    body.extend(b"\0" * (-len(body) % 4))
    view = {"buffer": 0, "byteOffset": len(body), "byteLength": len(data), "target": target}
    if stride is not None:
        view["byteStride"] = stride
    views.append(view)
    body.extend(data)
    return len(views) - 1


def _glb(gltf: dict, data: bytes | None) -> bytes:
    text = json.dumps(gltf, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    chunks = struct.pack("<I4s", len(text), CHUNK_JSON) + text
    if data is not None:
        data += b"\0" * (-len(data) % 4)
        chunks += struct.pack("<I4s", len(data), CHUNK_BIN) + data
    return struct.pack("<4sII", GLB_MAGIC, GLB_VERSION, 12 + len(chunks)) + chunks


__all__ = [
    "POSITION_STEP_M",
    "Primitive",
    "counts",
    "external_buffer",
    "merged_glb",
    "quantized_glb",
    "read_glb",
    "read_primitives",
    "vertex_normals",
    "without_normal_data",
]
