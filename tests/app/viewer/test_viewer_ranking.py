"""Rank badges in the hub: kept per participant, pushed to its viewers, cleared by a new table.

That the view draws them is checked against a real viser server in test_viewer_interaction.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from app.viewer.hub import PlaybackHub, ViewState
from tests.support.hub_fakes import Silent


class RankingClient:
    def __init__(self) -> None:
        self.rankings: list[list[int]] = []
        self.layouts: list[object] = []

    def show_layout(self, layout: object) -> None:
        self.layouts.append(layout)

    def set_arm(self, arm_wxyz: np.ndarray) -> None: ...

    def show_ranking(self, ranking: list[int]) -> None:
        self.rankings.append(list(ranking))


def rest(layout: str = "row") -> ViewState:
    return ViewState(layout=layout, arm_wxyz=np.zeros((7, 4)))


def make_hub() -> PlaybackHub:
    return PlaybackHub(
        rate_hz=10.0,
        speed=1.0,
        require_viewer=True,
        listener=Silent(),
        view_provider=lambda token: rest() if token.startswith("known") else None,
    )


def test_a_ranking_reaches_the_participants_viewers_only() -> None:
    hub = make_hub()
    a1, a2, b = RankingClient(), RankingClient(), RankingClient()
    hub.attach("known-a", a1)
    hub.attach("known-a", a2)
    hub.attach("known-b", b)
    assert a1.rankings == []  # nothing ranked yet: nothing sent
    hub.show_ranking("known-a", [3, 1])
    hub.show_ranking("known-a", [3, 1, 4])
    assert a1.rankings == a2.rankings == [[3, 1], [3, 1, 4]]
    assert b.rankings == []
    assert hub.ranking("known-a") == (3, 1, 4)


def test_a_reconnecting_viewer_shows_the_ranking_again() -> None:
    hub = make_hub()
    hub.show_ranking("known-a", [2, 5])  # before any viewer: kept
    late = RankingClient()
    hub.attach("known-a", late)
    assert late.rankings == [[2, 5]]


def test_a_new_layout_clears_the_ranking() -> None:
    hub = make_hub()
    client = RankingClient()
    hub.attach("known-a", client)
    hub.show_ranking("known-a", [1])
    hub.show("known-a", rest())  # same table: the ranking stays
    assert hub.ranking("known-a") == (1,)
    hub.show("known-a", rest("clutter"))
    assert client.layouts == ["clutter"]  # the view drops its badges with the old objects
    assert hub.ranking("known-a") == ()
    again = RankingClient()
    hub.attach("known-a", again)
    assert again.rankings == []


def test_unknown_participants_and_failing_viewers() -> None:
    class Broken(RankingClient):
        def show_ranking(self, ranking: list[int]) -> None:
            raise ConnectionError("gone")

    hub = make_hub()
    with pytest.raises(KeyError, match="unknown participant"):
        hub.show_ranking("stranger", [1])
    good = RankingClient()
    hub.attach("known-a", good)
    hub.attach("known-a", Broken())
    hub.show_ranking("known-a", [4])
    assert good.rankings == [[4]]
    assert hub.viewer_count("known-a") == 1
