"""The documentation holds together: every relative link reaches a file and, with an anchor, one
of its headings (GitHub's slugs); the planners README's example runs; docs/configuration.md is
what docs/configuration.py writes from the Settings fields."""

from __future__ import annotations

import importlib.util
import re
import unicodedata
from pathlib import Path
from types import ModuleType

import pytest
from pydantic import Field

ROOT = Path(__file__).resolve().parents[1]
PAGES = sorted(
    [ROOT / "README.md", ROOT / "CONTRIBUTING.md", ROOT / "planners" / "README.md"]
    + [ROOT / "bench" / "README.md"]
    + list((ROOT / "docs").glob("*.md"))
)
FENCE = re.compile(r"^(```|~~~)")
HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*#*\s*$")
INLINE_CODE = re.compile(r"`[^`]*`")
# [text](target) and ![alt](target), with an optional "title".
LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
EXTERNAL = re.compile(r"^[a-z][a-z0-9+.-]*:", re.IGNORECASE)  # http:, https:, mailto: ...


def prose_lines(text: str) -> list[str]:
    """The lines outside fenced code blocks."""
    lines, fenced = [], False
    for line in text.splitlines():
        if FENCE.match(line.strip()):
            fenced = not fenced
            continue
        if not fenced:
            lines.append(line)
    return lines


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: its text lower-cased, punctuation dropped, spaces to '-'."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # a link reads as its text
    text = re.sub(r"<[^>]+>", "", text).lower()
    kept = (
        c
        for c in text
        if c in " -_" or unicodedata.category(c)[0] in "LNM"  # letters, numbers, marks
    )
    return "".join(kept).replace(" ", "-")


def anchors(path: Path) -> set[str]:
    """Every heading's anchor in a Markdown file; repeated headings get -1, -2, ... as on GitHub."""
    seen: dict[str, int] = {}
    found: set[str] = set()
    for line in prose_lines(path.read_text(encoding="utf-8")):
        match = HEADING.match(line)
        if not match:
            continue
        base = slug(match.group(2))
        count = seen.get(base, 0)
        seen[base] = count + 1
        found.add(base if count == 0 else f"{base}-{count}")
    return found


def relative_links(path: Path) -> list[str]:
    """The link targets of a file that point into the repository (not URLs)."""
    targets = []
    for line in prose_lines(path.read_text(encoding="utf-8")):
        for target in LINK.findall(INLINE_CODE.sub("", line)):
            if not EXTERNAL.match(target):
                targets.append(target)
    return targets


def broken_links(path: Path) -> list[str]:
    """Each relative link of ``path`` whose file or heading does not exist, with the reason."""
    problems = []
    for target in relative_links(path):
        file_part, _, anchor = target.partition("#")
        linked = (path.parent / file_part).resolve() if file_part else path
        if not linked.exists():
            problems.append(f"{target}: no file {linked}")
        elif anchor:
            if linked.is_dir() or linked.suffix != ".md":
                problems.append(f"{target}: an anchor into a file that is not Markdown")
            elif anchor not in anchors(linked):
                problems.append(f"{target}: no heading '#{anchor}' in {linked.name}")
    return problems


# -- the checker itself ------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("heading", "expected"),
    [
        ("Running a study in eight steps", "running-a-study-in-eight-steps"),
        ("xi's formula and unit", "xis-formula-and-unit"),
        ("7. Erase on request", "7-erase-on-request"),
        ("`[blocks.viewer]`", "blocksviewer"),
        ("`[consent]` and `[instructions]`", "consent-and-instructions"),
        ("Before you run: exposure", "before-you-run-exposure"),
        ("The [planners](planners/README.md) library", "the-planners-library"),
        ("Größe & Maß", "größe--maß"),
        ("snake_case stays", "snake_case-stays"),
    ],
)
def test_a_heading_gets_githubs_anchor(heading: str, expected: str) -> None:
    assert slug(heading) == expected


def test_the_checker_finds_a_planted_broken_link(tmp_path: Path) -> None:
    (tmp_path / "other.md").write_text("# Other page\n\n## A section\n\n## A section\n")
    page = tmp_path / "page.md"
    page.write_text(
        "# Page\n\n## Here\n\n"
        "[fine](other.md) [fine too](other.md#a-section) [repeated](other.md#a-section-1)\n"
        "[here](#here) [web](https://example.org/x.md#nowhere) `[code](missing.md)`\n"
        "[no file](missing.md) [no heading](other.md#nowhere) [no local heading](#gone)\n"
        "![no picture](pictures/none.png)\n\n"
        "```\n[in a code block](also-missing.md)\n```\n"
    )
    problems = broken_links(page)
    assert len(problems) == 4, problems
    assert problems[0].startswith("missing.md: no file")
    assert problems[1] == "other.md#nowhere: no heading '#nowhere' in other.md"
    assert problems[2] == "#gone: no heading '#gone' in page.md"
    assert problems[3].startswith("pictures/none.png: no file")


def test_the_pages_are_found() -> None:
    names = {str(p.relative_to(ROOT)) for p in PAGES}
    assert {"README.md", "CONTRIBUTING.md", "docs/architecture.md", "bench/README.md"} <= names
    assert "planners/README.md" in names and "docs/configuration.md" in names


# -- the pages ---------------------------------------------------------------------------------


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_reaches_a_file_and_heading(page: Path) -> None:
    assert broken_links(page) == []


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_page_points_at_an_issue_tracker(page: Path) -> None:
    text = page.read_text(encoding="utf-8")
    assert not re.search(r"\bissues?\s*#?\d+|(?<![\w&])#\d+\b", text, re.IGNORECASE)


def test_the_readme_is_read_in_ten_minutes() -> None:
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 260
    commands = {"serve", "simulate", "export", "report", "power", "backup"}
    assert {c for c in commands if f"python -m app {c}" in "\n".join(lines)} == commands


def test_the_planners_readmes_example_runs(capsys: pytest.CaptureFixture[str]) -> None:
    text = (ROOT / "planners" / "README.md").read_text(encoding="utf-8")
    blocks = re.findall(r"^```python\n(.*?)^```", text, re.DOTALL | re.MULTILINE)
    assert blocks, "planners/README.md has no python example"
    for block in blocks:
        exec(compile(block, "planners/README.md", "exec"), {})  # as a reader runs it
    printed = capsys.readouterr().out
    assert "xi = 0.058 m²" in printed  # the value the example's comment promises
    assert "potential field:" in printed and "Bodden:" in printed


# -- the configuration page --------------------------------------------------------------------


def configuration_generator() -> ModuleType:
    path = ROOT / "docs" / "configuration.py"
    spec = importlib.util.spec_from_file_location("docs_configuration", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_configuration_page_is_generated_from_the_settings() -> None:
    generator = configuration_generator()
    committed = (ROOT / "docs" / "configuration.md").read_text(encoding="utf-8")
    assert committed == generator.render(), "run: python docs/configuration.py"
    for name in generator.Settings.model_fields:
        assert f"| `STUDY_{name.upper()}` |" in committed


def test_the_generator_refuses_a_setting_without_a_description(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    generator = configuration_generator()

    class Undocumented(generator.Settings):  # type: ignore[name-defined,misc]
        described: int = Field(default=1, description="Has one.")
        bare: int = 2

    monkeypatch.setattr(generator, "Settings", Undocumented)
    with pytest.raises(ValueError, match="Settings.bare has no Field"):
        generator.render()
