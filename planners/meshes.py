"""Baxter's visual meshes as small, coloured GLB blobs for the 3D viewer.

Every visual geometry of the Baxter URDF (example-robot-data) becomes one `VisualMesh`: the joint
it hangs on, its placement in that joint's frame, and GLB bytes ready for `scene.add_glb`.

Why 25 % by default: the shipped meshes are about 541k vertices / 413k faces (a 4.9 MB GLB,
3.5-4.9 s to the first frame in the prototype). A quarter of the faces, with crease-aware
normals, looks like the original from the study camera and cuts what one viewer receives from
7.1 MB to 2.8 MB on the wire (viser 1.1.1, headless Chromium). Lower ratios gain little: open
edges are kept (see DECIMATION_PRESERVE_BORDER), so 10 % still keeps a quarter of the faces,
and it looks faceted up close.

Decimating takes seconds, so the result is built once, stored on disk (keyed by the source file
hashes, the ratio, the library versions and this module's tuning constants) and then kept in
memory: a warm start only reads bytes, and every viewer client shares the same blobs.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import json
import logging
import math
import numbers
import os
import struct
import tempfile
import threading
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

import fast_simplification
import numpy as np
import pinocchio as pin
import trimesh

from planners.baxter import URDF_SUFFIX, find_baxter_urdf

log = logging.getLogger(__name__)

# --- tuning ---------------------------------------------------------------------------------
DEFAULT_RATIO = 0.25
# Submeshes below this face count (logos, screw heads, the screen quad) are kept as they are:
# decimating them saves almost nothing and is where quadric decimation visibly breaks shapes.
MIN_FACES_TO_DECIMATE = 300
# Lower than fast-simplification's default of 7: with 7 the quadric placement threw 2-3 cm spikes
# on the torso and elbows (with borders kept); 3 keeps every vertex within about 7 mm of the
# original surface for under a second of extra build time.
DECIMATION_AGGRESSION = 3.0
# Keep open edges where they are. The DAE files split each link by material, so every colour
# seam is an open edge; moving them opens cracks between red and grey, and the pedestal column
# (an open tube) collapsed to a few slivers without this. Cost: border-heavy submeshes keep more
# than `ratio` of their faces (the whole robot ends near 27 % at ratio 0.25).
DECIMATION_PRESERVE_BORDER = True
# Plain dielectric surfaces: glTF's default metallic=1 renders almost black without an
# environment map, and the DAE files describe painted plastic, not metal.
METALLIC_FACTOR = 0.0
# Used when a DAE material gives no roughness; trimesh derives one from the Phong shininess.
DEFAULT_ROUGHNESS = 0.5
# Colour of the URDF primitives (display, hand camera and range finder, sonar ring).
PRIMITIVE_RGBA = (40, 40, 40, 255)
# Colour of a DAE submesh without any material when the URDF gives none either.
FALLBACK_RGBA = (128, 128, 128, 255)
# Without normals in the GLB three.js shades flat, and the decimated arm looked visibly faceted;
# smooth normals everywhere blurred the machined edges. Smooth within CREASE_ANGLE_DEG, sharp
# beyond, looks like the full meshes for about 1.9x the bytes of flat shading (normals, plus
# vertices split at creases). SMOOTH_NORMALS = False gives the smaller, faceted variant.
SMOOTH_NORMALS = True
CREASE_ANGLE_DEG = 45.0
CYLINDER_SECTIONS = 24
SPHERE_SUBDIVISIONS = 2
# The URDF declares the head's collision spheres as visuals too; the real robot shows nothing.
SKIPPED_NAME_PREFIX = "collision_"

# --- where things live ------------------------------------------------------------------------
CACHE_DIR_ENV = "STUDY_CACHE_DIR"
DEFAULT_CACHE_DIR = Path("data") / "cache"
# Bump when the pipeline changes in a way the constants above do not capture.
CACHE_FORMAT_VERSION = 1
CACHE_FILE_MODE = 0o644
_CACHE_LIBRARIES = ("trimesh", "fast-simplification", "pycollada", "numpy")
_BUILD_LOCK = threading.Lock()


@dataclass(frozen=True, eq=False)
class VisualMesh:
    """One visual geometry: GLB bytes placed in the frame of `joint` (None = robot base)."""

    name: str
    joint: str | None
    wxyz: np.ndarray  # (4,) unit quaternion, w first
    xyz: np.ndarray  # (3,) metres
    glb: bytes


@dataclass(frozen=True)
class MeshSummary:
    """Totals over all visuals; the two arms share blobs, counted once in `unique_glb_bytes`."""

    meshes: int
    vertices: int
    faces: int
    glb_bytes: int
    unique_glb_bytes: int


# --- public API ---------------------------------------------------------------------------------
def robot_visuals(
    *, ratio: float = DEFAULT_RATIO, cache_dir: str | os.PathLike[str] | None = None
) -> tuple[VisualMesh, ...]:
    """Baxter's visual meshes decimated to `ratio` of their faces (1.0 = untouched).

    Built once per (sources, ratio, library versions) and cached in `cache_dir` (default: the
    STUDY_CACHE_DIR environment variable, else ./data/cache), then kept in memory per process.
    """
    if isinstance(ratio, bool) or not isinstance(ratio, numbers.Real):
        raise ValueError(f"ratio must be a number in (0, 1], got {ratio!r}")
    if not (0.0 < ratio <= 1.0):  # also rejects NaN
        raise ValueError(f"ratio must be in (0, 1] (fraction of faces kept), got {ratio!r}")
    # One build even when several viewer threads ask at once on the first connections.
    with _BUILD_LOCK:
        return _cached_visuals(float(ratio), str(_resolve_cache_dir(cache_dir)))


def total_glb_bytes(visuals: Iterable[VisualMesh]) -> int:
    """Bytes a viewer receives for the robot (each mesh node is sent, shared blobs included)."""
    return sum(len(v.glb) for v in visuals)


def summary(visuals: Iterable[VisualMesh]) -> MeshSummary:
    """Vertex and face counts read from the GLB headers (no mesh decoding)."""
    visuals = tuple(visuals)
    vertices = faces = 0
    for visual in visuals:
        n_vertices, n_faces = _glb_counts(visual.glb)
        vertices += n_vertices
        faces += n_faces
    unique = {id(v.glb): len(v.glb) for v in visuals}
    return MeshSummary(
        len(visuals), vertices, faces, total_glb_bytes(visuals), sum(unique.values())
    )


# --- caching ------------------------------------------------------------------------------------
def _resolve_cache_dir(cache_dir: str | os.PathLike[str] | None) -> Path:
    if cache_dir is None:
        cache_dir = os.environ.get(CACHE_DIR_ENV) or DEFAULT_CACHE_DIR
    return Path(cache_dir).expanduser().resolve()


@functools.lru_cache(maxsize=8)
def _cached_visuals(ratio: float, cache_dir: str) -> tuple[VisualMesh, ...]:
    urdf = _urdf_path()
    key = _cache_key(ratio, _source_digest(urdf))
    path = Path(cache_dir) / f"baxter_visuals_r{ratio:g}_{key[:16]}.npz"
    visuals = _read_cache(path, key)
    if visuals is None:
        visuals = _build_visuals(urdf, ratio)
        _write_cache(path, key, visuals)
    return visuals


def _urdf_path() -> Path:
    return find_baxter_urdf()


def _share_dir(urdf: Path) -> Path:
    # <share>/example-robot-data/robots/baxter_description/urdf/baxter.urdf: URDF mesh names are
    # package://example-robot-data/..., so <share> is the package directory pinocchio needs.
    return urdf.parents[len(PurePosixPath(URDF_SUFFIX).parts)]


@functools.cache
def _source_digest(urdf: Path) -> str:
    """Hash of the URDF and every file of the robot description's meshes folder.

    Hashing the whole folder avoids parsing the URDF (pinocchio loads every mesh when it lists
    the geometries, about 2 s) on a warm start.
    """
    digest = hashlib.sha256()
    robot_dir = urdf.parent.parent
    files = [urdf, *sorted(p for p in (robot_dir / "meshes").rglob("*") if p.is_file())]
    for file in files:
        digest.update(file.relative_to(robot_dir).as_posix().encode() + b"\0")
        digest.update(hashlib.sha256(file.read_bytes()).digest())
    return digest.hexdigest()


def _cache_key(ratio: float, source_digest: str) -> str:
    fields = {
        "format": CACHE_FORMAT_VERSION,
        "sources": source_digest,
        "ratio": ratio,
        "libraries": {name: importlib.metadata.version(name) for name in _CACHE_LIBRARIES},
        "tuning": [
            MIN_FACES_TO_DECIMATE,
            DECIMATION_AGGRESSION,
            DECIMATION_PRESERVE_BORDER,
            METALLIC_FACTOR,
            DEFAULT_ROUGHNESS,
            SMOOTH_NORMALS,
            CREASE_ANGLE_DEG,
            PRIMITIVE_RGBA,
            FALLBACK_RGBA,
            CYLINDER_SECTIONS,
            SPHERE_SUBDIVISIONS,
            SKIPPED_NAME_PREFIX,
        ],
    }
    return hashlib.sha256(json.dumps(fields, sort_keys=True).encode()).hexdigest()


def _read_cache(path: Path, key: str) -> tuple[VisualMesh, ...] | None:
    """The cached visuals, or None when missing or unreadable (then they are rebuilt)."""
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(data["meta"].tobytes())
            if meta["key"] != key:  # file names carry a key prefix only
                return None
            blobs = [data[f"blob{i}"].tobytes() for i in range(meta["blobs"])]
        return tuple(
            VisualMesh(
                name=m["name"],
                joint=m["joint"],
                wxyz=_frozen(m["wxyz"]),
                xyz=_frozen(m["xyz"]),
                glb=blobs[m["blob"]],
            )
            for m in meta["visuals"]
        )
    except (OSError, ValueError, KeyError, IndexError, TypeError) as exc:
        log.warning("ignoring unreadable mesh cache %s: %s", path, exc)
        return None


def _write_cache(path: Path, key: str, visuals: tuple[VisualMesh, ...]) -> None:
    """Atomic write (temp file + os.replace): readers never see a half-written file."""
    blob_index: dict[int, int] = {}  # id(bytes) -> index; left and right arm share blobs
    blobs: list[bytes] = []
    entries = []
    for visual in visuals:
        if id(visual.glb) not in blob_index:
            blob_index[id(visual.glb)] = len(blobs)
            blobs.append(visual.glb)
        entries.append(
            {
                "name": visual.name,
                "joint": visual.joint,
                "wxyz": visual.wxyz.tolist(),
                "xyz": visual.xyz.tolist(),
                "blob": blob_index[id(visual.glb)],
            }
        )
    meta = json.dumps({"key": key, "blobs": len(blobs), "visuals": entries}).encode()
    arrays = {"meta": np.frombuffer(meta, np.uint8)}
    arrays |= {f"blob{i}": np.frombuffer(blob, np.uint8) for i, blob in enumerate(blobs)}
    tmp_name = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(
            dir=path.parent, prefix=path.name, suffix=".tmp", delete=False
        ) as tmp:
            tmp_name = tmp.name
            np.savez(tmp, **arrays)  # type: ignore[arg-type]  # uncompressed: GLB blobs barely compress, loading is instant
            tmp.flush()
            os.fchmod(tmp.fileno(), CACHE_FILE_MODE)  # mkstemp makes 0600 files
            os.fsync(tmp.fileno())
        os.replace(tmp_name, path)
        tmp_name = None
    except OSError as exc:  # a read-only disk costs the next start a rebuild, nothing more
        log.warning("could not write mesh cache %s: %s", path, exc)
    finally:
        if tmp_name is not None:
            Path(tmp_name).unlink(missing_ok=True)


# --- building -----------------------------------------------------------------------------------
def _build_visuals(urdf: Path, ratio: float) -> tuple[VisualMesh, ...]:
    model = pin.buildModelFromUrdf(str(urdf))
    geometry = pin.buildGeomFromUrdf(
        model, str(urdf), pin.GeometryType.VISUAL, package_dirs=[str(_share_dir(urdf))]
    )
    blobs: dict[tuple, bytes] = {}  # the two arms reuse the same DAE files: decimate once
    visuals = []
    for obj in geometry.geometryObjects:
        if obj.name.startswith(SKIPPED_NAME_PREFIX):
            continue
        fallback = _urdf_rgba(obj)
        blob_key = (
            obj.meshPath,
            tuple(np.asarray(obj.meshScale).tolist()),
            fallback,
            _primitive_key(obj.geometry),
        )
        if blob_key not in blobs:
            blobs[blob_key] = _geometry_glb(obj, ratio, fallback)
        placement = obj.placement
        xyzw = pin.Quaternion(placement.rotation).normalized().coeffs()
        visuals.append(
            VisualMesh(
                name=obj.name,
                joint=None if obj.parentJoint == 0 else str(model.names[obj.parentJoint]),
                wxyz=_frozen([xyzw[3], xyzw[0], xyzw[1], xyzw[2]]),
                xyz=_frozen(placement.translation),
                glb=blobs[blob_key],
            )
        )
    return tuple(visuals)


def _frozen(values: Iterable[float]) -> np.ndarray:
    # Cached visuals are shared by every caller: make accidental in-place edits fail loudly.
    array = np.array(values, dtype=np.float64)
    array.flags.writeable = False
    return array


def _urdf_rgba(obj: pin.GeometryObject) -> tuple[int, int, int, int]:
    """The URDF <material> colour, used only for DAE submeshes that have no material."""
    if not obj.overrideMaterial:
        return FALLBACK_RGBA
    r, g, b, a = (int(c) for c in np.clip(np.round(np.asarray(obj.meshColor) * 255), 0, 255))
    return (r, g, b, a)


def _primitive_key(geometry: object) -> tuple:
    return tuple(
        tuple(np.round(np.atleast_1d(getattr(geometry, attr)), 9).tolist())
        for attr in ("halfSide", "radius", "halfLength")
        if hasattr(geometry, attr)
    )


def _geometry_glb(obj: pin.GeometryObject, ratio: float, fallback: tuple[int, ...]) -> bytes:
    shape = obj.geometry
    if isinstance(shape, pin.coal.Box):
        meshes = [trimesh.creation.box(extents=2.0 * np.asarray(shape.halfSide))]
    elif isinstance(shape, pin.coal.Cylinder):
        meshes = [
            trimesh.creation.cylinder(
                radius=shape.radius, height=2.0 * shape.halfLength, sections=CYLINDER_SECTIONS
            )
        ]
    elif isinstance(shape, pin.coal.Sphere):
        meshes = [trimesh.creation.icosphere(subdivisions=SPHERE_SUBDIVISIONS, radius=shape.radius)]
    else:
        return _export(_dae_meshes(Path(obj.meshPath), np.asarray(obj.meshScale), ratio, fallback))
    return _export(
        [_shaded_mesh(m.vertices, m.faces, PRIMITIVE_RGBA, DEFAULT_ROUGHNESS) for m in meshes]
    )


def _dae_meshes(
    path: Path, scale: np.ndarray, ratio: float, fallback: tuple[int, ...]
) -> list[trimesh.Trimesh]:
    """One coloured, merged and decimated mesh per DAE submesh, in the mesh file's frame."""
    scene = trimesh.load_scene(path)
    meshes = []
    for node in scene.graph.nodes_geometry:
        transform, geometry_name = scene.graph[node]
        source = scene.geometry[geometry_name]
        if not isinstance(source, trimesh.Trimesh) or len(source.faces) == 0:
            continue
        rgba, roughness = _source_colour(source, fallback)
        vertices = trimesh.transform_points(source.vertices, transform) * scale
        faces = np.asarray(source.faces)
        if np.linalg.det(transform[:3, :3]) * np.prod(scale) < 0:  # mirrored: keep faces outward
            faces = faces[:, ::-1]
        mesh = trimesh.Trimesh(vertices, faces, process=False)
        # The DAE stores three vertices per face; decimation needs the shared topology.
        mesh.merge_vertices()
        mesh.update_faces(mesh.nondegenerate_faces())
        mesh.remove_unreferenced_vertices()
        if ratio < 1.0 and len(mesh.faces) >= MIN_FACES_TO_DECIMATE:
            target = max(1, round(ratio * len(mesh.faces)))
            vertices, faces = _decimate(mesh.vertices, mesh.faces, target)
            mesh = trimesh.Trimesh(vertices, faces, process=False)
            mesh.update_faces(mesh.nondegenerate_faces())
            mesh.remove_unreferenced_vertices()
        meshes.append(_shaded_mesh(mesh.vertices, mesh.faces, rgba, roughness))
    if not meshes:
        raise ValueError(f"{path} contains no triangles")
    return meshes


def _decimate(
    vertices: np.ndarray, faces: np.ndarray, target_faces: int
) -> tuple[np.ndarray, np.ndarray]:
    """Quadric edge-collapse decimation down to about `target_faces` faces."""
    return fast_simplification.simplify(
        np.asarray(vertices, np.float64),
        np.asarray(faces, np.int32),
        target_count=target_faces,
        agg=DECIMATION_AGGRESSION,
        preserve_border=DECIMATION_PRESERVE_BORDER,
    )


def _source_colour(
    mesh: trimesh.Trimesh, fallback: tuple[int, ...]
) -> tuple[tuple[int, ...], float]:
    """Base colour (RGBA 0-255) and roughness of a loaded DAE submesh; textures are ignored."""
    visual = mesh.visual
    material = getattr(visual, "material", None)
    if isinstance(material, trimesh.visual.material.PBRMaterial):
        if material.baseColorFactor is not None:
            roughness = material.roughnessFactor
            return _rgba(material.baseColorFactor), float(
                DEFAULT_ROUGHNESS if roughness is None else roughness
            )
    elif isinstance(material, trimesh.visual.material.SimpleMaterial):
        return _rgba(material.diffuse), DEFAULT_ROUGHNESS
    elif isinstance(visual, trimesh.visual.ColorVisuals) and visual.defined:
        return _rgba(visual.main_color), DEFAULT_ROUGHNESS
    return fallback, DEFAULT_ROUGHNESS


def _rgba(colour: Iterable[float]) -> tuple[int, int, int, int]:
    r, g, b, a = (int(c) for c in trimesh.visual.color.to_rgba(np.asarray(colour)))
    return (r, g, b, a)


def _material_visual(rgba: tuple[int, ...], roughness: float) -> trimesh.visual.TextureVisuals:
    material = trimesh.visual.material.PBRMaterial(
        baseColorFactor=np.asarray(rgba, np.uint8),
        metallicFactor=METALLIC_FACTOR,
        roughnessFactor=roughness,
    )
    return trimesh.visual.TextureVisuals(material=material)


def _shaded_mesh(
    vertices: np.ndarray, faces: np.ndarray, rgba: tuple[int, ...], roughness: float
) -> trimesh.Trimesh:
    if SMOOTH_NORMALS:
        vertices, faces, normals = _crease_normals(vertices, faces, CREASE_ANGLE_DEG)
        mesh = trimesh.Trimesh(vertices, faces, vertex_normals=normals, process=False)
    else:
        mesh = trimesh.Trimesh(vertices, faces, process=False)
    mesh.visual = _material_visual(rgba, roughness)
    return mesh


def _crease_normals(
    vertices: np.ndarray, faces: np.ndarray, crease_deg: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Smooth vertex normals that stay sharp across edges bent more than `crease_deg`.

    Each face corner averages (area-weighted) the normals of the faces around its vertex that
    lie within `crease_deg` of its own face; vertices are then split once per distinct corner
    normal. Returns (vertices, faces, unit normals) of the split mesh.
    """
    vertices = np.asarray(vertices, np.float64)
    faces = np.asarray(faces, np.int64)
    triangles = vertices[faces]
    cross = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    length = np.linalg.norm(cross, axis=1)
    unit = cross / np.where(length > 0.0, length, 1.0)[:, None]  # |cross| = 2 * area

    # Every ordered pair of corners sharing a vertex: group corners by vertex, then expand
    # each group of size k into its k * k pairs.
    corner_vertex = faces.ravel()
    corner_face = np.repeat(np.arange(len(faces)), 3)
    order = np.argsort(corner_vertex, kind="stable")
    sorted_vertex = corner_vertex[order]
    starts = np.flatnonzero(np.r_[True, sorted_vertex[1:] != sorted_vertex[:-1]])
    sizes = np.diff(np.r_[starts, len(sorted_vertex)])
    group = np.repeat(np.arange(len(starts)), sizes)
    pairs = sizes[group]
    first = np.repeat(np.arange(len(sorted_vertex)), pairs)
    rank = np.arange(len(first)) - np.repeat(np.cumsum(pairs) - pairs, pairs)
    second = starts[group[first]] + rank
    corner, other = order[first], order[second]

    face, other_face = corner_face[corner], corner_face[other]
    smooth = np.einsum("ij,ij->i", unit[face], unit[other_face]) >= math.cos(
        math.radians(crease_deg)
    )
    normals = np.zeros((len(corner_vertex), 3))
    np.add.at(normals, corner[smooth], cross[other_face[smooth]])
    norm = np.linalg.norm(normals, axis=1)
    normals = np.where(
        norm[:, None] > 0.0, normals / np.where(norm > 0.0, norm, 1.0)[:, None], unit[corner_face]
    )

    # Corners of one vertex with equal normals share one output vertex.
    key = np.column_stack([corner_vertex, np.round(normals * 1e4).astype(np.int64)])
    _, first_corner, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    return (
        vertices[corner_vertex[first_corner]],
        inverse.reshape(faces.shape),
        normals[first_corner],
    )


def _export(meshes: list[trimesh.Trimesh]) -> bytes:
    return trimesh.Scene(meshes).export(file_type="glb", include_normals=SMOOTH_NORMALS)


def _glb_counts(glb: bytes) -> tuple[int, int]:
    """(vertices, faces) from a GLB's JSON chunk: POSITION accessor counts and indices / 3."""
    magic, _version, _length = struct.unpack_from("<4sII", glb, 0)
    chunk_length, chunk_type = struct.unpack_from("<I4s", glb, 12)
    if magic != b"glTF" or chunk_type != b"JSON":
        raise ValueError("not a GLB blob")
    gltf = json.loads(glb[20 : 20 + chunk_length])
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


__all__ = [
    "DEFAULT_RATIO",
    "MeshSummary",
    "VisualMesh",
    "robot_visuals",
    "summary",
    "total_glb_bytes",
]
