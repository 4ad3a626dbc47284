"""The queue consumer: claims jobs, runs the solver in supervised child processes.

Layout: :mod:`app.services.queue` (huey transport), :mod:`worker.child` (solver child process),
:mod:`worker.supervisor` (one attempt of one job), :mod:`worker.consumer` (slots, sweeper,
signals), ``python -m worker`` / ``dlcc worker``.
"""
