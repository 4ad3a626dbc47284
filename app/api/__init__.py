"""The JSON API under ``/api/v1``, one router a module: :mod:`~app.api.jobs`, :mod:`~app.api.studies`,
:mod:`~app.api.system` (health, metrics, docs), :mod:`~app.api.gateway`, :mod:`~app.api.robots`;
composed with the pages by :func:`app.main.create_app`. What the pages share with the API
(dependencies, security, errors, views) is :mod:`app.http`; the work itself is :mod:`app.services`.
"""
