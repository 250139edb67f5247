"""The study files a power simulation can run on: the served one and the project's examples."""

from __future__ import annotations

from pathlib import Path

# The example studies a power simulation can run on besides the served one (its second file).
from app.core.resources import STUDIES_DIR

SERVED_STUDY = ""  # the form's name of the served study file


def study_label(source: str | Path | None) -> str:
    """A study file as the page names it: relative to the project when inside it."""
    if not source:
        return "(unknown study file)"
    path = Path(source).resolve()
    try:
        return str(path.relative_to(STUDIES_DIR.parent))
    except ValueError:
        return str(path)


def study_files(served: str | Path) -> dict[str, Path]:
    """The study files a power simulation can run on, by the name the form sends:
    ``SERVED_STUDY`` for the served one, then every ``studies/*.toml`` (not the served one)."""
    served_path = Path(served).resolve()
    files = {SERVED_STUDY: served_path}
    for path in sorted(STUDIES_DIR.glob("*.toml")):
        if path.resolve() != served_path:
            files[study_label(path)] = path.resolve()
    return files
