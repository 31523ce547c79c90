"""The ``cobot`` command.

Usage::

    cobot serve                       # API on 127.0.0.1:8000, simulated Panda in real time
    cobot serve --port 9000 --log-level debug
    COBOT_API_TOKEN=... cobot serve --host 0.0.0.0
    cobot worker --workers 2          # train on the configured queue (COBOT_REDIS_URL or the data dir)
    cobot db upgrade                  # migrate COBOT_DATABASE_URL to the latest schema
    cobot db current                  # which schema revision the database is at
    cobot db backup cobot-backup.db   # a consistent copy, taken while servers and workers run
    cobot bench sim --help            # simulator benchmarks (options belong to the benchmark)
    cobot bench api                   # dataset store API latency
"""

from __future__ import annotations

import argparse
import importlib
import ipaddress
import logging
import sys
from collections.abc import Sequence

log = logging.getLogger(__name__)

LOG_LEVELS = ("debug", "info", "warning", "error")


def configure_logging(level: str) -> None:
    logging.basicConfig(level=level.upper(), format="%(asctime)s %(levelname)s %(name)s: %(message)s")


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def serve(args: argparse.Namespace) -> int:
    import uvicorn
    from pydantic import ValidationError

    from server.core.config import Settings
    from server.main import create_app

    overrides = {k: v for k, v in (("host", args.host), ("port", args.port)) if v is not None}
    try:
        settings = Settings(**overrides)
    except ValidationError as exc:
        print(f"cobot serve: invalid settings:\n{exc}", file=sys.stderr)
        return 2
    if not is_loopback(settings.host) and settings.api_token is None:
        print(f"cobot serve: refusing to listen on {settings.host}, which is reachable from other "
              "machines, without COBOT_API_TOKEN set; use --host 127.0.0.1 or set a token",
              file=sys.stderr)
        return 2
    configure_logging(args.log_level)
    try:
        app = create_app(settings)
    except ValueError as exc:
        print(f"cobot serve: {exc}", file=sys.stderr)
        return 2
    log.info("serving on http://%s:%d (API docs at /docs)", settings.host, settings.port)
    # Camera streams never end on their own: give them a few seconds at shutdown, then cut them.
    uvicorn.run(app, host=settings.host, port=settings.port, log_config=None,
                log_level=args.log_level, timeout_graceful_shutdown=3)
    return 0


def worker(args: argparse.Namespace) -> int:
    """Consume the training queue until SIGINT / SIGTERM; runs in progress go back to the queue."""
    from pydantic import ValidationError

    from server.core.config import Settings
    from server.db.migrate import upgrade
    from server.services.training_process import RunReaper, training_queue
    from workers.consumer import TrainingConsumer

    try:
        settings = Settings()
    except ValidationError as exc:
        print(f"cobot worker: invalid settings:\n{exc}", file=sys.stderr)
        return 2
    configure_logging(args.log_level)
    upgrade(settings.database_url)
    queue = training_queue(settings)
    workers = args.workers or settings.training_workers
    log.info("training worker on the %s queue %r with %d worker(s)",
             "Redis" if settings.redis_url else "SQLite", settings.queue_name, workers)
    try:
        reaper = RunReaper(settings.database_url, settings.training_stale_after_s)
        TrainingConsumer(queue, reaper, workers=workers, reap_every_s=reaper.every_s).run()
    finally:
        queue.close()
    return 0


def database_command(args: argparse.Namespace) -> int:
    from server.core.config import Settings
    from server.db.engine import make_engine
    from server.db.migrate import current_revision, head_revision, upgrade

    url = Settings().database_url
    if args.db_command == "backup":
        return backup_command(url, args.path, args.force)
    if args.db_command == "upgrade":
        upgrade(url)
    engine = make_engine(url)
    try:
        current, head = current_revision(engine), head_revision(url)
    finally:
        engine.dispose()
    print(f"database: {engine.url.render_as_string(hide_password=True)}")
    print(f"current revision: {current or 'none (empty database)'}")
    print(f"latest revision:  {head}")
    return 0


def backup_command(url: str, path: str, force: bool) -> int:
    from pathlib import Path

    from server.db.backup import BackupError, backup_database

    try:
        result = backup_database(url, Path(path), force=force)
    except BackupError as exc:
        print(f"cobot db backup: {exc}", file=sys.stderr)
        return 1
    kind = "SQLite database" if result.backend == "sqlite" else "pg_dump archive (custom format)"
    print(f"wrote {result.path}: {kind}, {result.size / 1024 / 1024:.1f} MiB ({result.size} bytes), "
          f"schema revision {result.revision or 'none'}")
    for table, rows in result.row_counts.items():
        print(f"  {table}: {rows} rows")
    if result.backend == "postgresql":
        print(f"restore it into an empty database with: pg_restore --no-owner --dbname=<URL> {result.path}")
    return 0


BENCHMARKS = {
    "sim": "simulator: camera render time, physics rate, real time while streaming",
    "api": "dataset store API: record a step, list demonstrations, fetch a thumbnail",
    "replay": "replay a pick-and-place with each controller: time and tracking error",
    "train": "GraspNet training: wall time of the default run, share generating samples, metrics",
    "inference": "GraspNet full-frame (480x640) inference time per camera frame",
    "camera": "camera stream frame rate and robot-state latency, idle and while a model trains",
    "grasp": "the paper's Table 1 in simulation: Smart grasp vs Cartesian replay, and in clutter",
    "ui": "operator page in Chromium: record key to thumbnail on screen, camera fps it displays",
    "load": "camera viewers plus a steady API request rate: errors, API latency, server memory",
}


def run_benchmark(name: str, argv: Sequence[str]) -> int:
    """Each benchmark is the module ``server.bench.<name>`` with a ``run(argv)`` function."""
    module = importlib.import_module(f"server.bench.{name}")
    return int(module.run(list(argv)) or 0)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="cobot", description="Cobot Demonstrator: program a "
                                     "simulated Franka Panda by demonstration.")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    serve_parser = commands.add_parser("serve", help="run the web API and the simulated robot",
                                       description="Run the web API and the simulated robot. "
                                       "Settings come from COBOT_* environment variables; "
                                       "options here override them.")
    serve_parser.add_argument("--host", help="address to listen on (default: COBOT_HOST or 127.0.0.1)")
    serve_parser.add_argument("--port", type=int, help="port to listen on (default: COBOT_PORT or 8000)")
    serve_parser.add_argument("--log-level", choices=LOG_LEVELS, default="info")

    worker_parser = commands.add_parser("worker", help="train step models from the task queue",
                                        description="Run a training consumer on the configured queue "
                                        "(COBOT_REDIS_URL, else the SQLite queue in COBOT_DATA_DIR).")
    worker_parser.add_argument("--workers", type=int,
                               help="training runs at once, each in a process of its own "
                               "(default: COBOT_TRAINING_WORKERS or 1)")
    worker_parser.add_argument("--log-level", choices=LOG_LEVELS, default="info")

    db_parser = commands.add_parser("db", help="database schema: upgrade, current revision; backups")
    db_commands = db_parser.add_subparsers(dest="db_command", required=True, metavar="ACTION")
    db_commands.add_parser("upgrade", help="migrate the database (COBOT_DATABASE_URL) to the latest schema")
    db_commands.add_parser("current", help="print the database's schema revision and the latest one")
    backup_parser = db_commands.add_parser(
        "backup", help="write a consistent copy of the database (COBOT_DATABASE_URL) to PATH",
        description="Write a consistent copy of the database to PATH while servers and workers go on "
        "using it: a SQLite database file (SQLite's online backup), or a pg_dump archive in custom "
        "format for PostgreSQL (needs pg_dump on PATH; restore with pg_restore).")
    backup_parser.add_argument("path", metavar="PATH", help="file to write")
    backup_parser.add_argument("--force", action="store_true", help="overwrite PATH if it exists")

    bench_parser = commands.add_parser("bench", help="benchmarks")
    benches = bench_parser.add_subparsers(dest="bench", required=True, metavar="BENCH")
    # Options after the benchmark's name belong to the benchmark itself, which parses them.
    for name, summary in BENCHMARKS.items():
        benches.add_parser(name, help=f"{summary} (see `cobot bench {name} --help`)", add_help=False)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if args.command == "bench":
        return run_benchmark(args.bench, argv[argv.index(args.bench) + 1:])
    if extra:
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    if args.command == "serve":
        return serve(args)
    if args.command == "worker":
        if args.workers is not None and args.workers < 1:
            parser.error("--workers must be at least 1")
        return worker(args)
    if args.command == "db":
        return database_command(args)
    parser.error(f"unknown command {args.command!r}")
    return 2


if __name__ == "__main__":
    sys.exit(main())
