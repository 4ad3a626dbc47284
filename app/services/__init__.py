"""The service floor: what the HTTP API and the browser pages do, without HTTP.

- :mod:`app.services.validation`: is a job document acceptable (schema, model checks, limits)?
- :mod:`app.services.jobs`: submit, look up, cancel, result, listings.
- :mod:`app.services.devices`: operations on an arm gateway (port policy, lock, device call).
- :mod:`app.services.deploy`: deploy a job's controller (gate, device, history).
- :mod:`app.services.errors`: the domain errors; the adapters turn them into responses.

Nothing here imports FastAPI or Starlette.
"""
