"""Service commands of ``dlcc``: ``serve``, ``worker``, ``db upgrade``.

``dlcc serve`` is a small supervisor: it applies migrations, then runs the API (uvicorn) and N
worker processes as children. The first SIGINT drains (the API stops accepting, workers finish
their running jobs) and says what it waits for (the running jobs by id, read from the database,
then each process as it ends), a second SIGINT (or SIGTERM) stops now (workers hand their jobs back to the
queue). A child that dies is restarted, except an API that cannot start at all: a busy port
is refused before anything starts (one line, exit 2), and an API that dies within its first
seconds stops the whole command instead of restarting forever while the workers join some other
server's queue.
"""

from __future__ import annotations

import errno
import logging
import os
import signal
import socket
import subprocess
import sys
import time
from functools import partial
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Annotated

import typer

from app.solver.parallel import share_cores

if TYPE_CHECKING:
    from app.settings import Settings

log = logging.getLogger("dlcc.serve")

API_START_GRACE_S = 5.0  # an API exiting this soon after its first start failed to start


def port_in_use(host: str, port: int) -> bool:
    """Would binding ``host:port`` fail because something listens there already?"""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as uvicorn does
        try:
            s.bind((host, port))
        except OSError as exc:
            return exc.errno == errno.EADDRINUSE
    return False


def _settings() -> Settings:
    """The process settings (imported here: keeps ``dlcc --help`` fast)."""
    from app.settings import get_settings

    return get_settings()


def _worker_preexec(parent: int) -> None:
    from app.procutil import die_with_parent

    os.setpgid(0, 0)  # terminal Ctrl-C reaches the supervisor only; it forwards
    die_with_parent(signal.SIGTERM)
    if os.getppid() != parent:
        os._exit(1)



def api_command(host: str, port: int, access_log: bool = True, max_connections: int | None = None) -> list[str]:
    """The API process as ``dlcc serve`` runs it: uvicorn with the guarded h11 protocol
    (:mod:`app.api.connection_guard`: request deadlines, connections per address) and the
    connection cap ``DLCC_MAX_CONNECTIONS`` (``--limit-concurrency``: 503 beyond it)."""
    cmd = [sys.executable, "-m", "uvicorn", "--factory", "app.main:create_app", "--host", host, "--port", str(port)]
    cmd += ["--http", "app.api.connection_guard:GuardedH11Protocol", "--timeout-graceful-shutdown", "10"]
    cmd += ["--limit-concurrency", str(max_connections or _settings().max_connections)]
    return cmd + ([] if access_log else ["--no-access-log"])

class Supervisor:
    """Runs the API and ``workers`` worker processes; restarts the ones that die."""

    def __init__(self, host: str, port: int, workers: int, access_log: bool = True) -> None:
        self.host, self.port, self.workers, self.access_log = host, port, workers, access_log
        self.children: dict[str, subprocess.Popen[bytes]] = {}
        self.restarts: dict[str, int] = {}
        self.draining = False
        self.stopping = False
        self.started_at: dict[str, float] = {}
        self.db_url: str | None = None  # where _announce_drain reads the running jobs
        self.announce = False
        self.waiting: set[str] = set()

    def _cmd(self, name: str) -> list[str]:
        if name == "api":
            return api_command(self.host, self.port, self.access_log)
        return [sys.executable, "-m", "worker", "--concurrency", "1"]

    def _start(self, name: str) -> None:
        env = None if name == "api" else share_cores(self.workers)  # jobs of all workers share the cores
        self.children[name] = subprocess.Popen(
            self._cmd(name), preexec_fn=partial(_worker_preexec, os.getpid()), env=env
        )
        self.started_at.setdefault(name, time.monotonic())
        log.info("started %s (pid %d)", name, self.children[name].pid)

    def _signal_all(self, sig: int) -> None:
        for p in self.children.values():
            if p.poll() is None:
                try:
                    p.send_signal(sig)
                except ProcessLookupError:
                    pass

    def _on_sigint(self, _sig: int, _frame: FrameType | None) -> None:
        if not self.draining:
            self.draining = True
            self.announce = True  # said by the run loop: a signal handler does no database reads
            self._signal_all(signal.SIGINT)
        else:
            self._on_sigterm(_sig, _frame)

    def _announce_drain(self) -> None:
        """Say what the drain waits for: the running jobs (from the database) and the processes."""
        self.announce = False
        running = running_jobs(self.db_url) if self.db_url else None
        if running is None:
            jobs_words = "the running jobs"
        elif not running:
            jobs_words = "no running job"
        else:
            jobs_words = f"{len(running)} running job(s) to finish: " + ", ".join(running)
        alive = [n for n, p in self.children.items() if p.poll() is None]
        typer.echo(
            f"dlcc serve: draining: the API stops taking requests; waiting for {jobs_words} "
            f"({', '.join(alive) or 'no process'} still up). Ctrl-C again to stop now "
            "(running jobs go back to the queue).",
            err=True,
        )
        self.waiting = set(alive)

    def _report_exits(self) -> None:
        """While draining: one line per process that has ended, naming the ones still awaited."""
        ended = {n for n in self.waiting if self.children[n].poll() is not None}
        if ended:
            self.waiting -= ended
            rest = f"still waiting for {', '.join(sorted(self.waiting))}" if self.waiting else "all stopped"
            typer.echo(f"dlcc serve: {', '.join(sorted(ended))} stopped; {rest}", err=True)

    def _on_sigterm(self, _sig: int, _frame: FrameType | None) -> None:
        self.draining = self.stopping = True
        typer.echo("dlcc serve: stopping now", err=True)
        self._signal_all(signal.SIGTERM)

    def _failed_to_start(self, name: str) -> bool:
        return time.monotonic() - self.started_at.get(name, 0.0) < API_START_GRACE_S

    def _wait_stopped(self, timeout: float = 10.0) -> None:
        deadline = time.monotonic() + timeout
        for p in self.children.values():
            try:
                p.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()

    def run(self) -> int:
        signal.signal(signal.SIGINT, self._on_sigint)
        signal.signal(signal.SIGTERM, self._on_sigterm)
        names = ["api"] + [f"worker-{i + 1}" for i in range(self.workers)]
        for n in names:
            self._start(n)
        stop_deadline: float | None = None
        while True:
            time.sleep(0.2)
            alive = [n for n, p in self.children.items() if p.poll() is None]
            if self.draining:
                if self.announce:
                    self._announce_drain()
                self._report_exits()
                if not alive:
                    return 0
                if self.stopping:
                    stop_deadline = stop_deadline or time.monotonic() + 10
                    if time.monotonic() > stop_deadline:
                        self._signal_all(signal.SIGKILL)
                continue
            for n, p in list(self.children.items()):
                if p.poll() is not None:
                    if n == "api" and not self.restarts.get(n) and self._failed_to_start(n):
                        typer.echo(f"dlcc serve: the API exited with {p.returncode} while starting; stopping", err=True)
                        self._on_sigterm(signal.SIGTERM, None)
                        self._wait_stopped()
                        return 2
                    self.restarts[n] = self.restarts.get(n, 0) + 1
                    log.warning(
                        "%s exited with %s; restarting (restart %d)", n, p.returncode, self.restarts[n]
                    )
                    typer.echo(f"dlcc serve: {n} exited with {p.returncode}; restarting", err=True)
                    time.sleep(min(5.0, 0.2 * self.restarts[n]))
                    self._start(n)


def running_jobs(db_url: str) -> list[str] | None:
    """Ids of the jobs running now, or None when the database cannot say."""
    try:
        from app.db.repo import JobStore

        items, _total = JobStore.from_url(db_url).list("running", limit=100)
    except Exception:  # a drain must not fail on a status line
        log.warning("could not list the running jobs", exc_info=True)
        return None
    return [j.id for j in items]


def serve(
    host: Annotated[str, typer.Option(help="Bind address.")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="TCP port.", envvar="DLCC_PORT")] = 8000,
    workers: Annotated[int, typer.Option(min=0, help="Embedded worker processes (0 = API only).")] = 2,
    access_log: Annotated[bool, typer.Option(help="uvicorn access log.")] = True,
) -> None:
    """Run the API and N worker processes (migrations first)."""
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    settings = _settings()
    try:
        settings.check_secrets()
        settings.check_bind(host)
    except RuntimeError as exc:
        typer.echo(f"dlcc serve: {exc}", err=True)
        raise typer.Exit(2) from exc
    if port_in_use(host, port):
        typer.echo(f"dlcc serve: {host}:{port} is already in use (another dlcc serve?); use --port", err=True)
        raise typer.Exit(2)
    settings.ensure_data_dir()
    from app.db.migrate import upgrade

    upgrade(settings.resolved_database_url)
    typer.echo(f"dlcc serve: http://{host}:{port}/api/v1/docs with {workers} worker(s)", err=True)
    supervisor = Supervisor(host, port, workers, access_log)
    supervisor.db_url = settings.resolved_database_url
    raise typer.Exit(supervisor.run())


def worker(
    concurrency: Annotated[int, typer.Option(min=1, help="Jobs run at the same time.")] = 1,
) -> None:
    """Consume the queue: each job runs in a supervised child process."""
    # The consumer is its own program, as `dlcc serve` starts it: app imports nothing from worker.
    os.execv(sys.executable, [sys.executable, "-m", "worker", "--concurrency", str(concurrency)])


def db_upgrade(revision: Annotated[str, typer.Argument(help="Target revision.")] = "head") -> None:
    """Apply the database migrations (DLCC_DATABASE_URL, default SQLite in DLCC_DATA_DIR)."""
    from app.db.migrate import upgrade

    settings = _settings()
    settings.ensure_data_dir()
    upgrade(settings.resolved_database_url, revision)
    typer.echo(f"database at {revision}: {settings.resolved_database_url.split('@')[-1]}")


COMPOSE_SECRETS = ("POSTGRES_PASSWORD", "REDIS_PASSWORD")


def compose_env(
    path: Annotated[Path, typer.Argument(help="The env file docker compose reads.")] = Path("docker/.env"),
) -> None:
    """Write the docker compose env file with fresh PostgreSQL and Redis passwords (32 random
    bytes each, URL-safe), readable by its owner only; an existing file is never overwritten."""
    import secrets

    if path.exists():
        typer.echo(f"error: {path} exists; remove it first to make new passwords", err=True)
        raise typer.Exit(2)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.writelines(f"{name}={secrets.token_urlsafe(32)}\n" for name in COMPOSE_SECRETS)
    typer.echo(f"wrote {path} ({', '.join(COMPOSE_SECRETS)})")


def register(app: typer.Typer) -> None:
    """Add ``serve``, ``worker``, ``compose-env`` and ``db upgrade`` to the ``dlcc`` command."""
    app.command("serve", epilog="Example: dlcc serve --host 127.0.0.1 --port 8000 --workers 2")(serve)
    app.command(
        "worker", short_help="Consume the job queue (N slots).", epilog="Example: dlcc worker --concurrency 2"
    )(worker)
    app.command(
        "compose-env",
        short_help="Write docker/.env with fresh database and queue passwords.",
        epilog="Example: dlcc compose-env, then docker compose -f docker/compose.yaml up --build",
    )(compose_env)
    db = typer.Typer(help="Database maintenance.", no_args_is_help=True)
    db.command("upgrade", epilog="Example: DLCC_DATABASE_URL=postgresql+psycopg://u@h/db dlcc db upgrade")(db_upgrade)
    app.add_typer(db, name="db")

