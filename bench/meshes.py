"""Baxter's viewer meshes, full and as served: sizes, build times, and pictures to judge them by.

    .venv/bin/python bench/meshes.py [--ratio 0.25] [--pictures DIR]

Two variants, each merged into one mesh per moving joint as the viewer loads them: full (every
face of the shipped meshes) and served (what viewers get: `--ratio` of the faces, default
STUDY_MESH_RATIO's, and less where planners.meshes.PART_DETAIL says). For each it prints the
mesh nodes a viewer loads, vertices and faces; the bytes of the GLBs; the robot's mesh data as
the viewer serves it over HTTP (one asset, raw and gzip: gzip is what goes on the wire, once
per browser) and the GLB headers that still travel in every viewer's scene messages (zstd level
1, as viser compresses them); the cold build (empty cache) and the warm start (read from disk).

With --pictures DIR it renders both in headless Chromium (viser's own client page as the study
serves it, the viewer's lights, the default study's table and objects) from the study's
cameras and from closer and wider viewpoints, and writes DIR/<view>.png: the full robot on the
left, the served one on the right, and prints the share of pixels that differ.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# Run as a script, this file's folder comes first on the path, where bench/planners.py and
# bench/http.py would hide the planners package and the standard library's http.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]
sys.path.insert(0, str(ROOT))

import argparse  # noqa: E402
import contextlib  # noqa: E402
import dataclasses  # noqa: E402
import io  # noqa: E402
import tempfile  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402
from collections.abc import Iterator  # noqa: E402

import zstandard  # noqa: E402

from app.core.config import Settings  # noqa: E402
from app.viewer.assets import mesh_asset  # noqa: E402
from app.viewer.camera import Camera  # noqa: E402
from app.viewer.scene import CameraSpec, RobotAssets, ViserClientView, robot_assets  # noqa: E402
from planners import Q_HOME_RIGHT, glb, load_baxter, load_layout, meshes  # noqa: E402
from planners.baxter import LEFT_ARM_JOINTS, RIGHT_ARM_JOINTS  # noqa: E402

VIEWPORT = {"width": 960, "height": 720}
CAPTION_PX = 34
PIXEL_TOLERANCE = 20  # grey levels: smaller differences are shading noise
STABLE_SHOTS = 2  # this many equal screenshots in a row: the frame is final
SHOT_INTERVAL_S = 0.3
SHOT_TIMEOUT_S = 30.0
WIRE_ZSTD_LEVEL = 1  # viser's scene messages
# Extra viewpoints (world frame: position, look-at), besides the study's own cameras.
EXTRA_VIEWS: dict[str, Camera] = {
    "right-arm-close": Camera((1.15, -1.15, 1.45), (0.35, -0.45, 1.05)),
    "torso-close": Camera((1.25, -0.25, 1.4), (0.15, -0.05, 1.1)),
    "left-side": Camera((1.25, 1.35, 1.45), (0.15, 0.3, 0.95)),
    "whole-robot": Camera((2.7, 0.9, 1.75), (0.15, 0.0, 0.85)),
}


@dataclasses.dataclass(frozen=True)
class Variant:
    label: str
    merged: tuple[meshes.VisualMesh, ...]  # one GLB per moving joint + base, as viewers get them
    asset_raw: int
    asset_gzip: int
    headers_zstd: int
    cold_s: float
    warm_s: float


def _forget_memory() -> None:
    # What a new process starts with: no cached visuals, no source hash.
    meshes._cached_visuals.cache_clear()
    meshes._source_digest.cache_clear()


def _merge(visuals: tuple[meshes.VisualMesh, ...]) -> tuple[meshes.VisualMesh, ...]:
    baxter = load_baxter()
    wxyz, xyz = baxter.local_joint_poses(Q_HOME_RIGHT[None, :])
    return meshes.merge_rigid(
        visuals,
        joint_names=baxter.joint_names,
        joint_parents=baxter.joint_parents,
        rest_wxyz=wxyz[0],
        rest_xyz=xyz[0],
        moving=RIGHT_ARM_JOINTS + LEFT_ARM_JOINTS,
    )


def build(label: str, ratio: float, detail: tuple, cache_dir: str) -> Variant:
    _forget_memory()
    start = time.perf_counter()
    visuals = meshes.robot_visuals(ratio=ratio, detail=detail, cache_dir=cache_dir)
    cold = time.perf_counter() - start
    _forget_memory()
    start = time.perf_counter()
    warm_visuals = meshes.robot_visuals(ratio=ratio, detail=detail, cache_dir=cache_dir)
    warm = time.perf_counter() - start
    if [v.glb for v in warm_visuals] != [v.glb for v in visuals]:
        raise RuntimeError("warm start returned different bytes")
    # As viewers get them: without the normals' data, which viser computes.
    merged = tuple(
        dataclasses.replace(v, glb=glb.without_normal_data(v.glb)) for v in _merge(visuals)
    )
    served, asset = mesh_asset(merged)
    headers = zstandard.ZstdCompressor(level=WIRE_ZSTD_LEVEL).compress(
        b"".join(v.glb for v in served)
    )
    return Variant(label, merged, len(asset.body), len(asset.gzip_body), len(headers), cold, warm)


def print_table(variants: list[Variant]) -> None:
    print(
        f"{'variant':<8} {'nodes':>5} {'vertices':>9} {'faces':>8} {'GLB MB':>7} "
        f"{'asset MB':>8} {'wire MB':>7} {'headers kB':>10} {'cold s':>7} {'warm s':>7}"
    )
    for v in variants:
        stats = meshes.summary(v.merged)
        print(
            f"{v.label:<8} {stats.meshes:>5} {stats.vertices:>9,d} {stats.faces:>8,d} "
            f"{stats.glb_bytes / 1e6:>7.2f} {v.asset_raw / 1e6:>8.2f} {v.asset_gzip / 1e6:>7.2f} "
            f"{v.headers_zstd / 1e3:>10.1f} {v.cold_s:>7.2f} {v.warm_s:>7.3f}"
        )
    print(
        "GLB: the merged GLBs with their data, as viewers get them (no normals' data: viser\n"
        "computes the normals); asset: that data as the viewer serves it; wire: the asset\n"
        "gzip-compressed (once per browser); headers: the GLBs' JSON in the scene messages (zstd)."
    )


# --- pictures ----------------------------------------------------------------------------------
@contextlib.contextmanager
def scene_server(assets: RobotAssets, layout, camera: CameraSpec) -> Iterator[tuple[str, dict]]:  # type: ignore[no-untyped-def]
    """A viser server (127.0.0.1) that shows the robot at rest with `layout` on the table."""
    import viser

    from app.simulate.server import free_port
    from app.viewer.server import configure_lighting

    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    server.scene.world_axes.visible = False
    configure_lighting(server.scene)
    views: dict[str, ViserClientView] = {}
    built = threading.Event()

    @server.on_client_connect
    def _(client: viser.ClientHandle) -> None:
        view = ViserClientView(client, assets, camera=camera)
        view.build(layout, assets.rest_wxyz[list(assets.arm_joint_indices)])
        views["view"] = view
        built.set()

    try:
        yield f"http://127.0.0.1:{server.get_port()}", {"views": views, "built": built}
    finally:
        server.stop()


def stable_screenshot(page) -> bytes:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + SHOT_TIMEOUT_S
    shots: list[bytes] = []
    while time.monotonic() < deadline:
        time.sleep(SHOT_INTERVAL_S)
        shots.append(page.screenshot())
        if len(shots) >= STABLE_SHOTS and len(set(shots[-STABLE_SHOTS:])) == 1:
            return shots[-1]
    return shots[-1]


def render(assets: RobotAssets, layout, views: dict, out: dict[str, bytes], browser) -> None:  # type: ignore[no-untyped-def]
    first = next(iter(views.values()))
    with scene_server(assets, layout, CameraSpec(first, allow_control=True)) as (url, state):
        page = browser.new_page(viewport=VIEWPORT)
        page.goto(f"{url}/")  # viser's own page; the study's hides viser's panel, as here:
        page.add_style_tag(path=ROOT / "static" / "viewer" / "frame.css")
        if not state["built"].wait(60):
            raise RuntimeError("the viewer did not connect")
        for name, camera in views.items():
            state["views"]["view"].set_camera(camera)
            out[name] = stable_screenshot(page)
        page.close()


def side_by_side(left: bytes, right: bytes, captions: tuple[str, str]):  # type: ignore[no-untyped-def]
    from PIL import Image, ImageDraw, ImageFont

    images = [Image.open(io.BytesIO(b)).convert("RGB") for b in (left, right)]
    width, height = images[0].size
    sheet = Image.new("RGB", (2 * width + 4, height + CAPTION_PX), (255, 255, 255))
    draw = ImageDraw.Draw(sheet)
    font = ImageFont.load_default(size=20)
    for i, (image, caption) in enumerate(zip(images, captions, strict=True)):
        sheet.paste(image, (i * (width + 4), CAPTION_PX))
        draw.text((i * (width + 4) + 10, 6), caption, fill=(20, 20, 20), font=font)
    return sheet


def pictures(variants: list[Variant], folder: Path) -> list[Path]:
    from playwright.sync_api import sync_playwright

    from app.study.definition_loader import load_definition
    from tests.support.chromium import CHROMIUM, CHROMIUM_ARGS

    if not CHROMIUM.exists():
        raise SystemExit(f"{CHROMIUM} is missing (apt-get install chromium)")
    definition = load_definition(None)
    block = definition.blocks[0]
    layout = load_layout(block.layout)
    views = {"study-camera": definition.viewer.camera}
    for each in definition.blocks:
        views[f"block-{each.name}"] = definition.camera_of(each.name)
    views |= EXTRA_VIEWS
    bare = robot_assets(Settings().mesh_ratio, "unused", meshes=False)
    shots: dict[str, dict[str, bytes]] = {}
    with sync_playwright() as p:
        for variant in variants:
            # A browser of its own: a second page in the same browser rendered the same meshes
            # lighter (its lights differ), which would read as a difference in the meshes.
            browser = p.chromium.launch(
                executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS
            )
            try:
                shots[variant.label] = {}
                assets = dataclasses.replace(bare, visuals=variant.merged)
                render(assets, layout, views, shots[variant.label], browser)
            finally:
                browser.close()
    folder.mkdir(parents=True, exist_ok=True)
    left, right = variants
    captions = tuple(
        f"{v.label}: {meshes.summary(v.merged).faces:,d} faces, {v.asset_gzip / 1e6:.2f} MB gzip"
        for v in (left, right)
    )
    written = []
    for name in views:
        path = folder / f"{name}.png"
        side_by_side(shots[left.label][name], shots[right.label][name], captions).save(path)  # type: ignore[arg-type]
        share = differing_pixels(shots[left.label][name], shots[right.label][name])
        print(f"{path}: {100 * share:.2f} % of pixels differ by more than {PIXEL_TOLERANCE}/255")
        written.append(path)
    return written


def differing_pixels(left: bytes, right: bytes) -> float:
    """Fraction of pixels whose grey level differs by more than PIXEL_TOLERANCE."""
    import numpy as np
    from PIL import Image

    a, b = (np.asarray(Image.open(io.BytesIO(x)).convert("L"), float) for x in (left, right))
    return float((np.abs(a - b) > PIXEL_TOLERANCE).mean())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--ratio", type=float, default=Settings().mesh_ratio, help="served fraction of faces"
    )
    parser.add_argument("--pictures", type=Path, help="folder for side-by-side PNGs")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="mesh_bench_") as cache_dir:
        variants = [
            build("full", 1.0, (), cache_dir),
            build("served", args.ratio, meshes.PART_DETAIL, cache_dir),
        ]
    print_table(variants)
    if args.pictures:
        pictures(variants, args.pictures)


if __name__ == "__main__":
    main()
