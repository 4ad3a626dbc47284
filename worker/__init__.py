"""The queue consumer: claims jobs, runs the solver in supervised child processes.

Layout: :mod:`worker.child` (solver child process), :mod:`worker.supervisor` (one attempt of one
job), :mod:`worker.consumer` (slots, sweeper, signals), ``python -m worker`` / ``dlcc worker``;
the queue it reads is :mod:`app.services.queue` (huey transport). The worker imports the app,
the app never the worker.
"""
