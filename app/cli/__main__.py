"""``python -m app.cli``: the ``dlcc`` command."""

from app.cli import main

main()
