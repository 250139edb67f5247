"""Baxter's visual meshes as small, coloured GLB blobs for the 3D viewer.

Every visual geometry of the Baxter URDF (example-robot-data) becomes one `VisualMesh`: the joint
it hangs on, its placement in that joint's frame, and GLB bytes ready for `scene.add_glb`;
`merge_rigid` joins the visuals that move together into one mesh per moving joint.

The shipped meshes are about 541k vertices / 413k faces (a 4.9 MB GLB, 3.5-4.9 s to the first
frame in the prototype). What a viewer gets is smaller in two ways (bench/meshes.py compares):

- Fewer faces (`ratio`, 25 % by default), and fewer still where the study cameras see least
  (PART_DETAIL): they stand across the table looking at the right arm, which moves and passes
  close to them; the head is behind it, the pedestal mostly behind the table. Open edges are
  kept (see DECIMATION_PRESERVE_BORDER), so border-heavy parts keep more than their share:
  about 108k faces in all.
- Quantized GLBs (planners/glb.py): 16-bit positions on a 0.1 mm grid, 8-bit normals and
  16-bit indices, 12 bytes a vertex and 6 a face instead of 24 and 12; vertices are split at
  creases (CREASE_ANGLE_DEG), so the normals viser's loader recomputes keep edges sharp.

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
import tempfile
import threading
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

import fast_simplification
import numpy as np
import pinocchio as pin
import scipy.sparse
import scipy.sparse.csgraph
import trimesh

from planners import glb
from planners.baxter import URDF_SUFFIX, find_baxter_urdf

log = logging.getLogger(__name__)

# --- tuning ---------------------------------------------------------------------------------
DEFAULT_RATIO = 0.25
# Fraction of `ratio` each part of the robot keeps, by visual name prefix (first match; parts
# not listed keep `ratio`). The study cameras stand across the table looking at the right arm,
# which moves and passes close to them; the head is above and behind it, the pedestal mostly
# hidden by the table. Not listed: the torso, whose open edges already stop it at 10k faces at
# 25 % (asking for fewer only moved its facets about); and the left arm, which keeps the right
# arm's detail because its links are the same mesh files, so the viewer's asset holds their
# data once (a coarser left arm saved 5k of its 47k faces and cost 0.3 MB of data of its own).
PART_DETAIL: tuple[tuple[str, float], ...] = (
    ("head", 0.4),
    ("screen", 0.4),
    ("pedestal", 0.2),
)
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
# viser's GLB loader recomputes smooth vertex normals for every mesh, averaging over the faces
# that share a vertex: vertices shared everywhere blurred the machined edges, one vertex per face
# corner looked faceted. Vertices are split along edges where faces meet at more than
# CREASE_ANGLE_DEG, so the recomputed normals are smooth within a surface and sharp across its
# edges.
CREASE_ANGLE_DEG = 45.0
CYLINDER_SECTIONS = 24
SPHERE_SUBDIVISIONS = 2
# The URDF declares the head's collision spheres as visuals too; the real robot shows nothing.
SKIPPED_NAME_PREFIX = "collision_"

# --- where things live ------------------------------------------------------------------------
CACHE_DIR_ENV = "STUDY_CACHE_DIR"
DEFAULT_CACHE_DIR = Path("data") / "cache"
# Bump when the pipeline changes in a way the constants above do not capture.
CACHE_FORMAT_VERSION = 4
CACHE_FILE_MODE = 0o644
_CACHE_LIBRARIES = ("trimesh", "fast-simplification", "pycollada", "numpy", "scipy")
_BUILD_LOCK = threading.Lock()


@dataclass(frozen=True, eq=False)
class VisualMesh:
    """One visual geometry: GLB bytes placed in the frame of `joint` (None = robot base).

    `parts` names the visuals a merged mesh holds (`merge_rigid`); empty for a single visual.
    """

    name: str
    joint: str | None
    wxyz: np.ndarray  # (4,) unit quaternion, w first
    xyz: np.ndarray  # (3,) metres
    glb: bytes
    parts: tuple[str, ...] = ()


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
    *,
    ratio: float = DEFAULT_RATIO,
    detail: Iterable[tuple[str, float]] = PART_DETAIL,
    cache_dir: str | os.PathLike[str] | None = None,
) -> tuple[VisualMesh, ...]:
    """Baxter's visual meshes decimated to `ratio` of their faces, less where `detail` says.

    A visual whose name starts with a prefix of `detail` keeps `ratio * fraction` of its faces
    (the first matching prefix; `ratio` when none matches). `ratio=1.0, detail=()` gives the
    untouched meshes. Built once per (sources, ratio, detail, library versions) and cached in
    `cache_dir` (default: the STUDY_CACHE_DIR environment variable, else ./data/cache), then
    kept in memory per process.
    """
    _check_fraction("ratio", ratio)
    detail = tuple(detail)
    for entry in detail:
        if not (isinstance(entry, tuple) and len(entry) == 2 and isinstance(entry[0], str)):
            raise ValueError(f"detail entries must be (name prefix, fraction), got {entry!r}")
        _check_fraction(f"detail fraction of {entry[0]!r}", entry[1])
    detail = tuple((prefix, float(fraction)) for prefix, fraction in detail)
    # One build even when several viewer threads ask at once on the first connections.
    with _BUILD_LOCK:
        return _cached_visuals(float(ratio), detail, str(_resolve_cache_dir(cache_dir)))


def merge_rigid(
    visuals: Iterable[VisualMesh],
    *,
    joint_names: Sequence[str],
    joint_parents: Sequence[int],
    rest_wxyz: np.ndarray,
    rest_xyz: np.ndarray,
    moving: Iterable[str],
) -> tuple[VisualMesh, ...]:
    """One mesh per moving joint, and one for the robot base, of the visuals that move with it.

    A visual belongs to the nearest moving joint up its chain (the base when there is none) and
    is placed there by the rest pose of the joints in between, which never move. Equal
    materials merge, so a viewer loads and draws a handful of meshes instead of one per link.
    `joint_parents[j]` is the index of joint j's parent joint (-1: the base); `rest_wxyz`
    (J, 4) and `rest_xyz` (J, 3) place every joint in its parent's frame. The merged meshes are
    named `<joint>_links` (`base_links`), in the order of the joints.
    """
    visuals = tuple(visuals)
    names = list(joint_names)
    moving = set(moving)
    rest_wxyz, rest_xyz = np.asarray(rest_wxyz, np.float64), np.asarray(rest_xyz, np.float64)
    if len(joint_parents) != len(names) or rest_wxyz.shape != (len(names), 4):
        raise ValueError("joint_parents and rest_wxyz need one entry per joint")
    if rest_xyz.shape != (len(names), 3):
        raise ValueError(f"rest_xyz must have shape ({len(names)}, 3), got {rest_xyz.shape}")
    if unknown := sorted(moving - set(names)):
        raise ValueError(f"moving joints that are not joints: {unknown}")
    index = {name: i for i, name in enumerate(names)}
    groups: dict[str | None, list[tuple[VisualMesh, np.ndarray]]] = {}
    for visual in visuals:
        if visual.joint is not None and visual.joint not in index:
            raise ValueError(f"visual {visual.name!r} hangs on unknown joint {visual.joint!r}")
        transform = _matrix(visual.wxyz, visual.xyz)
        at = index[visual.joint] if visual.joint is not None else -1
        while at >= 0 and names[at] not in moving:
            transform = _matrix(rest_wxyz[at], rest_xyz[at]) @ transform
            at = joint_parents[at]
        groups.setdefault(names[at] if at >= 0 else None, []).append((visual, transform))
    order: list[str | None] = [None, *names]
    merged = []
    for group in (j for j in order if j in groups):
        members = groups[group]
        merged.append(
            VisualMesh(
                name=f"{group or 'base'}_links",
                joint=group,
                wxyz=_frozen([1.0, 0.0, 0.0, 0.0]),
                xyz=_frozen([0.0, 0.0, 0.0]),
                glb=glb.merged_glb([(v.glb, t) for v, t in members]),
                parts=tuple(v.name for v, _ in members),
            )
        )
    return tuple(merged)


def _matrix(wxyz: np.ndarray, xyz: np.ndarray) -> np.ndarray:
    """4x4 transform of a rotation (unit quaternion, w first) and a translation."""
    w, x, y, z = (float(c) for c in wxyz)
    transform = np.eye(4)
    transform[:3, :3] = pin.Quaternion(w, x, y, z).normalized().toRotationMatrix()
    transform[:3, 3] = np.asarray(xyz, np.float64)
    return transform


def part_ratio(name: str, ratio: float, detail: Iterable[tuple[str, float]]) -> float:
    """Fraction of faces the visual `name` keeps: `ratio` times its part's detail fraction."""
    for prefix, fraction in detail:
        if name.startswith(prefix):
            return ratio * fraction
    return ratio


def total_glb_bytes(visuals: Iterable[VisualMesh]) -> int:
    """Bytes a viewer receives for the robot (each mesh node is sent, shared blobs included)."""
    return sum(len(v.glb) for v in visuals)


def summary(visuals: Iterable[VisualMesh]) -> MeshSummary:
    """Vertex and face counts read from the GLB headers (no mesh decoding)."""
    visuals = tuple(visuals)
    vertices = faces = 0
    for visual in visuals:
        n_vertices, n_faces = glb.counts(visual.glb)
        vertices += n_vertices
        faces += n_faces
    unique = {id(v.glb): len(v.glb) for v in visuals}
    return MeshSummary(
        len(visuals), vertices, faces, total_glb_bytes(visuals), sum(unique.values())
    )


def _check_fraction(what: str, value: object) -> None:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{what} must be a number in (0, 1], got {value!r}")
    if not (0.0 < float(value) <= 1.0):  # also rejects NaN
        raise ValueError(f"{what} must be in (0, 1] (fraction of faces kept), got {value!r}")


# --- caching ------------------------------------------------------------------------------------
def _resolve_cache_dir(cache_dir: str | os.PathLike[str] | None) -> Path:
    if cache_dir is None:
        cache_dir = os.environ.get(CACHE_DIR_ENV) or DEFAULT_CACHE_DIR
    return Path(cache_dir).expanduser().resolve()


@functools.lru_cache(maxsize=8)
def _cached_visuals(
    ratio: float, detail: tuple[tuple[str, float], ...], cache_dir: str
) -> tuple[VisualMesh, ...]:
    urdf = _urdf_path()
    key = _cache_key(ratio, detail, _source_digest(urdf))
    path = Path(cache_dir) / f"baxter_visuals_r{ratio:g}_{key[:16]}.npz"
    visuals = _read_cache(path, key)
    if visuals is None:
        visuals = _build_visuals(urdf, ratio, detail)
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


def _cache_key(ratio: float, detail: tuple[tuple[str, float], ...], source_digest: str) -> str:
    fields = {
        "format": CACHE_FORMAT_VERSION,
        "sources": source_digest,
        "ratio": ratio,
        "detail": [list(entry) for entry in detail],
        "libraries": {name: importlib.metadata.version(name) for name in _CACHE_LIBRARIES},
        "tuning": [
            MIN_FACES_TO_DECIMATE,
            DECIMATION_AGGRESSION,
            DECIMATION_PRESERVE_BORDER,
            METALLIC_FACTOR,
            DEFAULT_ROUGHNESS,
            CREASE_ANGLE_DEG,
            glb.POSITION_STEP_M,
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
def _build_visuals(
    urdf: Path, ratio: float, detail: tuple[tuple[str, float], ...]
) -> tuple[VisualMesh, ...]:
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
        kept = part_ratio(obj.name, ratio, detail)
        blob_key = (
            kept,
            obj.meshPath,
            tuple(np.asarray(obj.meshScale).tolist()),
            fallback,
            _primitive_key(obj.geometry),
        )
        if blob_key not in blobs:
            blobs[blob_key] = _geometry_glb(obj, kept, fallback)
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


def _geometry_glb(
    obj: pin.GeometryObject, ratio: float, fallback: tuple[int, int, int, int]
) -> bytes:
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
        return glb.quantized_glb(
            _dae_meshes(Path(obj.meshPath), np.asarray(obj.meshScale), ratio, fallback)
        )
    return glb.quantized_glb(
        [_shaded_mesh(m.vertices, m.faces, PRIMITIVE_RGBA, DEFAULT_ROUGHNESS) for m in meshes]
    )


def _dae_meshes(
    path: Path, scale: np.ndarray, ratio: float, fallback: tuple[int, int, int, int]
) -> list[glb.Primitive]:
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
    mesh: trimesh.Trimesh, fallback: tuple[int, int, int, int]
) -> tuple[tuple[int, int, int, int], float]:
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


def _shaded_mesh(
    vertices: np.ndarray, faces: np.ndarray, rgba: tuple[int, int, int, int], roughness: float
) -> glb.Primitive:
    """A primitive whose vertices are split at creases (the viewer recomputes the normals)."""
    vertices, faces = _split_at_creases(vertices, faces, CREASE_ANGLE_DEG)
    return glb.Primitive(vertices, faces, rgba, roughness, METALLIC_FACTOR)


def _split_at_creases(
    vertices: np.ndarray, faces: np.ndarray, crease_deg: float
) -> tuple[np.ndarray, np.ndarray]:
    """The mesh with its vertices split along edges bent more than `crease_deg`.

    A vertex is kept once per fan of the faces around it that reach one another across edges
    bent less than `crease_deg`. A viewer that averages the normals of the faces sharing a
    vertex (three.js's computeVertexNormals, which viser runs on every GLB mesh) then shades
    smoothly within a surface and sharply across its edges. Returns (vertices, faces) of the
    split mesh. Shapes: (N, 3), (M, 3) -> (N', 3), (M, 3).
    """
    vertices = np.asarray(vertices, np.float64)
    faces = np.asarray(faces, np.int64)
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    smooth = mesh.face_adjacency_angles < math.radians(crease_deg)  # NaN (no area): a crease
    pairs, edges = mesh.face_adjacency[smooth], mesh.face_adjacency_edges[smooth]

    def corner(face: np.ndarray, vertex: np.ndarray) -> np.ndarray:
        """Index (3 * face + slot) of the corner of `face` at `vertex`."""
        return 3 * face + np.argmax(faces[face] == vertex[:, None], axis=1)

    # Across a smooth edge, the two faces' corners at each end of the edge are one vertex.
    first = np.concatenate([corner(pairs[:, 0], edges[:, 0]), corner(pairs[:, 0], edges[:, 1])])
    second = np.concatenate([corner(pairs[:, 1], edges[:, 0]), corner(pairs[:, 1], edges[:, 1])])
    corners = 3 * len(faces)
    links = scipy.sparse.coo_matrix(
        (np.ones(len(first), np.int8), (first, second)), shape=(corners, corners)
    )
    _, label = scipy.sparse.csgraph.connected_components(links, directed=False)
    _, first_corner = np.unique(label, return_index=True)
    return vertices[faces.ravel()[first_corner]], label.reshape(faces.shape)


__all__ = [
    "DEFAULT_RATIO",
    "PART_DETAIL",
    "MeshSummary",
    "VisualMesh",
    "merge_rigid",
    "part_ratio",
    "robot_visuals",
    "summary",
    "total_glb_bytes",
]
