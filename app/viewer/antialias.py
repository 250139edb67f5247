"""The 3D view's multisampling choices (a study file's ``viewer.antialias``).

"auto": on, except where the browser draws WebGL in software (SwiftShader, llvmpipe), where a
multisampled frame of the robot takes about three times as long (0.28 s instead of 0.09 s in
headless Chromium) and the motion would play at a few frames/s.
"""

from __future__ import annotations

ANTIALIAS_CHOICES: tuple[str, ...] = ("auto", "always", "never")
DEFAULT_ANTIALIAS = "auto"
