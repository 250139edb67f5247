"""viser's client as a small page and three cached assets, instead of one self-unpacking page.

viser (1.1.1) ships its client as one 0.82 MB index.html: the app's styles and script are
zstd-compressed and base-88 encoded in a `data-p` attribute, and an inline script decodes them
on every load (with a zstd decoder compiled from WebAssembly that is gzip'd and base-88 encoded
beside it), then runs the 2.5 MB script as an inline module. Browsers cannot cache any of it
(every viewer page, every reload and every participant of a lab computer downloads and unpacks
the whole client again) and they compile an inline script on the main thread, only once it is
inserted.

Here the same bytes are unpacked once per process: the styles, the script and the decoder become
content-addressed assets under /viewer/assets/ (app/viewer/assets.py: immutable, ETag, gzip),
and the page keeps viser's own head and body with a short loader that does what viser's did:
it compiles the decoder and publishes it as `globalThis.__viserZstdWasm` (viser's app decodes its
messages with it), then runs the app's script as a module. The browser fetches and compiles the
script while the decoder compiles (`modulepreload`) and keeps it, compiled, for the next load.
"""

from __future__ import annotations

import gzip
import html
import json
import logging
import re
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import viser
import zstandard

from app.viewer.assets import Asset, static_asset

log = logging.getLogger(__name__)

VISER_CLIENT_HTML = Path(viser.__file__).parent / "client" / "build" / "index.html"
# viser's base-88 alphabet: printable ASCII without " & ' < > ` (safe in an HTML attribute).
BASE88 = "".join(chr(c) for c in range(0x21, 0x7F) if chr(c) not in "\"&'<>`")
PACKED_SCRIPT = re.compile(
    r'<script data-p="(?P<payload>[^"]*)" data-ss="(?P<styles>\d+)" data-cs="(?P<script>\d+)">'
    r"(?P<loader>.*?)</script>",
    re.S,
)
PACKED_DECODER = re.compile(r'const gzWasm="(?P<literal>(?:[^"\\]|\\.)*)"')
LOADER_ID = "viser-loader"  # the loader's <script id>: page patches must come before it


class ClientFormatError(ValueError):
    """viser's client page is not laid out as this module reads it (another viser version)."""


@dataclass(frozen=True)
class ViserClient:
    """viser's client unpacked: its page around the loader, and the assets the loader uses."""

    before: str  # viser's page up to its packed script
    after: str  # and from the end of that script
    styles: Asset
    script: Asset
    decoder: Asset

    @property
    def assets(self) -> tuple[Asset, ...]:
        return (self.styles, self.script, self.decoder)

    def page(self, patch: str) -> str:
        """The page: `patch` first in <head>, then viser's head, the styles and the loader."""
        head = self.before.index("<head>") + len("<head>")
        return self.before[:head] + patch + self.before[head:] + self.loader() + self.after

    def loader(self) -> str:
        styles, script, decoder = self.styles.url, self.script.url, self.decoder.url
        return (
            f'<link rel="stylesheet" href="{styles}">'
            f'<link rel="modulepreload" href="{script}">'
            f'<script id="{LOADER_ID}">(async () => {{'
            # compileStreaming needs application/wasm; a proxy that changes the type gets the
            # slower path, not a blank view.
            f'  const response = fetch("{decoder}");'
            "  let module;"
            "  try { module = await WebAssembly.compileStreaming(response); }"
            f"  catch (error) {{ module = await WebAssembly.compile("
            f'await (await fetch("{decoder}")).arrayBuffer()); }}'
            "  globalThis.__viserZstdWasm = module;"
            "  const run = () => {"
            '    const app = document.createElement("script");'
            f'    app.type = "module"; app.src = "{script}";'
            "    document.head.appendChild(app);"
            "  };"
            '  if (document.readyState === "loading") '
            'document.addEventListener("DOMContentLoaded", run); else run();'
            "})();</script>"
        )


def base88_decode(text: str) -> bytes:
    """viser's base-88: 5 characters a big-endian 4-byte group, a shorter tail of r characters
    for r - 1 bytes."""
    codes = np.frombuffer(text.encode("ascii"), dtype=np.uint8)
    lookup = np.full(128, -1, dtype=np.int64)
    lookup[np.frombuffer(BASE88.encode("ascii"), dtype=np.uint8)] = np.arange(88)
    if codes.size and (codes.max() >= 128 or (lookup[codes] < 0).any()):
        raise ClientFormatError("the packed client holds characters outside base-88")
    whole, rest = divmod(codes.size, 5)
    if rest == 1:
        raise ClientFormatError("the packed client's length is not base-88")
    digits = lookup[codes[: whole * 5]].reshape(whole, 5)
    values = np.zeros(whole, dtype=np.int64)
    for column in range(5):
        values = values * 88 + digits[:, column]
    if (values >= 1 << 32).any():
        raise ClientFormatError("the packed client's groups overflow 4 bytes")
    out = values.astype(">u4").tobytes()
    if rest:
        tail = 0
        for code in codes[whole * 5 :]:
            tail = tail * 88 + int(lookup[code])
        out += tail.to_bytes(rest - 1, "big")
    return out


def unpack(page: str) -> ViserClient:
    """viser's single-file client page as a `ViserClient`; ClientFormatError if it is not one."""
    packed = PACKED_SCRIPT.search(page)
    if packed is None:
        raise ClientFormatError("no packed script (data-p, data-ss, data-cs) in the page")
    decoder_literal = PACKED_DECODER.search(packed.group("loader"))
    if decoder_literal is None:
        raise ClientFormatError("no zstd decoder (gzWasm) in the page's loader")
    styles_size, script_size = int(packed.group("styles")), int(packed.group("script"))
    try:
        payload = base88_decode(html.unescape(packed.group("payload")))
        unpacked = zstandard.ZstdDecompressor().decompress(
            payload, max_output_size=styles_size + script_size
        )
        decoder = gzip.decompress(base88_decode(json.loads(f'"{decoder_literal["literal"]}"')))
    except (zstandard.ZstdError, OSError, EOFError, json.JSONDecodeError) as exc:
        raise ClientFormatError(f"the packed client does not unpack: {exc}") from exc
    if len(unpacked) != styles_size + script_size:
        raise ClientFormatError(
            f"the packed client unpacks to {len(unpacked)} bytes, not {styles_size + script_size}"
        )
    if not decoder.startswith(b"\0asm"):
        raise ClientFormatError("the packed zstd decoder is not WebAssembly")
    name = f"viser-{viser.__version__}-"  # then the content's digest
    return ViserClient(
        before=page[: packed.start()],
        after=page[packed.end() :],
        styles=static_asset(name, ".css", unpacked[:styles_size], "text/css; charset=utf-8"),
        script=static_asset(name, ".js", unpacked[styles_size:], "text/javascript; charset=utf-8"),
        decoder=static_asset(f"{name}zstd-", ".wasm", decoder, "application/wasm"),
    )


@lru_cache(maxsize=1)
def viser_client() -> ViserClient | None:
    """The installed viser's client, unpacked once per process; None (viser's own page is
    served) if it is not laid out as `unpack` reads it."""
    try:
        return unpack(VISER_CLIENT_HTML.read_text(encoding="utf-8"))
    except ClientFormatError as exc:
        log.warning("serving viser's client page as it is (%s): it cannot be cached", exc)
        return None
