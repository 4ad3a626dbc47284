"""The float32 build compiles for a Cortex-M4F (issue 31, item 3) with Debian's
``gcc-arm-none-eabi`` through the export's own ``make cortex-m4``: no warning, no library call
beyond ``sinf``/``cosf``/``sqrtf`` and no double-precision helper (``__aeabi_d*``: the M4F's FPU
is single precision, so one would mean software floating point in the loop), and the table
object's size is the ``DLCC_TABLE_BYTES`` the header states. Skipped with a one-line reason when
the toolchain is absent, a failure under ``DLCC_REQUIRE_SERVICES=1`` (``.ci/run`` installs it)."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

from app.export.c_library import c_library
from app.solver.gains.table import as_stored
from tests.conftest import require

FIXTURE = Path(__file__).resolve().parents[1] / "web" / "fixtures" / "seed-harmonic-robust.result.json"
ALLOWED = {"sinf", "cosf", "sqrtf", "dlcc_coefficients", "dlcc_u_ff", "dlcc_x_ref"}


def test_float32_build_for_cortex_m4f(tmp_path: Path) -> None:
    require(shutil.which("arm-none-eabi-gcc") is not None, "arm-none-eabi-gcc (apt-get install gcc-arm-none-eabi)")
    gains = json.loads(FIXTURE.read_text())["gains"]
    for key in ("coefficients", "u_ff", "x_ref", "q_d"):  # as the solver exports them today
        gains[key] = as_stored(gains[key]).tolist()
    lib = c_library(gains)
    for name, text in lib.files.items():
        (tmp_path / name).write_text(text)
    run = subprocess.run(["make", "-s", "cortex-m4"], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert run.stderr == ""
    sizes = {
        m.group(4): (int(m.group(1)), int(m.group(2)), int(m.group(3)))
        for m in re.finditer(r"^\s*(\d+)\s+(\d+)\s+(\d+)\s+\d+\s+[0-9a-f]+\s+(\S+)$", run.stdout, re.M)
    }
    print(sizes)
    assert sizes["dlcc_table.m4.o"] == (lib.table_bytes, 0, 0) and lib.table_bytes == 4 * 1001 * (10 + 6)
    assert 0 < sizes["dlcc_controller.m4.o"][0] < 4096 and sizes["dlcc_controller.m4.o"][1:] == (0, 0)
    for obj in ("dlcc_controller.m4.o", "dlcc_table.m4.o"):
        nm = subprocess.run(["arm-none-eabi-nm", "-u", obj], cwd=tmp_path, capture_output=True, text=True, check=True)
        undefined = {line.split()[-1] for line in nm.stdout.splitlines() if line.strip()}
        assert undefined <= ALLOWED, undefined
    dump = subprocess.run(["arm-none-eabi-objdump", "-d", "dlcc_controller.m4.o"], cwd=tmp_path,
                          capture_output=True, text=True, check=True).stdout  # fmt: skip
    assert "vmul.f32" in dump and "__aeabi_d" not in dump
