"""Which server process a section's play belongs to (several processes may serve one study)."""

from __future__ import annotations


def played_elsewhere(play_process: str | None, process: str | None) -> bool:
    """Whether a play is another server process's (a process knows only its own players).

    With `process` None (one process, or tests), every play is this process's."""
    return process is not None and play_process != process
