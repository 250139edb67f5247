"""One participant's 3D scene in one viser client: Baxter as a tree of joint frames, table, objects.

The robot is built per client as one frame per joint, nested like the kinematic chain, with the
decimated meshes as static children; a playback sample then is the 7 arm frames' rotations in
one websocket frame, which the browser's relay sends itself (app/viewer/stream.py), or, for a
client connected without a relay, 7 rotation updates in one `client.atomic()` block.
World frame: floor at z = 0, robot base at BASE_HEIGHT_IN_WORLD.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Coroutine, Iterable, Sequence
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import TYPE_CHECKING, Literal

import numpy as np
import viser
from viser import _messages as viser_messages
from viser.transforms import SO3

from app.viewer import labels
from app.viewer.assets import Asset, mesh_asset
from app.viewer.camera import Camera, Vec3
from app.viewer.labels import LABEL_LIFT, LabelSpot
from app.viewer.stream import READY_NODE, ArmStream
from app.vocabulary import ordinal
from planners import (
    BASE_HEIGHT_IN_WORLD,
    OBJECT_SIZE,
    Q_HOME_RIGHT,
    TABLE,
    Layout,
    SceneObject,
    load_baxter,
)
from planners.baxter import LEFT_ARM_JOINTS, RIGHT_ARM_JOINTS
from planners.meshes import VisualMesh, merge_rigid, robot_visuals

if TYPE_CHECKING:
    from PIL import ImageDraw

ROBOT_ROOT = "/baxter"
TABLE_COLOR = (176, 132, 84)
TABLE_THICKNESS = 0.03
TABLE_LEG = 0.04
# Standing across the table, facing the robot (world frame, metres).
CAMERA_POSITION = (1.60, -0.45, 1.80)
CAMERA_LOOK_AT = (0.45, -0.45, 0.95)
CAMERA_UP = (0.0, 0.0, 1.0)

# Labels are tiles lying flat on the table beside their object, in front of it as the camera
# sees it where there is room, each sized so that it reads the same on screen wherever it lies,
# and placed where no object hides it (app/viewer/labels.py): part of the 3D scene, so they are
# in place from the first frame and never float over another object. A tile is a child of its
# object: a click on it picks that object. An invisible box a little larger than the object is
# the object's other click target; objects further apart than OBJECT_SIZE + 2 * PICK_MARGIN
# never share a click target.
PICK_MARGIN = 0.008
LABEL_TILE_PX = 100  # texture height; the width follows labels.LABEL_ASPECT
LABEL_COLOR = (255, 255, 255)
LABEL_INK = (29, 35, 48)
# Rank badges: a gold tile "1st", "2nd", ... over the object's label tile (ranks are ordinals,
# labels letters: neither reads as the other), and a gold disc under the object.
RANK_COLOR = (255, 190, 0)
RANK_LIFT = 0.002
RANK_DISC_RADIUS = OBJECT_SIZE / 2 + 0.004  # clear of the label tile
RANK_DISC_THICKNESS = 0.003
# A planned gripper path drawn for the experimenter (previews only).
PATH_NODE = "/planned_path"
PATH_COLOR = (31, 94, 234)
PATH_THICKNESS_PX = 3.0


@dataclass(frozen=True)
class CameraSpec:
    """Where every new viewer starts, and whether the participant may move the camera."""

    camera: Camera = Camera(CAMERA_POSITION, CAMERA_LOOK_AT)
    allow_control: bool = True


DEFAULT_CAMERA = CameraSpec()


@dataclass(frozen=True)
class RobotAssets:
    """Per-process robot data shared by every client: joint tree, rest pose, meshes.

    Each visual's GLB is JSON only; its geometry is `mesh_asset`, which the browser fetches
    over HTTP once and caches (app/viewer/assets.py).
    """

    joint_paths: tuple[str, ...]  # scene path of every joint frame, model order
    rest_wxyz: np.ndarray  # Shape: (J, 4)
    rest_xyz: np.ndarray  # Shape: (J, 3)
    arm_joint_indices: tuple[int, ...]
    visuals: tuple[VisualMesh, ...]
    mesh_asset: Asset | None = None

    @property
    def glb_bytes(self) -> int:
        """Bytes of robot GLBs each client gets in its scene messages (JSON only)."""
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
    visuals: tuple[VisualMesh, ...] = ()
    asset = None
    if meshes:
        # One mesh per arm joint and one for the rest (the base, the head, which never move): a
        # client loads and draws 15 meshes instead of 36, and the arms share their data.
        rigid = merge_rigid(
            robot_visuals(ratio=mesh_ratio, cache_dir=cache_dir),
            joint_names=baxter.joint_names,
            joint_parents=baxter.joint_parents,
            rest_wxyz=wxyz[0],
            rest_xyz=xyz[0],
            moving=RIGHT_ARM_JOINTS + LEFT_ARM_JOINTS,
        )
        visuals, asset = mesh_asset(rigid)
    return RobotAssets(
        joint_paths=tuple(paths),
        rest_wxyz=wxyz[0],
        rest_xyz=xyz[0],
        arm_joint_indices=tuple(baxter.arm_joint_indices),
        visuals=visuals,
        mesh_asset=asset,
    )


def _rgb(hex_color: str) -> tuple[int, int, int]:
    value = hex_color.lstrip("#")
    return (int(value[0:2], 16), int(value[2:4], 16), int(value[4:6], 16))


def object_node_name(object_id: int) -> str:
    """Scene node of an object; its label, click targets and badge are children of it."""
    return f"/objects/o{object_id}"


def view_axes(camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """(right, away) on the table as this camera sees it: unit vectors in the xy plane."""
    return labels.view_axes(camera.position, camera.look_at)


def tile_wxyz(camera: Camera) -> tuple[float, float, float, float]:
    """Rotation of a flat label tile: text along the view's horizontal, its top away from it."""
    right, away = view_axes(camera)
    matrix = np.column_stack([[*right, 0.0], [*away, 0.0], [0.0, 0.0, 1.0]])
    w, x, y, z = (float(v) for v in SO3.from_matrix(matrix).wxyz)
    return (w, x, y, z)


def label_spots(layout: Layout, camera: Camera) -> dict[int, LabelSpot]:
    """Where each object's tile lies for this camera, and how large (app/viewer/labels.py)."""
    return labels.label_spots(layout, camera.position, camera.look_at)


TileShape = Literal["tile", "square", "disc"]


def tile_shape(spot: LabelSpot, obj: SceneObject) -> TileShape:
    """A table tile's texture, or a lid's: a square on a block, a disc on a can."""
    if not spot.on_top:
        return "tile"
    return "disc" if obj.shape == "cylinder" else "square"


@lru_cache(maxsize=256)
def tile_image(
    text: str, background: tuple[int, int, int], shape: TileShape = "tile"
) -> np.ndarray:
    """A label's texture: `text` centred on `background` with a thin dark border; a table tile
    is LABEL_ASPECT times as wide as high, a lid square, a disc transparent outside its circle.
    RGB uint8 (RGBA for a disc)."""
    from PIL import Image, ImageDraw, ImageFont

    height = LABEL_TILE_PX
    width = round(height * labels.LABEL_ASPECT) if shape == "tile" else height
    image = Image.new("RGBA", (width, height), (*background, 0 if shape == "disc" else 255))
    draw = ImageDraw.Draw(image)
    if shape == "disc":
        draw.ellipse(
            (0, 0, width - 1, height - 1), fill=(*background, 255), outline=LABEL_INK, width=4
        )
    else:
        draw.rectangle((0, 0, width - 1, height - 1), outline=LABEL_INK, width=4)
    # The text's box, as shares of the texture's width and height (a disc's within its circle).
    room = (0.62, 0.62) if shape == "disc" else (0.86, 0.74)
    box = (width * room[0], height * room[1])
    # On one line, or where that makes the letters larger (a badge on a lid), on two.
    layouts = [text.replace(" ", "\n", 1)] if " " in text else []
    best = max(([text, *layouts]), key=lambda t: _fitted_font(draw, t, box)[0])
    size, (left, top, right, bottom) = _fitted_font(draw, best, box)
    font = ImageFont.load_default(size=size)
    x = (width - (right - left)) / 2 - left
    y = (height - (bottom - top)) / 2 - top
    draw.multiline_text((x, y), best, fill=LABEL_INK, font=font, align="center", spacing=4)
    pixels = np.asarray(image if shape == "disc" else image.convert("RGB"), dtype=np.uint8)
    # viser maps an image's first row to the plane's -y edge: flip it so the text's top is +y.
    return np.ascontiguousarray(pixels[::-1])


def _fitted_font(
    draw: ImageDraw.ImageDraw, text: str, box: tuple[float, float]
) -> tuple[int, tuple[float, float, float, float]]:
    """The largest size of Pillow's own font (no download) at which `text` fits in `box`
    (width, height), and the text's bounding box at that size."""
    from PIL import ImageFont

    size = LABEL_TILE_PX
    while True:
        font = ImageFont.load_default(size=size)
        left, top, right, bottom = draw.multiline_textbbox(
            (0, 0), text, font=font, align="center", spacing=4
        )
        if (right - left <= box[0] and bottom - top <= box[1]) or size <= 8:
            return size, (left, top, right, bottom)
        size -= 2


def tile_png(text: str, background: tuple[int, int, int], shape: TileShape = "tile") -> bytes:
    """`tile_image` as PNG bytes, drawn and encoded once per process.

    Every viewer of a layout shows the same tiles; viser's add_image would draw and encode each
    again for every viewer (3-4 ms a tile, through imageio after a failed `import cv2`), which
    made building the cluttered table's 20 tiles the largest part of a view's build.
    """
    return _tile_png(text, background, shape)


@lru_cache(maxsize=1024)
def _tile_png(text: str, background: tuple[int, int, int], shape: TileShape) -> bytes:
    import io

    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(tile_image(text, background, shape)).save(buffer, format="PNG")
    return buffer.getvalue()


def prepare_tiles(layouts: Iterable[Layout], ranks: int) -> int:
    """Make every label and rank badge of these layouts ahead (about 1 ms a tile), as a table
    tile and as the object's lid, so that no viewer's build or ranking waits for one; the
    number of tiles."""
    made = 0
    for layout in layouts:
        for obj in layout.objects:
            lid = tile_shape(LabelSpot((0.0, 0.0), (0.0, 0.0), 0.0, on_top=True), obj)
            for shape in ("tile", lid):
                tile_png(obj.label, LABEL_COLOR, shape)
                for rank in range(1, ranks + 1):
                    tile_png(badge_text(rank), RANK_COLOR, shape)  # cached: once per shape
                made += 1 + ranks
    return made


def prepare_labels(views: Iterable[tuple[Layout, Camera]]) -> int:
    """Work out where the tiles of these tables lie for these cameras ahead (0.1-0.4 s each),
    so that no viewer's build waits for it; the number of tables."""
    made = 0
    for layout, camera in views:
        label_spots(layout, camera)
        made += 1
    return made


def badge_text(rank: int) -> str:
    """What a ranked object's gold tile says: the rank as an ordinal ("1st", "2nd", "11th")."""
    return ordinal(rank)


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
        stream: ArmStream | None = None,
    ) -> None:
        self.client = client
        self._assets = assets
        self._stream = stream  # the relay's: arm poses go to the browser past viser
        self._camera = camera
        self._on_pick = on_pick
        # The hub (API and player threads) and viser's threads both change objects and badges.
        self._lock = threading.RLock()
        self._arm_frames: list[viser.FrameHandle] = []
        self._objects: dict[int, viser.SceneNodeHandle] = {}
        self._shown: dict[int, SceneObject] = {}  # object id -> the object on the table
        self._label_spots: dict[int, LabelSpot] = {}  # object id -> its tile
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
        if self._stream is not None:
            # The stream opens once the relay forwarded this node, which comes after the arm's
            # frames; viser never sends their orientation again (set_arm goes to the stream).
            self._stream.bind([frame.name for frame in self._arm_frames], str(client.client_id))
            client.scene.add_frame(READY_NODE, show_axes=False, visible=False)

    def reset_camera(self) -> None:
        """Put this client's camera at the study viewpoint (quick: only queues messages)."""
        camera = self.client.camera
        # Setting the position shifts look_at along with it, so look_at is set afterwards.
        camera.position = self._camera.camera.position
        camera.look_at = self._camera.camera.look_at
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
            self._shown = {obj.id: obj for obj in layout.objects}
            self._label_spots = label_spots(layout, self._camera.camera)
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
        self._add_tile(f"{name}/label", obj, obj.label, LABEL_COLOR, LABEL_LIFT)
        if self._on_pick is not None:
            size = OBJECT_SIZE + 2 * PICK_MARGIN
            self._add_click_target(f"{name}/pick", (size, size, size), (0.0, 0.0, 0.0))
            handle.on_click(self._click_handler(obj.id))
        return handle

    def _add_tile(
        self,
        name: str,
        obj: SceneObject,
        text: str,
        background: tuple[int, int, int],
        lift: float,
    ) -> viser.SceneNodeHandle:
        """The object's label tile (on the table, or its lid), `lift` above the table top or the
        object's top."""
        spot = self._label_spots[obj.id]
        dx, dy = spot.offset
        width, depth = spot.size
        # What scene.add_image sends, with the PNG made once (tile_png); viser is pinned exactly.
        message = viser_messages.ImageMessage(
            name=name,
            props=viser_messages.ImageProps(
                _format="png",
                _data=tile_png(text, background, tile_shape(spot, obj)),
                render_width=width,
                render_height=depth,
                cast_shadow=False,
                receive_shadow=False,
                scale=1.0,
            ),
        )
        z = OBJECT_SIZE / 2 if spot.on_top else -OBJECT_SIZE / 2
        position = (dx, dy, z + lift)
        return viser.ImageHandle._make(
            self.client.scene, message, name, tile_wxyz(self._camera.camera), position, True
        )

    def _add_click_target(
        self,
        name: str,
        dimensions: Vec3,
        position: Vec3,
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

    def show_ranking(self, ranking: Sequence[int | None]) -> None:
        """Badge the ranked objects with their rank: ranking[k] gets badge_text(k + 1); None is
        an empty rank (numbered as the lists are: the ranks after it keep their numbers)."""
        with self._lock, self.client.atomic():
            for handle in self._badges:
                handle.remove()
            self._badges = []
            for rank, object_id in enumerate(ranking, start=1):
                if object_id is not None and object_id in self._objects:
                    self._badges.extend(self._add_badge(object_id, rank))

    def _add_badge(self, object_id: int, rank: int) -> list[viser.SceneNodeHandle]:
        name = object_node_name(object_id)
        obj = self._shown[object_id]
        tile = self._add_tile(f"{name}/rank", obj, badge_text(rank), RANK_COLOR, RANK_LIFT)
        disc = self.client.scene.add_cylinder(
            f"{name}/rank_disc",
            radius=RANK_DISC_RADIUS,
            height=RANK_DISC_THICKNESS,
            color=RANK_COLOR,
            cast_shadow=False,
            receive_shadow=False,
            position=(0.0, 0.0, -OBJECT_SIZE / 2 + RANK_DISC_THICKNESS / 2 + 0.0005),
        )
        return [tile, disc]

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

    def set_camera(self, camera: Camera) -> None:
        """Move this client's camera (world frame; quick: only queues messages).

        It becomes the view's viewpoint: a locked camera is kept here from now on.
        """
        self._camera = replace(self._camera, camera=camera)
        handle = self.client.camera
        # As in reset_camera: the position first, since setting it shifts look_at along.
        handle.position = camera.position
        handle.look_at = camera.look_at
        handle.up_direction = CAMERA_UP

    def set_arm(self, arm_wxyz: np.ndarray) -> None:
        """Pose the 7 arm joint frames at once. Shape: (7, 4).

        Through the relay's stream (it only queues the pose), else in one atomic viser update.
        """
        if self._stream is not None:
            self._stream.post(arm_wxyz)
            return
        with self.client.atomic():
            for frame, wxyz in zip(self._arm_frames, arm_wxyz, strict=True):
                frame.wxyz = wxyz
