"""A worker's resident memory after 50 jobs versus after 5 (target: within 20%, no leak).

RSS of the worker process itself (each solve runs in a child process that exits). Default jobs:
the seed arm, open-loop controller, no robustness runs (~2 s each); ``--full`` uses the seed job.
python bench/service_memory.py [--first 5 --total 50]
"""

from __future__ import annotations

import argparse
import time

from _service import quick_job, small_job, temp_service

from app.procutil import rss_bytes


def run(svc, c, n: int, tag: str, full: bool) -> None:
    make = small_job if full else quick_job
    ids = [svc.submit(c, make(f"{tag}-{i}"))["id"] for i in range(n)]
    for job_id in ids:
        svc.wait_status(c, job_id, {"succeeded", "infeasible", "failed", "cancelled"}, 1200, 0.2)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--first", type=int, default=5)
    ap.add_argument("--total", type=int, default=50)
    ap.add_argument("--full", action="store_true", help="seed jobs with the verified controller (slower)")
    args = ap.parse_args()
    svc = temp_service()
    svc.start_api()
    w = svc.start_worker()
    try:
        with svc.client() as c:
            time.sleep(2.0)
            start = rss_bytes(w.pid)
            run(svc, c, args.first, "a", args.full)
            time.sleep(1.0)
            after_first = rss_bytes(w.pid)
            t0 = time.perf_counter()
            run(svc, c, args.total - args.first, "b", args.full)
            time.sleep(1.0)
            after_total = rss_bytes(w.pid)
            elapsed = time.perf_counter() - t0
    finally:
        svc.stop()
    mb = 1 / 2**20
    print(
        f"worker RSS: start {start * mb:.1f} MiB, after {args.first} jobs {after_first * mb:.1f} MiB, "
        f"after {args.total} jobs {after_total * mb:.1f} MiB ({elapsed:.0f} s)"
    )
    print(f"  ratio {args.total}/{args.first} = {after_total / after_first:.3f} (target <= 1.20)")


if __name__ == "__main__":
    main()
