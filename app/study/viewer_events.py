"""What participants do in their 3D view, stored as events (called on the viewer's threads)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from app import crud
from app.core.db import Database
from app.viewer.camera import Camera
from app.viewer.hub import is_preview_token
from app.viewer.picks import PickBoard
from app.vocabulary import EventKind


@dataclass(frozen=True)
class ViewerEventLog:
    """Logs viewer attach/detach, 3D clicks (also kept for the page) and camera moves.

    Experimenters' previews are nobody's views: whatever they report is dropped unlogged (the
    viewer server does not report them either).
    """

    db: Database
    picks: PickBoard
    # The label of an object of the table the participant sees now (for the log's readers).
    label_of: Callable[[str, int], str | None] = lambda _token, _object_id: None

    def _log(self, token: str, kind: EventKind, detail: dict[str, Any]) -> None:
        if is_preview_token(token):
            return

        def write() -> None:
            with self.db.write() as session:
                participant = crud.get_participant_row(session, token=token)
                if participant is not None:
                    crud.add_event(session, participant_id=participant.id, kind=kind, detail=detail)

        self.db.call(write)

    def viewer(self, token: str, kind: EventKind, client_id: int) -> None:
        """A viewer attached or detached."""
        self._log(token, kind, {"client": client_id})

    def pick(self, token: str, object_id: int) -> None:
        """An object was clicked: the page picks it up by polling, and the click is logged."""
        if is_preview_token(token):
            return
        seq = self.picks.add(token, object_id)
        detail: dict[str, Any] = {"object": object_id, "seq": seq}
        label = self.label_of(token, object_id)
        if label is not None:
            detail["label"] = label
        self._log(token, EventKind.OBJECT_CLICKED, detail)

    def camera(self, token: str, client_id: int, camera: Camera) -> None:
        """The camera moved (throttled by the viewer server)."""
        self._log(
            token,
            EventKind.CAMERA_CHANGED,
            {
                "client": client_id,
                "position": list(camera.position),
                "look_at": list(camera.look_at),
            },
        )
