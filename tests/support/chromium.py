"""Debian's Chromium, as the browser tests and the viewer benchmark launch it."""

from pathlib import Path

CHROMIUM = Path("/usr/bin/chromium")
# Headless as root, no GPU, and no background connections: this machine's network is closed.
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--enable-unsafe-swiftshader",
]
