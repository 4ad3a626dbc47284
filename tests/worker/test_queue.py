"""The queue backend follows the queue URL, and the settings refuse a default token outside
development mode."""

from __future__ import annotations

from pathlib import Path

import pytest
from huey import RedisHuey, SqliteHuey

from app.services.queue import JobQueue, make_huey
from app.settings import Settings


def test_queue_backend_follows_the_url(tmp_path: Path) -> None:
    assert isinstance(make_huey(Settings(data_dir=tmp_path)), SqliteHuey)
    assert isinstance(make_huey(Settings(data_dir=tmp_path, queue_url="redis://127.0.0.1:6379/0")), RedisHuey)
    with pytest.raises(ValueError):
        make_huey(Settings(data_dir=tmp_path, queue_url="amqp://x"))
    q = JobQueue(Settings(data_dir=tmp_path))
    q.enqueue("abc")
    assert q.depth() == 1 and q.dequeue() == "abc" and q.dequeue() is None


def test_settings_refuse_default_token_outside_development(tmp_path: Path) -> None:
    Settings(data_dir=tmp_path).check_secrets()  # development: fine
    with pytest.raises(RuntimeError, match="DLCC_API_TOKEN"):
        Settings(env="production").check_secrets()
    with pytest.raises(RuntimeError, match="missing"):
        Settings(env="production", api_token="").check_secrets()
    Settings(env="production", api_token="s3cret-token-Kq3vZ8pW1xYb7N2mR5tL0cJ9hF4dG6sA").check_secrets()  # item 16
    assert Settings(serial_allowlist="/dev/ttyUSB0, /dev/ttyACM0").serial_allowlist == [
        "/dev/ttyUSB0",
        "/dev/ttyACM0",
    ]
