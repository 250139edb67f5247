"""Files every viewer shares, as cached HTTP assets: the robot's mesh data (here; scene messages
carry only the GLBs' headers) and viser's client (app/viewer/client_bundle.py).

viser sends a GLB inside its scene messages, over the websocket, so no browser could cache it:
every viewer, every reload and every reconnect downloaded the whole robot again. Here each GLB
keeps only its JSON and points at one shared buffer, `/viewer/assets/baxter-<digest>.bin`
(planners.glb.external_buffer), without the normals, which viser computes itself
(planners.glb.without_normal_data). The viewer's GLTFLoader fetches that URL when the meshes
arrive (its loads of one URL in flight at once are one request) and the browser keeps it: the
name changes with the content, so it is served `immutable` for a year, with an ETag for the
revalidations browsers still make (304 on a matching If-None-Match), compressed once per
process when the browser accepts gzip.
"""

from __future__ import annotations

import dataclasses
import gzip
import hashlib
from collections.abc import Iterable
from dataclasses import dataclass

from planners.glb import external_buffer, without_normal_data
from planners.meshes import VisualMesh

ASSET_PATH = "/viewer/assets"
ASSET_PREFIX = "baxter-"
ASSET_SUFFIX = ".bin"
DIGEST_CHARS = 20  # of the SHA-256 hex digest, in the name and the ETag
CACHE_CONTROL = "public, max-age=31536000, immutable"
MEDIA_TYPE = "application/octet-stream"
GZIP_LEVEL = 9
GZIP_ETAG_SUFFIX = "-gzip"  # the gzip body is another representation: another strong ETag


@dataclass(frozen=True, eq=False)
class Asset:
    """A file every viewer shares (the mesh buffer, viser's client): its content-addressed
    name, both of its encodings and its media type."""

    name: str
    body: bytes
    gzip_body: bytes
    digest: str
    media_type: str = MEDIA_TYPE

    @property
    def url(self) -> str:
        return f"{ASSET_PATH}/{self.name}"

    @property
    def etag(self) -> str:
        """Strong ETag of the identity body (quoted, as it travels in headers)."""
        return f'"{self.digest}"'

    @property
    def gzip_etag(self) -> str:
        return f'"{self.digest}{GZIP_ETAG_SUFFIX}"'


@dataclass(frozen=True)
class AssetReply:
    """What to answer a GET of the asset: status, headers and body (empty for a 304)."""

    status: int
    headers: dict[str, str]
    body: bytes


def static_asset(prefix: str, suffix: str, body: bytes, media_type: str) -> Asset:
    """`body` served as `<prefix><digest><suffix>` (the digest of its bytes)."""
    if not body:
        raise ValueError("an asset needs a body")
    digest = hashlib.sha256(body).hexdigest()[:DIGEST_CHARS]
    return _encoded(f"{prefix}{digest}{suffix}", body, digest, media_type)


def _encoded(name: str, body: bytes, digest: str, media_type: str = MEDIA_TYPE) -> Asset:
    """The asset with its gzip encoding, made once."""
    return Asset(
        name=name,
        body=body,
        gzip_body=gzip.compress(body, GZIP_LEVEL, mtime=0),
        digest=digest,
        media_type=media_type,
    )


def find(name: str, candidates: Iterable[Asset | None]) -> Asset | None:
    """The asset of this name among `candidates` (None: not served here)."""
    return next((a for a in candidates if a is not None and a.name == name), None)


def mesh_asset(visuals: Iterable[VisualMesh]) -> tuple[tuple[VisualMesh, ...], Asset]:
    """The visuals with JSON-only GLBs that reference the asset, and the asset itself."""
    visuals = tuple(visuals)
    if not visuals:
        raise ValueError("no visuals to serve")
    digest = hashlib.sha256()
    for visual in visuals:
        digest.update(len(visual.glb).to_bytes(8, "little") + visual.glb)
    short = digest.hexdigest()[:DIGEST_CHARS]
    name = f"{ASSET_PREFIX}{short}{ASSET_SUFFIX}"
    # viser recomputes every mesh's normals: their data need not travel (see without_normal_data).
    glbs = [without_normal_data(v.glb) for v in visuals]
    stubs, body = external_buffer(glbs, f"{ASSET_PATH}/{name}")
    asset = _encoded(name, body, short)
    # Equal GLBs get one stub object: the scene sends each as often as it is placed.
    served = tuple(dataclasses.replace(v, glb=s) for v, s in zip(visuals, stubs, strict=True))
    return served, asset


def reply(asset: Asset, *, if_none_match: str | None, accept_encoding: str | None) -> AssetReply:
    """The asset's response: 304 when the browser's copy is current, else the (gzip) bytes."""
    gzip_ok = _accepts_gzip(accept_encoding or "")
    etag = asset.gzip_etag if gzip_ok else asset.etag
    headers = {"ETag": etag, "Cache-Control": CACHE_CONTROL, "Vary": "Accept-Encoding"}
    if if_none_match is not None and _matches(if_none_match, (asset.etag, asset.gzip_etag)):
        return AssetReply(304, headers, b"")
    headers["Content-Type"] = asset.media_type
    if gzip_ok:
        headers["Content-Encoding"] = "gzip"
        return AssetReply(200, headers, asset.gzip_body)
    return AssetReply(200, headers, asset.body)


def _matches(if_none_match: str, etags: tuple[str, ...]) -> bool:
    """If-None-Match's weak comparison (RFC 9110 13.1.2): W/ prefixes do not count."""
    for tag in (t.strip() for t in if_none_match.split(",")):
        if tag == "*" or tag.removeprefix("W/") in etags:
            return True
    return False


def _accepts_gzip(accept_encoding: str) -> bool:
    for item in accept_encoding.split(","):
        coding, _, params = item.strip().partition(";")
        if coding.strip().lower() not in ("gzip", "x-gzip"):
            continue
        q = params.strip()
        if q.startswith("q="):
            try:
                return float(q[2:]) > 0
            except ValueError:
                return False
        return True
    return False
