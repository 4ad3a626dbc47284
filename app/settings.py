"""Service settings (pydantic-settings, environment prefix ``DLCC_``).

One :class:`Settings` object describes where data lives and how the service behaves:

- ``DLCC_DATA_DIR`` (default ``./data``): SQLite database, SQLite queue, plot cache.
- ``DLCC_DATABASE_URL``: SQLAlchemy URL; empty -> ``sqlite:///<DATA_DIR>/dlcc.db``.
- ``DLCC_QUEUE_URL``: empty -> SqliteHuey in ``<DATA_DIR>/queue.db``; ``redis://...`` -> RedisHuey.
- ``DLCC_API_TOKEN``: bearer token required on every write. Outside development mode
  (``DLCC_ENV`` other than ``development``) a missing or default token stops start-up; a weak
  one (under 32 random bytes' worth, :func:`token_strength_problem`) stops it in every mode.
  ``DLCC_API_TOKEN_FILE``: where to read the token (created with 32 random bytes if missing)
  when ``DLCC_API_TOKEN`` is empty.
- HTTP hardening (``DLCC_ALLOWED_HOSTS``, validation pool and time cap, 401 rate limit, JSON
  depth): the block marked "HTTP hardening" below.
"""

from __future__ import annotations

import ipaddress
import json
import math
import os
import secrets
from functools import lru_cache
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

DEFAULT_API_TOKEN = "dev-token"
MIN_TOKEN_BITS = 256  # 32 random bytes
LOOPBACK_HOSTS = ["localhost", "127.0.0.1", "::1", "[::1]"]


class Settings(BaseSettings):
    """All knobs of the API, the queue and the workers."""

    model_config = SettingsConfigDict(env_prefix="DLCC_", env_file=None, extra="ignore")

    env: Literal["development", "production", "test"] = Field(
        "development", description="development accepts the default token; anything else refuses it."
    )
    data_dir: Path = Field(Path("./data"), description="SQLite files and plot cache.")
    database_url: str = Field("", description="SQLAlchemy URL; empty = SQLite file in data_dir.")
    queue_url: str = Field("", description="Empty = SqliteHuey under data_dir; redis://... = RedisHuey.")
    queue_name: str = Field("dlcc", description="huey name (Redis key prefix); unique per deployment.")
    api_token: str = Field(DEFAULT_API_TOKEN, description="Bearer token for writes.")
    protect_reads: bool = Field(False, description="Require the token on reads too.")

    heartbeat_timeout: float = Field(
        20.0, gt=0, description="Running jobs silent this long are requeued (s)."
    )
    heartbeat_interval: float = Field(0.5, gt=0, description="Supervisor heartbeat/progress period (s).")
    sweep_interval: float = Field(0.0, ge=0, description="Sweeper period (s); 0 = heartbeat_timeout / 4.")
    job_time_limit: float = Field(3600.0, gt=0, description="Hard wall-clock limit per attempt (s).")
    max_attempts: int = Field(3, ge=1, description="Attempts before a job whose worker keeps dying fails.")
    solver_nice: int = Field(5, ge=0, le=19, description="Niceness of solver children.")
    poll_interval: float = Field(0.025, gt=0, description="Idle queue polling period (SQLite queue) (s).")

    max_body_bytes: int = Field(1_000_000, gt=0, description="Largest accepted request body (bytes).")
    max_links: int = Field(12, ge=1, description="Most links a submitted robot may have.")
    max_elements: int = Field(2000, ge=2, description="Most finite elements a submitted job may ask for.")
    max_duration: float = Field(600.0, gt=0, description="Longest trajectory duration accepted (s).")

    # ---------------------------------------------------------------- hardening limits (issue 13)
    max_table_rows: int = Field(
        1_000_000, ge=2, description="Most gain-table rows (duration x rate_hz + 1) a job may ask for."
    )
    max_nlp_variables: int = Field(
        250_000, ge=100, description="Most NLP decision variables (elements x (degree+1) x 3n, about)."
    )
    max_result_bytes: int = Field(
        320 * 2**20, ge=10_000, description="Largest estimated result document (JSON bytes)."
    )
    max_ik_work: int = Field(
        1_500_000, ge=1, description="Most IK work at validation: tool targets x joints x iterations."
    )
    max_rate_hz: float = Field(20_000.0, gt=0, description="Highest gain-table rate accepted (Hz).")
    max_degree: int = Field(9, ge=1, description="Most collocation points per element.")
    max_collocation_points: int = Field(
        8000, ge=2, description="Most collocation points in all (elements x degree)."
    )
    max_stage_time_limit: float = Field(
        1800.0, gt=0, description="Longest IPOPT wall-time limit per solve (time_limit, s)."
    )
    max_solves: int = Field(40, ge=1, description="Most NLP solves a job may plan (attempts x stages).")
    max_study_points: int = Field(
        400, ge=1, description="Most points (jobs) one study may expand into (product of its axes' lengths)."
    )
    max_job_work: float = Field(
        8 * 3600.0, gt=0, description="Most estimated solver time of one job (CPU s, app.services.work)."
    )
    max_study_work: float = Field(
        48 * 3600.0, gt=0, description="Most estimated solver time of one study, all its points (CPU s)."
    )
    max_parameters: int = Field(64, ge=0, description="Most named trajectory parameters.")
    job_memory_limit: int = Field(
        2 * 2**30, ge=0, description="Address-space limit of each solver child (bytes); 0 = none."
    )
    spare_children: bool = Field(
        True,
        description="Keep one solver child per job slot started and imported ahead of its job"
        " (worker.spares: ~1 s less per job, ~150 MB resident per idle spare).",
    )
    metrics_dir: Path | None = Field(
        None, description="prometheus_client multiprocess directory shared by the API and workers."
    )
    heartbeat_backoff_max: float = Field(
        2.0, gt=0, description="Longest wait between retries of a failing heartbeat/queue read (s)."
    )

    serial_allowlist: Annotated[list[str], NoDecode] = Field(
        default_factory=list, description="Serial ports the gateway may open (JSON list or comma list)."
    )

    # ------------------------------------------------------------------ HTTP hardening
    api_token_file: Path | None = Field(
        None, description="Token file read (or created with 32 random bytes) when DLCC_API_TOKEN is empty."
    )
    allowed_hosts: Annotated[list[str], NoDecode] = Field(
        default_factory=lambda: list(LOOPBACK_HOSTS),
        description="Host header names served (port ignored; JSON list or comma list; '*' = any).",
    )
    validation_workers: int = Field(2, ge=1, le=64, description="Threads checking job documents at once.")
    validation_timeout: float = Field(
        20.0,
        gt=0,
        description="CPU time a document check (or a checker process's share of a study's points) may "
        "compute (s); over it: 422.",
    )
    validation_load_factor: float = Field(
        3.0,
        ge=1,
        le=100,
        description="A check may take this many times DLCC_VALIDATION_TIMEOUT of wall time, queueing included, "
        "before the machine's load is blamed: 503 with Retry-After.",
    )
    max_json_depth: int = Field(64, ge=4, le=1000, description="Deepest nesting of a submitted JSON document.")
    auth_failures_per_minute: int = Field(
        20, ge=1, description="401s one client address may get per minute before it is answered 429."
    )
    max_heavy_reads: int = Field(
        2, ge=1, le=64, description="Large renders (gain-table downloads, overlay plots) one API process runs at once."
    )
    # slow and crowding clients (app.api.connection_guard; dlcc serve passes max_connections to uvicorn)
    header_timeout: float = Field(10.0, gt=0, description="Longest a client may take to send a request head (s).")
    body_timeout: float = Field(60.0, gt=0, description="Longest a client may take to send a request body (s).")
    max_connections_per_client: int = Field(
        64, ge=1, description="Open connections one client address may hold; more are closed at once."
    )
    max_connections: int = Field(
        512, ge=1, description="Open connections and requests in flight per API process (503 beyond)."
    )

    @field_validator("serial_allowlist", "allowed_hosts", mode="before")
    @classmethod
    def _split(cls, v: object) -> object:
        if isinstance(v, str):
            if v.strip().startswith("["):
                return json.loads(v)
            return [p.strip() for p in v.split(",") if p.strip()]
        return v

    # ------------------------------------------------------------------ derived
    @property
    def development(self) -> bool:
        return self.env == "development"

    @property
    def resolved_database_url(self) -> str:
        if self.database_url:
            return self.database_url
        return f"sqlite:///{(self.data_dir / 'dlcc.db').resolve()}"

    @property
    def queue_file(self) -> Path:
        return (self.data_dir / "queue.db").resolve()

    @property
    def resolved_metrics_dir(self) -> Path:
        return (self.metrics_dir or self.data_dir / "metrics").resolve()

    @property
    def resolved_sweep_interval(self) -> float:
        return self.sweep_interval or max(0.5, self.heartbeat_timeout / 4)

    def ensure_data_dir(self) -> Path:
        self.data_dir.mkdir(parents=True, exist_ok=True)
        return self.data_dir

    def check_secrets(self) -> None:
        """Refuse to start outside development with a missing or default token, and in any mode
        with a weak one (the development default excepted: the JSON API never accepts it)."""
        if not self.api_token and self.api_token_file is not None:
            self.api_token = read_or_create_token(self.api_token_file)
        if not self.development and (not self.api_token or self.api_token == DEFAULT_API_TOKEN):
            raise RuntimeError(
                f"DLCC_API_TOKEN is {'missing' if not self.api_token else 'the default'}; "
                f"set a secret token (DLCC_ENV={self.env} is not development)."
            )
        if self.api_token and self.api_token != DEFAULT_API_TOKEN:
            problem = token_strength_problem(self.api_token)
            if problem:
                raise RuntimeError(f"DLCC_API_TOKEN is too weak: {problem}")

    @property
    def api_token_accepted(self) -> bool:
        """Whether the JSON API accepts the configured token (never the public default)."""
        return bool(self.api_token) and self.api_token != DEFAULT_API_TOKEN

    def check_bind(self, host: str) -> None:
        """Refuse to serve development mode (no token on the pages) on a non-loopback address."""
        if self.development and not is_loopback(host):
            raise RuntimeError(
                f"development mode (DLCC_ENV=development) serves loopback addresses only, not {host!r}; "
                "set DLCC_ENV=production and a DLCC_API_TOKEN to serve other hosts"
            )

    def host_allowed(self, host_header: str) -> bool:
        """Whether a request's ``Host`` header (port ignored) names this service."""
        name = host_name(host_header)
        return "*" in self.allowed_hosts or name in {h.lower() for h in self.allowed_hosts}


def host_name(host_header: str) -> str:
    """``Host`` without its port, lower case (``[::1]:8000`` -> ``[::1]``)."""
    host = host_header.strip().lower()
    if host.startswith("["):
        return host.split("]", 1)[0] + "]"
    return host.rsplit(":", 1)[0] if host.count(":") == 1 else host


def is_loopback(host: str) -> bool:
    """Whether a bind address or host name is loopback only (``localhost``, 127/8, ``::1``)."""
    name = host.strip("[]").lower()
    if name == "localhost":
        return True
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False


HOW_TO_MAKE_A_TOKEN = "e.g. `python -c 'import secrets; print(secrets.token_urlsafe(32))'`"


def token_strength_problem(token: str) -> str:
    """Why ``token`` is weaker than 32 random bytes, or "" if it is not.

    The estimate is length x bits per character of the smallest alphabet holding it (hex: 4,
    base64/url-safe: 6, other printable: 6.5), and at least 10 distinct characters. A token that
    repeats a shorter pattern (``abcdefghijabcdefghij...``) or is mostly a run of consecutive
    characters (``abcdef...``, ``9876...``) is refused whatever its length: its few real bits are
    in the pattern."""
    if len(set(token)) < 10:
        return f"{len(set(token))} distinct characters; use {HOW_TO_MAKE_A_TOKEN}"
    period = repeat_period(token)
    if period:
        return f"a pattern of {period} characters repeated; use {HOW_TO_MAKE_A_TOKEN}"
    steps = sum(abs(ord(b) - ord(a)) == 1 for a, b in zip(token, token[1:], strict=False))
    if steps > (len(token) - 1) // 2:
        return f"{steps} of its {len(token) - 1} steps go to the next or previous character; use {HOW_TO_MAKE_A_TOKEN}"
    hexdigits = set("0123456789abcdefABCDEF")
    b64 = hexdigits | set("ghijklmnopqrstuvwxyzGHIJKLMNOPQRSTUVWXYZ-_+/=")
    per_char = 4.0 if set(token) <= hexdigits else 6.0 if set(token) <= b64 else math.log2(94)
    bits = len(token) * per_char
    if bits < MIN_TOKEN_BITS:
        return f"about {bits:.0f} bits; at least {MIN_TOKEN_BITS} (32 random bytes) are required, {HOW_TO_MAKE_A_TOKEN}"
    return ""


def repeat_period(text: str) -> int:
    """The shortest ``p`` (at most half the length) with ``text[i] == text[i + p]`` throughout, or 0."""
    for p in range(1, len(text) // 2 + 1):
        if text[p:] == text[:-p]:
            return p
    return 0


def read_or_create_token(path: Path) -> str:
    """The token stored in ``path``; a new one (32 random bytes, url-safe) if it does not exist."""
    path = Path(path)
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        except FileExistsError:  # another process created it first
            return path.read_text().strip()
        with os.fdopen(fd, "w") as f:
            f.write(secrets.token_urlsafe(32) + "\n")
    return path.read_text().strip()


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The process-wide settings, read once from the environment."""
    return Settings()
