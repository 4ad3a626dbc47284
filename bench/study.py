"""Study wall time: the duration study of the seed harmonic example (examples/seed-harmonic.json,
``trajectory.duration`` from 0.4 to 3 s) through the service with 1, 2 and 4 worker processes,
locally with ``dlcc study --workers 1``, and against the same points as independent
``dlcc solve`` runs one after the other (one worker). Target: study on one worker <= 0.6x the
independent runs.

    python bench/study.py [--points 40] [--coarse] [--workers 1,2,4] [--repeat 1]

``--coarse``: 10 elements, a 200 Hz controller and no robustness runs (the test suite's case),
for a quick look. Wall times depend on the machine's other load: the load average is printed
before and after, and every ratio is taken within one run of this script.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _service import AUTH, running_service

REPO = Path(__file__).resolve().parents[1]
TERMINAL = {"finished", "cancelled"}


def children_cpu() -> float:
    """CPU seconds (user + system) of the finished child processes and their reaped descendants:
    the API, the workers and their solver children, the ``dlcc`` processes and their pools."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def study_body(points: int, coarse: bool) -> dict:
    base = json.loads((REPO / "examples" / "seed-harmonic.json").read_text())
    if coarse:
        base["discretization"] = {"elements": 10, "degree": 3, "scheme": "radau"}
        base["controller"] = {"type": "hjb-tracking", "rate_hz": 200.0}
        base["verification"] = {"robustness": False}
    axes = [{"path": "trajectory.duration", "start": 0.4, "stop": 3.0, "num": points}]
    return {"name": "bench: seed harmonic vs duration", "base": base, "axes": axes}


def through_service(body: dict, workers: int) -> tuple[float, dict]:
    """Wall time from the submit to the study finished, and the study."""
    with running_service(workers) as (_, c):
        t0 = time.perf_counter()
        r = c.post("/studies", json=body, headers=AUTH)
        r.raise_for_status()
        study_id = r.json()["id"]
        while True:
            study = c.get(f"/studies/{study_id}").json()
            if study["status"] in TERMINAL:
                return time.perf_counter() - t0, study
            time.sleep(0.25)


def _dlcc(*args: str) -> list[str]:
    return [sys.executable, "-c", "import sys; from app.cli import main; sys.argv[0] = 'dlcc'; main()", *args]


def independent(body: dict, tmp: Path) -> tuple[float, list[float | None], dict[str, float]]:
    """The study's points as separate ``dlcc solve --json`` runs, one after the other; the wall
    time, the capacities and where the runs' time went (summed from their result documents:
    ``nlp`` the IPOPT solves, ``verify`` the verification simulations, ``other`` the rest of
    the pipeline; the process start-up is the wall time less all three)."""
    from app.schemas.study import StudyRequest
    from app.services.studies import expand
    from app.settings import Settings

    points = expand(StudyRequest.model_validate(body), Settings(data_dir=tmp))
    caps = []
    spent = {"nlp": 0.0, "verify": 0.0, "other": 0.0}
    t0 = time.perf_counter()
    for i, p in enumerate(points):
        path = tmp / f"point-{i}.json"
        path.write_text(json.dumps(p.document))
        out = subprocess.run(_dlcc("solve", str(path), "--json"), cwd=REPO, capture_output=True, text=True)
        result = json.loads(out.stdout) if out.returncode == 0 else {}
        caps.append(result.get("dlcc_kg"))
        nlp = sum(float(s.get("seconds") or 0.0) for s in result.get("stages") or [])
        spent["nlp"] += nlp
        spent["verify"] += float(result.get("verify_seconds") or 0.0)
        spent["other"] += float(result.get("solve_seconds") or 0.0) - nlp
    return time.perf_counter() - t0, caps, spent


def local_study(body: dict, tmp: Path, workers: int) -> float:
    path = tmp / "study.json"
    path.write_text(json.dumps(body))
    t0 = time.perf_counter()
    subprocess.run(_dlcc("study", str(path), "--workers", str(workers), "--json"), cwd=REPO, check=True,
                   capture_output=True)  # fmt: skip
    return time.perf_counter() - t0


def one_run(body: dict, workers: list[int], tmp: Path) -> dict[str, float]:
    """One measurement: the service study with each worker count, ``dlcc study --workers 1``
    and the independent runs, printed; returns its ratios (``service``, ``local``, ``floor``,
    ``own``, ``speedup{w}``)."""
    service, cpu = {}, {}
    for w in workers:
        c0 = children_cpu()
        service[w], study = through_service(body, w)
        cpu[f"service{w}"] = children_cpu() - c0
        counts = {k: v for k, v in study["counts"].items() if v}
        print(f"  service, {w} worker process(es): {service[w]:7.1f} s wall, {cpu[f'service{w}']:6.1f} s CPU  {counts}")
    c0 = children_cpu()
    local = local_study(body, tmp, 1)
    cpu["local"] = children_cpu() - c0
    print(f"  dlcc study --workers 1:          {local:7.1f} s wall, {cpu['local']:6.1f} s CPU")
    c0 = children_cpu()
    alone, caps, spent = independent(body, tmp)
    cpu["alone"] = children_cpu() - c0
    print(f"  {len(caps)} independent dlcc solve runs: {alone:7.1f} s wall, {cpu['alone']:6.1f} s CPU")
    start_up = alone - sum(spent.values())
    print(f"    of which IPOPT solves {spent['nlp']:.1f} s, verification {spent['verify']:.1f} s, the rest of the"
          f" pipeline {spent['other']:.1f} s, process start-up {start_up:.1f} s")
    ratios = {"local": local / alone, "floor": (spent["nlp"] + spent["verify"]) / alone,
              "own": sum(spent.values()) / alone}  # fmt: skip
    print(f"  floor: the points' own IPOPT solves + verification / independent runs = {ratios['floor']:.2f}")
    print(f"  the points' own pipeline work (IPOPT, verification, transcription, Riccati sweep, table, report)"
          f" / independent runs = {ratios['own']:.2f} (a study that shares only the process start-up lands"
          " near this)")
    if 1 in service:
        ratios["service"] = service[1] / alone
        print(f"  CPU ratio service study (1 worker) / independent runs = {cpu['service1'] / cpu['alone']:.2f}")
    print(f"  CPU ratio dlcc study --workers 1 / independent runs     = {cpu['local'] / cpu['alone']:.2f}")
    if 1 in service:
        print(f"  ratio service study (1 worker) / independent runs = {ratios['service']:.2f} (target <= 0.60)")
    print(f"  ratio dlcc study --workers 1 / independent runs     = {ratios['local']:.2f}")
    for w in sorted(service):
        if w != 1 and 1 in service:
            ratios[f"speedup{w}"] = service[1] / service[w]
            print(f"  speed-up with {w} workers: {ratios[f'speedup{w}']:.2f}x")
    return ratios


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=40)
    ap.add_argument("--coarse", action="store_true")
    ap.add_argument("--workers", default="1,2,4")
    ap.add_argument("--repeat", type=int, default=1, help="measurements; medians printed when > 1")
    args = ap.parse_args()
    body = study_body(args.points, args.coarse)
    tmp = Path(tempfile.mkdtemp(prefix="dlcc-bench-study-"))
    print(f"{os.cpu_count()} CPUs, load average before: {os.getloadavg()[0]:.2f}")
    variant = "coarse" if args.coarse else "as in examples/"
    print(f"{args.points} points of the seed harmonic duration study ({variant})")
    runs = []
    for k in range(args.repeat):
        if args.repeat > 1:
            print(f"run {k + 1} of {args.repeat}")
        runs.append(one_run(body, [int(x) for x in args.workers.split(",")], tmp))
    if args.repeat > 1:
        print(f"medians of {args.repeat} runs:")
        for key in runs[0]:
            values = [r[key] for r in runs]
            print(f"  {key}: {statistics.median(values):.2f}  ({', '.join(f'{v:.2f}' for v in values)})")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
