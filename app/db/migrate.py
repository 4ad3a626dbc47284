"""Apply the Alembic migrations programmatically (``dlcc db upgrade``, ``dlcc serve``).

Alembic's set-up chatter at every start (one "setup plugin ..." line per autogenerate plugin, and
"Context impl ..." / "Will assume ... DDL") is logged at DEBUG instead of INFO; the "Running
upgrade" lines stay at INFO."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from alembic.config import Config

REPO_ROOT = Path(__file__).resolve().parents[2]


def migrations_root() -> Path:
    """The directory holding ``alembic/``: the source tree, else the working directory (image)."""
    for root in (REPO_ROOT, Path.cwd()):
        if (root / "alembic" / "env.py").exists():
            return root
    raise FileNotFoundError("alembic/ not found next to the app package nor in the working directory")


class _SetupAsDebug(logging.Filter):
    """Turns Alembic's INFO set-up records into DEBUG ones, kept only where DEBUG is enabled."""

    PREFIXES = ("setup plugin ", "Context impl ", "Will assume ")

    def filter(self, record: logging.LogRecord) -> bool:
        if record.levelno != logging.INFO or not record.getMessage().startswith(self.PREFIXES):
            return True
        record.levelno, record.levelname = logging.DEBUG, "DEBUG"
        return logging.getLogger(record.name).isEnabledFor(logging.DEBUG)


_QUIET = _SetupAsDebug()


def quiet_setup_logs() -> None:
    """Install :class:`_SetupAsDebug` on Alembic's loggers (once)."""
    for name in ("alembic.runtime.plugins", "alembic.runtime.migration"):
        logger = logging.getLogger(name)
        if _QUIET not in logger.filters:
            logger.addFilter(_QUIET)


def alembic_config(url: str | None = None) -> Config:
    quiet_setup_logs()  # first: importing alembic logs its plugins' set-up
    from alembic.config import Config

    root = migrations_root()
    ini = root / "alembic.ini"
    cfg = Config(str(ini)) if ini.exists() else Config()
    cfg.set_main_option("script_location", str(root / "alembic"))
    cfg.attributes["configure_logging"] = False
    if url:
        cfg.set_main_option("sqlalchemy.url", url.replace("%", "%%"))
    return cfg


def upgrade(url: str | None = None, revision: str = "head") -> None:
    """Bring the database at ``url`` (default: from the settings) to ``revision``."""
    cfg = alembic_config(url)
    from alembic import command

    command.upgrade(cfg, revision)
