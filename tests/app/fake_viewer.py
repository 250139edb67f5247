"""A scripted stand-in for viser's browser client: connects, sends one camera message, reads.

It speaks the same protocol as the browser (subprotocol `viser-v<version>`, msgpack messages),
so the relay, the token binding and the hub are exercised without a browser.
"""

from __future__ import annotations

import msgspec
import viser
import websockets
from viser._messages import ViewerCameraMessage

SUBPROTOCOL = f"viser-v{viser.__version__}"


def camera_message() -> bytes:
    """The first message a browser sends; viser attaches the client after it."""
    message = ViewerCameraMessage(
        wxyz=(1.0, 0.0, 0.0, 0.0),
        position=(2.0, -0.4, 1.5),
        fov=1.0,
        near=0.01,
        far=100.0,
        image_height=720,
        image_width=1280,
        look_at=(0.5, -0.4, 0.9),
        up_direction=(0.0, 0.0, 1.0),
    )
    return msgspec.msgpack.encode(message.as_serializable_dict())


async def connect(url: str) -> websockets.ClientConnection:
    """Open the viewer websocket like a browser does and announce the camera."""
    ws = await websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None)
    await ws.send(camera_message())
    return ws
