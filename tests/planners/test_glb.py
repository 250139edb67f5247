"""planners.glb: quantized GLBs, merging them, and moving their data into one shared buffer."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from planners import glb

RED = (200, 20, 20, 255)
GREY = (90, 90, 90, 255)


def _box(size: float = 0.1, offset=(0.0, 0.0, 0.0), rgba=RED) -> glb.Primitive:
    box = trimesh.creation.box(extents=(size, size, size))
    return glb.Primitive(box.vertices + np.asarray(offset), box.faces, rgba, 0.5)


def _reload(data: bytes) -> trimesh.Scene:
    return trimesh.load(
        trimesh.util.wrap_as_stream(data), file_type="glb", force="scene", process=False
    )


def test_a_quantized_glb_reloads_within_half_a_step():
    box = _box(offset=(0.3, -0.2, 0.9))
    data = glb.quantized_glb([box])
    (primitive,) = glb.read_primitives(data)
    np.testing.assert_allclose(primitive.vertices, box.vertices, atol=glb.POSITION_STEP_M / 2)
    np.testing.assert_array_equal(primitive.faces, box.faces)
    assert primitive.rgba == RED and primitive.roughness == 0.5
    assert glb.counts(data) == (8, 12)
    # Another reader (trimesh) places it where it was: the node's scale and translation apply.
    np.testing.assert_allclose(_reload(data).bounds, [[0.25, -0.25, 0.85], [0.35, -0.15, 0.95]])


def test_positions_16_bit_normals_8_bit_indices_16_bit():
    data = glb.quantized_glb([_box()])
    gltf, binary = glb.read_glb(data)
    (primitive,) = gltf["meshes"][0]["primitives"]
    accessors = gltf["accessors"]
    assert accessors[primitive["attributes"]["POSITION"]]["componentType"] == glb.SHORT
    assert accessors[primitive["attributes"]["NORMAL"]]["componentType"] == glb.BYTE
    assert accessors[primitive["attributes"]["NORMAL"]]["normalized"] is True
    assert accessors[primitive["indices"]]["componentType"] == glb.UNSIGNED_SHORT
    assert binary is not None and len(binary) == 8 * 12 + 12 * 3 * 2  # 12 B a vertex, 6 a face


def test_normals_are_the_area_weighted_average_of_the_faces_at_each_vertex():
    # A vertex shared by a large face in the xy plane and a small one in the xz plane.
    vertices = np.array([[0, 0, 0], [2, 0, 0], [0, 2, 0], [0, 0, 0.1]], float)
    faces = np.array([[0, 1, 2], [0, 3, 1]])
    normals = glb.vertex_normals(vertices, faces)
    np.testing.assert_allclose(normals[2], [0, 0, 1])
    np.testing.assert_allclose(normals[3], [0, 1, 0])
    expected = np.array([0, 0.2, 4.0]) / np.linalg.norm([0, 0.2, 4.0])
    np.testing.assert_allclose(normals[0], expected)
    np.testing.assert_allclose(
        glb.vertex_normals(np.eye(3), np.zeros((0, 3), int)), np.tile([0, 0, 1], (3, 1))
    )


def test_faces_the_grid_flattens_are_dropped():
    sliver = glb.Primitive(
        np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.5, 1e-6, 0]], float),
        np.array([[0, 1, 2], [0, 1, 3]]),
        GREY,
        0.5,
    )
    (primitive,) = glb.read_primitives(glb.quantized_glb([sliver]))
    assert len(primitive.faces) == 1 and len(primitive.vertices) == 3


def test_a_wide_mesh_gets_a_coarser_grid_instead_of_overflowing():
    wide = _box(size=10.0)
    (primitive,) = glb.read_primitives(glb.quantized_glb([wide]))
    np.testing.assert_allclose(primitive.vertices, wide.vertices, atol=10.0 / 65534)


@pytest.mark.parametrize(
    "bad",
    [
        glb.Primitive(np.zeros((0, 3)), np.zeros((0, 3), int), RED, 0.5),
        glb.Primitive(np.zeros((3, 2)), np.array([[0, 1, 2]]), RED, 0.5),
        glb.Primitive(np.full((3, 3), np.nan), np.array([[0, 1, 2]]), RED, 0.5),
        glb.Primitive(np.eye(3), np.array([[0, 1, 3]]), RED, 0.5),
        glb.Primitive(np.eye(3), np.array([[0, 1, 2]]), (1, 2, 3), 0.5),  # type: ignore[arg-type]
    ],
)
def test_bad_primitives_are_refused(bad):
    with pytest.raises(ValueError):
        glb.quantized_glb([bad])


def test_merging_moves_parts_and_joins_equal_materials():
    shift = np.eye(4)
    shift[:3, 3] = (1.0, 0.0, 0.0)
    merged = glb.merged_glb(
        [
            (glb.quantized_glb([_box(rgba=RED)]), np.eye(4)),
            (glb.quantized_glb([_box(rgba=RED), _box(0.05, rgba=GREY)]), shift),
        ]
    )
    primitives = glb.read_primitives(merged)
    assert [p.rgba for p in primitives] == [RED, GREY]  # one draw per material
    red, grey = primitives
    assert len(red.vertices) == 16 and len(red.faces) == 24
    assert red.vertices[:, 0].max() == pytest.approx(1.05, abs=glb.POSITION_STEP_M)
    assert grey.vertices[:, 0].min() == pytest.approx(0.975, abs=glb.POSITION_STEP_M)


def test_external_buffer_moves_the_data_out_and_shares_equal_glbs():
    a, b = glb.quantized_glb([_box()]), glb.quantized_glb([_box(0.2, rgba=GREY)])
    stubs, shared = glb.external_buffer([a, b, a], "/assets/robot.bin")
    assert stubs[0] == stubs[2] and stubs[0] != stubs[1]
    for stub, original in zip(stubs, (a, b, a), strict=True):
        gltf, binary = glb.read_glb(stub)
        assert binary is None and len(stub) < len(original)
        assert gltf["buffers"] == [{"uri": "/assets/robot.bin", "byteLength": len(shared)}]
        # Put back together, the stub and the shared buffer give the original primitives.
        whole = glb._glb({**gltf, "buffers": [{"byteLength": len(shared)}]}, shared)
        pairs = zip(glb.read_primitives(whole), glb.read_primitives(original), strict=True)
        for got, want in pairs:
            np.testing.assert_array_equal(got.vertices, want.vertices)
            np.testing.assert_array_equal(got.faces, want.faces)
    assert len(shared) < len(a) + len(b)  # a once, not twice


def test_external_buffer_refuses_glbs_that_already_point_elsewhere():
    (stub,), _ = glb.external_buffer([glb.quantized_glb([_box()])], "/x.bin")
    with pytest.raises(ValueError, match="one buffer"):
        glb.external_buffer([stub], "/y.bin")
    with pytest.raises(ValueError, match="uri"):
        glb.external_buffer([glb.quantized_glb([_box()])], "")


def test_read_glb_refuses_what_is_not_a_glb():
    with pytest.raises(ValueError):
        glb.read_glb(b"not a glb at all, just bytes")


def test_normal_data_can_be_left_to_a_viewer_that_computes_normals():
    box = glb.quantized_glb([_box(), _box(0.05, rgba=GREY)])
    lean = glb.without_normal_data(box)
    gltf, binary = glb.read_glb(lean)
    for primitive in gltf["meshes"][0]["primitives"]:
        normal = gltf["accessors"][primitive["attributes"]["NORMAL"]]
        assert "bufferView" not in normal and normal["componentType"] == glb.FLOAT  # zeros
    assert binary is not None and len(binary) == len(glb.read_glb(box)[1]) - 2 * 8 * 4
    for got, want in zip(glb.read_primitives(lean), glb.read_primitives(box), strict=True):
        np.testing.assert_array_equal(got.vertices, want.vertices)
        np.testing.assert_array_equal(got.faces, want.faces)
