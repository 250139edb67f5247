"""The 3D view's page: viser's client (app/viewer/client_bundle.py) with the frame's own scripts
and styles first in <head>, so they run before viser's.

They are static files under static/viewer/, served and cached like the other static assets:
frame.css hides viser's developer panels, frame.js makes the frame behave inside the
participant's page (focus, "drawn" and "click" signals), lock-camera.js keeps viser's camera
controls from the participant when the study locks the camera, and antialias.js asks for a
context without multisampling where WebGL draws in software. A script's parameters travel in its
``data-`` attributes.
"""

from __future__ import annotations

import re
from functools import lru_cache

from app.viewer.antialias import ANTIALIAS_CHOICES, DEFAULT_ANTIALIAS
from app.viewer.camera import Camera
from app.viewer.client_bundle import VISER_CLIENT_HTML, viser_client

STATIC_URL = "/static/viewer/"  # static/viewer/ as the server mounts it
# frame.js tells the page the scene is drawn once a frame has at least this many triangles (the
# table and its objects, not only the floor grid).
SCENE_TRIANGLES = 200
HEAD_PATCH = (
    f'<link rel="stylesheet" href="{STATIC_URL}frame.css">'
    f'<script src="{STATIC_URL}frame.js" data-triangles="{SCENE_TRIANGLES}"></script>'
)
LOCK_CAMERA_PATCH = f'<script src="{STATIC_URL}lock-camera.js"></script>'
ANTIALIAS_PATCH = f'<script src="{STATIC_URL}antialias.js" data-mode="{{mode}}"></script>'
PRELOAD_URL = re.compile(r"/[A-Za-z0-9._/-]+")  # goes into an attribute: nothing to escape


def camera_query(camera: Camera) -> str:
    """The viewer page's query that opens viser's client at this camera (world frame).

    viser's client moves its camera to its initial pose once, when its controls are ready;
    that can come after the server has set the view's camera, which it then undoes. Naming the
    pose in the page's URL makes the initial pose the one wanted (URL parameters win).
    """
    position, look_at = camera.position, camera.look_at
    numbers = [*position, *look_at]
    if len(numbers) != 6 or not all(isinstance(v, int | float) for v in numbers):
        raise ValueError("a camera is a position and a look-at point, 3 numbers each")
    as_text = [",".join(f"{v:.4f}" for v in vector) for vector in (position, look_at)]
    return (
        f"?initialCameraPosition={as_text[0]}&initialCameraLookAt={as_text[1]}"
        "&initialCameraUp=0,0,1"
    )


def viewer_html(
    lock_camera: bool = False, preload: str | None = None, antialias: str = DEFAULT_ANTIALIAS
) -> bytes:
    """viser's client page (app/viewer/client_bundle.py) with HEAD_PATCH (and LOCK_CAMERA_PATCH,
    ANTIALIAS_PATCH) first in <head>.

    `preload` is the URL of the robot's mesh data: the browser fetches it while viser's client
    unpacks and connects (about a second), so the meshes draw as soon as their GLBs arrive.
    `antialias`: "always" keeps viser's multisampling, "never" turns it off, "auto" turns it
    off where the browser renders WebGL in software.
    """
    if preload is not None and not PRELOAD_URL.fullmatch(preload):
        raise ValueError(f"preload must be a same-origin path, got {preload!r}")
    if antialias not in ANTIALIAS_CHOICES:
        raise ValueError(
            f"antialias must be one of {', '.join(ANTIALIAS_CHOICES)}, got {antialias!r}"
        )
    return _patched_client(bool(lock_camera), preload, antialias)


@lru_cache(maxsize=16)
def _patched_client(lock_camera: bool, preload: str | None, antialias: str) -> bytes:
    patch = HEAD_PATCH + (LOCK_CAMERA_PATCH if lock_camera else "")
    if antialias != "always":
        patch += ANTIALIAS_PATCH.format(mode=antialias)
    if preload is not None:
        # three.js's FileLoader fetches in cors mode with same-origin credentials: a preload
        # with crossorigin="anonymous" is the one its request matches.
        patch += f'<link rel="preload" href="{preload}" as="fetch" crossorigin="anonymous">'
    client = viser_client()
    if client is not None:  # the small page whose script, styles and decoder browsers cache
        return client.page(patch).encode("utf-8")
    html = VISER_CLIENT_HTML.read_text(encoding="utf-8")
    head = html.index("<head>") + len("<head>")
    return (html[:head] + patch + html[head:]).encode("utf-8")
