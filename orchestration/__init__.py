"""Orchestration in four layers, each importing only the ones before it (tests/unit/test_layers.py):

- ``cosim``: a generic FMI 2.0 and 3.0 co-simulation core that names nothing of this project;
- ``config``: scenario and study files, resolved against FMU files into a system;
- ``rijke``: what the plant and controller mean to a run (roles, summary, the monolithic
  reference, figures);
- the application (this package's own modules: run, results, build, sweep, exports,
  studies) and, on top, ``cli``, one module per command.
"""
