"""planners.meshes: Baxter's decimated visual meshes and their disk / memory caches.

The real decimation at the default ratio runs once per session (about 3 s); the cache tests
replace the builder with a counter so they stay instant.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
import trimesh

from planners import Q_HOME_RIGHT, glb, load_baxter, meshes
from planners.baxter import LEFT_ARM_JOINTS, RIGHT_ARM_JOINTS

ARM_LINKS = (
    "upper_shoulder",
    "lower_shoulder",
    "upper_elbow",
    "lower_elbow",
    "upper_forearm",
    "lower_forearm",
    "wrist",
    "gripper_base_link",
)
# Links whose DAE paints them Baxter red (the shoulder, wrist and forearm end are dark grey).
RED_LINKS = ("lower_shoulder", "upper_elbow", "lower_elbow", "upper_forearm", "gripper_base_link")


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory: pytest.TempPathFactory):
    return tmp_path_factory.mktemp("plan_cache")


@pytest.fixture(scope="module")
def decimation_log(cache_dir) -> list[tuple[int, int, int]]:
    """(faces in, target, faces out) of every decimated submesh of the session build."""
    return []


@pytest.fixture(scope="module")
def visuals(cache_dir, decimation_log) -> tuple[meshes.VisualMesh, ...]:
    real = meshes._decimate

    def recording(vertices, faces, target_faces):
        out_vertices, out_faces = real(vertices, faces, target_faces)
        decimation_log.append((len(faces), target_faces, len(out_faces)))
        return out_vertices, out_faces

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(meshes, "_decimate", recording)
        return meshes.robot_visuals(ratio=meshes.DEFAULT_RATIO, cache_dir=cache_dir)


@pytest.fixture(scope="module")
def model() -> pin.Model:
    return pin.buildModelFromUrdf(str(meshes._urdf_path()))


@pytest.fixture
def fresh_memory():
    """Forget the in-process cache so the next call has to go to disk (restored afterwards)."""
    meshes._cached_visuals.cache_clear()
    yield
    meshes._cached_visuals.cache_clear()


@pytest.fixture
def counting_builder(monkeypatch, visuals) -> list[float]:
    """Replace the (slow) builder by one that records its ratio and reuses the session meshes."""
    calls: list[float] = []

    def build(urdf, ratio, detail):
        calls.append(ratio)
        return visuals

    monkeypatch.setattr(meshes, "_build_visuals", build)
    return calls


def _reload(glb: bytes) -> trimesh.Scene:
    return trimesh.load(
        trimesh.util.wrap_as_stream(glb), file_type="glb", force="scene", process=False
    )


def _by_name(visuals) -> dict[str, meshes.VisualMesh]:
    return {v.name: v for v in visuals}


# --- content ------------------------------------------------------------------------------
def test_every_visual_geometry_except_collision_spheres(visuals):
    names = [v.name for v in visuals]
    assert len(names) == len(set(names))
    assert not [n for n in names if n.startswith("collision_")]
    for side in ("left", "right"):
        for link in ARM_LINKS:
            assert f"{side}_{link}_0" in names
    for part in (
        "torso_0",
        "pedestal_0",
        "head_0",
        "screen_0",
        "display_0",
        "sonar_ring_0",
        "r_gripper_l_finger_0",
        "r_gripper_r_finger_tip_0",
    ):
        assert part in names


def test_joints_exist_in_the_model(visuals, model):
    joint_names = set(model.names[1:])  # names[0] is "universe"
    for visual in visuals:
        assert visual.joint is None or visual.joint in joint_names
    by_name = _by_name(visuals)
    assert by_name["pedestal_0"].joint is None and by_name["torso_0"].joint is None
    assert by_name["right_upper_shoulder_0"].joint == "right_s0"
    assert by_name["right_wrist_0"].joint == "right_w2"
    assert by_name["head_0"].joint == "head_pan"


def test_placements_are_unit_quaternions_and_read_only(visuals):
    for visual in visuals:
        assert visual.wxyz.shape == (4,) and visual.xyz.shape == (3,)
        assert math.isclose(np.linalg.norm(visual.wxyz), 1.0, rel_tol=1e-9)
        with pytest.raises(ValueError):
            visual.xyz[0] = 1.0  # shared between callers


def test_glb_bytes_reload_with_baxter_red_on_the_arms(visuals):
    def colours(glb):
        scene = _reload(glb)
        assert len(scene.geometry) > 0
        return [np.asarray(g.visual.material.baseColorFactor) for g in scene.geometry.values()]

    for visual in visuals:
        assert visual.glb[:4] == b"glTF"
        colours(visual.glb)
    by_name = _by_name(visuals)
    for side in ("left", "right"):
        for link in RED_LINKS:
            rgba = colours(by_name[f"{side}_{link}_0"].glb)
            assert any(c[0] > 100 and c[1] < 40 and c[2] < 40 for c in rgba), (link, rgba)


def _corner_angles(mesh: trimesh.Trimesh) -> np.ndarray:
    """Angle (degrees) between each face and the normals a viewer recomputes at its corners.

    three.js (viser's GLB loader) averages the area-weighted normals of the faces sharing a
    vertex, as planners.glb.vertex_normals does.
    """
    vertex_normals = glb.vertex_normals(mesh.vertices, mesh.faces)[mesh.faces]  # (M, 3, 3)
    cosine = np.einsum("mkj,mj->mk", vertex_normals, mesh.face_normals)
    return np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0)))


def test_glbs_are_quantized_with_the_normals_the_viewer_would_compute(visuals):
    data = _by_name(visuals)["right_upper_elbow_0"].glb
    gltf, _ = glb.read_glb(data)
    assert gltf["extensionsRequired"] == ["KHR_mesh_quantization"]
    for mesh in gltf["meshes"]:
        for primitive in mesh["primitives"]:
            # Without normals three.js's GLTFLoader shades the mesh flat, whatever viser adds.
            assert set(primitive["attributes"]) == {"POSITION", "NORMAL"}
            assert (
                gltf["accessors"][primitive["attributes"]["POSITION"]]["componentType"] == glb.SHORT
            )
            assert gltf["accessors"][primitive["attributes"]["NORMAL"]]["componentType"] == glb.BYTE
    mesh = next(iter(_reload(data).geometry.values()))
    # trimesh reads the normalized bytes as they are (-127..127): compare directions only.
    stored = mesh.vertex_normals / np.linalg.norm(mesh.vertex_normals, axis=1)[:, None]
    cosine = np.einsum("ij,ij->i", stored, glb.vertex_normals(mesh.vertices, mesh.faces))
    assert cosine.min() > np.cos(np.radians(2.0))


def test_vertices_are_split_at_creases_so_recomputed_normals_keep_edges_sharp(visuals):
    box = next(iter(_reload(_by_name(visuals)["display_0"].glb).geometry.values()))
    np.testing.assert_allclose(_corner_angles(box), 0.0, atol=1e-3)  # flat sides, sharp edges
    elbow = next(iter(_reload(_by_name(visuals)["right_upper_elbow_0"].glb).geometry.values()))
    angles = _corner_angles(elbow)
    # Smooth within a surface: corners are mostly shaded close to their face...
    assert np.median(angles) < 10.0 and np.quantile(angles, 0.95) < meshes.CREASE_ANGLE_DEG
    # Never shaded from across an edge (but for slivers the 0.1 mm grid turned over).
    assert np.mean(angles > 90.0) < 0.002


def test_neutral_pose_bounding_box(visuals, model):
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    corners = []
    for visual in visuals:
        joint = model.getJointId(visual.joint) if visual.joint else 0
        w, x, y, z = visual.wxyz
        placement = pin.SE3(pin.Quaternion(w, x, y, z).toRotationMatrix(), visual.xyz)
        mesh_in_base = (data.oMi[joint] * placement).homogeneous
        bounds = _reload(visual.glb).bounds
        corners.append(trimesh.transform_points(trimesh.bounds.corners(bounds), mesh_in_base))
    low, high = np.vstack(corners).min(axis=0), np.vstack(corners).max(axis=0)
    assert low[2] == pytest.approx(-0.924, abs=0.005)  # pedestal bottom (spec)
    assert 0.85 < high[2] < 0.95  # torso top: about 1.8 m tall with the pedestal
    assert high[1] == pytest.approx(-low[1], abs=0.01)  # arms stretched out symmetrically
    assert high[1] > 1.0


def test_decimation_keeps_about_ratio_of_faces(visuals, decimation_log):
    assert decimation_log, "the session build did not decimate"
    fractions = {1.0, *(fraction for _, fraction in meshes.PART_DETAIL)}
    faces_in = sum(n for n, _, _ in decimation_log)
    faces_out = sum(n for _, _, n in decimation_log)
    for n_in, target, n_out in decimation_log:
        assert n_in >= meshes.MIN_FACES_TO_DECIMATE
        assert target in {round(meshes.DEFAULT_RATIO * f * n_in) for f in fractions}
        assert n_out <= n_in
    # Kept borders make some submeshes stop above target (about 26 % overall at 25 %).
    assert 0.2 < faces_out / faces_in < 0.35


def test_parts_out_of_the_way_keep_fewer_faces(visuals):
    assert meshes.part_ratio("right_upper_elbow_0", 0.25, meshes.PART_DETAIL) == 0.25
    assert meshes.part_ratio("left_upper_elbow_0", 0.25, meshes.PART_DETAIL) == 0.25
    assert meshes.part_ratio("pedestal_0", 0.25, meshes.PART_DETAIL) < 0.25
    by_name = _by_name(visuals)
    # The left arm keeps the right arm's detail, so the two share their GLBs.
    assert by_name["left_upper_elbow_0"].glb is by_name["right_upper_elbow_0"].glb


def test_summary_matches_the_glb_contents(visuals):
    stats = meshes.summary(visuals)
    assert stats.meshes == len(visuals)
    assert stats.glb_bytes == meshes.total_glb_bytes(visuals) == sum(len(v.glb) for v in visuals)
    assert stats.unique_glb_bytes < stats.glb_bytes  # both arms share their blobs
    sample = [v for v in visuals if v.name in ("torso_0", "right_upper_elbow_0", "display_0")]
    reloaded = [g for v in sample for g in _reload(v.glb).geometry.values()]
    small = meshes.summary(sample)
    assert small.vertices == sum(len(g.vertices) for g in reloaded)
    assert small.faces == sum(len(g.faces) for g in reloaded)


# --- caches ----------------------------------------------------------------------------------
def test_repeated_calls_are_served_from_memory(visuals, cache_dir, counting_builder):
    first = meshes.robot_visuals(ratio=meshes.DEFAULT_RATIO, cache_dir=cache_dir)
    assert meshes.robot_visuals(ratio=0.25, cache_dir=str(cache_dir)) is first
    assert counting_builder == []


def test_warm_start_reads_the_disk_without_decimating(
    visuals, cache_dir, monkeypatch, fresh_memory
):
    def fail(*args, **kwargs):
        raise AssertionError("a warm start must not rebuild")

    monkeypatch.setattr(meshes, "_decimate", fail)
    monkeypatch.setattr(meshes, "_build_visuals", fail)
    warm = meshes.robot_visuals(ratio=meshes.DEFAULT_RATIO, cache_dir=cache_dir)
    assert warm is not visuals
    assert [(v.name, v.joint, v.glb) for v in warm] == [(v.name, v.joint, v.glb) for v in visuals]
    for cold, loaded in zip(visuals, warm, strict=True):
        np.testing.assert_array_equal(cold.wxyz, loaded.wxyz)
        np.testing.assert_array_equal(cold.xyz, loaded.xyz)
    # Blobs shared in memory stay shared after a reload (left and right arm).
    assert meshes.summary(warm).unique_glb_bytes == meshes.summary(visuals).unique_glb_bytes


def test_other_ratio_gets_its_own_entry(visuals, tmp_path, counting_builder, fresh_memory):
    meshes.robot_visuals(ratio=0.25, cache_dir=tmp_path)
    meshes.robot_visuals(ratio=0.5, cache_dir=tmp_path)
    meshes.robot_visuals(ratio=0.5, cache_dir=tmp_path)  # memory
    assert counting_builder == [0.25, 0.5]
    files = sorted(p.name for p in tmp_path.iterdir())
    assert len(files) == 2 and all(f.endswith(".npz") for f in files)
    assert any("r0.5_" in f for f in files) and any("r0.25_" in f for f in files)

    meshes._cached_visuals.cache_clear()
    meshes.robot_visuals(ratio=0.5, cache_dir=tmp_path)  # disk
    assert counting_builder == [0.25, 0.5]


def test_cache_dir_defaults_to_the_environment(
    tmp_path, monkeypatch, counting_builder, fresh_memory
):
    monkeypatch.setenv(meshes.CACHE_DIR_ENV, str(tmp_path / "from_env"))
    meshes.robot_visuals()
    assert counting_builder == [meshes.DEFAULT_RATIO]
    assert len(list((tmp_path / "from_env").glob("*.npz"))) == 1


def test_unreadable_cache_file_is_rebuilt(tmp_path, counting_builder, fresh_memory):
    meshes.robot_visuals(ratio=0.5, cache_dir=tmp_path)
    (path,) = tmp_path.iterdir()
    path.write_bytes(b"truncated")
    meshes._cached_visuals.cache_clear()
    meshes.robot_visuals(ratio=0.5, cache_dir=tmp_path)
    assert counting_builder == [0.5, 0.5]
    assert path.stat().st_size > 1000  # rewritten whole
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temp files left


@pytest.mark.parametrize(
    "ratio", [0, 0.0, -0.25, 1.0001, 2, math.nan, math.inf, "0.25", None, True]
)
def test_ratio_outside_zero_one_is_rejected(ratio, tmp_path):
    with pytest.raises(ValueError, match="ratio"):
        meshes.robot_visuals(ratio=ratio, cache_dir=tmp_path)
    assert list(tmp_path.iterdir()) == []


# --- merged per moving joint ------------------------------------------------------------------
@pytest.fixture(scope="module")
def rest():
    baxter = load_baxter()
    wxyz, xyz = baxter.local_joint_poses(Q_HOME_RIGHT[None, :])
    return baxter, wxyz[0], xyz[0]


@pytest.fixture(scope="module")
def merged(visuals, rest):
    baxter, wxyz, xyz = rest
    return meshes.merge_rigid(
        visuals,
        joint_names=baxter.joint_names,
        joint_parents=baxter.joint_parents,
        rest_wxyz=wxyz,
        rest_xyz=xyz,
        moving=RIGHT_ARM_JOINTS + LEFT_ARM_JOINTS,
    )


def _in_base(joint: str | None, rest) -> np.ndarray:
    """4x4 pose of a joint's frame in the base frame at the rest pose."""
    baxter, wxyz, xyz = rest
    transform = np.eye(4)
    index = baxter.joint_names.index(joint) if joint is not None else -1
    while index >= 0:
        transform = meshes._matrix(wxyz[index], xyz[index]) @ transform
        index = baxter.joint_parents[index]
    return transform


def test_every_moving_joint_keeps_its_links_under_its_own_frame_name(visuals, merged):
    moving = RIGHT_ARM_JOINTS + LEFT_ARM_JOINTS
    by_joint = {m.joint: m for m in merged}
    assert set(by_joint) == {None, *moving}
    assert [m.name for m in merged] == [f"{m.joint or 'base'}_links" for m in merged]
    held = [part for m in merged for part in m.parts]
    assert sorted(held) == sorted(v.name for v in visuals)  # every visual, once
    for visual in visuals:
        if visual.joint in moving:
            assert visual.name in by_joint[visual.joint].parts
    # Links on joints that never move ride with the nearest moving joint above them.
    assert "r_gripper_l_finger_tip_0" in by_joint["right_w2"].parts
    assert {"head_0", "screen_0", "torso_0", "pedestal_0"} <= set(by_joint[None].parts)
    for mesh in merged:
        np.testing.assert_array_equal(mesh.wxyz, [1, 0, 0, 0])
        np.testing.assert_array_equal(mesh.xyz, [0, 0, 0])


def test_merged_meshes_stand_where_their_parts_stood(visuals, merged, rest):
    def points(data: bytes, joint: str | None, placement: np.ndarray) -> np.ndarray:
        local = _reload(data).to_geometry().vertices  # node transforms applied
        return trimesh.transform_points(local, _in_base(joint, rest) @ placement)

    for mesh in merged:
        parts = [v for v in visuals if v.name in mesh.parts]
        want = np.vstack([points(v.glb, v.joint, meshes._matrix(v.wxyz, v.xyz)) for v in parts])
        got = points(mesh.glb, mesh.joint, np.eye(4))
        np.testing.assert_allclose(got.min(axis=0), want.min(axis=0), atol=1e-3)
        np.testing.assert_allclose(got.max(axis=0), want.max(axis=0), atol=1e-3)
        assert meshes.summary([mesh]).faces <= meshes.summary(parts).faces
        assert meshes.summary([mesh]).faces > 0.99 * meshes.summary(parts).faces


def test_merge_refuses_joints_it_does_not_know(visuals, rest):
    baxter, wxyz, xyz = rest
    with pytest.raises(ValueError, match="not joints"):
        meshes.merge_rigid(
            visuals,
            joint_names=baxter.joint_names,
            joint_parents=baxter.joint_parents,
            rest_wxyz=wxyz,
            rest_xyz=xyz,
            moving=["elbow_of_nobody"],
        )


@pytest.mark.parametrize(
    "detail", [[("right_", 0.0)], [("right_", 1.5)], [("right_",)], [(3, 0.5)], [("x", "0.5")]]
)
def test_detail_outside_zero_one_is_rejected(detail, tmp_path):
    with pytest.raises(ValueError, match="detail"):
        meshes.robot_visuals(detail=detail, cache_dir=tmp_path)
    assert list(tmp_path.iterdir()) == []
