"""40 simulated observers walk the default study over HTTP; everything they did is in every
export, the command's summary is the analysis of the exported data, and they see the target
better after section 2 than after section 1."""

from __future__ import annotations

import csv
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from app.experimenter.analysis import CellSummary, Selection, analyse
from app.study.definition import DEFAULT_DEFINITION_PATH
from app.study.definition_loader import load_definition
from app.study.runtime import StudyRuntime
from tests.support.paths import REPO_ROOT

pytestmark = pytest.mark.slow

PEOPLE = 40
ROW = re.compile(r"^(\S+)\s+(\S+)\s+(\d+)\s+(\d+)\s+(\d\.\d{3})$", re.MULTILINE)


def _run(*args: str, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "app", *args], env=env, cwd=REPO_ROOT, capture_output=True,
        text=True, timeout=600,
    )  # fmt: skip


def _csv(path: Path) -> list[dict[str, str]]:
    with path.open(encoding="utf-8", newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def simulated(
    tmp_path_factory: pytest.TempPathFactory, plan_cache: Path, runtime: StudyRuntime
) -> tuple[str, Path]:
    """The command's output, and the export of the database it kept (the default study's
    motions from the run's plan cache)."""
    folder = tmp_path_factory.mktemp("simulated-study")
    kept = folder / "study.db"
    env = {
        **os.environ,
        "STUDY_DEFINITION": str(DEFAULT_DEFINITION_PATH),
        "STUDY_CACHE_DIR": str(plan_cache),
        "STUDY_DATABASE_URL": f"sqlite:///{kept}",
    }
    done = _run("simulate", "--participants", str(PEOPLE), "--observer", "goal_inference",
                "--seed", "11", "--keep-database", str(kept), env=env)  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr
    exported = _run("export", "--out", str(folder / "export"), env=env)
    assert exported.returncode == 0, exported.stderr
    return done.stdout, folder / "export"


def test_forty_walk_the_study_without_an_error(simulated: tuple[str, Path]) -> None:
    stdout, _ = simulated
    assert f"{PEOPLE} completed, 0 failed" in stdout
    assert re.search(r"Requests: \d+ \(\d+/s\), 0 5xx, 0 without response", stdout), stdout


def test_every_export_holds_them(simulated: tuple[str, Path]) -> None:
    _, export = simulated
    definition = load_definition()
    people = _csv(export / "participants.csv")
    assert len(people) == PEOPLE
    assert {(p["kind"], p["status"], p["excluded"]) for p in people} == {
        ("simulated", "completed", "false")
    }
    ids = {p["participant_id"] for p in people}
    responses = _csv(export / "responses.csv")
    per_person = definition.n_trials * len(definition.rank_after_sections)
    assert len(responses) == PEOPLE * per_person  # every trial's rankings, practice included
    assert {r["participant_id"] for r in responses} == ids
    assert {r["is_simulated"] for r in responses} == {"true"}
    assert all(r["rank_distance_score"] != "" for r in responses)
    for row in responses:  # what each play showed: from the pause before it to its cut
        assert (
            0 <= float(row["section_start_time_fraction"]) < float(row["section_end_time_fraction"])
        )
    for item in definition.questions + definition.demographics:  # every answer, per person
        assert all(p[item.id] != "" for p in people), item.id
    events = _csv(export / "events.csv")
    assert {e["participant_id"] for e in events} == ids
    assert {"enrolled", "playback_ended"} <= {e["kind"] for e in events}
    data = json.loads((export / "data.json").read_text(encoding="utf-8"))
    assert len(data["participants"]) == PEOPLE
    assert data["study_hash"] == definition.hash


@pytest.fixture(scope="module")
def cells(simulated: tuple[str, Path]) -> dict[tuple[str, str, int], CellSummary]:
    """The analysis of the exported files: its descriptives per block, planner and section."""
    _, export = simulated
    result = analyse(
        pd.read_csv(export / "responses.csv"),
        pd.read_csv(export / "participants.csv"),
        selection=Selection(include_simulated=True),
        models=False,
    )
    return {(c.block, c.planner, c.section): c for c in result.descriptives}


def test_the_summary_is_the_analysis_of_the_export(
    simulated: tuple[str, Path], cells: dict[tuple[str, str, int], CellSummary]
) -> None:
    stdout, _ = simulated
    printed = {
        (block, planner, int(section)): (int(n), float(top1))
        for block, planner, section, n, top1 in ROW.findall(stdout)
    }
    assert printed.keys() == cells.keys() and len(cells) == 8
    for key, (n, top1) in printed.items():
        assert n == cells[key].n
        assert top1 == pytest.approx(cells[key].accuracy, abs=5e-4 + 1e-9)  # printed to 3 places


def test_simulated_observers_see_more_after_section_2(
    cells: dict[tuple[str, str, int], CellSummary],
) -> None:
    for block, planner, _ in cells:
        first, second = cells[(block, planner, 1)], cells[(block, planner, 2)]
        assert second.mean_score < first.mean_score, (block, planner)
    mean = {s: sum(c.accuracy for k, c in cells.items() if k[2] == s) / 4 for s in (1, 2)}
    assert mean[2] > mean[1]
