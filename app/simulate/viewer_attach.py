"""What a scripted participant's 3D view sends to attach: viser's subprotocol and a camera.

The walker (`app.simulate.walker`) opens a view as the page's iframe does when the server holds
a section for one; the first camera message attaches it.
"""

from __future__ import annotations

from typing import Any

import msgspec
import viser
from viser._messages import ViewerCameraMessage
from websockets.typing import Subprotocol

from app.viewer.camera import Vec3

SUBPROTOCOL = Subprotocol(f"viser-v{viser.__version__}")
DEFAULT_POSITION = (2.0, -0.4, 1.5)
DEFAULT_LOOK_AT = (0.5, -0.4, 0.9)


def encode(message: Any) -> bytes:
    """A viser message as the browser sends it (msgpack of its serializable dict)."""
    return msgspec.msgpack.encode(message.as_serializable_dict())


def camera_message(position: Vec3 = DEFAULT_POSITION, look_at: Vec3 = DEFAULT_LOOK_AT) -> bytes:
    """The camera message a browser sends after every camera change (the first one attaches)."""
    message = ViewerCameraMessage(
        wxyz=(1.0, 0.0, 0.0, 0.0),
        position=position,
        fov=1.0,
        near=0.01,
        far=100.0,
        image_height=720,
        image_width=1280,
        look_at=look_at,
        up_direction=(0.0, 0.0, 1.0),
    )
    return encode(message)
