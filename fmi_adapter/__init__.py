"""Generic pythonfmu glue shared by the project's FMUs; no physics here.

- :mod:`fmi_adapter.slave`: :class:`GuardedSlave`, a pythonfmu slave base class that
  never lets an exception escape, with array ports, a block of port values shared with
  the FMU's binary, finite-value checks, full FMU state and an honest ModelStructure.
- :mod:`fmi_adapter.binary`: the FMU's C binary (``fmu_binary.c``) in front of
  pythonfmu's: it starts Python in hosts without one, checks the FMI calling sequence,
  reports errors as fmi2Error and serves port values from memory.
"""
from .slave import ERROR, OK, GuardedSlave, SlaveError

__all__ = ["ERROR", "OK", "GuardedSlave", "SlaveError"]
