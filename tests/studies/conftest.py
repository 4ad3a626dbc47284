"""Fixtures of the study tests: the worker tests' temporary services, fresh PostgreSQL database
and unique Redis key prefix."""

from tests.worker.conftest import service_factory  # noqa: F401
from tests.worker.test_scale_out import fresh_postgres, queue_name  # noqa: F401
