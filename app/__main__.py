"""Command line: `python -m app serve|simulate|backup|export|report|power`."""

from __future__ import annotations

import os

# One BLAS thread: the server's numpy work is many small arrays on 2 cores shared with uvicorn,
# viser and the player thread; extra BLAS threads only add hand-offs.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import secrets  # noqa: E402
import sqlite3  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

from pydantic import SecretStr, ValidationError  # noqa: E402

from app.core.config import Settings  # noqa: E402

GENERATED_PASSWORD_FILE = Path("data") / "admin-password"


def _admin_password(settings: Settings) -> tuple[Settings, str]:
    """Use STUDY_ADMIN_PASSWORD, else a generated one kept in data/admin-password.

    The password is printed once, when it is made; later starts name the file. The file is
    created readable by its owner only from the start (never world-readable, not even for a
    moment), and a second process starting at the same time reads the first one's.
    """
    if settings.admin_password is not None:
        return settings, "(from STUDY_ADMIN_PASSWORD)"
    GENERATED_PASSWORD_FILE.parent.mkdir(parents=True, exist_ok=True)
    password = secrets.token_urlsafe(12)
    # Written whole to a file of our own (mode 0600 from its creation), then linked into place:
    # the link fails if the file exists, so it appears complete or not at all.
    draft = GENERATED_PASSWORD_FILE.with_name(f".{GENERATED_PASSWORD_FILE.name}.{os.getpid()}")
    descriptor = os.open(draft, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(descriptor, "w") as file:
        file.write(password + "\n")
    try:
        os.link(draft, GENERATED_PASSWORD_FILE)
    except FileExistsError:
        password = GENERATED_PASSWORD_FILE.read_text().strip()
        note = f"(kept in {GENERATED_PASSWORD_FILE}, readable by its owner only)"
    else:
        note = f"{password}   (generated now, kept in {GENERATED_PASSWORD_FILE}; shown only once)"
    finally:
        draft.unlink()
    settings = settings.model_copy(update={"admin_password": SecretStr(password)})
    return settings, note


def serve(args: argparse.Namespace) -> int:
    """Apply migrations, then serve the study."""
    import uvicorn

    from app.core.migrate import upgrade_to_head
    from app.core.server_lock import ServerAlreadyRunning, hold_database
    from app.main import create_app

    overrides = {k: v for k, v in (("host", args.host), ("port", args.port)) if v is not None}
    settings = Settings(**overrides) if overrides else Settings()
    try:
        lock = hold_database(settings.database_url)  # noqa: F841 - held while this process lives
    except ServerAlreadyRunning as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    settings, password_note = _admin_password(settings)
    from app.study.definition_loader import load_definition
    from app.study.runtime import build_runtime

    definition = load_definition(settings.definition)  # fail before touching the database
    try:  # plan (or load from the cache) every motion now, so a bad layout stops here
        build_runtime(definition, rate_hz=settings.playback_hz, cache_dir=settings.cache_dir)
    except RuntimeError as exc:  # IK or planner failures name the motion
        print(f"error: the study cannot be played: {exc}", file=sys.stderr)
        return 2
    upgrade_to_head(settings.database_url)
    print("Database migrated:", settings.database_url, flush=True)
    print(
        f"Study: {definition.name} ({definition.source}), {definition.n_trials} trials", flush=True
    )
    app = create_app(settings, definition, freeze_heap=True)
    base = settings.base_url
    print(
        "\n"
        f"  Participant link:  {base}/\n"
        f"  Dashboard:         {base}/admin   password: {password_note}\n"
        f"  API docs:          {base}/docs\n",
        flush=True,
    )
    uvicorn.run(app, **uvicorn_options(settings))
    return 0


def uvicorn_options(settings: Settings) -> dict[str, Any]:
    """How `serve` runs uvicorn for these settings."""
    from app.core.logs import log_config

    return {
        "host": settings.host,
        "port": settings.port,
        "log_level": "info",
        "log_config": log_config(),  # no participant token, no client address in any line
        "access_log": settings.access_log,  # off by default
        # Forwarded headers only from the proxies named in STUDY_TRUSTED_PROXIES (default none).
        "proxy_headers": bool(settings.proxies),
        "forwarded_allow_ips": settings.proxies or None,
        # The only websockets are the viewers', whose frames viser already compresses (zstd):
        # deflating them again took a third of the CPU of sending the arm's poses.
        "ws_per_message_deflate": False,
    }


def simulate(args: argparse.Namespace) -> int:
    """Walk simulated participants through the study over HTTP; print what they ranked."""
    from app.simulate.command import Refused, plan, run

    try:
        the_plan = plan(
            participants=args.participants,
            base_url=args.base_url,
            seed=args.seed,
            concurrency=args.concurrency,
            observer=args.observer,
            keep_database=args.keep_database,
            playback_speed=args.playback_speed,
        )
        settings = Settings()
        password = settings.admin_password.get_secret_value() if settings.admin_password else None
        if password is None and GENERATED_PASSWORD_FILE.exists():  # the one `serve` generated
            password = GENERATED_PASSWORD_FILE.read_text().strip()
        return run(the_plan, settings=settings, admin_password=password)
    except Refused as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        kept = "; those enrolled so far stay, as simulated" if args.base_url else ""
        print(f"\ninterrupted: the simulation stopped{kept}", file=sys.stderr)
        return 130


def _add_simulate(sub: Any) -> None:
    from app.simulate.observers import OBSERVERS

    p_sim = sub.add_parser(
        "simulate",
        help="walk simulated participants through the study over HTTP and summarise their rankings",
        description=(
            "Simulated participants (kind simulated) take the whole study through the HTTP API "
            "as the participant page does. Without --base-url the study is served by a child "
            "process on a new, temporary SQLite database."
        ),
    )
    p_sim.add_argument("--participants", "-n", type=int, required=True, help="how many")
    p_sim.add_argument(
        "--base-url",
        help="a running server (e.g. http://127.0.0.1:8000; its admin password from "
        "STUDY_ADMIN_PASSWORD); default: start one",
    )
    p_sim.add_argument("--seed", type=int, help="seed of the rankings (default: drawn, printed)")
    p_sim.add_argument("--concurrency", type=int, help="participants at a time (default: up to 20)")
    p_sim.add_argument(
        "--observer",
        default="random",
        help=f"how they rank: {', '.join(OBSERVERS)} (default random; the models as in power)",
    )
    p_sim.add_argument(
        "--keep-database",
        type=Path,
        metavar="PATH",
        help="own server: keep its SQLite database at PATH (a new file)",
    )
    p_sim.add_argument(
        "--playback-speed",
        type=float,
        help="own server: playback time scale (default 50)",
    )
    p_sim.set_defaults(func=simulate)


def backup(args: argparse.Namespace) -> int:
    """Copy the live database to a new file (SQLite), or say how to (PostgreSQL)."""
    from app.core.backup import backup_sqlite, pg_dump_command

    settings = Settings()
    if settings.database_url.startswith("postgresql"):
        print(
            "error: python -m app backup copies SQLite databases; back up PostgreSQL with "
            f"pg_dump (the password from PGPASSWORD or ~/.pgpass):\n"
            f"  {pg_dump_command(settings.database_url, args.out)}",
            file=sys.stderr,
        )
        return 2
    try:
        report = backup_sqlite(settings.database_url, args.out)
    except (RuntimeError, sqlite3.Error) as exc:
        print(f"error: the backup failed, nothing was written: {exc}", file=sys.stderr)
        return 1
    print(
        f"Backed up {report.participants} participants to {report.path} "
        f"({report.size_bytes / 1e6:.1f} MB in {report.seconds:.2f} s; integrity check ok)"
    )
    return 0


def export(args: argparse.Namespace) -> int:
    """Write every export file of the study's database into a new folder."""
    from app.core.db import Database
    from app.core.migrate import is_at_head
    from app.experimenter.export import ExportRefused, write_export
    from app.study.definition_loader import load_definition
    from app.study.runtime import build_runtime

    settings = Settings()
    if not is_at_head(settings.database_url):
        print(
            "error: the database is not migrated to this version; start the server once "
            "(python -m app serve applies the migrations) or check STUDY_DATABASE_URL",
            file=sys.stderr,
        )
        return 2
    definition = load_definition(settings.definition)
    runtime = build_runtime(definition, rate_hz=settings.playback_hz, cache_dir=settings.cache_dir)
    db = Database(settings.database_url, pool_size=2)
    selection = _selection(args)
    try:
        report = write_export(
            db,
            runtime,
            args.out,
            with_external_ids=args.with_external_ids,
            required_external_param=settings.require_external_id,
            progress=lambda n: print(f"  {n} participants", end="\r", file=sys.stderr),
            selection=selection,
        )
    except ExportRefused as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    finally:
        db.dispose()
    rows = ", ".join(f"{name} {n}" for name, n in report.rows.items())
    print(f"Exported {report.participants} participants to {report.folder} (rows: {rows})")
    print(f"Analysed (analysis.csv, descriptives.csv, figures/): {selection.words}")
    if report.analysis_note:
        print(f"Note: {report.analysis_note}")
    return 0


def _selection(args: argparse.Namespace) -> Any:
    """The analysis' selection from report's and export's --include-... flags."""
    from app.experimenter.selection import SWITCHES, selection_of

    return selection_of(**{s.field: bool(getattr(args, s.field)) for s in SWITCHES})


def _add_selection_flags(parser: argparse.ArgumentParser, *, what: str) -> None:
    from app.experimenter.selection import SWITCHES

    group = parser.add_argument_group(
        "whose rankings are analysed",
        f"{what} By default completed live participants who are not excluded (as the "
        "dashboard's Analysis page); each flag adds people, as the page's switches do.",
    )
    for switch in SWITCHES:
        group.add_argument(switch.flag, dest=switch.field, action="store_true",
                           help=f"analyse {switch.words} too")  # fmt: skip


def report(args: argparse.Namespace) -> int:
    """Analyse the study's database and write the report page (with analysis.csv, figures)."""
    from app.core.db import Database
    from app.core.migrate import is_at_head
    from app.experimenter.dataset import load_frames
    from app.experimenter.exposure import study_exposure
    from app.experimenter.report import write_report_files
    from app.study.definition_loader import load_definition
    from app.study.runtime import build_runtime

    settings = Settings()
    if args.out.exists() and not args.out.is_dir():
        print(f"error: {args.out} is a file; give a folder to write into", file=sys.stderr)
        return 2
    if not is_at_head(settings.database_url):
        print(
            "error: the database is not migrated to this version; start the server once "
            "(python -m app serve applies the migrations) or check STUDY_DATABASE_URL",
            file=sys.stderr,
        )
        return 2
    definition = load_definition(settings.definition)
    runtime = build_runtime(definition, rate_hz=settings.playback_hz, cache_dir=settings.cache_dir)
    db = Database(settings.database_url, pool_size=2)
    try:
        with db.read() as session:
            responses, participants = load_frames(session, runtime)
    finally:
        db.dispose()
    selection = _selection(args)
    written = write_report_files(
        args.out, responses, participants, definition, selection, exposure=study_exposure(runtime)
    )
    print(f"Report written: {written.page} ({selection.words})")
    if written.note:
        print(f"Note: {written.note}")
    return 0


def power(args: argparse.Namespace) -> int:
    """Simulate the study many times per sample size and print each test's power."""
    from app.core.db import Database
    from app.core.migrate import is_at_head
    from app.experimenter.power.text import format_power, power_rows
    from app.simulate.power import power_curves
    from app.study.definition_loader import load_definition
    from app.study.runtime import build_runtime

    settings = Settings()
    if args.store and not is_at_head(settings.database_url):
        print(
            "error: the database is not migrated to this version; start the server once "
            "(python -m app serve applies the migrations), check STUDY_DATABASE_URL, or run "
            "with --no-store",
            file=sys.stderr,
        )
        return 2
    if args.out is not None and args.out.exists() and any(args.out.iterdir()):
        print(f"error: {args.out} is not empty; give a new or empty folder", file=sys.stderr)
        return 2
    definition = load_definition(settings.definition)
    runtime = build_runtime(definition, rate_hz=settings.playback_hz, cache_dir=settings.cache_dir)
    progress_file: Path | None = args.progress_file

    def progress(done: int, total: int) -> None:
        if progress_file is not None and (done == total or done % 10 == 0):
            progress_file.write_text(f"{done} {total}\n", encoding="utf-8")
        if args.progress_file is None and sys.stderr.isatty():
            print(f"  {done}/{total} simulated studies", end="\r", file=sys.stderr)

    result = power_curves(
        runtime, ns=args.n, runs=args.runs, seed=args.seed, observer=args.observer,
        progress=progress,
    )  # fmt: skip
    print(format_power(result))
    if args.out is not None:
        import csv
        import json

        from app.experimenter.power.figure import power_png

        args.out.mkdir(parents=True, exist_ok=True)
        rows = power_rows(result)
        with (args.out / "power.csv").open("w", encoding="utf-8", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(rows[0]) if rows else ["test"])
            writer.writeheader()
            writer.writerows(rows)
        (args.out / "power.json").write_text(json.dumps(result.to_dict(), indent=1))
        (args.out / "power.png").write_bytes(power_png(result))
        print(f"Written: {args.out / 'power.csv'}, power.json, power.png")
    if args.store:
        from app import crud

        db = Database(settings.database_url, pool_size=1)
        try:
            with db.write() as session:
                run_id = crud.add_power_run(session, result=result.to_dict())
        finally:
            db.dispose()
        print(f"Stored as power run {run_id} (the dashboard's Pilot page shows it)")
    return 0


def _add_power(sub: Any) -> None:
    from app.experimenter.power.options import DEFAULT_NS, DEFAULT_OBSERVER, DEFAULT_RUNS, OBSERVERS

    p_power = sub.add_parser(
        "power", help="power of the analysis' tests against sample size, from simulated observers"
    )
    p_power.add_argument("--n", nargs="+", type=int, default=list(DEFAULT_NS),
                         help="sample sizes (participants per simulated study)")  # fmt: skip
    p_power.add_argument("--runs", type=int, default=DEFAULT_RUNS, help="studies per sample size")
    p_power.add_argument("--seed", type=int, default=0, help="seed of the simulation")
    p_power.add_argument("--observer", choices=list(OBSERVERS), default=DEFAULT_OBSERVER)
    p_power.add_argument("--out", type=Path, help="also write power.csv, power.json, power.png")
    p_power.add_argument("--no-store", dest="store", action="store_false",
                         help="do not store the result in the study's database")  # fmt: skip
    p_power.add_argument("--progress-file", type=Path, help=argparse.SUPPRESS)
    p_power.set_defaults(func=power)


def _add_report(sub: Any) -> None:
    p_report = sub.add_parser("report", help="write the analysis as one self-contained HTML page")
    p_report.add_argument("--out", required=True, type=Path, help="the folder to write into")
    _add_selection_flags(p_report, what="The report, analysis.csv, descriptives.csv, figures/.")
    p_report.set_defaults(func=report)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m app", description="Legible motion study server"
    )
    sub = parser.add_subparsers(dest="command", required=True)
    p_serve = sub.add_parser("serve", help="apply migrations and start the study server")
    p_serve.add_argument("--host", help="bind address (default STUDY_HOST or 127.0.0.1)")
    p_serve.add_argument("--port", type=int, help="port (default STUDY_PORT or 8000)")
    p_serve.set_defaults(func=serve)
    _add_simulate(sub)
    p_backup = sub.add_parser(
        "backup", help="copy the SQLite database to a file while the study runs"
    )
    p_backup.add_argument("--out", required=True, type=Path, help="the new backup file")
    p_backup.set_defaults(func=backup)
    p_export = sub.add_parser("export", help="write the study's data (CSV, JSON, codebook)")
    p_export.add_argument("--out", required=True, type=Path, help="a new (or empty) folder")
    p_export.add_argument(
        "--with-external-ids",
        action="store_true",
        help="keep recruitment ids (PROLIFIC_PID ...) instead of their keyed hash",
    )
    _add_selection_flags(
        p_export,
        what="analysis.csv, descriptives.csv and figures/ only: the data files (responses.csv, "
        "participants.csv, ...) always hold everybody, flagged.",
    )
    p_export.set_defaults(func=export)
    _add_report(sub)
    _add_power(sub)
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except ValidationError as exc:
        print(f"error: invalid setting: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:  # e.g. a study definition that does not validate
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
