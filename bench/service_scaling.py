"""A batch of 8 seed jobs on 2 workers versus 1 worker (target: 2 workers <= 0.6x the time).

Wall time from the first submit to the last job finished.   python bench/service_scaling.py [--jobs 8]
"""

from __future__ import annotations

import argparse
import os
import time

from _service import running_service, small_job


def batch(workers: int, jobs: int) -> tuple[float, float]:
    """Wall time of the batch and the mean solve_seconds per job."""
    with running_service(workers) as (svc, c):
        t0 = time.perf_counter()
        ids = [svc.submit(c, small_job(f"batch-{i}"))["id"] for i in range(jobs)]
        solve = []
        for job_id in ids:
            j = svc.wait_status(c, job_id, {"succeeded", "infeasible", "failed", "cancelled"}, 1200, 0.1)
            assert j["status"] == "succeeded", j
            solve.append(j["summary"]["solve_seconds"])
        return time.perf_counter() - t0, sum(solve) / len(solve)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--jobs", type=int, default=8)
    args = ap.parse_args()
    print(f"{os.cpu_count()} CPUs, load average before: {os.getloadavg()[0]:.2f}")
    one, s1 = batch(1, args.jobs)
    two, s2 = batch(2, args.jobs)
    print(
        f"{args.jobs} seed jobs: 1 worker {one:.1f} s (mean solve {s1:.1f} s), "
        f"2 workers {two:.1f} s (mean solve {s2:.1f} s)"
    )
    print(f"  ratio 2/1 = {two / one:.2f} (target <= 0.60); load average after: {os.getloadavg()[0]:.2f}")
    print("  (solve_seconds growing with 2 workers means the cores were not free: other load on the machine)")


if __name__ == "__main__":
    main()
