"""Fixtures of the study tests: the worker tests' temporary services and scale-out service."""

from tests.worker.conftest import scale_out_service, service_factory  # noqa: F401
