"""Section settings of a study reach the played motions, the stored plays and the export:
cut rule and timing per block, "from_start" replays, and the minimum section duration."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient
from sqlalchemy import select

from app.core.config import Settings
from app.experimenter.export import write_export
from app.main import create_app
from app.models import SectionPlay
from app.study.definition_loader import load_definition
from app.study.runtime import build_runtime
from tests.support.bot import walk
from tests.support.paths import SMALL_STUDY


def _study(tmp_path: Path, **study: str | float) -> Path:
    """The small study with these [study] settings added."""
    lines = "".join(f"{key} = {value!r}\n".replace("'", '"') for key, value in study.items())
    text = SMALL_STUDY.read_text(encoding="utf-8").replace(
        'block_order = "fixed"\n', f'block_order = "fixed"\n{lines}'
    )
    path = tmp_path / "study.toml"
    path.write_text(text, encoding="utf-8")
    return path


def _responses(client: TestClient, out: Path) -> list[dict[str, str]]:
    write_export(client.app.state.services.db, client.app.state.services.runtime, out)  # type: ignore[attr-defined]
    with (out / "responses.csv").open(encoding="utf-8", newline="") as f:
        return list(csv.DictReader(f))


def _fractions(row: dict[str, str]) -> tuple[float, ...]:
    names = ("start_time", "end_time", "start_path", "end_path")
    return tuple(float(row[f"section_{name}_fraction"]) for name in names)


def test_plays_store_what_they_showed_and_the_export_has_it(
    client: TestClient, tmp_path: Path
) -> None:
    walk(client)
    runtime = client.app.state.services.runtime  # type: ignore[attr-defined]
    rows = _responses(client, tmp_path / "out")
    assert rows
    for row in rows:
        motion = runtime.motion(row["block"], int(row["target_id"]), row["planner"])
        bounds = motion.trajectory.boundary_fractions()
        section = int(row["section"])
        # "continue": the play before a ranking ran from the previous pause to this one.
        expected = (*zip(bounds[section - 1], bounds[section], strict=True),)
        start_t, end_t, start_p, end_p = _fractions(row)
        assert (start_t, end_t) == pytest.approx(expected[0])
        assert (start_p, end_p) == pytest.approx(expected[1])
        assert 0 <= start_t < end_t < 1 and 0 <= start_p < end_p < 1
    with client.app.state.services.db.read() as session:  # type: ignore[attr-defined]
        plays = list(session.scalars(select(SectionPlay)))
    assert plays and all(p.end_time_fraction is not None for p in plays)
    assert {p.end_time_fraction for p in plays if p.section == 3} == {1.0}


def test_from_start_replays_from_the_home_pose_before_each_ranking(
    settings: Settings, tmp_path: Path
) -> None:
    study = _study(tmp_path, section_playback="from_start")
    with TestClient(create_app(settings.model_copy(update={"definition": study}))) as client:
        walk(client)
        runtime = client.app.state.services.runtime  # type: ignore[attr-defined]
        rows = _responses(client, tmp_path / "out")
    assert {int(r["section"]) for r in rows} == {1, 2}
    for row in rows:
        start_t, end_t, start_p, _ = _fractions(row)
        assert start_t == 0.0 and start_p == 0.0 and 0 < end_t < 1
    motion = next(iter(runtime.motions.values()))
    cut_1, cut_2 = (c.index for c in motion.trajectory.cuts)
    # Section 2 replays from the home pose up to the second cut; section 3 continues.
    np.testing.assert_array_equal(motion.section_samples(2), motion.arm_wxyz[: cut_2 + 1])
    np.testing.assert_array_equal(motion.rest_before(2), motion.arm_wxyz[0])
    np.testing.assert_array_equal(motion.section_samples(3), motion.arm_wxyz[cut_2:])
    assert motion.play_fractions(3)[0] == motion.trajectory.cuts[1].time_fraction
    assert cut_1 < cut_2


def test_blocks_are_cut_and_timed_by_their_settings(tmp_path: Path) -> None:
    text = _study(tmp_path, section_cut="arc_length").read_text(encoding="utf-8")
    text = text.replace("targets = [2]\n", 'targets = [2]\nsection_timing = "continuous"\n')
    (tmp_path / "study.toml").write_text(text, encoding="utf-8")
    definition = load_definition(tmp_path / "study.toml")
    runtime = build_runtime(definition, rate_hz=30.0, cache_dir=tmp_path / "cache")
    trajectory = runtime.motion("uncluttered", 2, "straight_line").trajectory
    # arc_length: thirds of the path; continuous: the arm passes the cuts at speed, so the
    # first third of the path takes more than a third of the time.
    half_step = 0.25 / 30 / 2  # m: the sample nearest the cut
    arc = [c.arc_fraction for c in trajectory.cuts]
    assert arc == pytest.approx([1 / 3, 2 / 3], abs=half_step / 0.3)
    assert trajectory.cuts[0].time_fraction > 0.38


def test_a_section_below_the_minimum_stops_the_study(tmp_path: Path) -> None:
    definition = load_definition(_study(tmp_path, min_section_duration=30.0))
    with pytest.raises(
        ValueError, match=r"straight_line: section 1 lasts \d\.\d\d s, .*\(minimum 30"
    ):
        build_runtime(definition, rate_hz=30.0, cache_dir=tmp_path / "cache")


def test_the_page_says_when_a_section_replays_from_the_start(tmp_path: Path) -> None:
    from app.study.flow import build_steps
    from app.study.step_pages import step_page

    for playback, expected in (("from_start", {1: True, 2: True, 3: False}),
                               ("continue", {1: False, 2: False, 3: False})):  # fmt: skip
        definition = load_definition(_study(tmp_path, section_playback=playback))
        plays = [s for s in build_steps(definition) if s.kind == "play"]
        assert {s.section: step_page(definition, s)["from_start"] for s in plays} == expected
