"""Security headers on every response (a pure ASGI middleware: no per-request task or copy)."""

from __future__ import annotations

from starlette.types import ASGIApp, Message, Receive, Scope, Send

VIEWER_PREFIX = "/viewer/"
# The study pages load only their own scripts, styles and the viewer frame, and may not be
# framed by anyone.
PAGE_CSP = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
    "connect-src 'self'; frame-src 'self'; frame-ancestors 'none'; form-action 'self'; "
    "base-uri 'none'; object-src 'none'"
)
# viser's client is one self-unpacking file: an inline script decompresses the app with a
# WebAssembly zstd decoder and inserts it as an inline module, and three.js loads meshes from
# blob: and data: URLs. Only this frame gets these allowances, and only the study pages of this
# server may embed it.
VIEWER_CSP = (
    "default-src 'self'; script-src 'self' 'unsafe-inline' 'wasm-unsafe-eval'; "
    "style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; font-src 'self' data:; "
    "connect-src 'self' ws: wss: data: blob:; worker-src 'self' blob:; "
    "frame-ancestors 'self'; base-uri 'none'; object-src 'none'"
)
# FastAPI's API docs (/docs, /redoc) are an inline script over Swagger UI or ReDoc from a CDN.
DOCS_PREFIXES = ("/docs", "/redoc")
DOCS_CSP = (
    "default-src 'self'; script-src 'self' 'unsafe-inline' https://cdn.jsdelivr.net; "
    "style-src 'self' 'unsafe-inline' https://cdn.jsdelivr.net https://fonts.googleapis.com; "
    "font-src 'self' https://fonts.gstatic.com; img-src 'self' data: https:; "
    "worker-src 'self' blob:; frame-ancestors 'none'; base-uri 'none'; object-src 'none'"
)
COMMON_HEADERS: tuple[tuple[bytes, bytes], ...] = (
    (b"x-content-type-options", b"nosniff"),
    (b"referrer-policy", b"no-referrer"),
    (b"cross-origin-opener-policy", b"same-origin"),
    (b"permissions-policy", b"camera=(), microphone=(), geolocation=()"),
)


class SecurityHeadersMiddleware:
    """Adds the CSP, framing and sniffing headers to every HTTP response."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        path = scope["path"]
        viewer = path.startswith(VIEWER_PREFIX)
        csp = VIEWER_CSP if viewer else DOCS_CSP if path.startswith(DOCS_PREFIXES) else PAGE_CSP
        extra = (
            (b"content-security-policy", csp.encode()),
            (b"x-frame-options", b"SAMEORIGIN" if viewer else b"DENY"),
            *COMMON_HEADERS,
        )

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                message["headers"] = [*message.get("headers", ()), *extra]
            await send(message)

        await self.app(scope, receive, send_with_headers)
