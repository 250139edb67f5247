"""One participant's 3D scene in one viser client: Baxter as a tree of joint frames, table, objects.

The robot is built per client as one frame per joint, nested like the kinematic chain, with the
decimated meshes as static children; a playback sample then is 7 rotation updates in one
`client.atomic()` block. World frame: floor at z = 0, robot base at BASE_HEIGHT_IN_WORLD.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import viser

from planners import BASE_HEIGHT_IN_WORLD, OBJECT_SIZE, Q_HOME_RIGHT, TABLE, Layout, load_baxter
from planners.meshes import VisualMesh, robot_visuals

ROBOT_ROOT = "/baxter"
TABLE_COLOR = (176, 132, 84)
TABLE_THICKNESS = 0.03
TABLE_LEG = 0.04
LABEL_HEIGHT_ABOVE_OBJECT = 0.035
# Standing across the table, facing the robot (world frame, metres).
CAMERA_POSITION = (1.75, -0.45, 1.50)
CAMERA_LOOK_AT = (0.45, -0.45, 0.90)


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
def robot_assets(mesh_ratio: float, cache_dir: str) -> RobotAssets:
    """Build (once per process) what every client's robot needs."""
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
        visuals=robot_visuals(ratio=mesh_ratio, cache_dir=cache_dir),
    )


def _rgb(hex_color: str) -> tuple[int, int, int]:
    value = hex_color.lstrip("#")
    return (int(value[0:2], 16), int(value[2:4], 16), int(value[4:6], 16))


def world_from_base(p_base: np.ndarray) -> np.ndarray:
    """Base-frame point to world frame (a pure lift). Shape: (3,) -> (3,)."""
    return np.asarray(p_base, dtype=float) + np.array([0.0, 0.0, BASE_HEIGHT_IN_WORLD])


class ViserClientView:
    """A participant's scene in one browser tab; implements the hub's ClientView."""

    def __init__(self, client: viser.ClientHandle, assets: RobotAssets) -> None:
        self.client = client
        self._assets = assets
        self._arm_frames: list[viser.FrameHandle] = []
        self._object_handles: list[object] = []

    @property
    def client_id(self) -> int:
        return self.client.client_id

    def build(self, layout: Layout, arm_wxyz: np.ndarray) -> None:
        """Send the whole scene, robot posed at `arm_wxyz` (7, 4)."""
        client, assets = self.client, self._assets
        client.gui.configure_theme(show_logo=False, show_share_button=False)
        client.scene.set_up_direction("+z")
        client.camera.position = CAMERA_POSITION
        client.camera.look_at = CAMERA_LOOK_AT
        client.camera.up_direction = (0.0, 0.0, 1.0)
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
        """Replace the objects on the table by those of `layout`, each with its label."""
        scene = self.client.scene
        for handle in self._object_handles:
            handle.remove()  # type: ignore[attr-defined]
        self._object_handles = []
        for obj in layout.objects:
            p_world = world_from_base(obj.position)
            name = f"/objects/o{obj.id}"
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
                    name,
                    color=_rgb(obj.color),
                    dimensions=(OBJECT_SIZE,) * 3,
                    position=p_world,
                )
            label = scene.add_label(
                f"{name}/label",
                obj.label,
                position=(0.0, 0.0, OBJECT_SIZE / 2 + LABEL_HEIGHT_ABOVE_OBJECT),
                anchor="bottom-center",
                font_screen_scale=1.4,
            )
            self._object_handles.extend([label, handle])

    def set_arm(self, arm_wxyz: np.ndarray) -> None:
        """Pose the 7 arm joint frames in one atomic update. Shape: (7, 4)."""
        with self.client.atomic():
            for frame, wxyz in zip(self._arm_frames, arm_wxyz, strict=True):
                frame.wxyz = wxyz
