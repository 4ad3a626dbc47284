"""Browser pages of the DLCC service.

- :mod:`app.web.routes`: the HTML pages (``/``, ``/jobs/{id}``, ``/compare``), the server-side
  form submission (``POST /submit``) and the plot endpoint
  ``GET /api/v1/jobs/{id}/plots/{name}.png|svg``; included by ``app.main.create_app``
  (``router``, ``plots_router``, ``compare_router`` and ``static_files()`` at ``/static``).
- :mod:`app.web.plot_overlay`: several jobs on one chart per plot (the compare page).
- :mod:`app.web.forms`: guided form <-> job document, with errors keyed by form field.
- :mod:`app.web.plots`: matplotlib (Agg) figures drawn from a result document, cached under
  ``<data_dir>/plots``; the drawings in :mod:`app.web.plot_arm` (tool path, arm),
  :mod:`app.web.plot_joints` (angles, velocities, torques), :mod:`app.web.plot_error` (tracking
  error, robustness, tube) and :mod:`app.web.plot_gains` (controller coefficients), on
  :mod:`app.web.plot_data` (what they read from a result) and :mod:`app.web.plot_layout`
  (style, lock, joint panels).
- :mod:`app.web.explain`: results and failures in words.
- :mod:`app.services.as_deployed`: how a job was verified (rate, hold, delay), the sampled loop's
  spectral radius, nominal vs robust capacity (shared with the ``dlcc solve`` table).
- :mod:`app.web.plot_tube`: the tracking-error tube over an uncertainty set (plot ``tube``).
- :mod:`app.web.deploy`: the job page's "Deploy to arm" section (``static/deploy.js``), served
  server-side by the gateway services under ``/jobs/{id}/deploy...``.

Token handling of the form: in development mode (``DLCC_ENV=development``) the page submits with
the server's own token (it never reaches the browser); in any other mode the form has a token
field and the server compares it with ``DLCC_API_TOKEN`` before creating the job. The deploy
section does the same (token field sent as ``X-DLCC-Token`` to our own proxy, never to the API).
Both rules live in :class:`app.http.deps.PageAuth`.
"""
