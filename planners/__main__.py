"""Command line of the planners library.

    python -m planners plot LAYOUT [--targets 1 2] [--planners bodden potential_field] [--out DIR]
    python -m planners report [LAYOUT ...] [--min-section-duration S]
    python -m planners cache [LAYOUT ...]

Every command plans (or reads from the cache in --cache-dir) the layout's targets with the
chosen planners from Baxter's home configuration, timed with --section-cut, --section-timing
and --peak-speed (defaults: those of the default study).
"""

from __future__ import annotations

import os

# One BLAS thread: the optimiser's small dense solves only lose time to thread hand-offs.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from planners.layouts import available_layouts, load_layout  # noqa: E402
from planners.motions import PLANNERS, MotionRequest, Timing, study_motions  # noqa: E402
from planners.trajectory import SECTION_CUTS, SECTION_TIMINGS  # noqa: E402

DEFAULT_CACHE_DIR = Path("data") / "cache"
DEFAULT_LAYOUTS = ("uncluttered-row", "cluttered-tools")


def _layouts(names: list[str]) -> list:
    return [load_layout(name) for name in (names or DEFAULT_LAYOUTS)]


def _timing(args: argparse.Namespace) -> Timing:
    if not args.peak_speed > 0:
        raise ValueError(f"--peak-speed must be > 0, got {args.peak_speed}")
    return Timing(
        peak_speed=args.peak_speed,
        section_cut=args.section_cut,
        section_timing=args.section_timing,
    )


def _plot(args: argparse.Namespace) -> int:
    from planners.plot import plot_layout

    (layout,) = _layouts([args.layout])
    targets = args.targets or list(layout.targets)
    requests = [MotionRequest(layout, t, p) for t in targets for p in args.planners]
    motions = study_motions(requests, cache_dir=args.cache_dir, timing=_timing(args))
    for path in plot_layout(layout, motions, args.out):
        print(path)
    return 0


def _report(args: argparse.Namespace) -> int:
    from planners.report import format_report, study_report

    layouts = _layouts(args.layouts)
    scores = study_report(
        layouts,
        planners=args.planners,
        cache_dir=args.cache_dir,
        timing=_timing(args),
        min_section_duration=args.min_section_duration,
    )
    print(format_report(layouts, scores))
    return 0


def _cache(args: argparse.Namespace) -> int:
    layouts = _layouts(args.layouts)
    requests = [
        MotionRequest(layout, t, p)
        for layout in layouts
        for t in layout.targets
        for p in args.planners
    ]
    started = time.perf_counter()
    motions = study_motions(requests, cache_dir=args.cache_dir, timing=_timing(args))
    print(
        f"{len(motions)} motions ready in {args.cache_dir} ({time.perf_counter() - started:.2f} s)"
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m planners", description=__doc__.split("\n")[0])
    parser.add_argument("--cache-dir", type=Path, default=DEFAULT_CACHE_DIR)
    parser.add_argument("--section-cut", choices=SECTION_CUTS, default=Timing.section_cut)
    parser.add_argument("--section-timing", choices=SECTION_TIMINGS, default=Timing.section_timing)
    parser.add_argument(
        "--peak-speed", type=float, default=Timing.peak_speed, help="m/s (default %(default)s)"
    )
    sub = parser.add_subparsers(dest="command", required=True)

    def planner_option(p: argparse.ArgumentParser) -> None:
        p.add_argument("--planners", nargs="+", choices=list(PLANNERS), default=list(PLANNERS))

    p_plot = sub.add_parser("plot", help="top and side views (PNG) of a layout's planned paths")
    p_plot.add_argument("layout", help=f"one of {', '.join(available_layouts())} or a JSON path")
    p_plot.add_argument("--targets", nargs="+", type=int, help="object ids (default: its targets)")
    p_plot.add_argument("--out", type=Path, default=Path("."), help="output folder")
    planner_option(p_plot)
    p_plot.set_defaults(func=_plot)

    p_report = sub.add_parser("report", help="clutteredness and planner scores without people")
    p_report.add_argument("layouts", nargs="*", help="default: the two study layouts")
    p_report.add_argument(
        "--min-section-duration",
        type=float,
        default=0.0,
        help="seconds; shorter sections fail the validity check (default %(default)s)",
    )
    planner_option(p_report)
    p_report.set_defaults(func=_report)

    p_cache = sub.add_parser("cache", help="plan and cache every target of the layouts")
    p_cache.add_argument("layouts", nargs="*", help="default: the two study layouts")
    planner_option(p_cache)
    p_cache.set_defaults(func=_cache)

    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except (ValueError, RuntimeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
