"""Every column of every export file, defined once: the writers take their headers from here
and codebook.csv is this list. File and column names are a stable interface."""

from __future__ import annotations

from dataclasses import dataclass

from app.vocabulary import ParticipantKind, ParticipantStatus

TIME_FORMAT = "ISO 8601, UTC, e.g. 2026-12-15T14:03:07.123Z"


@dataclass(frozen=True)
class Column:
    name: str
    type: str  # string, integer, number, boolean, time, json
    description: str
    unit: str = ""
    allowed: str = ""


def _kinds() -> str:
    return "|".join(ParticipantKind)


def _statuses() -> str:
    return "|".join(ParticipantStatus)


PARTICIPANT_ID = Column(
    "participant_id",
    "string",
    "Stable pseudonymous id of the participant (P + their number); never the link's token",
)


def response_columns(ranking_size: int) -> tuple[Column, ...]:
    """responses.csv: one row per ranking (practice included and flagged)."""
    ranks = range(1, ranking_size + 1)
    return (
        PARTICIPANT_ID,
        Column("kind", "string", "Who the participant is", allowed=_kinds()),
        Column(
            "is_pilot", "boolean", "kind is pilot (the signed pilot link)", allowed="true|false"
        ),
        Column("is_simulated", "boolean", "kind is simulated", allowed="true|false"),
        Column("is_excluded", "boolean", "Excluded by an experimenter (stays in the data)",
               allowed="true|false"),
        Column("is_practice", "boolean", "The practice trial", allowed="true|false"),
        Column("trial_index", "integer",
               "Position of the trial in the participant's schedule (0 = practice, if any), "
               "as the API names trials"),
        Column("trial_number", "integer",
               "1-based number among the analysed trials (empty for the practice trial)"),
        Column("block", "string", "The block (table layout) of the trial"),
        Column("layout", "string", "The layout's name (loadable with planners.load_layout)"),
        Column("xi", "number", "Clutteredness of the layout (variant named in study.json)"),
        Column("target", "string", "Label of the object the robot reached for"),
        Column("target_id", "integer", "Object id of the target in the layout"),
        Column("planner", "string", "The planner of the motion"),
        Column("section", "integer", "The section after which the ranking was made (from 1)"),
        Column("section_end_time_fraction", "number",
               "Where the section ended (the robot paused there for the ranking), as a fraction "
               "of the motion's duration", unit="1"),
        Column("section_end_path_fraction", "number",
               "Where the section ended, as a fraction of the gripper path's length", unit="1"),
        Column("section_start_time_fraction", "number",
               "Where the play before the ranking started, as a fraction of the motion's "
               "duration: the previous pause, or 0 when it replayed from the home pose "
               "(section_playback = from_start)", unit="1"),
        Column("section_start_path_fraction", "number",
               "Where the play before the ranking started, as a fraction of the gripper path's "
               "length", unit="1"),
        *(Column(f"rank_{k}", "string", f"Label of the object ranked {k}") for k in ranks),
        *(Column(f"rank_{k}_id", "integer", f"Object id ranked {k}") for k in ranks),
        Column("target_rank", "integer", "Rank given to the target (empty when not ranked)"),
        Column("correct", "boolean", "Rank 1 is the target (top-1 accuracy)", allowed="true|false"),
        Column("rank_distance_score", "number",
               "The paper's score: sum over the ranks before the target's of the x-y distance "
               "from the guessed object to the target, divided by the mean x-y distance from the "
               "target to every other object of the layout; 0 when rank 1 is the target; when "
               "the target is not ranked, the sum over all ranks", unit="1 (balanced distance)"),
        Column("rank_distance_complete", "boolean",
               "false when the target was not ranked (the score then sums every rank)",
               allowed="true|false"),
        *(Column(f"balanced_distance_{k}", "number",
                 f"x-y distance from the object ranked {k} to the target over the mean distance "
                 "from the target to the other objects (the paper's Figs. 4-5)", unit="1")
          for k in ranks),
        Column("response_ms", "integer",
               "Server time from the section's end (the step's start) to the ranking", unit="ms"),
        Column("client_response_ms", "integer", "The page's own measure of the same", unit="ms"),
        Column("played_at", "time", f"When the section started playing; {TIME_FORMAT}"),
        Column("submitted_at", "time", f"When the ranking was stored; {TIME_FORMAT}"),
    )  # fmt: skip


PARTICIPANT_COLUMNS: tuple[Column, ...] = (
    PARTICIPANT_ID,
    Column("kind", "string", "Who the participant is", allowed=_kinds()),
    Column("status", "string", "How far they got", allowed=_statuses()),
    Column("excluded", "boolean", "Excluded by an experimenter", allowed="true|false"),
    Column("exclusion_reason", "string", "The experimenter's reason (empty if not excluded)"),
    Column("block_order", "string", "Their blocks in the order they saw them, joined by ;"),
    Column("seed", "integer", "Seed of their schedule (with the study hash it reproduces it)"),
    Column("study_hash", "string", "SHA-256 of the study definition they were enrolled under"),
    Column("started", "time", f"Enrolment; {TIME_FORMAT}"),
    Column("completed", "time", f"Completion or declining (empty otherwise); {TIME_FORMAT}"),
    Column("duration_s", "number", "From enrolment to completion (empty otherwise)", unit="s"),
    Column("external_id", "string",
           "The recruitment platform's id as PARAMETER:value, or its keyed hash (export "
           "without --with-external-ids)"),
    Column("check_webgl", "boolean", "The browser check found WebGL", allowed="true|false"),
    Column("check_width", "integer", "Browser window width at the check", unit="px"),
    Column("check_height", "integer", "Browser window height at the check", unit="px"),
    Column("check_software_gl", "boolean",
           "The browser draws WebGL in software (SwiftShader, llvmpipe): its 3D view had no "
           "multisampling under viewer.antialias = \"auto\" and may have played the motions "
           "at fewer frames/s; empty where the browser did not say", allowed="true|false"),
    Column("user_agent", "string", "The browser's user agent"),
)  # fmt: skip

EVENT_COLUMNS: tuple[Column, ...] = (
    PARTICIPANT_ID,
    Column("at", "time", f"When it happened (server clock); {TIME_FORMAT}"),
    Column("kind", "string", "What happened (enrolled, playback_started, camera_changed, ...)"),
    Column("detail", "json", "Details of the event as a JSON object"),
)

ANALYSIS_COLUMNS: tuple[Column, ...] = (
    Column("hypothesis", "string", "normality, H1 (clutter effect), H2 (planner effect), or the "
           "mixed models (added, not in the paper)"),
    Column("block", "string", "The block tested (all: the test spans blocks)"),
    Column("planner", "string", "The planner tested (all: the test spans planners)"),
    Column("section", "string", "The section after which the rankings were made (all: every)"),
    Column("test", "string", "The test and its outcome (Shapiro-Wilk; Mann-Whitney U: the "
           "score, Mann-Whitney U (first rank), Mann-Whitney U (top-1 accuracy); Wilcoxon "
           "signed-rank (mean score | first rank | top-1 accuracy)) or the model (mixed linear, "
           "mixed logistic)"),
    Column("term", "string", "The model term (empty for tests)"),
    Column("statistic", "number", "The test statistic, or the model term's coefficient"),
    Column("p_value", "number", "Two-sided p value (Wald for the linear model's terms)"),
    Column("p_holm", "number", "p value Holm-corrected over its family (all H1; all H2 tests)"),
    Column("effect_size", "number", "Rank-biserial correlation; positive: the first-named "
           "condition (block: the first; planner: the study's first-listed) has the higher "
           "values (score and first rank: worse; top-1 accuracy: better)"),
    Column("ci_low", "number", "Lower end of the coefficient's 95 % interval (models)"),
    Column("ci_high", "number", "Upper end of the coefficient's 95 % interval (models)"),
    Column("n", "integer", "Observations: rankings, or pairs of participant means"),
    Column("note", "string", "Why a test was not run, or what a fit reported"),
    Column("origin", "string", "The paper's test (and its reading, the first rank: the "
           "balanced distance of the rank-1 guess; Mann-Whitney treats rankings as independent, "
           "as the paper did), or added, not in the paper (H1 paired on participant means, the "
           "mixed models)"),
)  # fmt: skip

SELECTION_COLUMNS: tuple[Column, ...] = (
    Column("selection", "string", "Whose rankings were analysed, in words (the same on every "
           "row of the file)"),
    Column("include_pilots", "boolean", "Pilot participants were analysed too "
           "(--include-pilots)", allowed="true|false"),
    Column("include_simulated", "boolean", "Simulated participants were analysed too "
           "(--include-simulated)", allowed="true|false"),
    Column("include_excluded", "boolean", "Excluded participants were analysed too "
           "(--include-excluded)", allowed="true|false"),
    Column("include_incomplete", "boolean", "Participants who had not completed (in progress, "
           "declined) were analysed too (--include-incomplete); otherwise completed ones only",
           allowed="true|false"),
    Column("selection_note", "string", "Empty when rankings matched the selection; otherwise "
           "who exists and which switch includes them (then the file's only row, if it has no "
           "other, holds nothing else)"),
)  # fmt: skip


def descriptive_columns(ranking_size: int) -> tuple[Column, ...]:
    """descriptives.csv: the Analysis page's descriptives, one row per block x planner x
    section of the analysed (selected, non-practice, scored) rankings."""
    ranks = range(1, ranking_size + 1)
    return (
        Column("block", "string", "The block (table layout)"),
        Column("planner", "string", "The planner of the motions"),
        Column("section", "integer", "The section after which the rankings were made"),
        Column("n", "integer", "Rankings in this cell"),
        Column("n_participants", "integer", "Participants with rankings in this cell"),
        Column("n_correct", "integer", "Rankings whose rank 1 is the target"),
        Column("accuracy", "number", "Top-1 accuracy: n_correct / n", unit="1"),
        Column("accuracy_low", "number", "Lower end of its 95 % Wilson interval", unit="1"),
        Column("accuracy_high", "number", "Upper end of its 95 % Wilson interval", unit="1"),
        Column("mean_score", "number", "Mean rank-distance score (lower is better)",
               unit="1 (balanced distance)"),
        Column("median_score", "number", "Median rank-distance score",
               unit="1 (balanced distance)"),
        Column("n_incomplete", "integer",
               "Rankings without the target (their score sums every rank)"),
        *(Column(f"mean_balanced_distance_{k}", "number",
                 f"Mean balanced distance of the guess at rank {k} (the paper's Figs. 4-5)",
                 unit="1") for k in ranks),
        *SELECTION_COLUMNS,
    )  # fmt: skip


CODEBOOK_COLUMNS: tuple[Column, ...] = (
    Column("file", "string", "The export file"),
    Column("name", "string", "The column"),
    Column("type", "string", "string, integer, number, boolean, time or json",
           allowed="string|integer|number|boolean|time|json"),
    Column("unit", "string", "Unit of a number"),
    Column("allowed", "string", "Allowed values, separated by |"),
    Column("description", "string", "What the column holds"),
)  # fmt: skip
