"""The Pilot page's power simulation job: one child process at a time, its progress and failure.

A power simulation runs as its own lowered-priority process (``python -m app power``, which
stores its result), so hundreds of simulated studies never slow the participants' requests;
``PowerJobs`` starts it and reports its progress from the file the process writes.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

NICENESS = 10  # the simulation's process yields the CPU to the server's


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
