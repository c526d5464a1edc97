"""Generic pythonfmu glue shared by the project's FMUs; no physics here.

- :mod:`fmi_adapter.slave`: :class:`GuardedSlave`, a pythonfmu slave base class that
  never lets an exception escape, with array ports, finite-value checks, full FMU state
  and an honest ModelStructure.
- :mod:`fmi_adapter.shim`: the small C binary that reports the slave's errors as
  fmi2Error (pythonfmu alone can only say fmi2Discard or fmi2Fatal).
"""
from .slave import ERROR, OK, STATUS_VALUE_REFERENCE, GuardedSlave, SlaveError

__all__ = ["ERROR", "OK", "STATUS_VALUE_REFERENCE", "GuardedSlave", "SlaveError"]
