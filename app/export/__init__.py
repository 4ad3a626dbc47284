"""Exports of a verified controller outside the service: a self-contained C99 library
(:mod:`app.export.c_library`) and the table as MATLAB/Octave ``.mat`` and NumPy ``.npz``
(:mod:`app.export.arrays`). Pure code generation: no web, no database (docs/firmware.md)."""
