"""Request hardening as pure ASGI middleware (no per-request task or copy): security headers
on every response, and a body limit answered before anything is read."""

from __future__ import annotations

import json

from starlette.types import ASGIApp, Message, Receive, Scope, Send

VIEWER_PREFIX = "/viewer/"
# The study pages load only their own scripts, styles and the viewer frame, and may not be
# framed by anyone.
PAGE_CSP = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
    "connect-src 'self'; frame-src 'self'; frame-ancestors 'none'; form-action 'self'; "
    "base-uri 'none'; object-src 'none'"
)
# viser's client: the page's inline script (the loader of app/viewer/client_bundle.py, or
# viser's own page, which unpacks itself into an inline
# module) compile a WebAssembly zstd decoder, the app compiles some code from strings at start-up
# (without 'unsafe-eval' it throws there), and three.js loads meshes from blob: and data: URLs.
# Only this frame gets these allowances, and only the study pages of this server may embed it.
VIEWER_CSP = (
    "default-src 'self'; script-src 'self' 'unsafe-inline' 'unsafe-eval' 'wasm-unsafe-eval'; "
    "style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; font-src 'self' data:; "
    "connect-src 'self' ws: wss: data: blob:; worker-src 'self' blob:; "
    "frame-ancestors 'self'; base-uri 'none'; object-src 'none'"
)
# The API docs (/docs, /redoc; app/api/routes/docs.py): scripts and styles of this server only;
# Swagger UI and ReDoc set styles inline, ReDoc runs a worker from a blob: URL.
DOCS_PREFIXES = ("/docs", "/redoc")
DOCS_CSP = (
    "default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; "
    "img-src 'self' data:; font-src 'self' data:; connect-src 'self'; worker-src 'self' blob:; "
    "frame-ancestors 'none'; form-action 'self'; base-uri 'none'; object-src 'none'"
)
COMMON_HEADERS: tuple[tuple[bytes, bytes], ...] = (
    (b"x-content-type-options", b"nosniff"),
    (b"referrer-policy", b"no-referrer"),
    (b"cross-origin-opener-policy", b"same-origin"),
    (b"permissions-policy", b"camera=(), microphone=(), geolocation=()"),
)


PROCESS_HEADER = b"x-study-process"
API_PREFIX = "/api/"
# The API's answers carry tokens, platform ids and answers: no cache (browser, proxy) keeps them.
NO_STORE = (b"cache-control", b"no-store")
HSTS = (b"strict-transport-security", b"max-age=31536000")


class SecurityHeadersMiddleware:
    """Adds the CSP, framing and sniffing headers to every HTTP response; `Cache-Control:
    no-store` to every API answer that sets no cache policy of its own; HSTS when the study is
    reached over https; and, where several processes serve one study (a `process_name` is
    given), the name of the one that answered (X-Study-Process)."""

    def __init__(
        self, app: ASGIApp, *, process_name: str | None = None, https: bool = False
    ) -> None:
        self.app = app
        self.common = (
            COMMON_HEADERS
            + (((PROCESS_HEADER, process_name.encode("ascii")),) if process_name else ())
            + ((HSTS,) if https else ())
        )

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
            *self.common,
        )

        api = path.startswith(API_PREFIX)

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = [*message.get("headers", ()), *extra]
                if api and not any(name.lower() == b"cache-control" for name, _ in headers):
                    headers.append(NO_STORE)
                message["headers"] = headers
            await send(message)

        await self.app(scope, receive, send_with_headers)


class BodyLimitMiddleware:
    """Refuses request bodies over the limit with a JSON 413 before the app parses them.

    A declared Content-Length over the limit is refused unread; a body sent without a length
    (chunked) is read up to the limit and refused once it passes it. Bodies within the limit are
    handed on whole (the API's bodies are small JSON documents).
    """

    def __init__(self, app: ASGIApp, *, max_body_bytes: int) -> None:
        self.app = app
        self.max_body_bytes = max_body_bytes
        self.body = json.dumps(
            {"detail": f"the request body is larger than the limit of {max_body_bytes} bytes"}
        ).encode()

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        if self._declared_length(scope) > self.max_body_bytes:
            await self._refuse(send)
            return
        parts: list[bytes] = []
        size = 0
        while True:
            message = await receive()
            if message["type"] != "http.request":  # the client went away
                return
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_body_bytes:
                await self._refuse(send)
                return
            parts.append(chunk)
            if not message.get("more_body", False):
                break
        body = b"".join(parts)
        whole: Message | None = {"type": "http.request", "body": body, "more_body": False}

        async def replay() -> Message:
            nonlocal whole
            if whole is not None:
                message, whole = whole, None
                return message
            return await receive()  # after the body: a disconnect, when it comes

        await self.app(scope, replay, send)

    async def _refuse(self, send: Send) -> None:
        headers = [
            (b"content-type", b"application/json"),
            (b"content-length", str(len(self.body)).encode()),
            (b"connection", b"close"),
        ]
        await send({"type": "http.response.start", "status": 413, "headers": headers})
        await send({"type": "http.response.body", "body": self.body})

    @staticmethod
    def _declared_length(scope: Scope) -> int:
        for name, value in scope["headers"]:
            if name == b"content-length":
                try:
                    return int(value)
                except ValueError:
                    return 0
        return 0
