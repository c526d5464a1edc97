"""What several test modules share: paths, FMU loaders, raw FMI probes in a subprocess,
a mock slave for the core, and a recorder of the master's steps. pyproject's
``pythonpath`` puts ``tests/`` on the path, so tests import ``helpers.<module>``."""
