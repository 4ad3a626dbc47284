"""Did an IPOPT solve fail because memory ran out? Under an address-space limit
(``DLCC_JOB_MEMORY_LIMIT``, ``RLIMIT_AS`` in the worker's child) MUMPS's refused allocation does
not always surface as ``Insufficient_Memory``: IPOPT falls back to its restoration phase, which
fails at once (``Restoration_Failed`` at iteration 0 or 1), and the pipeline would read that as
an infeasible path. Such an early failure while the process's address space reached its limit
is an allocation failure, not an answer about the robot.
"""

from __future__ import annotations

import resource

MEMORY_STATUS = "Insufficient_Memory"
EARLY_FAILURES = ("Restoration_Failed", "Error_In_Step_Computation", "Invalid_Number_Detected", "Internal_Error")
EARLY_ITERATIONS = 2  # IPOPT iterations up to which such a failure is suspect
LIMIT_HEADROOM = 64 * 2**20  # bytes: a peak address space this close to the limit means it was hit


def address_space_limit() -> int | None:
    """This process's soft ``RLIMIT_AS`` in bytes, or None when unlimited."""
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    return None if soft == resource.RLIM_INFINITY else int(soft)


def peak_address_space() -> int:
    """The process's largest address space so far (``VmPeak``, bytes); 0 where unknown."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            return next(int(line.split()[1]) * 1024 for line in fh if line.startswith("VmPeak:"))
    except (OSError, StopIteration, ValueError, IndexError):
        return 0


def allocation_failed(status: str, iterations: int) -> bool:
    """Whether an IPOPT solve that ended ``status`` after ``iterations`` ran out of memory."""
    if status == MEMORY_STATUS:
        return True
    limit = address_space_limit()
    if limit is None or status not in EARLY_FAILURES or iterations > EARLY_ITERATIONS:
        return False
    return limit - peak_address_space() < LIMIT_HEADROOM
