"""The Pilot page's work: power simulations run, stored and drawn, and the simulated crowd.

A power simulation (``app.simulate.power``) runs as its own lowered-priority process
(``python -m app power``, which stores its result), so hundreds of simulated studies never slow
the participants' requests; ``PowerJobs`` starts it and reports its progress from the file the
process writes.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import matplotlib

matplotlib.use("Agg")  # before pyplot: no display, safe in server threads

from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from sqlalchemy.orm import Session  # noqa: E402

from app import crud  # noqa: E402
from app.core.resources import STUDIES_DIR  # noqa: E402
from app.experimenter.labels import planner_label  # noqa: E402
from app.simulate.power import ALPHA, PowerResult, TestKey  # noqa: E402

DPI = 110
TARGET_POWER = 0.8  # the dash-dotted line of the figure: the usual planning goal
SERVED_STUDY = ""  # the form's name of the served study file
NICENESS = 10  # the simulation's process yields the CPU to the server's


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


@dataclass(frozen=True)
class StoredPower:
    """A stored power simulation, as the page lists it."""

    id: int
    created_at: object
    observer: str
    ns: tuple[int, ...]
    runs: int
    seed: int
    seconds: float
    current_study: bool  # run on the study the server runs now
    study: str = ""  # its study file (study_label), "" when the result does not say


def stored_power(session: Session, *, study_hash: str, limit: int = 20) -> list[StoredPower]:
    """The latest stored power simulations, newest first."""
    return [
        StoredPower(
            id=row.id,
            created_at=row.created_at,
            observer=row.observer,
            ns=tuple(row.result.get("ns", ())),
            runs=row.runs,
            seed=row.seed,
            seconds=float(row.result.get("seconds", math.nan)),
            current_study=row.study_hash == study_hash,
            study=study_label(row.result["study_file"]) if row.result.get("study_file") else "",
        )
        for row in crud.power_runs(session, limit=limit)
    ]


def load_power(session: Session, *, run_id: int) -> PowerResult | None:
    """One stored power simulation's result, or None if there is no such run."""
    row = crud.get_power_run(session, run_id=run_id)
    return None if row is None else PowerResult.from_dict(row.result)


@dataclass(frozen=True)
class ComparedTest:
    """One test in two simulations: its power at each n of either (NaN: not run there)."""

    test: TestKey
    power: tuple[tuple[float, float], ...]  # per n of PowerComparison.ns: (first's, second's)
    effect: tuple[float, float]  # mean effect at each simulation's largest n


@dataclass(frozen=True)
class PowerComparison:
    """Two stored simulations side by side (e.g. the same study under two cut rules)."""

    first: PowerResult
    second: PowerResult
    ns: tuple[int, ...]  # every n of either, ascending
    tests: tuple[ComparedTest, ...]  # the first's tests in its order, then the second's others


def compare_power(first: PowerResult, second: PowerResult) -> PowerComparison:
    """Match the two simulations' tests by name and their powers by n (H1 and H2 only)."""
    ns = tuple(sorted(set(first.ns) | set(second.ns)))

    def table(result: PowerResult) -> dict[TestKey, tuple[dict[int, float], float]]:
        return {
            test: (
                {n: float(result.power[i, j]) for j, n in enumerate(result.ns)},
                float(result.effect[i, -1]),
            )
            for i, test in enumerate(result.tests)
            if test.hypothesis != "normality"
        }

    a, b = table(first), table(second)
    missing: tuple[dict[int, float], float] = ({}, math.nan)
    tests = tuple(
        ComparedTest(
            test=test,
            power=tuple(
                (a.get(test, missing)[0].get(n, math.nan), b.get(test, missing)[0].get(n, math.nan))
                for n in ns
            ),
            effect=(a.get(test, missing)[1], b.get(test, missing)[1]),
        )
        for test in dict.fromkeys([*a, *b])
    )
    return PowerComparison(first=first, second=second, ns=ns, tests=tests)


# The power figure's panels: (title, which tests). H1's two designs apart: the paper's
# Mann-Whitney on rankings, and the within-subjects Wilcoxon on participant means (added).
POWER_PANELS: tuple[tuple[str, Callable[[TestKey], bool]], ...] = (
    ("H1 clutter effect: Mann-Whitney U on rankings\n(treats rankings as independent, as the "
     "paper did)", lambda t: t.hypothesis == "H1" and t.test.startswith("Mann-Whitney")),
    ("H1 clutter effect: Wilcoxon on participant means\n(within subjects; added, not in the "
     "paper)", lambda t: t.hypothesis == "H1" and t.test.startswith("Wilcoxon")),
    ("H2 planner effect: Wilcoxon on participant means, paired\n{pair}",
     lambda t: t.hypothesis == "H2"),
)  # fmt: skip
# Line style per outcome: the legend under the figure says which is which.
LineStyle = Literal["-", "--", ":", "-."]
OUTCOME_STYLES: tuple[tuple[str, str, LineStyle], ...] = (
    ("first rank", "(first rank)", "--"),
    ("score", "", "-"),
    ("top-1 accuracy", "(top-1 accuracy)", ":"),
)
TARGET_COLOUR = "grey"
TARGET_LINE: LineStyle = "-."


def _outcome(test: TestKey) -> tuple[str, LineStyle]:
    """The outcome a test ran on and its line style."""
    for name, marker, style in OUTCOME_STYLES:
        if marker and marker in test.test:
            return name, style
    return "score", "-"


def power_figure(result: PowerResult) -> Figure:
    """Power against n, a panel per design of each hypothesis (H1 Mann-Whitney, H1 paired, H2;
    normality left out); colour: the planner (H1) or block (H2) and section; line style: the
    outcome; the target power dash-dotted. Every style is in a legend; the figure is marked as
    simulated (it is made of simulated observers only)."""
    panels = [(title, [i for i, t in enumerate(result.tests) if chosen(t)])
              for title, chosen in POWER_PANELS]  # fmt: skip
    panels = [(title, tests) for title, tests in panels if tests]
    fig = Figure(figsize=(5.6 * max(1, len(panels)), 6.2), layout="constrained")
    if not panels:
        ax = fig.add_subplot()
        ax.text(0.5, 0.5, "No H1 or H2 test ran", ha="center", va="center")
        ax.set_axis_off()
        return fig
    axes = fig.subplots(1, len(panels), squeeze=False, sharey=True)[0]
    for ax, (title, tests) in zip(axes, panels, strict=True):
        colours: dict[str, str] = {}
        for i in tests:
            test = result.tests[i]
            where = test.block if test.hypothesis == "H2" else planner_label(test.planner)
            cell = f"{where}, section {test.section}"
            colour = colours.setdefault(cell, f"C{len(colours)}")
            _, style = _outcome(test)
            ax.plot(result.ns, result.power[i], style, color=colour, marker="o", markersize=4)
        ax.axhline(TARGET_POWER, color=TARGET_COLOUR, linestyle=TARGET_LINE, linewidth=1)
        ax.set_ylim(-0.02, 1.02)
        ax.set_xscale("log")
        ax.minorticks_off()  # the sample sizes are the ticks
        ax.set_xticks(result.ns, [str(n) for n in result.ns])
        ax.set_xlabel("participants (n)")
        ax.set_ylabel(f"power (share of runs with p < {ALPHA})")
        ax.yaxis.set_tick_params(labelleft=True)
        pair = planner_label(result.tests[tests[0]].planner)  # H2: first- vs second-listed
        ax.set_title(title.format(pair=pair), size=9)
        # Colours under their own panel: inside it would hide the lines.
        handles = [Line2D([], [], color=c, marker="o", markersize=4, label=cell)
                   for cell, c in colours.items()]  # fmt: skip
        ax.legend(handles=handles, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14),
                  ncol=2, title="colour", title_fontsize=7)  # fmt: skip
    present = {_outcome(result.tests[i]) for _, tests in panels for i in tests}
    styles = [Line2D([], [], color="black", linestyle=style, label=f"outcome: {name}")
              for name, _, style in OUTCOME_STYLES if (name, style) in present]  # fmt: skip
    styles.append(Line2D([], [], color=TARGET_COLOUR, linestyle=TARGET_LINE, linewidth=1,
                         label=f"target power {TARGET_POWER}"))  # fmt: skip
    fig.legend(handles=styles, loc="outside lower center", ncol=len(styles), fontsize=8,
               title="line style", title_fontsize=8)  # fmt: skip
    fig.suptitle(f"{result.runs} simulated studies per n · observer {result.observer} · seed "
                 f"{result.seed}", size=9)  # fmt: skip
    fig.text(0.5, 0.55, "SIMULATED DATA", ha="center", va="center", rotation=20, fontsize=44,
             fontweight="bold", color="#c0392b", alpha=0.18, gid="simulated",
             zorder=10)  # fmt: skip
    return fig


def power_png(result: PowerResult) -> bytes:
    """The power figure as PNG bytes."""
    buffer = io.BytesIO()
    power_figure(result).savefig(buffer, format="png", dpi=DPI)
    return buffer.getvalue()


@dataclass(frozen=True)
class JobStatus:
    """The running (or last) power simulation started from the page."""

    running: bool
    done: int = 0
    total: int = 0
    failed: str | None = None  # the process's last error line when it failed


class PowerJobs:
    """One power simulation at a time, each a child process ``python -m app power``."""

    def __init__(self, *, work_dir: Path, environment: Mapping[str, str]) -> None:
        self._work_dir = work_dir
        self._environment = dict(environment)
        self._lock = threading.Lock()
        self._process: subprocess.Popen[bytes] | None = None
        self._progress = work_dir / "power-progress.txt"
        self._errors = work_dir / "power-errors.txt"

    def start(
        self,
        *,
        ns: Sequence[int],
        runs: int,
        seed: int,
        observer: str,
        definition: Path | None = None,
    ) -> bool:
        """Start a simulation (of the study file ``definition``, else the served one); False
        when one is running already."""
        with self._lock:
            if self._process is not None and self._process.poll() is None:
                return False
            self._work_dir.mkdir(parents=True, exist_ok=True)
            self._progress.write_text("0 0\n")
            command = [
                sys.executable, "-m", "app", "power", "--n", *(str(n) for n in ns),
                "--runs", str(runs), "--seed", str(seed), "--observer", observer,
                "--progress-file", str(self._progress),
            ]  # fmt: skip
            with self._errors.open("wb") as errors:
                self._process = subprocess.Popen(
                    command,
                    env={
                        **os.environ,
                        **self._environment,
                        **({"STUDY_DEFINITION": str(definition)} if definition else {}),
                    },
                    stdout=subprocess.DEVNULL,
                    stderr=errors,
                )
            # Lowered from here, not in the child before exec: the server runs threads, and
            # code between fork and exec in a threaded process is unsafe.
            with contextlib.suppress(OSError):  # it may have ended already
                current = os.getpriority(os.PRIO_PROCESS, self._process.pid)
                os.setpriority(os.PRIO_PROCESS, self._process.pid, current + NICENESS)
            return True

    def status(self) -> JobStatus:
        """Whether a simulation runs, how far it got, and why the last one failed (if so)."""
        with self._lock:
            process = self._process
        if process is None:
            return JobStatus(running=False)
        code = process.poll()
        done, total = _read_progress(self._progress)
        if code is None:
            return JobStatus(running=True, done=done, total=total)
        failed = None
        if code != 0:
            lines = self._errors.read_text(encoding="utf-8", errors="replace").strip().splitlines()
            failed = lines[-1] if lines else f"exit code {code}"
        return JobStatus(running=False, done=done, total=total, failed=failed)

    def wait(self, timeout_s: float) -> int | None:
        """Wait for the running simulation (tests); its exit code, None if still running."""
        with self._lock:
            process = self._process
        if process is None:
            return None
        deadline = time.monotonic() + timeout_s
        while process.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        return process.poll()

    def stop(self) -> None:
        """Stop a running simulation (the server shuts down)."""
        with self._lock:
            process = self._process
        if process is not None and process.poll() is None:
            process.terminate()
            try:
                process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                process.kill()


def _read_progress(path: Path) -> tuple[int, int]:
    try:
        done, total = path.read_text(encoding="utf-8").split()[:2]
        return int(done), int(total)
    except (OSError, ValueError):
        return 0, 0
