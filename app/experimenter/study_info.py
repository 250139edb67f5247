"""The study as the experimenter reviews it: its definition, hash, and each layout with xi."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from app.experimenter.exposure import (
    EXPOSURE_TOLERANCE,
    ExposureGap,
    PlannerExposure,
    exposure_gaps,
    study_exposure,
)
from app.study.runtime import StudyRuntime
from planners import CLUTTER_UNITS, CLUTTER_VARIANTS, clutteredness
from planners.layouts import LAYOUT_UNIT

MAX_SOURCE_CHARS = 50_000


@dataclass(frozen=True)
class BlockInfo:
    name: str
    layout: str
    description: str
    n_objects: int
    targets: tuple[str, ...]  # "label (name)"
    xi: tuple[tuple[str, float], ...]  # (clutteredness variant, xi), positions in metres


@dataclass(frozen=True)
class StudyInfo:
    name: str
    title: str
    hash: str
    source: str
    source_text: str | None
    planners: tuple[str, ...]
    n_sections: int
    rank_after_sections: tuple[int, ...]
    ranking_size: int
    block_order: str
    n_trials: int
    practice: str | None
    blocks: tuple[BlockInfo, ...]
    questions: tuple[str, ...]
    demographics: tuple[str, ...]
    exposure: tuple[PlannerExposure, ...] = ()  # per block x planner, the block's targets
    exposure_gaps: tuple[ExposureGap, ...] = ()  # where the planners' mean cut fractions differ
    exposure_tolerance: float = EXPOSURE_TOLERANCE

    @property
    def xi_units(self) -> dict[str, str]:
        """The unit of each variant's value (the published formula's: m², positions in m)."""
        return dict(CLUTTER_UNITS)


def _source_text(source: str) -> str | None:
    try:
        text = Path(source).read_text(encoding="utf-8")
    except OSError:
        return None
    return text[:MAX_SOURCE_CHARS]


def describe(runtime: StudyRuntime) -> StudyInfo:
    """The running study's definition, with xi of every layout under every variant."""
    definition = runtime.definition
    blocks = []
    for block in definition.blocks:
        layout = runtime.layouts[block.name]
        by_id = {obj.id: obj for obj in layout.objects}
        positions = [obj.position for obj in layout.objects]
        blocks.append(
            BlockInfo(
                name=block.name,
                layout=layout.name,
                description=layout.description,
                n_objects=len(layout.objects),
                targets=tuple(f"{by_id[t].label} ({by_id[t].name})" for t in block.targets),
                xi=tuple(
                    (v, clutteredness(positions, variant=v, unit=LAYOUT_UNIT))
                    for v in CLUTTER_VARIANTS
                ),
            )
        )
    practice = definition.practice
    exposure = study_exposure(runtime)
    return StudyInfo(
        name=definition.name,
        title=definition.title,
        hash=definition.hash,
        source=definition.source,
        source_text=_source_text(definition.source) if definition.source else None,
        planners=definition.planners,
        n_sections=definition.n_sections,
        rank_after_sections=definition.rank_after_sections,
        ranking_size=definition.ranking_size,
        block_order=definition.block_order,
        n_trials=definition.n_trials,
        practice=(
            f"block {practice.block}, target {practice.target}, planner {practice.planner}"
            if practice
            else None
        ),
        blocks=tuple(blocks),
        questions=tuple(f"{q.id}: {q.prompt}" for q in definition.questions),
        demographics=tuple(f"{q.id}: {q.prompt}" for q in definition.demographics),
        exposure=exposure,
        exposure_gaps=exposure_gaps(exposure),
    )
