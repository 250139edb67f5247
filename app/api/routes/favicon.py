"""`/favicon.ico`: a small icon drawn in code (a gold disc on the pages' blue), cached a day."""

from __future__ import annotations

import io
from functools import lru_cache

from fastapi import APIRouter, Response

router = APIRouter(tags=["pages"], include_in_schema=False)

ICON_SIZES = (16, 32, 48)
ICON_BLUE = (31, 94, 234, 255)  # the pages' accent colour
ICON_GOLD = (255, 190, 0, 255)  # the rank badges' gold


@lru_cache(maxsize=1)
def favicon_bytes() -> bytes:
    """An ICO file (16, 32 and 48 px), drawn once per process with Pillow."""
    from PIL import Image, ImageDraw

    size = max(ICON_SIZES)
    image = Image.new("RGBA", (size, size), (0, 0, 0, 0))
    draw = ImageDraw.Draw(image)
    draw.rounded_rectangle((0, 0, size - 1, size - 1), radius=size // 5, fill=ICON_BLUE)
    inset = size // 4
    draw.ellipse((inset, inset, size - 1 - inset, size - 1 - inset), fill=ICON_GOLD)
    buffer = io.BytesIO()
    image.save(buffer, format="ICO", sizes=[(s, s) for s in ICON_SIZES])
    return buffer.getvalue()


@router.get("/favicon.ico")
def favicon() -> Response:
    return Response(
        favicon_bytes(),
        media_type="image/x-icon",
        headers={"Cache-Control": "public, max-age=86400"},
    )
