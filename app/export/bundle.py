"""The C library as one zip archive (``GET /api/v1/jobs/{id}/controller.zip``)."""

from __future__ import annotations

import io
import zipfile
from typing import Any

from app.export.c_library import c_library
from app.export.limits import Limits

FOLDER = "dlcc-controller"
_EPOCH = (1980, 1, 1, 0, 0, 0)  # fixed member times: the same table gives the same bytes


def controller_zip(gains: dict[str, Any], *, forced: str | None = None, limits: Limits | None = None) -> bytes:
    """``dlcc-controller/`` with the files of :func:`app.export.c_library.c_library`."""
    lib = c_library(gains, limits=limits, forced=forced)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name, text in lib.files.items():
            z.writestr(zipfile.ZipInfo(f"{FOLDER}/{name}", _EPOCH), text)
    return buf.getvalue()
