"""Reuse of built transcriptions across the jobs one process solves (the points of a study).

A :class:`~app.solver.nlp.transcription.Transcription` (the CasADi functions of every constraint
group, the structured Jacobian and Hessian, the IPOPT instance) depends on the robot, the
actuators, the reference motion, the weights, the mesh and the controller's hold, but not on
what reaches it only through the bounds of a stage (:func:`app.solver.nlp.stage_bounds.stage_bounds`
reads ``tolerance``, ``final_state`` and the payload mass from ``tr.p`` at every solve; the
payload body is part of the model, so of the key). So two jobs
that differ only there (a ``tolerance`` or ``payload.mass`` axis, or the same document twice)
share one transcription: on a hit it is rebound to the new job's problem and reset to the hold
points it was built with (:meth:`~app.solver.nlp.transcription.Transcription.reset`; the refined
NLPs of the previous job are kept, so re-refining to the same points rebuilds nothing). Every
solve passes its own start point and multipliers, so a reused transcription gives the same
iterates as a fresh one.

The cache is per process and bounded (:data:`MAX_ENTRIES`, least recently used first out);
:func:`stats` counts hits and builds (for benchmarks and tests).
"""

from __future__ import annotations

import json
import threading
from collections import OrderedDict
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from app.solver.nlp.transcription import Transcription
    from app.solver.problem.build import Problem

MAX_ENTRIES = 4

# Fields of the job document that a transcription never reads when it is built.
BOUND_ONLY_FIELDS = frozenset({"name", "tolerance", "final_state", "payload", "verification", "uncertainty"})

_entries: OrderedDict[tuple, Transcription] = OrderedDict()
_lock = threading.Lock()
_counts = {"hits": 0, "builds": 0}


def key(problem: Problem, family: str, time_limit: float, hold_seconds: float) -> tuple:
    """What the transcription of ``problem`` is built from: the job document without
    :data:`BOUND_ONLY_FIELDS`, the payload body (per kg, which the model's dynamics carry; the
    payload's mass is a bound), the family, the IPOPT wall-time limit and the hold (s)."""
    spec = problem.spec.model_dump(mode="json", exclude=set(BOUND_ONLY_FIELDS))
    body = problem.robot_document().get("payload_body")
    return (json.dumps(spec, sort_keys=True), json.dumps(body, sort_keys=True), family, float(time_limit),
            float(hold_seconds))  # fmt: skip


def transcription(problem: Problem, family: str, time_limit: float = 600.0, hold_seconds: float = 0.0) -> Transcription:
    """The transcription of ``problem`` for ``family``: a cached one rebound to ``problem``, or a
    new one (then cached)."""
    from app.solver.nlp.transcription import Transcription

    k = key(problem, family, time_limit, hold_seconds)
    with _lock:
        tr = _entries.get(k)
        if tr is not None:
            _entries.move_to_end(k)
            _counts["hits"] += 1
            tr.p = problem
            tr.reset()
            return tr
    tr = Transcription(problem, family, time_limit, hold_seconds=hold_seconds)
    with _lock:
        _counts["builds"] += 1
        _entries[k] = tr
        while len(_entries) > MAX_ENTRIES:
            _entries.popitem(last=False)
    return tr


def stats() -> dict[str, int]:
    """Hits and builds since the process started (or :func:`clear`)."""
    with _lock:
        return {**_counts, "entries": len(_entries)}


def clear() -> None:
    with _lock:
        _entries.clear()
        _counts.update(hits=0, builds=0)
