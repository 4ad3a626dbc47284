"""The device runs the exported C: the slot's controller as the C99 library ``dlcc export``
writes (:mod:`app.export.c_library`), compiled with the host's C compiler and called once per
tick through ``ctypes`` (:class:`app.export.native.NativeLaw`), so what the virtual gateway runs
and what a user flashes are one piece of code.

The library is generated from the slot's own float32 content (:func:`slot_to_document`), built
once per slot CRC-32 under the system's temporary directory, and used by :class:`SampledRun`
when present; without a compiler (or with ``DLCC_GATEWAY_NATIVE=0``), or if the build fails
(logged), the Python law (:mod:`app.gateway.law`, the oracle of the tests) runs instead.
"""

from __future__ import annotations

import logging
import os
import tempfile
import threading
from pathlib import Path

from app.export.native import NativeLaw, compiler
from app.export.slot import Slot, slot_to_document

log = logging.getLogger("dlcc.gateway")
_BUILD_LOCK = threading.Lock()


def native_enabled() -> bool:
    """Whether the device should run the compiled export: a C compiler and no opt-out."""
    return os.environ.get("DLCC_GATEWAY_NATIVE", "1") not in ("0", "false", "no") and compiler() is not None


def native_law(slot: Slot, crc: int, cache: Path | None = None) -> NativeLaw | None:
    """The compiled export of ``slot`` (CRC-32 ``crc``), or None when it cannot be built."""
    from app.export.c_library import c_library
    from app.export.limits import Limits
    from app.export.native import build

    directory = (cache or Path(tempfile.gettempdir()) / "dlcc-gateway-c") / f"{crc:08x}-{os.getpid()}"
    try:
        with _BUILD_LOCK:
            target = directory / "libdlcc.so"
            if not target.exists():
                directory.mkdir(parents=True, exist_ok=True)
                lib = c_library(slot_to_document(slot), limits=Limits(10**9, 1 << 40))
                for name, text in lib.files.items():
                    (directory / name).write_text(text)
                build(directory)
        return NativeLaw(target, slot.dof)
    except Exception:  # the Python law runs instead; the device must not fault for this
        log.warning("slot %08x: could not build the C law; running the Python law", crc, exc_info=True)
        return None
