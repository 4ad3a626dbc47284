"""What the JSON API (:mod:`app.api`) and the browser pages (:mod:`app.web`) share, neither
importing the other:

- :mod:`app.http.deps`: the request dependencies (``SettingsDep``, ``StoreDep``, ``QueueDep``,
  ``WriteAuth``, ``PageAuth``) over ``request.app.state``.
- :mod:`app.http.security`: token comparison, failed-auth throttling, session and CSRF cookies.
- :mod:`app.http.write_gate`: the write-token check before any request body is read.
- :mod:`app.http.errors`: domain errors and validation errors as responses (422 naming the field).
- :mod:`app.http.views`: the job view and the shared response declarations.
- :mod:`app.http.examples`: example job documents (OpenAPI, the page form).
- :mod:`app.http.urdf_upload`: a job submitted as a form with its URDF file.
"""
