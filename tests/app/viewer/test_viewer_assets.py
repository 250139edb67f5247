"""The robot's mesh data as one cached HTTP asset, and what viser's client does with the GLBs.

The live route (ETag, 304, gzip) is exercised in tests/app/viewer/test_viewer.py with the real
server.
"""

from __future__ import annotations

import gzip
import re

import numpy as np
import pytest
import trimesh
import zstandard
from hypothesis import given
from hypothesis import strategies as st

from app.viewer import assets, client_bundle
from app.viewer.client_bundle import VISER_CLIENT_HTML
from app.viewer.client_page import viewer_html
from planners import glb
from planners.meshes import VisualMesh


def _visual(name: str, size: float, joint: str | None = None) -> VisualMesh:
    box = trimesh.creation.box(extents=(size, size, size))
    data = glb.quantized_glb([glb.Primitive(box.vertices, box.faces, (200, 20, 20, 255), 0.5)])
    return VisualMesh(name, joint, np.array([1.0, 0, 0, 0]), np.zeros(3), data)


@pytest.fixture(scope="module")
def served() -> tuple[tuple[VisualMesh, ...], assets.Asset]:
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
    loader = f'<script id="{client_bundle.LOADER_ID}"'
    assert head < page.index(link) < page.index(loader)
    assert 'rel="preload"' not in viewer_html().decode()  # no asset, no preload
    with pytest.raises(ValueError):
        viewer_html(preload='/x" onload="alert(1)')


# -- viser's client, unpacked ---------------------------------------------------------------------
def _base88_encode(data: bytes) -> str:
    """The encoder viser's build uses, written from its loader's decoder (the test's oracle)."""
    out = []
    whole = len(data) - len(data) % 4
    for i in range(0, whole, 4):
        number = int.from_bytes(data[i : i + 4], "big")
        digits = []
        for _ in range(5):
            number, digit = divmod(number, 88)
            digits.append(client_bundle.BASE88[digit])
        out.append("".join(reversed(digits)))
    if rest := data[whole:]:
        number = int.from_bytes(rest, "big")
        digits = []
        for _ in range(len(rest) + 1):
            number, digit = divmod(number, 88)
            digits.append(client_bundle.BASE88[digit])
        out.append("".join(reversed(digits)))
    return "".join(out)


def test_base88_by_hand():
    assert len(client_bundle.BASE88) == 88 and not set("\"&'<>`") & set(client_bundle.BASE88)
    assert client_bundle.base88_decode("") == b""
    assert client_bundle.base88_decode("!!!!!") == b"\0\0\0\0"
    assert client_bundle.base88_decode("!!") == b"\0"  # a tail of r characters: r - 1 bytes
    top = client_bundle.BASE88
    # 88**5 > 2**32: the largest group is 0xFFFFFFFF.
    assert client_bundle.base88_decode(_base88_encode(b"\xff" * 4)) == b"\xff" * 4
    with pytest.raises(client_bundle.ClientFormatError, match="overflow"):
        client_bundle.base88_decode(top[-1] * 5)
    with pytest.raises(client_bundle.ClientFormatError, match="outside base-88"):
        client_bundle.base88_decode('ab"cd')
    with pytest.raises(client_bundle.ClientFormatError, match="length"):
        client_bundle.base88_decode("abcdef")


@given(st.binary(max_size=64))
def test_base88_decodes_what_viser_encodes(data: bytes):
    assert client_bundle.base88_decode(_base88_encode(data)) == data


def _packed_page(styles: bytes, script: bytes, decoder: bytes) -> str:
    payload = _base88_encode(zstandard.ZstdCompressor().compress(styles + script))
    wasm = _base88_encode(gzip.compress(decoder)).replace("\\", "\\\\")
    return (
        "<!doctype html><html><head><title>t</title>"
        f'<script data-p="{payload}" data-ss="{len(styles)}" data-cs="{len(script)}">'
        f'(async()=>{{const gzWasm="{wasm}";}})();</script></head><body><div id="root"></div>'
        "</body></html>"
    )


def test_a_packed_page_unpacks_into_its_assets_and_a_small_page():
    page = _packed_page(b"body{}", b"console.log(1);", b"\0asm\1\0\0\0")
    client = client_bundle.unpack(page)
    assert client.styles.body == b"body{}" and client.styles.media_type.startswith("text/css")
    assert client.script.body == b"console.log(1);"
    assert client.decoder.body == b"\0asm\1\0\0\0"
    assert client.decoder.media_type == "application/wasm"
    assert client.script.name.endswith(".js") and client.decoder.name.endswith(".wasm")
    served = client.page("<!--patch-->")
    assert "data-p" not in served and '<div id="root">' in served
    assert served.index("<head>") < served.index("<!--patch-->") < served.index("<title>")
    assert served.index("<title>") < served.index(client_bundle.LOADER_ID)
    for asset in client.assets:
        assert served.count(asset.url) >= 1


@pytest.mark.parametrize(
    ("page", "message"),
    [
        ("<html><head></head></html>", "no packed script"),
        ('<script data-p="!!!!!" data-ss="1" data-cs="1">x</script>', "no zstd decoder"),
        (
            '<script data-p="!!!!!" data-ss="1" data-cs="1">const gzWasm="!!!!!"</script>',
            "does not unpack",
        ),
    ],
)
def test_a_page_that_is_not_viser_s_packed_client_is_refused(page: str, message: str):
    with pytest.raises(client_bundle.ClientFormatError, match=message):
        client_bundle.unpack(page)


def test_a_client_of_other_sizes_or_no_webassembly_is_refused():
    page = _packed_page(b"body{}", b"x", b"\0asm")
    with pytest.raises(client_bundle.ClientFormatError, match="unpacks to 7 bytes, not 8"):
        client_bundle.unpack(page.replace('data-cs="1"', 'data-cs="2"'))
    with pytest.raises(client_bundle.ClientFormatError, match="not WebAssembly"):
        client_bundle.unpack(_packed_page(b"s", b"x", b"MZ"))


def test_the_installed_viser_unpacks_and_its_page_is_served_small():
    client = client_bundle.viser_client()
    assert client is not None, "viser's client page no longer unpacks (another viser version?)"
    packed = re.search(r'data-ss="(\d+)" data-cs="(\d+)"', VISER_CLIENT_HTML.read_text())
    assert packed
    assert len(client.styles.body) == int(packed.group(1))
    assert len(client.script.body) == int(packed.group(2))
    assert client.decoder.body.startswith(b"\0asm")
    # viser's app decodes its messages with the decoder the loader publishes.
    assert "globalThis.__viserZstdWasm" in client.script.body.decode()
    assert "globalThis.__viserZstdWasm = module" in client.loader()
    assert len(viewer_html()) < 10_000


def test_the_viewer_page_s_scripts_and_styles_are_served_like_the_other_static_files(client):
    page = viewer_html(lock_camera=True, antialias="auto").decode()
    urls = re.findall(r'(?:src|href)="(/static/viewer/[^"]+)"', page)
    names = ("antialias.js", "frame.css", "frame.js", "lock-camera.js")
    assert sorted(urls) == [f"/static/viewer/{name}" for name in names]
    study_js = client.get("/static/study.js")
    for url in urls:
        served = client.get(url)
        assert served.status_code == 200, url
        assert served.headers["content-type"].split(";")[0] in ("text/javascript", "text/css")
        # The same caching as static/study.js: validators, and a 304 when unchanged.
        assert served.headers.get("cache-control") == study_js.headers.get("cache-control")
        assert "etag" in served.headers and "last-modified" in served.headers
        again = client.get(url, headers={"If-None-Match": served.headers["etag"]})
        assert again.status_code == 304 and not again.content


def test_without_an_unpackable_client_viser_s_own_page_is_served(monkeypatch):
    from app.viewer import client_page

    monkeypatch.setattr(client_page, "viser_client", lambda: None)
    client_page._patched_client.cache_clear()
    try:
        page = viewer_html(lock_camera=True).decode()
        assert "<script data-p" in page and client_bundle.LOADER_ID not in page
        assert page.index(client_page.LOCK_CAMERA_PATCH) < page.index("<script data-p")
    finally:
        client_page._patched_client.cache_clear()


def _viser_bundle() -> str:
    """viser's app code (its client page keeps it zstd-compressed in base-88)."""
    client = client_bundle.viser_client()
    assert client is not None
    return client.script.body.decode()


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


def test_the_viewer_opens_at_a_camera_named_in_its_url() -> None:
    from app.viewer.camera import Camera
    from app.viewer.client_page import camera_query

    assert camera_query(Camera((0.95, -0.44, 1.25), (0.5, -0.44, 0.8))) == (
        "?initialCameraPosition=0.9500,-0.4400,1.2500"
        "&initialCameraLookAt=0.5000,-0.4400,0.8000&initialCameraUp=0,0,1"
    )
    with pytest.raises(ValueError, match="3 numbers each"):
        camera_query(Camera((1.0, 2.0), (0.0, 0.0, 0.0)))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="3 numbers each"):
        camera_query(Camera((1.0, 2.0, "3"), (0.0, 0.0, 0.0)))  # type: ignore[arg-type]
