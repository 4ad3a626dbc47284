"""The README's shell walk-throughs run as written in a fresh pair of terminals (issue 30, item 6):
the token a client sends is read from the file the Service section writes (``.dlcc-token``), never
from a ``$DLCC_API_TOKEN`` that no terminal exported, and every server started there is given it."""

from __future__ import annotations

import re
from pathlib import Path

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()
BLOCKS = re.findall(r"```(?:sh|bash)\n(.*?)```", README, re.S)


def test_the_readme_has_its_walk_throughs() -> None:
    assert len(BLOCKS) >= 5
    assert any("POST localhost:8000/api/v1/studies" in b for b in BLOCKS)


def test_every_client_block_reads_the_token_from_the_token_file() -> None:
    users = [b for b in BLOCKS if re.search(r"\$\{?TOKEN\b", b)]
    assert len(users) >= 3  # the jobs walk-through, studies, the gateway
    for block in users:
        assert "TOKEN=$(cat .dlcc-token)" in block, block


def test_no_block_reads_a_token_variable_it_never_set() -> None:
    for block in BLOCKS:
        assert not re.search(r"\$\{?DLCC_API_TOKEN\b", block), block


def test_every_server_started_in_a_block_is_given_the_token() -> None:
    starts = [line for b in BLOCKS for line in b.splitlines() if re.search(r"\bmake run\b|\bdlcc serve\b", line)]
    assert starts
    for line in starts:
        code = line.split("#", 1)[0]
        if code.strip():
            assert "DLCC_API_TOKEN=$(cat .dlcc-token)" in code, line
