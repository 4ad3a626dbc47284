"""The job queue: huey's storage used as a durable transport of job ids.

SqliteHuey under the data directory by default, RedisHuey when ``DLCC_QUEUE_URL=redis://...``.
The jobs table stays the system of record: a message only says "look at job X"; the worker
claims the row with a compare-and-set, so duplicate or stale messages are harmless. huey does
not acknowledge messages, so a message lost with a dying worker is recovered by the sweeper.

A message is the JSON text ``{"job_id": "<id>"}``, written to and read from huey's storage
directly: nothing in the queue is ever unpickled, so whoever can write to Redis or ``queue.db``
can at most name a job id (which the claim checks), never run code in a worker.
"""

from __future__ import annotations

import json
import logging

from huey import Huey, RedisHuey, SqliteHuey

from app.schemas.ids import is_id
from app.settings import Settings

log = logging.getLogger("dlcc.worker")

FRONT_PRIORITY = 10.0  # SQLite storage: served before ordinary messages


def encode(job_id: str) -> bytes:
    """The wire form of a message naming ``job_id``."""
    return json.dumps({"job_id": job_id}, separators=(",", ":")).encode()


def decode(data: bytes | str | None) -> str | None:
    """The job id a message names, or None for anything that is not our JSON message."""
    if data is None:
        return None
    try:
        body = json.loads(data)
    except (ValueError, UnicodeDecodeError):
        return None
    job_id = body.get("job_id") if isinstance(body, dict) else None
    if is_id(job_id):
        return job_id
    return None


class JobQueue:
    """Enqueue / dequeue job ids over huey storage."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.huey = make_huey(settings)
        self.storage = self.huey.storage
        self._redis = isinstance(self.huey, RedisHuey)

    def enqueue(self, job_id: str, front: bool = False) -> None:
        """Append a message for ``job_id``; ``front`` puts it before every ordinary message
        (re-enqueued orphans and requeued jobs do not wait behind newer jobs)."""
        if front:
            self.enqueue_front([job_id])
        else:
            self.storage.enqueue(encode(job_id))

    def enqueue_front(self, job_ids: list[str]) -> None:
        """Put messages for ``job_ids`` (oldest first) before every ordinary message, served in
        that order."""
        if self._redis:  # huey pops from the right: push the youngest first
            for job_id in reversed(job_ids):
                self.storage.conn.rpush(self.storage.queue_key, encode(job_id))
            return
        for job_id in job_ids:  # SQLite: by priority, then insertion order
            self.storage.enqueue(encode(job_id), priority=FRONT_PRIORITY)

    def dequeue(self) -> str | None:
        """Pop one job id (blocking up to ~1 s on Redis), or None. A message that is not ours
        (not JSON, a pickled huey task) is dropped with a warning."""
        data = self.storage.dequeue()
        if data is None:
            return None
        job_id = decode(data)
        if job_id is None:
            log.warning("queue: dropped a message that is not a job id (%d bytes)", len(data))
        return job_id

    def pending(self, limit: int = 10_000) -> set[str]:
        """Job ids of the messages waiting in the queue (at most ``limit`` looked at)."""
        return {j for j in (decode(d) for d in self.storage.enqueued_items(limit)) if j is not None}

    def depth(self) -> int:
        return int(self.storage.queue_size())

    def flush(self) -> None:
        self.storage.flush_queue()


def make_huey(settings: Settings) -> Huey:
    url = settings.queue_url.strip()
    if url.startswith(("redis://", "rediss://", "unix://")):
        return RedisHuey(name=settings.queue_name, url=url, results=False, blocking=True, read_timeout=1)
    if url:
        raise ValueError(f"DLCC_QUEUE_URL must be empty (SQLite) or redis://...; got {url!r}")
    settings.ensure_data_dir()
    return SqliteHuey(name=settings.queue_name, filename=str(settings.queue_file), results=False, timeout=30)
