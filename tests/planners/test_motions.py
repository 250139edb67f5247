"""Study motions: every study motion can be played, the disk cache, keys, workspace, CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import planners.motions as motions
from planners import (
    PLANNERS,
    MotionRequest,
    Timing,
    format_failures,
    keep_in_workspace,
    load_layout,
    study_motions,
)
from planners.__main__ import main as cli
from planners.report import format_report, score_motion

ROW = load_layout("uncluttered-row")
CLUTTER = load_layout("cluttered-tools")


@pytest.fixture(scope="module")
def cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("motion-cache")


@pytest.fixture(scope="module")
def all_motions(cache: Path) -> list:
    requests = [
        MotionRequest(layout, t, p)
        for layout in (ROW, CLUTTER)
        for t in layout.targets
        for p in PLANNERS
    ]
    return study_motions(requests, cache_dir=cache, progress=None)


def test_every_study_motion_is_playable(all_motions: list) -> None:
    # 2 layouts x all targets x 3 planners, with IK, continuity and section cuts.
    assert len(all_motions) == (5 + 10) * 3
    for motion in all_motions:
        trajectory = motion.trajectory
        target = motion.request.layout.by_id(motion.request.target_id).position
        np.testing.assert_allclose(trajectory.p_base_gripper[-1], target, atol=1e-9)
        assert np.abs(np.diff(trajectory.q, axis=0)).max() < 0.15
        assert len(trajectory.cuts) == 2
        assert trajectory.duration > 3.0  # sections long enough to watch
        assert motion.workspace_shift < 0.10


def test_every_compared_motion_is_valid(all_motions: list) -> None:
    # The study compares the potential field and Bodden's planner; the practice motion is the
    # row's straight line to object 3. Every one converges and clears the other objects.
    checked = [
        (m.request.title, m.validity())
        for m in all_motions
        if m.request.planner != "straight_line"
        or (m.request.layout is ROW and m.request.target_id == 3)
    ]
    assert len(checked) == (5 + 10) * 2 + 1
    assert format_failures(checked) == ""
    for m in all_motions:
        assert m.converged is (True if m.request.planner == "potential_field" else None)
    clearance = min(check.min_clearance for title, check in checked if "cluttered-tools" in title)
    assert clearance >= 0.03  # the layout's description: "at least 3 cm clear"


def test_a_warm_cache_returns_equal_motions_without_planning(
    all_motions: list, cache: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def refuse(*_args, **_kwargs):  # type: ignore[no-untyped-def]
        raise AssertionError("a warm cache must not plan")

    monkeypatch.setattr(motions, "compute_motion", refuse)
    again = study_motions([m.request for m in all_motions[:6]], cache_dir=cache, progress=None)
    for a, b in zip(again, all_motions[:6], strict=True):
        assert a.key == b.key
        np.testing.assert_array_equal(a.trajectory.q, b.trajectory.q)
        np.testing.assert_array_equal(a.path, b.path)
        assert a.trajectory.cuts == b.trajectory.cuts


def test_the_key_changes_with_every_input() -> None:
    request = MotionRequest(ROW, 1, "bodden")
    base = motions.motion_key(request, q_start=motions.Q_HOME_RIGHT, timing=Timing())
    variants = [
        motions.motion_key(
            MotionRequest(ROW, 2, "bodden"), q_start=motions.Q_HOME_RIGHT, timing=Timing()
        ),
        motions.motion_key(
            MotionRequest(ROW, 1, "straight_line"), q_start=motions.Q_HOME_RIGHT, timing=Timing()
        ),
        motions.motion_key(
            MotionRequest(ROW, 1, "bodden", {"w_G": 1.0}),
            q_start=motions.Q_HOME_RIGHT,
            timing=Timing(),
        ),
        motions.motion_key(request, q_start=motions.Q_HOME_RIGHT + 0.01, timing=Timing()),
        motions.motion_key(request, q_start=motions.Q_HOME_RIGHT, timing=Timing(rate_hz=60.0)),
        motions.motion_key(request, q_start=motions.Q_HOME_RIGHT, timing=Timing(peak_speed=0.2)),
    ]
    assert len({base, *variants}) == len(variants) + 1


def test_a_damaged_cache_file_is_planned_again(tmp_path: Path) -> None:
    request = MotionRequest(ROW, 3, "straight_line")
    (first,) = study_motions([request], cache_dir=tmp_path, progress=None)
    entry = tmp_path / "motions" / f"{first.key}.json"
    entry.write_text("{not json")
    (again,) = study_motions([request], cache_dir=tmp_path, progress=None)
    np.testing.assert_array_equal(again.trajectory.q, first.trajectory.q)
    assert json.loads(entry.read_text())["key"] == first.key


def test_progress_is_reported_while_planning(tmp_path: Path) -> None:
    import io

    stream = io.StringIO()
    study_motions([MotionRequest(ROW, 2, "straight_line")], cache_dir=tmp_path, progress=stream)
    assert "planning motions [" in stream.getvalue() and "1/1" in stream.getvalue()


def test_workspace_projection() -> None:
    shoulder = np.array([0.0, 0.0, 0.5])
    path = np.array([[0.5, 0.0, 0.1], [0.1, 0.0, 0.0], [0.0, -0.2, -0.1]])
    kept = keep_in_workspace(path, p_base_shoulder=shoulder, min_radius=0.3)
    np.testing.assert_allclose(kept[0], path[0])  # outside: untouched
    np.testing.assert_allclose(kept[1], [0.3, 0.0, 0.0])  # pushed out radially, height kept
    np.testing.assert_allclose(kept[2], [0.0, -0.3, -0.1])
    with pytest.raises(ValueError, match="shoulder axis"):
        keep_in_workspace(np.zeros((2, 3)), p_base_shoulder=shoulder)
    with pytest.raises(ValueError, match="shape"):
        keep_in_workspace(np.zeros((2, 2)), p_base_shoulder=shoulder)
    with pytest.raises(ValueError, match="min_radius"):
        keep_in_workspace(path, p_base_shoulder=shoulder, min_radius=0.0)


def test_request_errors() -> None:
    with pytest.raises(ValueError, match="unknown planner 'teleport'; valid planners"):
        MotionRequest(ROW, 1, "teleport")
    with pytest.raises(ValueError, match="no object with id 42"):
        MotionRequest(ROW, 42, "bodden")


def test_planner_failures_name_the_motion(tmp_path: Path) -> None:
    bad = MotionRequest(ROW, 1, "potential_field", {"k_update": -1.0})
    with pytest.raises(ValueError, match="uncluttered-row target 1 potential_field"):
        study_motions([bad], cache_dir=tmp_path, progress=None)


def test_report_scores(all_motions: list) -> None:
    scores = [score_motion(m) for m in all_motions]
    assert all(0.0 <= s.legibility <= 1.0 for s in scores)
    assert all(
        1 <= r <= len(ROW.objects) or s.layout != ROW.name for s in scores for r in s.observer_ranks
    )
    text = format_report([ROW, CLUTTER], scores)
    assert "clutteredness xi" in text and "cluttered-tools" in text and "bodden" in text


def test_report_lists_every_motion(all_motions: list) -> None:
    scores = [score_motion(m) for m in all_motions]
    for score, motion in zip(scores, all_motions, strict=True):
        trajectory = motion.trajectory
        assert score.converged == motion.converged
        assert score.min_clearance == motion.validity().min_clearance
        assert score.cut_time_fractions == tuple(c.time_fraction for c in trajectory.cuts)
        assert score.cut_arc_fractions == tuple(c.arc_fraction for c in trajectory.cuts)
        assert len(score.section_durations) == 3
        assert sum(score.section_durations) == pytest.approx(trajectory.duration)
        assert all(d > 0 for d in score.section_durations)
    lines = format_report([ROW, CLUTTER], scores).splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("per motion"))
    rows = lines[start + 2 : start + 2 + len(scores)]
    assert len(rows) == len(scores)
    s = next(s for s in scores if s.layout == CLUTTER.name and s.planner == "potential_field")
    row = next(r for r in rows if r.split()[:3] == [CLUTTER.name, s.target_label, s.planner])
    assert row.split()[3] == "yes"  # converged
    assert f"{100 * s.min_clearance:.1f}" in row
    assert " ".join(f"{v:.2f}" for v in s.cut_time_fractions) in row
    assert " ".join(f"{v:.2f}" for v in s.cut_arc_fractions) in row
    assert " ".join(f"{v:.1f}" for v in s.section_durations) in row
    assert f"{s.legibility:.3f}" in row
    assert row.endswith("yes")  # valid
    straight = [r for r in rows if "straight_line" in r and r.split()[0] == CLUTTER.name]
    assert any("NO: the gripper" in r for r in straight)  # straight lines clip the clutter
    invalid = sum(1 for s in scores if s.failures)
    assert lines[start + 2 + len(scores)].strip().startswith(f"{invalid} of {len(scores)}")


def test_cli_plot_report_cache_and_errors(
    cache: Path, all_motions: list, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert (
        cli(
            [
                "--cache-dir",
                str(cache),
                "plot",
                "cluttered-tools",
                "--targets",
                "8",
                "10",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    for name in ("cluttered-tools-top.png", "cluttered-tools-side.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert cli(["--cache-dir", str(cache), "report"]) == 0
    out = capsys.readouterr().out
    assert "1.0000" in out  # the row's paper xi
    assert cli(["--cache-dir", str(cache), "cache", "uncluttered-row"]) == 0
    assert "15 motions ready" in capsys.readouterr().out
    assert cli(["--cache-dir", str(cache), "plot", "nope"]) == 2
    assert "unknown layout 'nope'" in capsys.readouterr().err
    assert cli(["--cache-dir", str(cache), "plot", "uncluttered-row", "--targets", "9"]) == 2


def test_every_planner_has_one_display_name() -> None:
    from planners import PLANNER_NAMES, PLANNERS, planner_name

    assert set(PLANNER_NAMES) == set(PLANNERS)
    assert len(set(PLANNER_NAMES.values())) == len(PLANNER_NAMES)  # one name per planner
    assert planner_name("potential_field") == "Potential field (entropy-scaled)"
    assert planner_name("bodden") == "Bodden et al."
    assert planner_name("straight_line") == "Straight line"
    assert planner_name("someone_elses") == "someone_elses"  # unknown: shown as it is
