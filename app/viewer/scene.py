"""One participant's 3D scene in one viser client: Baxter as a tree of joint frames, table, objects.

The robot is built per client as one frame per joint, nested like the kinematic chain, with the
decimated meshes as static children; a playback sample then is 7 rotation updates in one
`client.atomic()` block. World frame: floor at z = 0, robot base at BASE_HEIGHT_IN_WORLD.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Coroutine, Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import viser
from viser.transforms import SO3

from planners import (
    BASE_HEIGHT_IN_WORLD,
    OBJECT_SIZE,
    Q_HOME_RIGHT,
    TABLE,
    Layout,
    SceneObject,
    load_baxter,
)
from planners.meshes import VisualMesh, robot_visuals

ROBOT_ROOT = "/baxter"
TABLE_COLOR = (176, 132, 84)
TABLE_THICKNESS = 0.03
TABLE_LEG = 0.04
LABEL_HEIGHT_ABOVE_OBJECT = 0.035
LABEL_FONT_SCALE = 1.4
# Standing across the table, facing the robot (world frame, metres).
CAMERA_POSITION = (1.60, -0.45, 1.80)
CAMERA_LOOK_AT = (0.45, -0.45, 0.95)
CAMERA_UP = (0.0, 0.0, 1.0)

# Click targets. viser labels cannot be clicked, so each object carries two invisible boxes: one
# a little larger than the object, and a thin plate facing the viewpoint where the label is
# drawn. Clicks on them bubble up to the object's own click handler. Labels keep a constant
# size on screen, so their size in the scene grows with distance; viser draws a label's "em"
# 0.3 * font scale * (depth / 10) * tan(fov / 2) * (800 px / view height) tall, and the plates
# are sized for its default 75 deg field of view in a view LABEL_REFERENCE_VIEW_PX tall.
PICK_MARGIN = 0.008
LABEL_REFERENCE_VIEW_PX = 720
LABEL_EM_PER_METRE = (
    0.3 * LABEL_FONT_SCALE / 10 * math.tan(math.radians(75 / 2)) * 800 / LABEL_REFERENCE_VIEW_PX
)
LABEL_PICK_EMS_HIGH = 1.36  # a label's background box, measured in Chromium
LABEL_PICK_EMS_PER_CHAR = 0.6
LABEL_PICK_EMS_PADDING = 0.25  # 1 character: 0.85 em wide, as measured
LABEL_PICK_THICKNESS = 0.01
# Rank badges: a larger "#k" label just above the object's label and a gold disc under it.
RANK_BADGE_GAP = 0.005
RANK_FONT_SCALE = 2.0
RANK_COLOR = (255, 190, 0)
RANK_DISC_RADIUS = 0.038
RANK_DISC_THICKNESS = 0.003
# A planned gripper path drawn for the experimenter (previews only).
PATH_NODE = "/planned_path"
PATH_COLOR = (31, 94, 234)
PATH_THICKNESS_PX = 3.0


@dataclass(frozen=True)
class CameraSpec:
    """Where every new viewer starts, and whether the participant may move the camera."""

    position: tuple[float, float, float] = CAMERA_POSITION
    look_at: tuple[float, float, float] = CAMERA_LOOK_AT
    allow_control: bool = True


DEFAULT_CAMERA = CameraSpec()


@dataclass(frozen=True)
class RobotAssets:
    """Per-process robot data shared by every client: joint tree, rest pose, GLB bytes."""

    joint_paths: tuple[str, ...]  # scene path of every joint frame, model order
    rest_wxyz: np.ndarray  # Shape: (J, 4)
    rest_xyz: np.ndarray  # Shape: (J, 3)
    arm_joint_indices: tuple[int, ...]
    visuals: tuple[VisualMesh, ...]

    @property
    def glb_bytes(self) -> int:
        """Bytes of robot meshes each client downloads."""
        return sum(len(v.glb) for v in self.visuals)


@lru_cache(maxsize=4)
def robot_assets(mesh_ratio: float, cache_dir: str, *, meshes: bool = True) -> RobotAssets:
    """Build (once per process) what every client's robot needs.

    `meshes=False` gives the bare joint tree (no GLBs), which fast tests use.
    """
    baxter = load_baxter()
    paths: list[str] = []
    for name, parent in zip(baxter.joint_names, baxter.joint_parents, strict=True):
        prefix = ROBOT_ROOT if parent < 0 else paths[parent]
        paths.append(f"{prefix}/{name}")

    wxyz, xyz = baxter.local_joint_poses(Q_HOME_RIGHT[None, :])
    return RobotAssets(
        joint_paths=tuple(paths),
        rest_wxyz=wxyz[0],
        rest_xyz=xyz[0],
        arm_joint_indices=tuple(baxter.arm_joint_indices),
        visuals=robot_visuals(ratio=mesh_ratio, cache_dir=cache_dir) if meshes else (),
    )


def _rgb(hex_color: str) -> tuple[int, int, int]:
    value = hex_color.lstrip("#")
    return (int(value[0:2], 16), int(value[2:4], 16), int(value[4:6], 16))


def object_node_name(object_id: int) -> str:
    """Scene node of an object; its label, click targets and badge are children of it."""
    return f"/objects/o{object_id}"


def facing_wxyz(at: np.ndarray, viewer: np.ndarray) -> tuple[float, float, float, float]:
    """Rotation whose x axis points from `at` to `viewer` and whose z axis stays upright."""
    normal = viewer - at
    normal = normal / np.linalg.norm(normal)
    side = np.cross((0.0, 0.0, 1.0), normal)
    if np.linalg.norm(side) < 1e-9:  # viewer straight above: any upright side will do
        side = np.array([0.0, 1.0, 0.0])
    side = side / np.linalg.norm(side)
    up = np.cross(normal, side)
    w, x, y, z = (float(v) for v in SO3.from_matrix(np.column_stack([normal, side, up])).wxyz)
    return (w, x, y, z)


def label_em(at: np.ndarray, viewer: Sequence[float]) -> float:
    """Height (m) of a label's em at `at` seen from `viewer` (see LABEL_EM_PER_METRE)."""
    return LABEL_EM_PER_METRE * float(np.linalg.norm(np.subtract(viewer, at)))


def world_from_base(p_base: np.ndarray) -> np.ndarray:
    """Base-frame point to world frame (a pure lift). Shape: (3,) -> (3,)."""
    return np.asarray(p_base, dtype=float) + np.array([0.0, 0.0, BASE_HEIGHT_IN_WORLD])


class ViserClientView:
    """A participant's scene in one browser tab; implements the hub's ClientView.

    Each object is one scene node (box or cylinder) whose children are its label, its invisible
    click targets and, when ranked, its badge; removing the object removes them all.
    """

    def __init__(
        self,
        client: viser.ClientHandle,
        assets: RobotAssets,
        *,
        camera: CameraSpec = DEFAULT_CAMERA,
        on_pick: Callable[[int], None] | None = None,
    ) -> None:
        self.client = client
        self._assets = assets
        self._camera = camera
        self._on_pick = on_pick
        # The hub (API and player threads) and viser's threads both change objects and badges.
        self._lock = threading.RLock()
        self._arm_frames: list[viser.FrameHandle] = []
        self._objects: dict[int, viser.SceneNodeHandle] = {}
        self._label_tops: dict[int, float] = {}  # object id -> label top above its centre
        self._badges: list[viser.SceneNodeHandle] = []
        self._path: viser.SceneNodeHandle | None = None

    @property
    def camera(self) -> CameraSpec:
        """The viewpoint this view shows now (a locked camera is kept there)."""
        return self._camera

    @property
    def client_id(self) -> int:
        return self.client.client_id

    def build(self, layout: Layout, arm_wxyz: np.ndarray) -> None:
        """Send the whole scene, robot posed at `arm_wxyz` (7, 4)."""
        client, assets = self.client, self._assets
        client.gui.configure_theme(show_logo=False, show_share_button=False)
        client.scene.set_up_direction("+z")
        self.reset_camera()
        with client.atomic():
            client.scene.add_grid(
                "/floor", width=6.0, height=6.0, cell_size=0.5, position=(0.0, 0.0, 0.0)
            )
            self._add_table()
            client.scene.add_frame(
                ROBOT_ROOT, show_axes=False, position=(0.0, 0.0, BASE_HEIGHT_IN_WORLD)
            )
            wxyz = assets.rest_wxyz.copy()
            wxyz[list(assets.arm_joint_indices)] = arm_wxyz
            frames = [
                client.scene.add_frame(path, show_axes=False, wxyz=q, position=p)
                for path, q, p in zip(assets.joint_paths, wxyz, assets.rest_xyz, strict=True)
            ]
            self._arm_frames = [frames[i] for i in assets.arm_joint_indices]
            by_name = dict(zip(self._joint_names(), assets.joint_paths, strict=True))
            for mesh in assets.visuals:
                parent = ROBOT_ROOT if mesh.joint is None else by_name[mesh.joint]
                client.scene.add_glb(
                    f"{parent}/{mesh.name}", mesh.glb, wxyz=mesh.wxyz, position=mesh.xyz
                )
            self.show_layout(layout)

    def reset_camera(self) -> None:
        """Put this client's camera at the study viewpoint (quick: only queues messages)."""
        camera = self.client.camera
        # Setting the position shifts look_at along with it, so look_at is set afterwards.
        camera.position = self._camera.position
        camera.look_at = self._camera.look_at
        camera.up_direction = CAMERA_UP

    def _joint_names(self) -> list[str]:
        return [path.rsplit("/", 1)[1] for path in self._assets.joint_paths]

    def _add_table(self) -> None:
        scene = self.client.scene
        top_z = BASE_HEIGHT_IN_WORLD + TABLE.top_z
        cx, cy = (TABLE.x_min + TABLE.x_max) / 2, (TABLE.y_min + TABLE.y_max) / 2
        dx, dy = TABLE.x_max - TABLE.x_min, TABLE.y_max - TABLE.y_min
        scene.add_box(
            "/table/top",
            color=TABLE_COLOR,
            dimensions=(dx, dy, TABLE_THICKNESS),
            position=(cx, cy, top_z - TABLE_THICKNESS / 2),
        )
        leg_height = top_z - TABLE_THICKNESS
        for i, (sx, sy) in enumerate(((-1, -1), (-1, 1), (1, -1), (1, 1))):
            scene.add_box(
                f"/table/leg{i}",
                color=TABLE_COLOR,
                dimensions=(TABLE_LEG, TABLE_LEG, leg_height),
                position=(
                    cx + sx * (dx / 2 - TABLE_LEG),
                    cy + sy * (dy / 2 - TABLE_LEG),
                    leg_height / 2,
                ),
            )

    def show_layout(self, layout: Layout) -> None:
        """Replace the objects on the table by those of `layout` (their badges go with them)."""
        with self._lock, self.client.atomic():
            for handle in self._objects.values():
                handle.remove()  # children (label, click targets, badge) too
            self._label_tops = {}
            self._objects = {obj.id: self._add_object(obj) for obj in layout.objects}
            self._badges = []

    def _add_object(self, obj: SceneObject) -> viser.SceneNodeHandle:
        scene = self.client.scene
        name = object_node_name(obj.id)
        p_world = world_from_base(obj.position)
        handle: viser.BoxHandle | viser.CylinderHandle
        if obj.shape == "cylinder":
            handle = scene.add_cylinder(
                name,
                radius=OBJECT_SIZE / 2,
                height=OBJECT_SIZE,
                color=_rgb(obj.color),
                position=p_world,
            )
        else:
            handle = scene.add_box(
                name, color=_rgb(obj.color), dimensions=(OBJECT_SIZE,) * 3, position=p_world
            )
        label_z = OBJECT_SIZE / 2 + LABEL_HEIGHT_ABOVE_OBJECT
        label_bottom = p_world + np.array([0.0, 0.0, label_z])
        em = label_em(label_bottom, self._camera.position)
        self._label_tops[obj.id] = label_z + em * LABEL_PICK_EMS_HIGH
        scene.add_label(
            f"{name}/label",
            obj.label,
            position=(0.0, 0.0, label_z),
            anchor="bottom-center",
            font_screen_scale=LABEL_FONT_SCALE,
        )
        if self._on_pick is not None:
            self._add_pick_box(name)
            self._add_label_pick_plate(name, obj, label_bottom, em)
            handle.on_click(self._click_handler(obj.id))
        return handle

    def _add_pick_box(self, name: str) -> None:
        size = OBJECT_SIZE + 2 * PICK_MARGIN
        self._add_click_target(f"{name}/pick", (size, size, size), (0.0, 0.0, 0.0))

    def _add_label_pick_plate(
        self, name: str, obj: SceneObject, label_bottom: np.ndarray, em: float
    ) -> None:
        label_z = OBJECT_SIZE / 2 + LABEL_HEIGHT_ABOVE_OBJECT
        width = em * (LABEL_PICK_EMS_PADDING + LABEL_PICK_EMS_PER_CHAR * len(obj.label))
        height = em * LABEL_PICK_EMS_HIGH
        wxyz = facing_wxyz(label_bottom, np.asarray(self._camera.position, dtype=float))
        self._add_click_target(
            f"{name}/pick_label",
            (LABEL_PICK_THICKNESS, width, height),
            (0.0, 0.0, label_z + height / 2),
            wxyz=wxyz,
        )

    def _add_click_target(
        self,
        name: str,
        dimensions: tuple[float, float, float],
        position: tuple[float, float, float],
        wxyz: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0),
    ) -> None:
        # Fully transparent, back faces only: it is hit by the ray (the click bubbles up to the
        # object's handler) but never hides the object, its hover outline or its label.
        self.client.scene.add_box(
            name,
            dimensions=dimensions,
            opacity=0.0,
            side="back",
            cast_shadow=False,
            receive_shadow=False,
            position=position,
            wxyz=wxyz,
        )

    def _click_handler(self, object_id: int) -> Callable[[object], Coroutine[None, None, None]]:
        on_pick = self._on_pick
        assert on_pick is not None

        async def clicked(_event: object) -> None:
            # Runs on viser's event loop; on_pick only hands the click on.
            on_pick(object_id)

        return clicked

    def show_ranking(self, ranking: Sequence[int]) -> None:
        """Badge the ranked objects "#1", "#2", ... (ranking[0] first); the others get none."""
        with self._lock, self.client.atomic():
            for handle in self._badges:
                handle.remove()
            self._badges = []
            for rank, object_id in enumerate(ranking, start=1):
                if object_id in self._objects:
                    self._badges.extend(self._add_badge(object_id, rank))

    def _add_badge(self, object_id: int, rank: int) -> list[viser.SceneNodeHandle]:
        scene = self.client.scene
        name = object_node_name(object_id)
        label = scene.add_label(
            f"{name}/rank",
            f"#{rank}",
            position=(0.0, 0.0, self._label_tops[object_id] + RANK_BADGE_GAP),
            anchor="bottom-center",
            font_screen_scale=RANK_FONT_SCALE,
        )
        disc = scene.add_cylinder(
            f"{name}/rank_disc",
            radius=RANK_DISC_RADIUS,
            height=RANK_DISC_THICKNESS,
            color=RANK_COLOR,
            cast_shadow=False,
            receive_shadow=False,
            position=(0.0, 0.0, -OBJECT_SIZE / 2 + RANK_DISC_THICKNESS / 2 + 0.0005),
        )
        return [label, disc]

    def show_path(self, points: np.ndarray | None) -> None:
        """Draw a path (world frame, Shape: (N, 3)) as a smooth line; None removes it."""
        with self._lock, self.client.atomic():
            if self._path is not None:
                self._path.remove()
                self._path = None
            if points is None or len(points) < 2:
                return
            self._path = self.client.scene.add_spline_catmull_rom(
                PATH_NODE,
                points=np.asarray(points, dtype=float),
                curve_type="centripetal",
                thickness=PATH_THICKNESS_PX,
                thickness_units="screen",
                color=PATH_COLOR,
            )

    def set_camera(
        self, position: tuple[float, float, float], look_at: tuple[float, float, float]
    ) -> None:
        """Move this client's camera (world frame; quick: only queues messages).

        It becomes the view's viewpoint: a locked camera is kept here from now on.
        """
        self._camera = CameraSpec(position, look_at, self._camera.allow_control)
        camera = self.client.camera
        # As in reset_camera: the position first, since setting it shifts look_at along.
        camera.position = position
        camera.look_at = look_at
        camera.up_direction = CAMERA_UP

    def set_arm(self, arm_wxyz: np.ndarray) -> None:
        """Pose the 7 arm joint frames in one atomic update. Shape: (7, 4)."""
        with self.client.atomic():
            for frame, wxyz in zip(self._arm_frames, arm_wxyz, strict=True):
                frame.wxyz = wxyz
