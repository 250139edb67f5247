"""What the server benchmarks share about the processes they start: CPU seconds from /proc, and
the options that put several study processes behind nginx (tests/support/proxy.py)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

MAX_PROCESSES = 8


def cpu_seconds(pid: int) -> float:
    """User and system CPU seconds of one process so far."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def tree_cpu_seconds(pid: int) -> float:
    """CPU of a process and its children (nginx: the master and its workers)."""
    children = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    return cpu_seconds(pid) + sum(cpu_seconds(int(child)) for child in children)


def add_scale_options(parser: argparse.ArgumentParser) -> None:
    """--processes N [N ...] and --proxy."""
    parser.add_argument(
        "--processes",
        type=int,
        nargs="+",
        default=[1],
        help="server processes (more than 1: behind nginx, PostgreSQL only)",
    )
    parser.add_argument("--proxy", action="store_true", help="nginx in front of one process too")


def check_scale_options(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Exit with a usage error for process counts outside 1..MAX_PROCESSES."""
    if any(p < 1 or p > MAX_PROCESSES for p in args.processes):
        parser.error(f"--processes takes counts from 1 to {MAX_PROCESSES}")
