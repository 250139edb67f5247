"""The robot's mesh data as one cached HTTP asset, and what viser's client does with the GLBs.

The live route (ETag, 304, gzip) is exercised in tests/app/test_viewer.py with the real server.
"""

from __future__ import annotations

import gzip
import re

import numpy as np
import pytest
import trimesh
import zstandard

from app.viewer import assets
from app.viewer.relay import VISER_CLIENT_HTML, viewer_html
from planners import glb
from planners.meshes import VisualMesh


def _visual(name: str, size: float, joint: str | None = None) -> VisualMesh:
    box = trimesh.creation.box(extents=(size, size, size))
    data = glb.quantized_glb([glb.Primitive(box.vertices, box.faces, (200, 20, 20, 255), 0.5)])
    return VisualMesh(name, joint, np.array([1.0, 0, 0, 0]), np.zeros(3), data)


@pytest.fixture(scope="module")
def served() -> tuple[tuple[VisualMesh, ...], assets.MeshAsset]:
    return assets.mesh_asset([_visual("a", 0.1, "j1"), _visual("b", 0.2), _visual("c", 0.1)])


def test_the_glbs_keep_their_json_and_point_at_the_asset(served):
    visuals, asset = served
    assert [v.name for v in visuals] == ["a", "b", "c"] and visuals[0].joint == "j1"
    assert asset.url == f"{assets.ASSET_PATH}/{asset.name}"
    assert re.fullmatch(r"baxter-[0-9a-f]{20}\.bin", asset.name)
    for visual in visuals:
        gltf, binary = glb.read_glb(visual.glb)
        assert binary is None
        assert gltf["buffers"] == [{"uri": asset.url, "byteLength": len(asset.body)}]
        (primitive,) = gltf["meshes"][0]["primitives"]
        assert "bufferView" not in gltf["accessors"][primitive["attributes"]["NORMAL"]]
    assert visuals[0].glb == visuals[2].glb  # equal meshes, one copy of their data
    assert gzip.decompress(asset.gzip_body) == asset.body


def test_the_name_follows_the_content():
    _, one = assets.mesh_asset([_visual("a", 0.1)])
    _, same = assets.mesh_asset([_visual("a", 0.1)])
    _, other = assets.mesh_asset([_visual("a", 0.3)])
    assert one.name == same.name != other.name


def test_a_matching_if_none_match_gets_a_304_without_a_body(served):
    _, asset = served
    for tag in (asset.etag, asset.gzip_etag, f"W/{asset.etag}", f'"other", {asset.etag}', "*"):
        answer = assets.reply(asset, if_none_match=tag, accept_encoding="gzip, deflate")
        assert answer.status == 304 and answer.body == b""
        assert answer.headers["ETag"] == asset.gzip_etag
        assert answer.headers["Cache-Control"] == assets.CACHE_CONTROL


def test_otherwise_the_same_bytes_every_time(served):
    _, asset = served
    for tag in (None, '"stale"'):
        plain = assets.reply(asset, if_none_match=tag, accept_encoding=None)
        assert plain.status == 200 and plain.body == asset.body
        assert plain.headers["ETag"] == asset.etag and "Content-Encoding" not in plain.headers
        packed = assets.reply(asset, if_none_match=tag, accept_encoding="br, gzip;q=0.8")
        assert packed.status == 200 and packed.headers["Content-Encoding"] == "gzip"
        assert gzip.decompress(packed.body) == asset.body
        assert packed.headers["Vary"] == "Accept-Encoding"
    refused = assets.reply(asset, if_none_match=None, accept_encoding="gzip;q=0, identity")
    assert refused.body == asset.body


def test_no_visuals_no_asset():
    with pytest.raises(ValueError):
        assets.mesh_asset([])


def test_the_viewer_page_preloads_the_asset():
    page = viewer_html(preload="/viewer/assets/baxter-0123.bin").decode()
    head = page.index("<head>")
    link = '<link rel="preload" href="/viewer/assets/baxter-0123.bin" as="fetch"'
    assert head < page.index(link) < page.index("<script data-p")
    assert "preload" not in viewer_html().decode()[: page.index("<script data-p")]
    with pytest.raises(ValueError):
        viewer_html(preload='/x" onload="alert(1)')


def _viser_bundle() -> str:
    """viser's app code: the client page keeps it zstd-compressed in base-88 (viser 1.1.1)."""
    html = VISER_CLIENT_HTML.read_text(encoding="utf-8")
    match = re.search(r'<script data-p="([^"]*)"', html)
    assert match, "viser's client page no longer looks as it did"
    alphabet = "".join(chr(c) for c in range(0x21, 0x7F) if chr(c) not in "\"&<>'`")
    value = {c: i for i, c in enumerate(alphabet)}
    text = match.group(1)
    out = bytearray()
    whole = len(text) - len(text) % 5
    for i in range(0, whole, 5):
        number = 0
        for c in text[i : i + 5]:
            number = number * 88 + value[c]
        out += number.to_bytes(4, "big")
    if rest := text[whole:]:
        number = 0
        for c in rest:
            number = number * 88 + value[c]
        out += number.to_bytes(len(rest) - 1, "big")
    return zstandard.ZstdDecompressor().decompressobj().decompress(bytes(out)).decode()


def test_viser_recomputes_glb_normals_and_shades_meshes_without_normals_flat():
    # What planners/glb.py relies on: viser recomputes every GLB mesh's normals from the faces
    # sharing each vertex (so vertices split at creases keep edges sharp), three.js's
    # GLTFLoader reads quantized positions, and it gives a mesh that has no normals a
    # flat-shaded material (so the GLBs keep theirs, although viser overwrites them).
    bundle = _viser_bundle()
    assert re.search(
        r"scene\.traverse\(\w+=>\{\w+ instanceof \w+&&\(\w+\.geometry\.computeVertexNormals\(\)",
        bundle,
    )
    assert "KHR_mesh_quantization" in bundle
    assert re.search(
        r"assignFinalMaterial\(\w+\)\{[^}]*?(\w+)=\w+\.attributes\.normal===void 0", bundle
    )
    assert re.search(r"\w+&&\(\w+\.flatShading=!0\)", bundle)
